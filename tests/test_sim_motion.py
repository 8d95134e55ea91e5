"""Tests of the motion sources: closed forms against integration, rates and accelerations against finite differences."""

import math

import numpy as np
import pytest

from imuarm.sim import ConstantRateMotion, Hold, ReplayMotion, Rotate, ScriptedMotion, StaticMotion, Translate
from imuarm.quaternion import conjugate as quat_conjugate, from_rotvec as quat_from_rotvec, multiply as quat_multiply
from imuarm.quaternion import to_matrix as quat_to_matrix, to_rotvec as quat_to_rotvec

DEG = math.pi / 180.0
H = 1e-5  # finite-difference step, s


def same_rotation(q1, q2, tol=1e-9):
    """q and −q are the same rotation."""
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < tol


def omega_by_differences(source, t, h=H):
    """Body rate from the orientation alone: 2·log(q(t−h)⁻¹ ⊗ q(t+h)) / 2h."""
    q0, q1 = source.state(t - h).q_wxyz, source.state(t + h).q_wxyz
    return quat_to_rotvec(quat_multiply(quat_conjugate(q0), q1)) / (2 * h)


def test_static_motion_holds_its_pose():
    motion = StaticMotion((0.0, 0.0, 0.0, 2.0), pos_m=(1.0, 2.0, 3.0))
    for t in (0.0, 10.0):
        s = motion.state(t)
        assert np.allclose(s.q_wxyz, [0, 0, 0, 1]) and np.allclose(s.pos_earth_m, [1, 2, 3])
        assert not s.omega_body_rad_s.any() and not s.acc_earth_m_s2.any()


def test_constant_rate_quarter_turn_about_z_is_a_yaw_of_90_deg():
    s = ConstantRateMotion((1, 0, 0, 0), (0.0, 0.0, math.pi / 2)).state(1.0)
    assert np.allclose(s.q_wxyz, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])


def test_constant_rate_motion_equals_the_integral_of_its_rate():
    q0 = np.array([0.8, 0.2, -0.5, 0.26]) / np.linalg.norm([0.8, 0.2, -0.5, 0.26])
    omega = np.array([0.7, -1.1, 0.4])
    motion = ConstantRateMotion(q0, omega, t0_s=0.5)

    def qdot(q):  # q̇ = ½ q ⊗ (0, ω)
        return 0.5 * quat_multiply(q, np.concatenate(([0.0], omega)))

    q, dt = q0.copy(), 1e-3
    for _ in range(2000):  # RK4 from t0 = 0.5 s to 2.5 s
        k1 = qdot(q)
        k2 = qdot(q + 0.5 * dt * k1)
        k3 = qdot(q + 0.5 * dt * k2)
        k4 = qdot(q + dt * k3)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.allclose(motion.state(2.5).q_wxyz, q, atol=1e-10)
    assert np.allclose(motion.state(0.5).q_wxyz, q0)
    assert np.allclose(omega_by_differences(motion, 1.3), omega, atol=1e-6)


def script():
    return ScriptedMotion(
        [
            Hold(0.5),
            Rotate((0, 0, 1), math.pi / 2, 1.0, ramp_s=0.4),
            Rotate((1, 1, 0), -0.8, 0.6, ramp_s=0.5, frame="earth"),
            Translate((0.3, -0.2, 0.1), 1.5),
            Rotate((0, 1, 0), 0.5, 0.5, ramp_s=1.0),  # no cruise: one cosine bell
            Translate((0.0, 0.0, 0.25), 0.8, frame="body"),
            Hold(0.5),
        ],
        q0_wxyz=(0.9, 0.3, 0.1, -0.2),
        pos0_m=(1.0, 0.5, 0.2),
        t0_s=2.0,
    )


def sample_times(motion):
    inner = np.linspace(motion.t_start_s + 0.01, motion.t_end_s - 0.01, 300)
    # ± a bit around each boundary, where a mistake in the hand-over would show
    edges = [t + d for t in motion.segment_start_times_s()[1:] for d in (-3e-4, 3e-4)]
    return np.concatenate([inner, edges])


def test_scripted_omega_is_the_derivative_of_the_orientation():
    motion = script()
    for t in sample_times(motion):
        assert np.allclose(motion.state(t).omega_body_rad_s, omega_by_differences(motion, t), atol=1e-6), t


