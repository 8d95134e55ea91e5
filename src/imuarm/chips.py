"""Datasheet constants of the Sensor Stick's chips (ADXL345, ITG-3200, HMC5843/HMC5883L) and nominal count→SI scales.

Standard library only, so that `imuarm.protocol`, the firmware's host tools and the simulator can share one table.
The conversion functions take a number or a numpy array (plain arithmetic, no numpy import here).

Sources (see /work/shared/reference/firmware.md §2 and docs/simulator.md):
  ADXL345 data sheet Rev. E, Table 1 and DATA_FORMAT text: full resolution keeps 256 LSB/g (3.9 mg/LSB) in every
    range; 10/11/12/13-bit output at ±2/4/8/16 g; noise density 290 µg/√Hz (x, y) and 430 µg/√Hz (z).
  ITG-3200 product specification PS-ITG-3200A §8: 14.375 LSB/(°/s) at FS_SEL = 3, int16 output; DLPF_CFG
    bandwidths; TEMP_OUT 280 LSB/°C with −13200 LSB at 35 °C.
  HMC5843 / HMC5883L data sheets (CRB gain tables GN 0..7 in LSB/Ga, CRA data-output rates DO 0..6),
    output range −2048..2047, −4096 on an axis whose ADC over- or underflowed.
"""

import math
import numbers

STANDARD_GRAVITY_M_S2 = 9.80665  # the "g" of every datasheet, also used by nominal conversions
UT_PER_GAUSS = 100.0  # 1 Ga = 10⁻⁴ T = 100 µT

# --- ADXL345 -------------------------------------------------------------------------------------------------------
ADXL345_LSB_PER_G = 256.0  # full resolution, any range (typ.; min 230, max 282 at ±2 g)
ADXL345_RANGES_G = (2, 4, 8, 16)
# Full resolution output limits per range: 10, 11, 12, 13 bits, two's complement.
ADXL345_FULL_RES_LIMITS = {2: (-512, 511), 4: (-1024, 1023), 8: (-2048, 2047), 16: (-4096, 4095)}
ADXL345_NOISE_DENSITY_UG_SQRT_HZ = (290.0, 290.0, 430.0)  # data sheet Figure 52

# Self-test: the electrostatic force's output change, limits of data sheet Table 1 at VS = 2.5 V, full resolution
# (LSB). The simulated device's nominal response sits inside them; supply scaling to 3.3 V is not modelled.
ADXL345_SELF_TEST_LIMITS_LSB = ((50, 540), (-540, -50), (75, 875))
ADXL345_SELF_TEST_NOMINAL_G = (0.75, -0.75, 1.10)

# --- ITG-3200 ------------------------------------------------------------------------------------------------------
ITG3200_LSB_PER_DEG_S = 14.375  # FS_SEL = 3 (±2000 °/s), the only valid setting
ITG3200_OUTPUT_LIMITS = (-32768, 32767)  # int16 registers; ±2000 °/s is 28750 LSB, the output clips at the rails
ITG3200_DLPF_BANDWIDTH_HZ = (256.0, 188.0, 98.0, 42.0, 20.0, 10.0, 5.0)  # DLPF_CFG 0..6
ITG3200_NOISE_DENSITY_DEG_S_SQRT_HZ = 0.038
ITG3200_TEMP_LSB_PER_C = 280.0
ITG3200_TEMP_OFFSET_LSB = -13200.0  # TEMP_OUT at ITG3200_TEMP_REFERENCE_C
ITG3200_TEMP_REFERENCE_C = 35.0

