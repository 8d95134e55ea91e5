"""The report's calibration method (seed, Table 2): per-axis offsets and gains from three poses and three sweeps.

Stationary part of sweep 1 (Z up): accelerometer offsets of X and Y (they should read 0), gain of Z (it reads 1 g);
gyro offsets of all three axes; the covariance R (gyro rates, roll, pitch). Stationary part of sweep 2 (X up): offset
of Z, gain of X. Of sweep 3 (Y up): gain of Y. Each sweep at a known rate about the vertical axis: the gyro gain of
that axis. In counts, as the report has it (Table 1):

  offset_a = mean counts of axis a where it is horizontal          gain_a = 1 g / (mean counts up − offset_a)
  gyro offset_a = mean counts at rest                              gyro gain_a = rate / (mean counts − offset_a)

and, in the file's model (measured = K·true + b on the nominal SI scale c): K = diag(c / (g·gain)), b = c·offset.
It assumes what the report's spirit level ensured: the poses exactly axis-aligned and level, axes orthogonal. The
R of the EKF: the sample variances of the calibrated gyro rates and of roll and pitch at rest (Z up); the yaw
variance is a setting (the report: "a somewhat arbitrary value").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imuarm.calibration import checks
from imuarm.calibration import model as cm
from imuarm.calibration.model import Calibration, SensorCal
from imuarm.calibration.noise import YAW_VARIANCE_DEFAULT_RAD2, noise_from_arrays
from imuarm.calibration.plans import AXES
from imuarm.calibration.segment import Segmentation, nominal_si
from imuarm.calibration.session import CalibrationError, Session
from imuarm import chips


@dataclass(frozen=True)
class SeedSettings:
    gravity_m_s2: float = chips.STANDARD_GRAVITY_M_S2  # what "1 g" is (the report: the local gravity)
    yaw_var_rad2: float = YAW_VARIANCE_DEFAULT_RAD2


@dataclass(frozen=True)
class SeedResult:
    """The report's numbers in its own units (Table 1): offsets in LSB, gains in g/LSB and rad/s/LSB."""

    acc_offset_lsb: np.ndarray
    acc_gain_g_per_lsb: np.ndarray
    gyr_offset_lsb: np.ndarray
    gyr_gain_rad_s_per_lsb: np.ndarray
    r_diag: np.ndarray  # roll, pitch, yaw (rad²), p, q, r ((rad/s)²)


def _pose(seg: Segmentation, up: str):
    for w in seg.statics:
        if w.up == up and not w.holdout:
            return w
    raise CalibrationError(f"the seed method needs a static pose with {up} up; the plan has none")


def _sweep(seg: Segmentation, axis: int):
    for w in seg.sweeps:
        if w.axis is not None and "xyz".index(w.axis[1]) == axis:
            return w
    raise CalibrationError(f"the seed method needs a sweep about the sensor's {'xyz'[axis]} axis; the plan has none")


def seed_numbers(session: Session, seg: Segmentation, settings: SeedSettings = SeedSettings()) -> SeedResult:
    """Table 2, step by step, on the raw counts."""
    acc, gyr = session.samples.acc, session.samples.gyr
    pz, px, py = _pose(seg, "+z"), _pose(seg, "+x"), _pose(seg, "+y")
    mz, mx, my = (acc[w.rows].mean(axis=0) for w in (pz, px, py))
    offset = np.array([mz[0], mz[1], mx[2]])  # X, Y from Z up; Z from X up
    up_counts = np.array([mx[0], my[1], mz[2]])
    gain = 1.0 / (up_counts - offset)  # g/LSB
    g_off = gyr[pz.rows].mean(axis=0)
    g_gain = np.zeros(3)
    for a in range(3):
        w = _sweep(seg, a)
        # the known rate about the nominal axis: the plan's sign times the joint's commanded rate
        rate = AXES[w.axis][a] * w.rate_rad_s
        g_gain[a] = rate / (gyr[w.rows, a].mean() - g_off[a])
    return SeedResult(offset, gain, g_off, g_gain, np.zeros(6))


