"""Tests of the report's EKF (imuarm.attitude.Ekf6 over core/ekf6.c): against the pure-Python twin on real and
synthetic data, against closed-form truths of synthetic motions, and of the Python API.

The behaviour tests (closed-form truths, status and rejection rules) take ``impl``: they run on the C filter and on
its twin (tests/oracles/ekf6.py), as VQF's suite runs every implementation, so a wrong expectation cannot hide
behind an agreement of the two."""

import math
from pathlib import Path

import numpy as np
import pytest

from imuarm import _core
from imuarm.attitude import METHODS, Ekf6, Ekf6Settings, Ekf6Status, estimate
from imuarm import quaternion as quat
from imuarm.attitude.broad import default_data_dir, load_trial

from oracles import ekf6 as oracle

G = 9.81
MAG_EARTH = np.array([0.0, 20.0, -40.0])  # ENU, µT: north (+y) and down
BROAD_02 = default_data_dir() / "02_undisturbed_slow_rotation_B.mat"
IMPLEMENTATIONS = {"core": Ekf6, "oracle": oracle.Ekf6}


@pytest.fixture(params=list(IMPLEMENTATIONS))
def impl(request):
    """The filter class under test: the C core's (imuarm.attitude.Ekf6) or the twin (oracles.ekf6.Ekf6)."""
    return IMPLEMENTATIONS[request.param]


def sensors(q_true: np.ndarray):
    """Ideal accelerometer (+g up, no linear acceleration) and magnetometer readings in the orientations q_true."""
    q_inv = quat.conjugate(q_true)
    return quat.rotate(q_inv, np.array([0.0, 0.0, G])), quat.rotate(q_inv, MAG_EARTH)