# --- HMC5843 / HMC5883L --------------------------------------------------------------------------------------------
HMC_PARTS = ("HMC5843", "HMC5883L")
HMC_GAIN_LSB_PER_GA = {  # CRB GN[7:5] = 0..7
    "HMC5843": (1620.0, 1300.0, 970.0, 780.0, 530.0, 460.0, 390.0, 280.0),
    "HMC5883L": (1370.0, 1090.0, 820.0, 660.0, 440.0, 390.0, 330.0, 230.0),
}
HMC_RATE_HZ = {  # CRA DO[4:2] = 0..6 (7 is reserved)
    "HMC5843": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),
    "HMC5883L": (0.75, 1.5, 3.0, 7.5, 15.0, 30.0, 75.0),
}
HMC_OUTPUT_LIMITS = (-2048, 2047)
# Self-test (positive bias, CRA MS=01, CRB gain 5): the bias field and the pass limits at gain 5 (HMC5883L data
# sheet "Self Test Operation"); the HMC5843's bias current gives about the same field (its data sheet: 0.55 Ga at
# its own gain, not modelled separately).
HMC_SELF_TEST_GAIN = 5
HMC_SELF_TEST_FIELD_GA = (1.16, 1.16, 1.08)
HMC_SELF_TEST_LIMITS_LSB = (243, 575)
HMC_OVERFLOW = -4096
HMC_PART_CODES = {1: "HMC5843", 2: "HMC5883L"}  # IDENTIFY_INFO.mag_part (docs/device-protocol.md, MagPart)


def hmc_gain_lsb_per_ga(part, gain):
    """LSB/Ga of an HMC58x3 part ('HMC5843' or 'HMC5883L') at CRB gain code `gain` (0..7)."""
    if part not in HMC_GAIN_LSB_PER_GA:
        raise ValueError(f"part: must be one of {', '.join(HMC_PARTS)}, got {part!r}")
    if not isinstance(gain, numbers.Integral) or isinstance(gain, bool) or not 0 <= gain <= 7:
        raise ValueError(f"gain: HMC CRB gain code must be an integer 0..7, got {gain!r}")
    return HMC_GAIN_LSB_PER_GA[part][int(gain)]


def hmc_rate_hz(part, rate):
    """Data output rate in Hz of an HMC58x3 part at CRA DO code `rate` (0..6)."""
    if part not in HMC_RATE_HZ:
        raise ValueError(f"part: must be one of {', '.join(HMC_PARTS)}, got {part!r}")
    if not isinstance(rate, numbers.Integral) or isinstance(rate, bool) or not 0 <= rate <= 6:
        raise ValueError(f"rate: HMC CRA data-output-rate code must be an integer 0..6, got {rate!r}")
    return HMC_RATE_HZ[part][int(rate)]


def mag_part_and_gain(device):
    """(part name, CRB gain code) from a device's IDENTIFY metadata: a mapping with "mag_part" (1 = HMC5843,
    2 = HMC5883L) and "mag_gain" (0..7), as numbers or as text (a recording's metadata holds text). What the
    metadata leaves out is the Sensor Stick's default: HMC5883L at gain code 1."""
    try:
        code, gain = int(device.get("mag_part", 2)), int(device.get("mag_gain", 1))
    except (TypeError, ValueError):
        raise ValueError(
            f"device metadata: mag_part and mag_gain must be integers, got mag_part="
            f"{str(device.get('mag_part'))[:40]}, mag_gain={str(device.get('mag_gain'))[:40]}"
        ) from None
    if code not in HMC_PART_CODES:
        raise ValueError(f"device metadata: mag_part must be 1 (HMC5843) or 2 (HMC5883L), got {code}")
    hmc_gain_lsb_per_ga(HMC_PART_CODES[code], gain)  # checks the gain code's range
    return HMC_PART_CODES[code], gain


def acc_counts_to_m_s2(counts):
    """ADXL345 full-resolution counts → m/s² with the nominal 256 LSB/g and standard gravity."""
    return counts * (STANDARD_GRAVITY_M_S2 / ADXL345_LSB_PER_G)


def gyr_counts_to_rad_s(counts):
    """ITG-3200 counts → rad/s with the nominal 14.375 LSB/(°/s)."""
    return counts * (math.pi / 180.0 / ITG3200_LSB_PER_DEG_S)


def mag_counts_to_ut(counts, part, gain):
    """HMC58x3 counts → µT with the nominal gain of `part` at code `gain`.

    An axis reading −4096 (overflow) is not valid data: check `MAG_OVERFLOW` in the sample's flags first.
    """
    return counts * (UT_PER_GAUSS / hmc_gain_lsb_per_ga(part, gain))


def temp_counts_to_c(counts):
    """ITG-3200 TEMP_OUT counts → °C: T = 35 + (raw + 13200) / 280."""
    return ITG3200_TEMP_REFERENCE_C + (counts - ITG3200_TEMP_OFFSET_LSB) / ITG3200_TEMP_LSB_PER_C