def test_scripted_angular_acceleration_is_the_derivative_of_omega():
    motion = script()
    for t in sample_times(motion):
        diff = (motion.state(t + H).omega_body_rad_s - motion.state(t - H).omega_body_rad_s) / (2 * H)
        assert np.allclose(motion.state(t).alpha_body_rad_s2, diff, atol=1e-5), t


def test_scripted_velocity_and_acceleration_are_derivatives_of_the_position():
    motion = script()
    h = 1e-4
    for t in sample_times(motion):
        p_minus, p0, p_plus = (motion.state(t + d).pos_earth_m for d in (-h, 0.0, h))
        s = motion.state(t)
        assert np.allclose(s.vel_earth_m_s, (p_plus - p_minus) / (2 * h), atol=1e-7), t
        assert np.allclose(s.acc_earth_m_s2, (p_plus - 2 * p0 + p_minus) / h**2, atol=1e-5), t


def test_scripted_state_is_continuous_across_segment_boundaries():
    motion = script()
    for t in motion.segment_start_times_s()[1:] + [motion.t_end_s]:
        before, after = motion.state(t - 1e-9), motion.state(t + 1e-9)
        assert same_rotation(before.q_wxyz, after.q_wxyz, 1e-12)
        assert np.allclose(before.omega_body_rad_s, after.omega_body_rad_s, atol=1e-6)
        assert np.allclose(before.pos_earth_m, after.pos_earth_m, atol=1e-9)
        assert np.allclose(before.vel_earth_m_s, after.vel_earth_m_s, atol=1e-6)


def test_scripted_rotation_reaches_its_angle_and_cruises_at_its_rate():
    motion = ScriptedMotion([Rotate((0, 0, 1), math.pi / 2, 1.0, ramp_s=0.5)])
    assert motion.t_end_s == pytest.approx(math.pi / 2 + 0.5)
    assert np.allclose(motion.state(1.0).omega_body_rad_s, [0, 0, 1.0])
    assert np.allclose(motion.state(0.0).omega_body_rad_s, 0.0)
    assert np.allclose(motion.state(motion.t_end_s).q_wxyz, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])


def test_scripted_earth_axis_rotation_turns_a_tilted_body_about_earth_z():
    q0 = quat_from_rotvec([math.pi / 2, 0.0, 0.0])  # rolled 90°
    motion = ScriptedMotion([Rotate((0, 0, 1), math.pi / 2, 0.5, ramp_s=0.5, frame="earth")], q0_wxyz=q0)
    yaw_90 = quat_to_matrix(quat_from_rotvec([0.0, 0.0, math.pi / 2]))
    assert np.allclose(quat_to_matrix(motion.state(motion.t_end_s).q_wxyz), yaw_90 @ quat_to_matrix(q0))
    # rolled 90° about x, the body's y axis points up: earth z is body y
    assert np.allclose(motion.state(1.5).omega_body_rad_s, [0.0, 0.5, 0.0])


def test_scripted_translation_follows_a_minimum_jerk_profile():
    motion = ScriptedMotion([Translate((0.4, 0.0, -0.2), 2.0)], pos0_m=(0.0, 1.0, 0.0))
    assert np.allclose(motion.state(2.0).pos_earth_m, [0.4, 1.0, -0.2])
    assert np.allclose(motion.state(1.0).pos_earth_m, [0.2, 1.0, -0.1])  # s(½) = ½
    assert np.allclose(motion.state(1.0).vel_earth_m_s, 1.875 * np.array([0.4, 0, -0.2]) / 2.0)  # ṡ(½) = 15/8
    assert np.allclose(motion.state(0.0).acc_earth_m_s2, 0.0) and np.allclose(motion.state(2.0).acc_earth_m_s2, 0.0)