def angle_between(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of q_a ⊗ q_b⁻¹ (sign of q ignored; atan2, as arccos near 1 would lose half the digits)."""
    e = quat.multiply(q_a, quat.conjugate(q_b))
    return 2.0 * np.arctan2(np.linalg.norm(e[..., 1:], axis=-1), np.abs(e[..., 0]))


def constant_rate(omega, rate_hz: float, duration_s: float):
    """Truth q(t) = exp(ω t / 2) from identity for a constant body rate ω, with the ideal sensors' samples."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    q = quat.from_rotvec(np.outer(t, omega))
    acc, mag = sensors(q)
    return q, np.tile(omega, (len(t), 1)).astype(float), acc, mag


def steady_gain(q_per_s: float, r: float, dt: float) -> float:
    """Steady-state Kalman gain of a scalar random walk (Q = q dt) measured with variance r."""
    qk = q_per_s * dt
    p_prior = 0.5 * (qk + math.sqrt(qk * qk + 4.0 * qk * r))
    return p_prior / (p_prior + r)


def run_both(gyr, acc, mag, dt, settings=None):
    c = Ekf6(settings)
    q_c, status = c.run(gyr, acc, mag, dt)
    ref = oracle.Ekf6(settings)
    q_ref, _ = ref.run(gyr, acc, mag, dt)
    return c, q_c, status, ref, q_ref


# --- the C filter against its pure-Python twin ---------------------------------------------------------------------


@pytest.mark.skipif(not BROAD_02.is_file(), reason="BROAD data not available")
def test_the_c_filter_equals_the_python_reference_on_a_broad_recording():
    trial = load_trial(BROAD_02)
    s = slice(11000, 14000)  # rest, then the start of the movement phase (rates up to 4 rad/s)
    dt = np.full(3000, 1.0 / trial.rate_hz)
    c, q_c, _, ref, q_ref = run_both(trial.gyr[s], trial.acc[s], trial.mag[s], dt)
    assert np.max(np.abs(q_c - q_ref)) < 1e-9
    assert np.max(np.abs(c.state - ref.state)) < 1e-9
    assert np.max(np.abs(c.covariance - ref.covariance)) < 1e-9


def test_the_c_filter_equals_the_python_reference_on_noisy_synthetic_data():
    rng = np.random.default_rng(7)
    n, rate_hz = 2000, 100.0
    t = np.arange(n) / rate_hz
    # a tumbling motion whose roll and yaw cross ±180°
    omega = np.column_stack([1.5 * np.sin(0.5 * t), 0.6 * np.cos(0.8 * t), 2.0 + np.sin(0.3 * t)])
    q = np.empty((n, 4))
    q[0] = quat.euler_to_quaternion([3.0, 0.2, -3.0])
    for k in range(1, n):
        q[k] = quat.multiply(q[k - 1], quat.from_rotvec(omega[k - 1] / rate_hz))
    acc, mag = sensors(q)
    gyr = omega + 0.01 * rng.standard_normal((n, 3))
    acc += 0.3 * rng.standard_normal((n, 3))
    mag += 0.5 * rng.standard_normal((n, 3))
    mag[500:520] = np.nan  # magnetometer missing for a while
    dt = np.full(n, 1.0 / rate_hz) * (1.0 + 0.05 * rng.standard_normal(n))  # jittery device timestamps
    dt[1000] = 0.0  # a repeated timestamp: rejected
    settings = Ekf6Settings(mag_declination_rad=0.05)
    c, q_c, status, ref, q_ref = run_both(gyr, acc, mag, dt, settings)
    assert np.max(np.abs(q_c - q_ref)) < 1e-9
    assert np.max(np.abs(c.covariance - ref.covariance)) < 1e-9
    assert status[1000] == Ekf6Status.BAD_DT
    assert all(status[500:520] & Ekf6Status.NO_MAG)


def test_the_c_filter_equals_the_python_reference_through_the_gimbal_clamp():
    n, rate_hz = 60, 100.0
    e0 = np.array([0.2, math.radians(89.95), 1.0])
    omega = np.array([0.3, 0.05, -0.4])
    q_true = quat.multiply(quat.euler_to_quaternion(e0), quat.from_rotvec(np.outer(np.arange(n) / rate_hz, omega)))
    acc, mag = sensors(q_true)
    gyr = np.tile(omega, (n, 1))
    c, ref = Ekf6(), oracle.Ekf6()
    c.set_state(e0, omega, 1e-2 * np.eye(6))
    ref.set_state(e0, omega, 1e-2 * np.eye(6))
    clamped = 0
    for k in range(n):
        status = c.update(gyr[k], acc[k], mag[k], 1.0 / rate_hz)
        assert status == ref.update(gyr[k], acc[k], mag[k], 1.0 / rate_hz)
        clamped += bool(status & Ekf6Status.NEAR_GIMBAL_LOCK)
        assert np.max(np.abs(c.quaternion - ref.quaternion)) < 1e-9
    assert clamped > 0
    assert np.max(np.abs(c.covariance - ref.covariance)) < 1e-9 * np.max(np.abs(c.covariance))


def test_the_c_pieces_equal_the_python_reference_pieces():
    py = oracle
    rng = np.random.default_rng(3)
    for _ in range(20):
        e = rng.uniform(-1.5, 1.5, 3)
        w = rng.uniform(-3, 3, 3)
        mag = rng.normal(size=3)
        acc = rng.normal(size=3)
        assert np.allclose(_core.ekf6_euler_rate(e, w, 1e-3)[0], py.euler_rate(e, w, 1e-3)[0], rtol=0, atol=1e-13)
        assert np.allclose(
            _core.ekf6_euler_rate_jacobian(e, w, 1e-3), py.euler_rate_jacobian(e, w, 1e-3), rtol=0, atol=1e-13
        )
        assert _core.ekf6_measure_tilt(acc) == py.measure_tilt(acc)
        assert _core.ekf6_measure_heading(mag, e[0], e[1], 0.1) == py.measure_heading(mag, e[0], e[1], 0.1)
        assert np.allclose(_core.ekf6_euler_to_quaternion(e), quat.euler_to_quaternion(e), rtol=0, atol=1e-15)


# --- synthetic motions with a known truth ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "omega, duration_s",
    [
        ((1.0, 0.0, 0.0), 8.0),  # roll through ±180° more than once
        ((0.0, 1.0, 0.0), 1.0),  # pitch to 57°, well short of 90°
        ((0.0, 0.0, -1.0), 8.0),  # yaw through ±180°
    ],
)
def test_a_constant_rate_about_one_axis_follows_the_closed_form_truth_to_rounding(impl, omega, duration_s):
    # From identity, a rotation about one body axis changes one Euler angle at the constant rate: the first-order
    # time update (Eq. 3) is then exact and the ideal measurements agree with it, so only rounding remains.
    q_true, gyr, acc, mag = constant_rate(np.array(omega), 100.0, duration_s)
    q_est, _ = impl().run(gyr, acc, mag, np.full(len(gyr), 0.01))
    assert np.max(angle_between(q_est, q_true)) < 1e-9