def solve_seed(session: Session, seg: Segmentation, settings: SeedSettings = SeedSettings()) -> Calibration:
    """The report's calibration as a Calibration (method "seed"): diagonal K, biases, no tilt, mount or mag."""
    nums = seed_numbers(session, seg, settings)
    c_acc, c_gyr = chips.acc_counts_to_m_s2(1.0), chips.gyr_counts_to_rad_s(1.0)
    acc_k = np.diag(c_acc / (settings.gravity_m_s2 * nums.acc_gain_g_per_lsb))
    gyr_k = np.diag(c_gyr / nums.gyr_gain_rad_s_per_lsb)
    acc_si, gyr_si, _mag, temp = nominal_si(session)
    pz = _pose(seg, "+z")
    acc_cal = SensorCal(
        bias=c_acc * nums.acc_offset_lsb,
        matrix=acc_k,
        bias_std=_offset_std(acc_si, seg),
        matrix_std=np.zeros((3, 3)),
        t_ref_c=float(np.mean(temp)),
    )
    gyr_cal = SensorCal(
        bias=c_gyr * nums.gyr_offset_lsb,
        matrix=gyr_k,
        bias_std=gyr_si[pz.rows].std(axis=0) / math.sqrt(len(pz.rows)),
        matrix_std=np.zeros((3, 3)),
        t_ref_c=float(np.mean(temp)),
    )
    # R: the report's sample variances of the processed observations, at rest with Z up
    a_cal = acc_cal.apply(acc_si[pz.rows])
    g_cal = gyr_cal.apply(gyr_si[pz.rows])
    # physics and the data sheets: a wrong count scale, an inverted axis or an offset no chip has stops here
    warnings = checks.check_triad(acc_cal.matrix, acc_cal.bias, checks.ACC_PRIOR)
    warnings += checks.check_triad(gyr_cal.matrix, gyr_cal.bias, checks.GYR_PRIOR)
    try:
        noise, _curves = noise_from_arrays(
            a_cal, g_cal, float(session.plan.rate_hz), yaw_var_rad2=settings.yaw_var_rad2
        )
    except cm.CalibrationFileError:  # all variances zero: no noise to measure
        noise = None
        warnings.append("the static data show no noise at all (a noise-free simulated device?): R not estimated")
    device_id = session.device.get("device_id")
    part, _ = chips.mag_part_and_gain(session.device)
    return Calibration(
        version=cm.FORMAT_VERSION,
        device_id=None if device_id is None else int(device_id),
        created_utc=cm.utc_now_text(),
        method="seed",
        counts_to_si=cm.nominal_counts_to_si(part, int(session.device.get("mag_gain", 1))),
        acc=acc_cal,
        gyr=gyr_cal,
        mag=None,
        noise=noise,
        clock_offset_s=seg.clock.offset_s,
        clock_offset_std_s=seg.clock.std_s,
        residuals={
            "acc_offset_lsb": list(nums.acc_offset_lsb),
            "acc_gain_g_per_lsb": list(nums.acc_gain_g_per_lsb),
            "gyr_offset_lsb": list(nums.gyr_offset_lsb),
            "gyr_gain_rad_s_per_lsb": list(nums.gyr_gain_rad_s_per_lsb),
        },
        warnings=[
            "seed method (the report's Table 2): assumes the poses exactly axis-aligned and level and the axes "
            "orthogonal; no misalignment, tilt, temperature or magnetometer calibration; uncertainties are "
            "the offsets' noise only (matrix_std 0: not estimated)"
        ]
        + warnings
        + seg.warnings,
    )


def _offset_std(acc_si: np.ndarray, seg: Segmentation) -> np.ndarray:
    """1σ of the offsets from the noise of the means they come from (X, Y from Z up; Z from X up)."""
    pz, px = _pose(seg, "+z"), _pose(seg, "+x")
    sz = acc_si[pz.rows].std(axis=0) / math.sqrt(len(pz.rows))
    sx = acc_si[px.rows].std(axis=0) / math.sqrt(len(px.rows))
    return np.array([sz[0], sz[1], sx[2]])
