"""core/include/imuarm/chips.h, the C code's one copy of the chips' data-sheet facts, against imuarm.chips.

The values come from the compiled header (imuarm._core.CHIPS, filled by bindings/cal_binding.cpp), so what is
checked is the doubles the C code holds; equal means equal bits (a float.hex comparison), not "close".
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from imuarm import _core, chips

CHIPS_H = Path(__file__).resolve().parents[1] / "core" / "include" / "imuarm" / "chips.h"

# Each macro of chips.h and what imuarm.chips says it is.
EXPECTED = {
    "IMU_STANDARD_GRAVITY_M_S2": chips.STANDARD_GRAVITY_M_S2,
    "IMU_UT_PER_GAUSS": chips.UT_PER_GAUSS,
    "IMU_PI": math.pi,
    "IMU_ADXL345_LSB_PER_G": chips.ADXL345_LSB_PER_G,
    "IMU_ADXL345_SELF_TEST_MIN_LSB": tuple(lo for lo, _ in chips.ADXL345_SELF_TEST_LIMITS_LSB),
    "IMU_ADXL345_SELF_TEST_MAX_LSB": tuple(hi for _, hi in chips.ADXL345_SELF_TEST_LIMITS_LSB),
    "IMU_ITG3200_LSB_PER_DEG_S": chips.ITG3200_LSB_PER_DEG_S,
    "IMU_ITG3200_TEMP_LSB_PER_C": chips.ITG3200_TEMP_LSB_PER_C,
    "IMU_ITG3200_TEMP_OFFSET_LSB": chips.ITG3200_TEMP_OFFSET_LSB,
    "IMU_ITG3200_TEMP_REFERENCE_C": chips.ITG3200_TEMP_REFERENCE_C,
    "IMU_HMC5843_GAIN_LSB_PER_GA": chips.HMC_GAIN_LSB_PER_GA["HMC5843"],
    "IMU_HMC5883L_GAIN_LSB_PER_GA": chips.HMC_GAIN_LSB_PER_GA["HMC5883L"],
    "IMU_HMC_SELF_TEST_MIN_LSB": chips.HMC_SELF_TEST_LIMITS_LSB[0],
    "IMU_HMC_SELF_TEST_MAX_LSB": chips.HMC_SELF_TEST_LIMITS_LSB[1],
    # the nominal scales: imuarm.chips's conversion of one count
    "IMU_ACC_M_S2_PER_LSB": chips.acc_counts_to_m_s2(1.0),
    "IMU_GYR_RAD_S_PER_LSB": chips.gyr_counts_to_rad_s(1.0),
}


def _bits(v):
    return tuple(_bits(x) for x in v) if isinstance(v, tuple) else (type(v).__name__, float(v).hex())


def test_every_macro_of_chips_h_is_checked_here():
    macros = set(re.findall(r"^#define (IMU_\w+) ", CHIPS_H.read_text(), re.M))
    assert macros == set(EXPECTED), "a fact added to chips.h needs its imuarm.chips counterpart in EXPECTED"
    assert set(_core.CHIPS) == macros


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_the_compiled_constant_is_the_python_chip_fact_bit_for_bit(name):
    assert _bits(_core.CHIPS[name]) == _bits(EXPECTED[name])


@pytest.mark.parametrize("part", chips.HMC_PARTS)
def test_the_nominal_magnetometer_scale_from_the_c_gains_is_imuarm_chips_one(part):
    gains = _core.CHIPS[f"IMU_{part}_GAIN_LSB_PER_GA"]
    for code in range(8):
        c_scale = _core.CHIPS["IMU_UT_PER_GAUSS"] / gains[code]  # what firmware/app/calblob.c computes
        assert c_scale.hex() == float(chips.mag_counts_to_ut(1.0, part, code)).hex()