def test_a_constant_rate_about_a_skew_axis_follows_the_closed_form_truth_within_the_integration_error(impl):
    rate_hz, dt = 100.0, 0.01
    q_true, gyr, acc, mag = constant_rate(np.array([0.3, 0.4, 0.5]), rate_hz, 3.0)
    q_est, _ = impl().run(gyr, acc, mag, np.full(len(gyr), dt))
    # Euler rates now vary: Eq. 3 errs by at most ½|ϑ̈|max Δt² per step; each update keeps (1 - K) of the error,
    # K ≥ K_yaw (the weakest measurement), so the error stays below ½|ϑ̈|max Δt² (1 - K)/K; factor 2 for the
    # coupling through P's cross terms.
    euler = np.unwrap(quat.quaternion_to_euler(q_true), axis=0)
    euler_acc = np.diff(euler, 2, axis=0) / dt**2
    k_yaw = steady_gain(Ekf6Settings().q_diag[2], Ekf6Settings().r_diag[2], dt)
    bound = 2.0 * 0.5 * np.max(np.abs(euler_acc)) * dt**2 * (1.0 - k_yaw) / k_yaw
    err = angle_between(q_est, q_true)
    assert np.max(err) < bound
    assert np.max(err) > 0.0  # the integration error is real: the bound is not vacuous


def test_at_rest_with_a_gyro_bias_the_measurements_hold_the_angles_at_a_small_constant_offset(impl):
    # The report's filter has no bias state: the rate states follow the biased gyro, the angles integrate it, and
    # the accelerometer (roll, pitch) and magnetometer (yaw) pull them back. A scalar filter in steady state keeps
    # the offset e = (1 - K)/K · b Δt per axis.
    rate_hz, dt, n = 100.0, 0.01, 6000
    bias = np.array([0.01, -0.02, 0.015])
    q_true = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    acc, mag = sensors(q_true)
    s = Ekf6Settings()
    f = impl(s)
    f.run(np.tile(bias, (n, 1)), acc, mag, np.full(n, dt))
    euler_60s = f.euler
    offset = [
        (1.0 - k) / k * b * dt for k, b in ((steady_gain(s.q_diag[i], s.r_diag[i], dt), bias[i]) for i in range(3))
    ]
    assert euler_60s[0] == pytest.approx(offset[0], rel=0.02)
    assert euler_60s[1] == pytest.approx(offset[1], rel=0.02)
    # Yaw also sees the a-priori pitch error θ⁻ = offset_θ + b_q Δt: the magnetometer is de-rotated with it
    # (as the report says), which tilts the field's vertical part into the heading: z_ψ ≈ θ⁻ m_z / m_y at ψ = 0.
    # The steady state e = (1 - K) (e + b_r Δt) + K z_ψ gives e = offset_ψ + z_ψ.
    z_yaw = (offset[1] + bias[1] * dt) * MAG_EARTH[2] / MAG_EARTH[1]
    assert euler_60s[2] == pytest.approx(offset[2] + z_yaw, rel=0.02)
    # and it is a constant offset, not a drift
    f.run(np.tile(bias, (n, 1)), acc, mag, np.full(n, dt))
    assert np.allclose(f.euler, euler_60s, rtol=0, atol=1e-9)


