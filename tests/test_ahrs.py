"""Tests of the improved filter (imuarm.attitude.Ahrs over core/ahrs.c): synthetic motions with a known truth, the
streaming object against the C batch, the batch methods of estimate(), one BROAD slice, and the float build.

The filter has no oracle (it was C from the start; docs/attitude.md, "No oracle"): every expectation here comes
from outside it, a closed form, a bound derived in the test, another path of the same filter, or optical truth."""

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from imuarm.attitude import Ahrs, AhrsSettings, AhrsStatus, estimate
from imuarm import quaternion as quat
from imuarm.attitude.broad import default_data_dir, errors_deg, load_trial

RATE_HZ = 100.0
DT = 1.0 / RATE_HZ
G = 9.81
MAG_EARTH = np.array([0.0, 20.0, -45.0])  # ENU, µT: north and down, dip 66°
ROOT = Path(__file__).resolve().parents[1]
BROAD_02 = default_data_dir() / "02_undisturbed_slow_rotation_B.mat"


def simulate(
    rates, q0=(1.0, 0.0, 0.0, 0.0), lin_acc=None, bias=(0.0, 0.0, 0.0), noise=(0.0, 0.0, 0.0), mag_offset=None, seed=0
):
    """Truth and ideal-plus-noise sensors of a body turning at rates (N, 3) [rad/s, body frame] from q0.

    The truth is the exact integral of the piecewise-constant rates; lin_acc (N, 3) [m/s², earth frame] adds to
    gravity in the accelerometer, mag_offset (N, 3) [µT, earth frame] to the earth's field in the magnetometer.
    Returns (truth (N, 4), gyr, acc, mag)."""
    rates = np.asarray(rates, dtype=float)
    n = rates.shape[0]
    rng = np.random.default_rng(seed)
    truth = np.empty((n, 4))
    q = np.asarray(q0, dtype=float)
    steps = quat.from_rotvec(rates * DT)
    for k in range(n):
        q = quat.multiply(q, steps[k])
        truth[k] = q
    f_earth = np.array([0.0, 0.0, G]) + (0.0 if lin_acc is None else np.asarray(lin_acc))
    m_earth = MAG_EARTH + (0.0 if mag_offset is None else np.asarray(mag_offset))
    inv = quat.conjugate(truth)
    gyr = rates + np.asarray(bias) + noise[0] * rng.standard_normal((n, 3))
    acc = quat.rotate(inv, np.broadcast_to(f_earth, (n, 3))) + noise[1] * rng.standard_normal((n, 3))
    mag = quat.rotate(inv, np.broadcast_to(m_earth, (n, 3))) + noise[2] * rng.standard_normal((n, 3))
    return truth, gyr, acc, mag


def angle_deg(q_est, q_true):
    """Angle [deg] of q_est ⊗ q_true⁻¹, per row."""
    e = quat.multiply(q_est, quat.conjugate(q_true))
    return np.degrees(2 * np.arccos(np.clip(np.abs(e[..., 0]) / np.linalg.norm(e, axis=-1), 0.0, 1.0)))


def split_deg(q_est, q_true):
    """(heading, inclination) errors [deg] per row, as the BROAD metric splits them (heading signed)."""
    e = quat.multiply(q_est, quat.conjugate(q_true))
    e = e * np.sign(e[..., :1])
    heading = np.degrees(2 * np.arctan(e[..., 3] / e[..., 0]))
    incl = np.degrees(2 * np.arccos(np.clip(np.hypot(e[..., 0], e[..., 3]) / np.linalg.norm(e, axis=-1), 0, 1)))
    return heading, incl


# --- settings and API --------------------------------------------------------------------------------------------


def test_default_settings_come_from_the_c_core_and_are_valid():
    s = AhrsSettings()
    assert s.tau_acc_s == 3.0 and s.tau_mag_s == 9.0 and s.mag_delay_auto is True


def test_invalid_settings_are_refused_with_a_message():
    with pytest.raises(ValueError, match="invalid ahrs settings"):
        AhrsSettings(tau_acc_s=-1.0)
    with pytest.raises(ValueError, match="mag_delay_auto"):
        AhrsSettings(mag_delay_auto=2)
    with pytest.raises(ValueError, match="rate_hz"):
        Ahrs(0.0)
    with pytest.raises(TypeError, match="AhrsSettings"):
        estimate(np.zeros((3, 3)), np.zeros((3, 3)), None, 100.0, "ahrs", settings={"tau_acc_s": 1.0})