def test_scripted_motion_rests_before_its_start_and_after_its_end():
    motion = script()
    first, last = motion.state(motion.t_start_s), motion.state(motion.t_end_s)
    assert same_rotation(motion.state(0.0).q_wxyz, first.q_wxyz)
    assert same_rotation(motion.state(100.0).q_wxyz, last.q_wxyz)
    assert np.allclose(motion.state(100.0).pos_earth_m, last.pos_earth_m)
    assert not motion.state(100.0).omega_body_rad_s.any()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Rotate((0, 0, 1), 0.1, 1.0, ramp_s=0.5), "too short"),
        (lambda: Rotate((0, 0, 0), 1.0, 1.0), "Rotate.axis"),
        (lambda: Rotate((0, 0, 1), 1.0, -1.0), "Rotate.rate_rad_s"),
        (lambda: Rotate((0, 0, 1), 1.0, 1.0, frame="world"), "Rotate.frame"),
        (lambda: Translate((0, 0), 1.0), "Translate.displacement_m: expected 3 numbers, got 2"),
        (lambda: Hold(0.0), "Hold.duration_s"),
        (lambda: ScriptedMotion([]), "segments"),
        (lambda: ScriptedMotion([Hold(1.0), "spin"]), r"segments\[1\]"),
    ],
)
def test_bad_segments_raise_errors_naming_the_field(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def recorded_track(rate_hz=50.0, seconds=2.0):
    """Samples of a known constant-rate motion."""
    truth = ConstantRateMotion((0.7, 0.1, -0.7, 0.1), (1.2, -0.4, 2.0))
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    return truth, t, np.array([truth.state(ti).q_wxyz for ti in t])


def test_replay_reproduces_its_samples():
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.005, 0.02, 40))
    q = np.array([quat_from_rotvec(rng.uniform(-1, 1, 3)) for _ in t])
    pos = rng.normal(size=(t.size, 3))
    motion = ReplayMotion(t, q, pos_m=pos)
    for ti, qi, pi in zip(t, q, pos):
        assert same_rotation(motion.state(ti).q_wxyz, qi)
        assert np.allclose(motion.state(ti).pos_earth_m, pi)


def test_replay_of_a_constant_rate_track_is_that_motion_between_samples():
    truth, t, q = recorded_track()
    motion = ReplayMotion(t, q)
    for ti in (t[:-1] + 0.37 * np.diff(t))[::7]:
        assert same_rotation(motion.state(ti).q_wxyz, truth.state(ti).q_wxyz)
        assert np.allclose(motion.state(ti).omega_body_rad_s, [1.2, -0.4, 2.0])
        assert np.allclose(motion.state(ti).omega_body_rad_s, omega_by_differences(motion, ti), atol=1e-6)


def test_replay_does_not_mind_the_sign_of_its_quaternions():
    _, t, q = recorded_track()
    flipped = q * np.where(np.arange(t.size) % 2, -1.0, 1.0)[:, None]
    assert np.allclose(ReplayMotion(t, flipped).state(0.5).omega_body_rad_s, [1.2, -0.4, 2.0])


def test_replay_acceleration_comes_from_the_positions():
    t = np.linspace(0.0, 2.0, 41)
    pos = np.stack([0.5 * 3.0 * t**2, 1.0 - t, np.zeros_like(t)], axis=1)  # 3 m/s² along x
    motion = ReplayMotion(t, np.tile([1.0, 0, 0, 0], (t.size, 1)), pos_m=pos)
    s = motion.state(1.234)
    assert np.allclose(s.acc_earth_m_s2, [3.0, 0.0, 0.0])
    assert np.allclose(s.vel_earth_m_s, [3.0 * 1.234, -1.0, 0.0])


def test_replay_without_positions_stays_at_the_origin():
    _, t, q = recorded_track()
    s = ReplayMotion(t, q).state(1.0)
    assert not s.acc_earth_m_s2.any() and not s.pos_earth_m.any()


def test_replay_outside_the_recording_raises():
    _, t, q = recorded_track()
    with pytest.raises(ValueError, match="outside the recording"):
        ReplayMotion(t, q).state(t[-1] + 0.1)


@pytest.mark.parametrize(
    "t, q, message",
    [
        ([0.0, 1.0, 1.0], np.tile([1.0, 0, 0, 0], (3, 1)), "strictly increasing"),
        ([0.0, 1.0], np.tile([1.0, 0, 0], (2, 1)), r"q_wxyz: expected 2×4"),
        ([0.0], np.tile([1.0, 0, 0, 0], (1, 1)), "at least 2"),
        ([0.0, 1.0], np.zeros((2, 4)), "non-zero"),
    ],
)
def test_replay_rejects_bad_recordings(t, q, message):
    with pytest.raises(ValueError, match=message):
        ReplayMotion(t, q)