def test_without_a_magnetometer_yaw_integrates_the_gyro_bias(impl):
    n, dt = 6000, 0.01
    bias = np.array([0.0, 0.0, 0.015])
    q_true = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    acc, _ = sensors(q_true)
    q_est, _ = impl().run(np.tile(bias, (n, 1)), acc, None, np.full(n, dt))
    yaw = quat.quaternion_to_euler(q_est)[:, 2]
    # 6D: yaw starts at 0 and follows ∫ r dt = b t exactly (nothing measures it)
    assert yaw[-1] == pytest.approx(bias[2] * (n - 1) * dt, rel=1e-9)


def test_pitch_through_ninety_degrees_gives_a_defined_output_and_recovers(impl):
    rate_hz = 100.0
    q_true, gyr, acc, mag = constant_rate(np.array([0.0, 1.0, 0.0]), rate_hz, 4.0)  # pitch 0 → 229°
    q_est, status = impl().run(gyr, acc, mag, np.full(len(gyr), 1.0 / rate_hz))
    assert np.all(np.isfinite(q_est))
    assert np.allclose(np.linalg.norm(q_est, axis=1), 1.0, atol=1e-12)
    near = (status & Ekf6Status.NEAR_GIMBAL_LOCK) != 0
    assert near.any()
    t_near = np.flatnonzero(near) / rate_hz
    assert np.all(np.abs(t_near - math.pi / 2) < 0.02)  # flagged only around the crossing
    # away from the crossing the estimate is the truth again (stored as roll = yaw = 180°, pitch < 90°)
    err = angle_between(q_est, q_true)
    t = np.arange(len(err)) / rate_hz
    assert np.max(err[t > 2.0]) < math.radians(0.5)


# --- the Python API -------------------------------------------------------------------------------------------------


def test_before_the_first_sample_the_orientation_is_nan_and_the_first_sample_initialises(impl):
    f = impl()
    assert np.all(np.isnan(f.quaternion)) and not f.initialised
    status = f.update([0.0, 0.0, 0.0], [0.0, 0.0, G], [0.0, 20.0, -40.0], 0.01)
    assert status == Ekf6Status.INITIALISED and f.initialised
    assert np.allclose(f.euler, [0.0, 0.0, 0.0], atol=1e-15)
    assert np.allclose(np.diag(f.covariance), Ekf6Settings().r_diag)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf])
def test_a_bad_dt_is_rejected_with_a_status_and_changes_nothing(impl, dt):
    f = impl()
    f.update([0.1, 0.0, 0.0], [0.0, 0.0, G], [0.0, 20.0, -40.0], 0.01)
    before = f.state, f.covariance
    status = f.update([0.1, 0.0, 0.0], [0.0, 0.0, G], [0.0, 20.0, -40.0], dt)
    assert status == Ekf6Status.BAD_DT and status.rejected and f.status == status
    assert np.array_equal(f.state, before[0]) and np.array_equal(f.covariance, before[1])


def test_mag_none_and_mag_nan_both_skip_the_yaw_measurement(impl):
    a, b = impl(), impl()
    for f, mag in ((a, None), (b, [math.nan] * 3)):
        f.set_state([0.0, 0.0, 0.5], [0.0, 0.0, 0.0])
        assert f.update([0.0, 0.0, 0.0], [0.0, 0.0, G], mag, 0.01) == Ekf6Status.NO_MAG
    assert np.array_equal(a.state, b.state)
    assert a.euler[2] == pytest.approx(0.5, abs=1e-15)