def test_a_new_filter_is_initialising_at_identity():
    f = Ahrs(RATE_HZ)
    assert f.status & AhrsStatus.INITIALISING
    np.testing.assert_array_equal(f.quaternion, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(f.bias, [0.0, 0.0, 0.0])


# --- synthetic motions with a known truth -----------------------------------------------------------------------


def test_constant_rate_without_corrections_is_the_closed_form_rotation():
    w = np.array([0.3, -0.2, 0.5])
    f = Ahrs(RATE_HZ, AhrsSettings(tau_acc_s=0.0, tau_mag_s=0.0))
    for _ in range(500):
        f.update(w, [0.0, 0.0, G])
    n, t = np.linalg.norm(w), 500 * DT
    expected = np.concatenate([[math.cos(n * t / 2)], math.sin(n * t / 2) * w / n])
    np.testing.assert_allclose(f.quaternion, expected, atol=1e-10)


def test_rest_with_a_gyro_bias_converges_to_the_bias_and_does_not_drift():
    # 0.17 deg/s noise per sample; the bias Kalman filter averages about 3 s (300 samples): sigma 0.01 deg/s,
    # so 0.05 deg/s is a 5-sigma bound. 6D, so only the bias keeps the heading from drifting.
    bias = np.radians([0.8, -0.5, 0.3])
    truth, gyr, acc, mag = simulate(
        np.zeros((4000, 3)), q0=quat.from_rotvec([0.2, 0.1, 0.3]), bias=bias, noise=(0.003, 0.02, 0.2), seed=3
    )
    out = Ahrs(RATE_HZ).batch(gyr, acc, None)
    assert out.status[1000] & AhrsStatus.AT_REST
    np.testing.assert_allclose(out.bias[-1], bias, atol=math.radians(0.05))
    heading, incl = split_deg(out.quaternion, truth)
    assert abs(heading[-1] - heading[1000]) < 0.3  # over 30 s: < 0.01 deg/s
    assert incl[-1] < 0.2


def test_a_step_in_the_field_is_flagged_heading_ignores_it_and_recovers():
    n = 4000
    offset = np.zeros((n, 3))
    offset[1500:3500, 0] = 30.0  # +17 % norm, the field's heading 56 deg off, for 20 s
    truth, gyr, acc, mag = simulate(np.tile([0.0, 0.0, 0.2], (n, 1)), mag_offset=offset, noise=(0, 0, 0.2), seed=4)
    out = Ahrs(RATE_HZ).batch(gyr, acc, mag)
    disturbed = (out.status & AhrsStatus.MAG_DISTURBED) != 0
    assert not disturbed[1400] and disturbed[1520:3500].all() and not disturbed[3600:].any()
    heading, _ = split_deg(out.quaternion, truth)
    assert np.abs(heading[1500:]).max() < 1.0


def test_translational_shaking_keeps_the_inclination():
    # +-15 cm at 1 Hz (up to 6 m/s^2, a 31 deg tilt for an accelerometer alone); the low-pass in the
    # almost-inertial frame attenuates 1 Hz 180-fold (2nd-order Butterworth at 0.075 Hz): bound 1 deg.
    n = 3500
    t = np.arange(n) * DT
    w = 2 * np.pi
    lin = np.zeros((n, 3))
    lin[500:, 0] = 0.15 * w * w * np.cos(w * t[500:])
    truth, gyr, acc, mag = simulate(
        np.zeros((n, 3)), q0=quat.from_rotvec([0.3, -0.2, 0.4]), lin_acc=lin, noise=(0, 0.05, 0), seed=5
    )
    _, incl = split_deg(Ahrs(RATE_HZ).batch(gyr, acc, mag).quaternion, truth)
    assert incl.max() < 1.0


def test_pitching_through_plus_minus_90_degrees_has_no_singularity():
    truth, gyr, acc, mag = simulate(np.tile([0.0, 0.6, 0.0], (2500, 1)), q0=quat.from_rotvec([0, 0, 0.7]))
    q = Ahrs(RATE_HZ).batch(gyr, acc, mag).quaternion
    assert np.all(np.isfinite(q)) and angle_deg(q, truth).max() < 0.1


def test_six_d_keeps_the_inclination_and_takes_heading_from_the_gyro_only():
    t = np.arange(3000) * DT
    rates = np.column_stack([0.8 * np.sin(0.9 * t), 0.6 * np.cos(1.3 * t), 0.5 * np.sin(0.5 * t)])
    truth, gyr, acc, _ = simulate(rates, q0=quat.from_rotvec([0.1, -0.2, math.radians(40)]), noise=(0, 0.02, 0))
    q = estimate(gyr, acc, None, RATE_HZ, "ahrs")
    heading, incl = split_deg(q, truth)
    assert incl.max() < 0.5
    assert np.ptp(heading) < 0.5  # the initial heading offset is kept, not corrected, not drifting


# --- streaming object, C batch, estimate() -----------------------------------------------------------------------


def noisy_recording(n=3000, mag_every=3):
    t = np.arange(n) * DT
    rates = np.column_stack([np.sin(1.1 * t), 0.8 * np.sin(0.7 * t + 1), 1.2 * np.sin(0.4 * t)]) * (t > 3)[:, None]
    truth, gyr, acc, mag = simulate(
        rates, q0=quat.from_rotvec([0.3, 0.2, 1.0]), bias=(0.01, 0, -0.008), noise=(0.002, 0.03, 0.3), seed=7
    )
    mag[np.arange(n) % mag_every != 0] = np.nan  # magnetometer at a third of the rate
    return truth, gyr, acc, mag


def test_the_streaming_object_equals_the_c_batch():
    truth, gyr, acc, mag = noisy_recording()
    batch = Ahrs(RATE_HZ).batch(gyr, acc, mag)
    f = Ahrs(RATE_HZ)
    q = np.empty_like(batch.quaternion)
    status = np.empty(len(q), dtype=int)
    for k in range(len(q)):
        f.update(gyr[k], acc[k], None if np.isnan(mag[k, 0]) else mag[k])
        q[k], status[k] = f.quaternion, f.status
    np.testing.assert_allclose(q, batch.quaternion, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(status, batch.status)
    np.testing.assert_allclose(f.bias, batch.bias[-1], rtol=0, atol=1e-12)


def test_separate_sensor_updates_equal_the_combined_update():
    _, gyr, acc, mag = noisy_recording(n=600, mag_every=1)
    a, b = Ahrs(RATE_HZ), Ahrs(RATE_HZ)
    for k in range(600):
        a.update(gyr[k], acc[k], mag[k])
        b.update_gyr(gyr[k])
        b.update_acc(acc[k])
        b.update_mag(mag[k])
    np.testing.assert_array_equal(a.quaternion, b.quaternion)


def test_estimate_runs_ahrs_and_its_offline_mode_and_both_follow_the_truth():
    truth, gyr, acc, mag = noisy_recording()
    for method, bound in (("ahrs", 1.0), ("ahrs_offline", 0.5)):
        q = estimate(gyr, acc, mag, RATE_HZ, method)
        assert q.shape == (len(gyr), 4)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert np.sqrt(np.mean(angle_deg(q[500:], truth[500:]) ** 2)) < bound, method


@pytest.mark.skipif(not BROAD_02.is_file(), reason="BROAD data not available")
def test_a_broad_slice_is_within_twice_the_benchmark_figure():
    # The first 80 s of trial 02 (40 s rest, then slow rotations). bench/broad.py gives 1.19 deg total and
    # 0.38 deg inclination on the whole trial (docs/attitude.md): bounds at twice those.
    trial = load_trial(BROAD_02)
    n = int(80 * trial.rate_hz)
    q = estimate(trial.gyr[:n], trial.acc[:n], trial.mag[:n], trial.rate_hz, "ahrs")
    total, _, inclination = errors_deg(q, trial.quat[:n], trial.movement[:n])
    assert total < 2.4 and inclination < 0.76


# --- the float build ---------------------------------------------------------------------------------------------


def c_compiler():
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler")
def test_the_float_build_compiles_cleanly_and_passes_the_c_tests(tmp_path):
    # The MCU build: imu_real = float (-DIMU_REAL_FLOAT), the core's flags with -Werror; core/test/test_ahrs.c
    # switches its exact-comparison tolerance to single precision.
    exe = tmp_path / "test_ahrs_float"
    flags = [
        "-std=c99",
        "-O2",
        "-ffp-contract=off",
        "-fno-fast-math",
        "-Wall",
        "-Wextra",
        "-Wpedantic",
        "-Wshadow",
        "-Wconversion",
        "-Werror",
        "-DIMU_REAL_FLOAT",
    ]
    sources = [ROOT / "core/src/ahrs.c", ROOT / "core/test/test_ahrs.c", ROOT / "core/test/check.c"]
    subprocess.run(
        [c_compiler(), *flags, "-I", str(ROOT / "core/include"), *map(str, sources), "-o", str(exe), "-lm"],
        check=True,
        capture_output=True,
        text=True,
    )
    result = subprocess.run([str(exe)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout
    assert " 0 failed" in result.stdout