def test_streaming_updates_equal_the_batch_run():
    q_true, gyr, acc, mag = constant_rate(np.array([0.3, -0.2, 0.6]), 50.0, 2.0)
    dt = np.full(len(gyr), 0.02)
    q_batch, status = Ekf6().run(gyr, acc, mag, dt)
    f = Ekf6()
    for k in range(len(gyr)):
        assert f.update(gyr[k], acc[k], mag[k], dt[k]) == status[k]
        assert np.array_equal(f.quaternion, q_batch[k])


def test_estimate_runs_the_c_batch_with_the_given_settings():
    q_true, gyr, acc, mag = constant_rate(np.array([0.3, -0.2, 0.6]), 50.0, 2.0)
    s = Ekf6Settings(r_diag=(1e-3,) * 6)
    q_expected, _ = Ekf6(s).run(gyr, acc, mag, np.full(len(gyr), 0.02))
    assert np.array_equal(estimate(gyr, acc, mag, 50.0, "ekf6", s), q_expected)
    # 6D too (the magnetometer-less bias test runs Ekf6.run, so that the twin can run it as well)
    q_6d, _ = Ekf6().run(gyr, acc, None, np.full(len(gyr), 0.02))
    assert np.array_equal(estimate(gyr, acc, None, 50.0, "ekf6"), q_6d)
    assert estimate(gyr, acc, mag, 50.0, "ekf6").shape == (len(gyr), 4)


def test_estimate_names_the_known_methods_for_an_unknown_one():
    with pytest.raises(ValueError, match="unknown attitude method 'madgwick'; known: .*ekf6"):
        estimate(np.zeros((2, 3)), np.zeros((2, 3)), None, 100.0, "madgwick")
    assert "ekf6" in METHODS


def test_estimate_refuses_bad_shapes_and_rates():
    with pytest.raises(ValueError, match=r"acc: expected an array of shape \(2, 3\)"):
        estimate(np.zeros((2, 3)), np.zeros((3, 3)), None, 100.0, "ekf6")
    with pytest.raises(ValueError, match="rate_hz"):
        estimate(np.zeros((2, 3)), np.zeros((2, 3)), None, 0.0, "ekf6")


def test_the_settings_defaults_are_the_c_defaults_and_those_documented():
    s = Ekf6Settings()
    assert s.r_diag == (6.2e-5, 4.461e-3, 1.0, 2e-6, 2e-6, 3e-6)
    assert s.q_diag == (5.0,) * 6
    assert s.mag_declination_rad == 0.0
    assert s.gimbal_margin_rad == pytest.approx(math.radians(0.1), rel=1e-15)
    doc = (Path(__file__).parents[1] / "docs" / "attitude.md").read_text()
    for text in ("6.2e-5", "4.461e-3", "2e-6", "3e-6", "5 rad²/s"):
        assert text in doc


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(r_diag=(0.0,) * 6), "r_diag: measurement variances must be > 0"),
        (dict(q_diag=(1.0,) * 5), r"q_diag: expected 6 numbers"),
        (dict(q_diag=(-1.0,) + (1.0,) * 5), "q_diag: process noise densities must be >= 0"),
        (dict(gimbal_margin_rad=2.0), r"gimbal_margin_rad: must be in \(0, pi/2\)"),
        (dict(mag_declination_rad=math.nan), "mag_declination_rad: must be finite"),
    ],
)
def test_invalid_settings_are_refused_with_a_message_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Ekf6Settings(**kwargs)


def test_set_settings_keeps_the_state(impl):
    f = impl()
    f.set_state([0.1, 0.2, 0.3], [0.0, 0.0, 0.0])
    f.set_settings(Ekf6Settings(r_diag=(1.0,) * 6))
    assert np.allclose(f.euler, [0.1, 0.2, 0.3]) and f.settings.r_diag == (1.0,) * 6
