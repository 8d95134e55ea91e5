"""Control laws (imuarm.teleop.laws over core/law.c) and their config: the report's seed law, the continuous law,
batch == streaming, and the C core against its numpy oracle (tests/oracles/law.py).

The tests of the laws' behaviour take ``impl``, the module under test: imuarm.teleop.laws (the C core) or the oracle,
which has the same names. Each hand-derived expectation is so checked on both, not only their agreement."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from imuarm import _core
from imuarm.attitude.broad import default_data_dir, load_trial
from imuarm.quaternion import euler_to_quaternion
from imuarm.teleop import laws
from imuarm.teleop.config import TeleopConfig, parameter_table
from imuarm.teleop.laws import ControlLaw, _core_settings, law_angles, velocity_commands, within_deadbands, wrap_angle

from oracles import law as oracle

DOCS = Path(__file__).resolve().parents[1] / "docs"
BROAD = default_data_dir()
VMAX = 0.25  # default max_speed, m/s
DT = 0.01
IMPLEMENTATIONS = {"core": laws, "oracle": oracle}


@pytest.fixture(params=list(IMPLEMENTATIONS))
def impl(request):
    """The laws under test: imuarm.teleop.laws (the C core) or the oracle (tests/oracles/law.py)."""
    return IMPLEMENTATIONS[request.param]


def q_of(roll_deg: float, pitch_deg: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    return euler_to_quaternion(np.radians([roll_deg, pitch_deg, yaw_deg]))


def engaged(impl, mode: str = "seed", yaw_deg: float = 0.0, **cfg):
    """impl's ControlLaw for TeleopConfig(**cfg), engaged level at the heading yaw_deg."""
    law = impl.ControlLaw(TeleopConfig(**cfg), mode)
    law.engage(q_of(0.0, 0.0, yaw_deg))
    return law


# ---------------------------------------------------------------------------------------------------- seed law


def test_seed_roll_of_minus_30_deg_moves_minus_x_at_a_third_of_max_speed(impl):
    v = engaged(impl).step(q_of(-30.0), DT)
    np.testing.assert_allclose(v, [-VMAX / 3.0, 0.0, 0.0], rtol=1e-12)


def test_seed_speed_is_proportional_to_the_angle_so_it_steps_at_the_deadband_edge(impl):
    law = engaged(impl)
    assert np.all(law.step(q_of(4.999), DT) == 0.0)
    v = law.step(q_of(5.001), DT)
    np.testing.assert_allclose(v[0], VMAX * 5.001 / 90.0, rtol=1e-9)  # ≈ 13.9 mm/s, not ≈ 0


def test_seed_deadband_edge_itself_is_no_motion(impl):
    a = impl.law_angles(q_of(30.0), 0.0)[0]
    law2 = engaged(impl, deadband_roll_rad=float(a))  # exactly the angle the law will see
    assert np.all(law2.step(q_of(30.0), DT) == 0.0)


def test_seed_angles_beyond_90_deg_saturate_at_max_speed(impl):
    np.testing.assert_allclose(engaged(impl).step(q_of(120.0), DT), [VMAX, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(engaged(impl).step(q_of(-179.0), DT), [-VMAX, 0, 0], rtol=1e-12)


def test_seed_pitch_drives_y_and_yaw_relative_to_engage_drives_z(impl):
    np.testing.assert_allclose(engaged(impl).step(q_of(0.0, 45.0), DT), [0, VMAX / 2, 0], atol=1e-15)
    np.testing.assert_allclose(
        engaged(impl, yaw_deg=50.0).step(q_of(0.0, 0.0, 50.0 - 60.0), DT), [0, 0, -VMAX * 60 / 90], rtol=1e-12
    )


def test_seed_yaw_inside_its_20_deg_deadband_is_no_motion(impl):
    assert np.all(engaged(impl, yaw_deg=10.0).step(q_of(0.0, 0.0, 29.0), DT) == 0.0)


def test_seed_yaw_relative_angle_wraps_through_180_deg(impl):
    # engaged at +170°, now at −160°: turned +30° (not −330°)
    np.testing.assert_allclose(engaged(impl, yaw_deg=170.0).step(q_of(0, 0, -160.0), DT), [0, 0, VMAX / 3], rtol=1e-9)
    # engaged at −175°, now at +175°: turned −10°, inside the deadband
    assert np.all(engaged(impl, yaw_deg=-175.0).step(q_of(0, 0, 175.0), DT) == 0.0)


def test_wrap_angle_maps_into_minus_pi_to_pi(impl):
    np.testing.assert_allclose(
        impl.wrap_angle([math.radians(190.0), -math.radians(190.0), 0.0]),
        [math.radians(-170.0), math.radians(170.0), 0.0],
        atol=1e-12,
    )
    assert impl.wrap_angle(math.pi) == -math.pi


def test_seed_roll_and_pitch_take_precedence_over_yaw_one_axis_at_a_time(impl):
    law = engaged(impl)
    np.testing.assert_allclose(law.step(q_of(0, 0, 60.0), DT), [0, 0, VMAX * 60 / 90], rtol=1e-12)
    v = law.step(q_of(30.0, 0, 60.0), DT)
    np.testing.assert_allclose(v, [VMAX / 3, 0, 0], rtol=1e-9)
    v = law.step(q_of(0.0, -18.0, 60.0), DT)
    np.testing.assert_allclose(v, [0, -VMAX * 18 / 90, 0], rtol=1e-9, atol=1e-15)
    assert law.last.axis == "pitch"


def test_seed_larger_excess_over_the_deadband_wins_between_roll_and_pitch(impl):
    v = engaged(impl).step(q_of(10.0, 20.0), DT)
    assert v[0] == 0.0 and v[1] > 0.0
    # with unequal deadbands the excess decides, not the angle: roll 12° − 10° = 2° < pitch 7° − 3° = 4°
    v = engaged(impl, deadband_roll_rad=math.radians(10), deadband_pitch_rad=math.radians(3)).step(q_of(12.0, 7.0), DT)
    assert v[0] == 0.0 and v[1] > 0.0


def test_seed_exact_tie_from_rest_goes_to_roll(impl):
    law = engaged(impl)
    v = law.step(q_of(20.0, 20.0), DT)  # |roll| and |pitch| of this quaternion differ by < 1e-12
    assert law.last.axis == "roll" and v[1] == 0.0


def test_seed_active_axis_keeps_it_until_the_other_beats_it_by_the_hysteresis(impl):
    law = engaged(impl)  # hysteresis 2°
    law.step(q_of(20.0, 10.0), DT)
    assert law.last.axis == "roll"
    for pitch in (19.0, 20.5, 21.9):  # pitch's excess within 2° above roll's: roll keeps the axis
        law.step(q_of(20.0, pitch), DT)
        assert law.last.axis == "roll", pitch
    v = law.step(q_of(20.0, 22.1), DT)
    assert law.last.axis == "pitch" and v[0] == 0.0
    law.step(q_of(21.9, 20.0), DT)  # now pitch is the incumbent: roll must beat it by 2°
    assert law.last.axis == "pitch"
    law.step(q_of(22.1, 20.0), DT)
    assert law.last.axis == "roll"


def test_seed_axis_mapping_and_signs_are_configurable(impl):
    law = engaged(impl, axis_roll="-y", axis_pitch="+z", axis_yaw="+x")
    np.testing.assert_allclose(law.step(q_of(30.0), DT), [0, -VMAX / 3, 0], rtol=1e-12, atol=1e-15)


def test_seed_max_speed_and_full_speed_angle_are_configurable(impl):
    law = engaged(impl, max_speed_m_s=0.1, full_speed_angle_rad=math.radians(45.0))
    np.testing.assert_allclose(law.step(q_of(30.0), DT), [0.1 * 30 / 45, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(law.step(q_of(60.0), DT), [0.1, 0, 0], rtol=1e-12)


def test_roll_and_pitch_are_absolute_whatever_the_heading(impl):
    law = engaged(impl, yaw_deg=0.0)
    # the same tilt at another heading (inside the yaw deadband) commands the same speed
    np.testing.assert_allclose(law.step(q_of(30.0, 0, 15.0), DT), [VMAX / 3, 0, 0], rtol=1e-9)


# ---------------------------------------------------------------------------------------------- continuous law


def test_continuous_has_no_step_at_the_deadband_edge(impl):
    law = engaged(impl, "continuous", accel_limit_m_s2=1e6)
    assert np.all(law.step(q_of(4.999), DT) == 0.0)
    assert law.step(q_of(5.0 + 1e-9), DT)[0] < 1e-10
    v = law.step(q_of(5.01), DT)
    # u = 0.01/85: the speed grows from zero, continuously
    np.testing.assert_allclose(v[0], VMAX * 0.01 / 85.0, rtol=1e-6)


def test_continuous_speed_is_linear_from_the_deadband_to_90_deg(impl):
    law = engaged(impl, "continuous", accel_limit_m_s2=1e6)
    np.testing.assert_allclose(law.step(q_of(47.5), DT)[0], VMAX * 0.5, rtol=1e-9)
    np.testing.assert_allclose(law.step(q_of(90.0 - 1e-9), DT)[0], VMAX, rtol=1e-9)


def test_continuous_curve_exponent_shapes_the_speed(impl):
    law = engaged(impl, "continuous", accel_limit_m_s2=1e6, curve_exponent=2.0)
    np.testing.assert_allclose(law.step(q_of(47.5), DT)[0], VMAX * 0.25, rtol=1e-9)


def test_continuous_drives_all_three_axes_at_once_with_the_norm_capped(impl):
    law = engaged(impl, "continuous", accel_limit_m_s2=1e6)
    v = law.step(q_of(0.0, 47.5, 30.0), DT)  # pitch u = 0.5, yaw u = 10/70
    np.testing.assert_allclose(v, [0, VMAX * 0.5, VMAX * 10 / 70], rtol=1e-9, atol=1e-15)
    v = law.step(q_of(80.0, 80.0, 170.0), DT)
    np.testing.assert_allclose(np.linalg.norm(v), VMAX, rtol=1e-12)
    assert np.all(np.abs(v) > 0.05)


def test_continuous_respects_the_acceleration_limit(impl):
    law = engaged(impl, "continuous")  # 500 mm/s²: 5 mm/s per 10 ms step
    speeds = [law.step(q_of(90.0), DT)[0] for _ in range(60)]
    np.testing.assert_allclose(speeds[:50], 0.005 * np.arange(1, 51), rtol=1e-9)
    assert speeds[-1] == pytest.approx(VMAX)
    # a reversal is limited in vector norm as well
    prev = law.step(q_of(90.0), DT)
    for _ in range(120):
        v = law.step(q_of(0.0, -90.0), DT)
        assert np.linalg.norm(v - prev) <= 0.5 * DT * (1 + 1e-12)
        prev = v
    np.testing.assert_allclose(prev, [0, -VMAX, 0], atol=1e-12)


def test_continuous_engage_starts_from_rest(impl):
    law = engaged(impl, "continuous")
    for _ in range(30):
        law.step(q_of(90.0), DT)
    law.engage(q_of(0.0))
    assert law.step(q_of(90.0), DT)[0] == pytest.approx(0.005)


def test_orientation_control_is_off_by_default(impl):
    with pytest.raises(ValueError, match="orientation_control"):
        engaged(impl, "continuous").select("orientation")
    with pytest.raises(ValueError, match="orientation_control"):
        engaged(impl, "seed", orientation_control=True).select("orientation")


def test_orientation_target_drives_angular_velocity_and_ramps_translation_down(impl):
    law = engaged(impl, "continuous", orientation_control=True)
    for _ in range(60):
        law.step_twist(q_of(47.5), DT)
    law.select("orientation")
    v, w = law.step_twist(q_of(47.5), DT)
    assert v[0] == pytest.approx(0.125 - 0.005)  # ramps down at the linear limit
    assert w[0] == pytest.approx(math.radians(90.0) * DT)  # ramps up at the angular limit
    for _ in range(100):
        v, w = law.step_twist(q_of(47.5), DT)
    assert np.all(v == 0.0)
    np.testing.assert_allclose(w, [math.radians(30.0) * 0.5, 0, 0], rtol=1e-9)


# --------------------------------------------------------------------------------------------- the law's API


def test_step_before_engage_is_refused(impl):
    with pytest.raises(RuntimeError, match="engage"):
        impl.ControlLaw().step(q_of(0.0), DT)


def test_non_finite_attitude_is_refused(impl):
    with pytest.raises(ValueError, match="non-finite"):
        engaged(impl).step([np.nan, 0, 0, 0], DT)
    with pytest.raises(ValueError, match=r"got shape \(4,\) with non-finite values"):  # core: checked in C
        engaged(impl).step(np.array([1.0, 0.0, np.inf, 0.0]), DT)
    with pytest.raises(ValueError, match="non-finite"):
        impl.ControlLaw().engage(np.array([np.nan, 0.0, 0.0, 0.0]))


def test_a_refused_step_leaves_the_state_as_it_was(impl):
    law = engaged(impl, "continuous")
    law.step(q_of(90.0), DT)
    last = law.last
    for q, dt in ((np.array([np.nan, 0, 0, 0]), DT), (q_of(90.0), -DT), (q_of(90.0), math.inf)):
        with pytest.raises(ValueError):
            law.step(q, dt)
    assert law.last is last
    assert law.step(q_of(90.0), DT)[0] == pytest.approx(0.010)  # the ramp goes on from 5 mm/s


def test_bad_dt_is_refused(impl):
    with pytest.raises(ValueError, match="dt_s must be a finite time"):
        engaged(impl).step(q_of(0.0), -0.01)
    with pytest.raises(ValueError, match="dt_s must be a finite time"):
        engaged(impl).step(q_of(0.0), math.nan)


def test_step_takes_one_quaternion_as_an_array_or_a_sequence(impl):
    law = engaged(impl)
    v = law.step([math.cos(math.radians(15.0)), math.sin(math.radians(15.0)), 0, 0], DT)  # roll 30°, as a list
    np.testing.assert_allclose(v, [VMAX / 3, 0, 0], rtol=1e-12)
    np.testing.assert_array_equal(
        law.step(q_of(30.0).astype(np.float32), DT), law.step(q_of(30.0).astype(np.float32).astype(float), DT)
    )
    np.testing.assert_array_equal(law.step(np.repeat(q_of(30.0), 2)[::2], DT), law.step(q_of(30.0), DT))  # strided
    with pytest.raises(ValueError, match=r"one quaternion .* got shape \(2, 4\)"):
        law.step(np.stack([q_of(30.0), q_of(30.0)]), DT)
    with pytest.raises(ValueError, match=r"got shape \(3,\)"):
        law.step([1.0, 0.0, 0.0], DT)


def test_step_twist_returns_copies_and_last_is_a_law_output(impl):
    law = engaged(impl, "continuous", orientation_control=True)
    v, w = law.step_twist(q_of(47.5), DT)
    out = law.last
    assert isinstance(out, impl.LawOutput) and out.axis is None
    assert all(
        isinstance(x, np.ndarray) and x.shape == (3,) and x.dtype == float
        for x in (v, w, out.angles_rad, out.v_m_s, out.omega_rad_s)
    )
    np.testing.assert_allclose(out.angles_rad, [math.radians(47.5), 0, 0], atol=1e-12)
    np.testing.assert_array_equal(out.v_m_s, v)
    v[:] = 9.0
    w[:] = 9.0
    assert out.v_m_s[0] == pytest.approx(0.005) and np.all(out.omega_rad_s == 0.0)
    law.step_twist(q_of(47.5), DT)
    assert law.last is not out and out.v_m_s[0] == pytest.approx(0.005)  # an earlier output stays as it was


def test_engage_disengage_and_select_are_reflected_in_the_attributes(impl):
    law = impl.ControlLaw(TeleopConfig(mode="continuous", orientation_control=True))
    assert not law.engaged and law.yaw_ref_rad is None and law.last is None and law.target == "translation"
    law.engage(q_of(0.0, 0.0, 170.0))
    assert law.engaged and law.yaw_ref_rad == pytest.approx(math.radians(170.0))
    law.select("orientation")
    law.step(q_of(10.0, 0.0, 170.0), DT)
    assert law.target == "orientation" and law.last is not None
    law.disengage()
    assert not law.engaged and law.yaw_ref_rad is None and law.last is None and law.target == "orientation"
    with pytest.raises(ValueError, match="target"):
        law.select("wrist")


def test_the_c_defaults_are_the_configs_defaults():
    # imu_law_settings_default (core/src/law.c) duplicates TeleopConfig's law defaults for C users: keep them equal
    c = TeleopConfig()
    assert _core.law_default_settings() == _core_settings(c, c.mode)


def test_the_core_refuses_bad_settings_and_unknown_keys():
    with pytest.raises(ValueError, match="unknown key"):
        _core.Law({"deadband_roll_rad": 0.1})
    with pytest.raises(ValueError, match="invalid law settings"):
        _core.Law({"axis": (0, 0, 2)})
    with pytest.raises(ValueError, match="mode"):
        _core.Law({"mode": "joystick"})


def test_unknown_mode_is_refused(impl):
    with pytest.raises(ValueError, match="mode"):
        impl.ControlLaw(mode="joystick")


# -------------------------------------------------------------------------------------------------- batch


def _attitude_walk(n: int, seed: int) -> np.ndarray:
    """A seeded random walk of roll, pitch and yaw, passing through ties, deadband edges and the yaw wrap."""
    rng = np.random.default_rng(seed)
    e = np.cumsum(rng.normal(0.0, 1.5, (n, 3)), axis=0) + [0.0, 0.0, 170.0]
    e[:, :2] = 60.0 * np.tanh(e[:, :2] / 60.0)
    e[n // 3 : n // 3 + 40, 1] = e[n // 3 : n // 3 + 40, 0]  # roll == pitch for a while
    return euler_to_quaternion(np.radians(e))


def _stream(impl, q: np.ndarray, rate_hz: float, mode: str, cfg: TeleopConfig) -> np.ndarray:
    law = impl.ControlLaw(cfg, mode)
    law.engage(q[0])
    return np.array([law.step(qk, 1.0 / rate_hz) for qk in q]) * 1000.0


@pytest.mark.parametrize("mode", ["seed", "continuous"])
@pytest.mark.parametrize("seed", [1, 2])
def test_batch_equals_streaming_to_the_bit(impl, mode, seed):
    q = _attitude_walk(1500, seed)
    cfg = TeleopConfig(curve_exponent=1.5 if seed == 2 else 1.0)
    batch = impl.velocity_commands(q, 100.0, mode, cfg)
    assert batch.shape == (1500, 3)
    np.testing.assert_array_equal(batch, _stream(impl, q, 100.0, mode, cfg))
    assert np.any(batch != 0.0)


def test_batch_seed_walk_exercises_every_axis_and_the_hysteresis(impl):
    q = _attitude_walk(1500, 1)
    v = impl.velocity_commands(q, 100.0, "seed")
    assert np.all(np.count_nonzero(v, axis=1) <= 1)  # one axis at a time
    assert all(np.any(v[:, i] != 0) for i in range(3))


def test_batch_is_in_mm_per_s_and_engages_at_the_first_sample(impl):
    q = np.stack([q_of(0, 0, 100.0), q_of(-30.0, 0, 100.0), q_of(0, 0, 100.0 + 45.0)])
    np.testing.assert_allclose(
        impl.velocity_commands(q, 50.0, "seed"), [[0, 0, 0], [-250 / 3, 0, 0], [0, 0, 125.0]], rtol=1e-9, atol=1e-12
    )


def test_batch_refuses_bad_input(impl):
    with pytest.raises(ValueError, match="rate_hz"):
        impl.velocity_commands(np.tile([1.0, 0, 0, 0], (3, 1)), 0.0, "seed")
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        impl.velocity_commands(np.array([1.0, 0, 0, 0]), 100.0, "seed")


# ------------------------------------------------------------------------------ the C core against its oracle
#
# core/law.c does the oracle's IEEE operations in the oracle's order. Bits can differ only where the two call
# different implementations of a transcendental function: the C core calls libm's atan2, asin and pow; numpy's
# float64 arctan2, arcsin and power call the same libm unless numpy has SIMD loops of its own for them on the CPU
# (its SVML loops, on AVX-512 machines). So the comparison is exact whenever numpy gives libm's results on the
# inputs at hand (checked below, with Python's math module, which calls libm); otherwise within 1e-12 and with
# the same axis choices. u² is not one of these: numpy squares for ** 2, and so does the C core (glibc's pow(u, 2)
# is sometimes 1 ulp off u·u).

CONFIGS = {
    "default": {},
    "mapped": dict(
        axis_roll="-y", axis_pitch="+z", axis_yaw="-x", max_speed_m_s=0.1, full_speed_angle_rad=math.radians(60.0)
    ),
    "unequal": dict(
        deadband_roll_rad=math.radians(9.0),
        deadband_pitch_rad=math.radians(3.0),
        deadband_yaw_rad=math.radians(10.0),
        tie_hysteresis_rad=math.radians(4.0),
    ),
    "curve 1.5": dict(curve_exponent=1.5, accel_limit_m_s2=2.0),
    "curve 2": dict(curve_exponent=2.0),
}


def _hand_motion(n: int, seed: int, rate_hz: float = 100.0) -> np.ndarray:
    """BROAD-like hand motion: slow random leans (roll/pitch up to ±70°, often near the 5° deadbands), heading
    turns through ±180°, 8–12 Hz tremor of about 0.5°, and now and then a spell of roll ≈ pitch (near ties)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    slow = np.cumsum(rng.normal(0.0, 0.8, (n, 3)), axis=0)
    slow -= np.linspace(0.0, 1.0, n)[:, None] * slow[-1]  # ends where it started
    e = np.empty((n, 3))
    e[:, :2] = 70.0 * np.tanh(slow[:, :2] / 40.0)
    e[:, 2] = 2.5 * slow[:, 2] + 175.0
    e += 0.5 * np.sin(2 * np.pi * rng.uniform(8, 12, 3) * t[:, None] + rng.uniform(0, 2 * np.pi, 3))
    for k0 in rng.integers(0, n - 60, 4):
        e[k0 : k0 + 60, 1] = np.sign(e[k0 : k0 + 60, 1] + 1e-9) * np.abs(e[k0 : k0 + 60, 0]) + rng.normal(0, 0.3, 60)
    return euler_to_quaternion(np.radians(e))


def _tumbling(n: int, seed: int) -> np.ndarray:
    """Uniformly random attitudes, unnormalised by up to 1e-9 (pitch near ±90° and every wrap included)."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True) * (1.0 + 1e-9 * rng.uniform(-1, 1, (n, 1)))


def _numpy_is_libm(q: np.ndarray, cfg: TeleopConfig) -> bool:
    """Whether numpy's arctan2, arcsin and power give libm's results (the C core's) on the law's inputs from q."""
    w, x, y, z = q.T
    for a, b in (
        (2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        (2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    ):
        if not np.array_equal(np.arctan2(a, b), [math.atan2(i, j) for i, j in zip(a, b)]):
            return False
    s = np.clip(2.0 * (w * y - x * z), -1.0, 1.0)
    if not np.array_equal(np.arcsin(s), [math.asin(v) for v in s]):
        return False
    p = cfg.curve_exponent
    if p in (1.0, 2.0):
        return True
    db = oracle._deadbands(cfg)
    u = np.clip((np.abs(oracle.law_angles(q, 0.0)) - db) / (cfg.full_speed_angle_rad - db), 0.0, 1.0).ravel()
    return np.array_equal(u**p, [math.pow(v, p) for v in u])  # (yaw_ref 0 is enough: a proxy of the same range)


def _same(got: np.ndarray, want: np.ndarray, exact: bool) -> None:
    if exact:
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)


def _stream_both(q: np.ndarray, mode: str, cfg: TeleopConfig, dt: float = DT, switch_at: int | None = None):
    """The C ControlLaw and the oracle's side by side: (angles, axis, v, ω) of both, per step."""
    laws = ControlLaw(cfg, mode), oracle.ControlLaw(cfg, mode)
    out = ([], [])
    for law in laws:
        law.engage(q[0])
    for k, qk in enumerate(q):
        for law, rows in zip(laws, out):
            if k == switch_at:
                law.select("orientation")
            v, w = law.step_twist(qk, dt)
            rows.append((law.last.angles_rad, law.last.axis, v, w))
    return out


def _compare_streams(c, ref, exact: bool) -> None:
    assert [r[1] for r in c] == [r[1] for r in ref]  # the same axis choices, always
    for i in (0, 2, 3):
        _same(np.array([r[i] for r in c]), np.array([r[i] for r in ref]), exact)


@pytest.mark.parametrize("mode", ["seed", "continuous"])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_c_law_equals_the_oracle_step_by_step_on_hand_motion(mode, name):
    cfg = TeleopConfig(**CONFIGS[name])
    for seed in (1, 2):
        q = _hand_motion(2000, seed)
        c, ref = _stream_both(q, mode, cfg)
        _compare_streams(c, ref, _numpy_is_libm(q, cfg))
        if mode == "seed":  # the sequence exercised what it is meant to
            axes = {r[1] for r in c}
            assert axes == {"roll", "pitch", "yaw", None}, axes


@pytest.mark.parametrize("mode", ["seed", "continuous"])
def test_the_c_law_equals_the_oracle_on_tumbling_attitudes(mode):
    cfg = TeleopConfig(curve_exponent=1.5, accel_limit_m_s2=50.0)
    q = _tumbling(3000, 5)
    c, ref = _stream_both(q, mode, cfg)
    _compare_streams(c, ref, _numpy_is_libm(q, cfg))
    _same(velocity_commands(q, 100.0, mode, cfg), oracle.velocity_commands(q, 100.0, mode, cfg), _numpy_is_libm(q, cfg))


def test_the_c_law_equals_the_oracle_through_a_switch_to_orientation():
    cfg = TeleopConfig(mode="continuous", orientation_control=True, curve_exponent=2.0)
    q = _hand_motion(1500, 3)
    c, ref = _stream_both(q, "continuous", cfg, switch_at=700)
    _compare_streams(c, ref, _numpy_is_libm(q, cfg))
    assert np.any(np.array([r[3] for r in c[700:]]) != 0.0)  # ω was driven


def test_the_c_law_equals_the_oracle_on_an_exact_tie():
    # the excesses equal to the bit (Sterbenz, as core/test/test_law.c): from rest roll wins, pitch keeps its axis
    q = q_of(20.0, 19.0)
    a = law_angles(q, 0.0)
    db_r = abs(a[0]) / 2
    cfg = TeleopConfig(deadband_roll_rad=db_r, deadband_pitch_rad=abs(a[1]) - db_r, tie_hysteresis_rad=0.0)
    assert abs(a[0]) - cfg.deadband_roll_rad == abs(a[1]) - cfg.deadband_pitch_rad
    seq = np.stack([q_of(0.0), q, q_of(0.0), q_of(0.0, 30.0), q])
    c, ref = _stream_both(seq, "seed", cfg)
    assert [r[1] for r in c] == [r[1] for r in ref] == [None, "roll", None, "pitch", "pitch"]


@pytest.mark.skipif(not (BROAD / "07_undisturbed_fast_rotation_B.mat").is_file(), reason="BROAD data not available")
@pytest.mark.parametrize("trial", ["07_undisturbed_fast_rotation_B", "21_undisturbed_fast_combined"])
def test_the_c_law_equals_the_oracle_on_broad_optical_truth(trial):
    t = load_trial(BROAD / f"{trial}.mat")
    q = t.quat.copy()
    for k in np.nonzero(np.isnan(q).any(axis=1))[0]:  # forward fill the tracking gaps (bench/teleop_broad.py)
        q[k] = q[k - 1] if k > 0 else (1.0, 0.0, 0.0, 0.0)
    for name in ("default", "curve 1.5"):
        cfg = TeleopConfig(**CONFIGS[name])
        exact = _numpy_is_libm(q, cfg)
        _same(law_angles(q, 0.3), oracle.law_angles(q, 0.3), exact)
        for mode in ("seed", "continuous"):
            v = velocity_commands(q, t.rate_hz, mode, cfg)
            _same(v, oracle.velocity_commands(q, t.rate_hz, mode, cfg), exact)
            assert np.count_nonzero(np.any(v != 0.0, axis=1)) > len(q) // 4  # the trial moves the arm
        # the seed law's speed outside a deadband is never 0: equal velocities mean the same axis choices
        # (a 1e-12 tolerance could not hide a different axis, whose speed is at least 5/90·250 mm/s)


def test_law_angles_and_wrap_angle_equal_the_oracle():
    q = _tumbling(500, 11)
    refs = np.random.default_rng(0).uniform(-math.pi, math.pi, 500)
    exact = _numpy_is_libm(q, TeleopConfig())
    _same(law_angles(q, 0.7), oracle.law_angles(q, 0.7), exact)
    _same(law_angles(q, refs), oracle.law_angles(q, refs), exact)  # a yaw reference per sample
    _same(law_angles(q.reshape(50, 10, 4), 0.7), oracle.law_angles(q.reshape(50, 10, 4), 0.7), exact)
    for qk in q[:50]:
        _same(law_angles(qk, -2.0), oracle.law_angles(qk, -2.0), exact)
    a = np.concatenate([np.linspace(-7.0, 7.0, 1001), [math.pi, -math.pi, 3 * math.pi, -math.pi - 4e-16, 0.0, -0.0]])
    np.testing.assert_array_equal([_core.law_wrap_angle(x) for x in a], wrap_angle(a))  # fmod: exact everywhere
    assert np.all(
        within_deadbands(law_angles(q, 0.0), TeleopConfig())
        == oracle.within_deadbands(oracle.law_angles(q, 0.0), TeleopConfig())
    )


# -------------------------------------------------------------------------------------------------- config


def test_config_defaults_are_the_reports_law_in_si():
    c = TeleopConfig()
    assert c.mode == "seed" and (c.axis_roll, c.axis_pitch, c.axis_yaw) == ("+x", "+y", "+z")
    assert c.deadband_roll_rad == pytest.approx(math.radians(5)) and c.deadband_yaw_rad == pytest.approx(
        math.radians(20)
    )
    assert c.full_speed_angle_rad == pytest.approx(math.pi / 2) and c.speed_limit_m_s == 0.25


def test_config_loads_yaml_in_user_units_and_keeps_defaults_for_the_rest(tmp_path):
    p = tmp_path / "teleop.yaml"
    p.write_text("mode: continuous\ndeadband_yaw_deg: 30\nmax_speed_mm_s: 100\nworkspace_max_mm: [500, 500, 700]\n")
    c = TeleopConfig.from_yaml(p)
    assert c.mode == "continuous"
    assert c.deadband_yaw_rad == pytest.approx(math.radians(30)) and c.max_speed_m_s == pytest.approx(0.1)
    assert c.workspace_max_m == pytest.approx((0.5, 0.5, 0.7))
    assert c.deadband_roll_rad == TeleopConfig().deadband_roll_rad


def test_config_round_trips_through_its_dict():
    c = TeleopConfig(deadband_roll_rad=math.radians(7.5), axis_yaw="-z")
    assert TeleopConfig.from_dict(c.to_dict()) == c


@pytest.mark.parametrize(
    "text, field",
    [
        ("deadband_rol_deg: 5\n", "deadband_rol_deg"),
        ("deadband_roll_deg: five\n", "deadband_roll_deg"),
        ("deadband_roll_deg: -1\n", "deadband_roll_deg"),
        ("deadband_yaw_deg: 95\n", "deadband_yaw_deg"),
        ("mode: joystick\n", "mode"),
        ("axis_roll: +y\n", "axis_roll"),
        ("speed_limit_mm_s: 400\n", "speed_limit_mm_s"),
        ("stale_timeout_s: 0.5\n", "stale_timeout_s"),
        ("workspace_min_mm: [0, 0]\n", "workspace_min_mm"),
        ("orientation_control: 1\n", "orientation_control"),
    ],
)
def test_config_errors_name_the_file_and_the_setting(tmp_path, text, field):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ValueError) as exc:
        TeleopConfig.from_yaml(p)
    assert str(p) in str(exc.value) and field in str(exc.value)


def test_config_default_yaml_text_loads_back_to_the_defaults(tmp_path):
    p = tmp_path / "default.yaml"
    p.write_text(TeleopConfig().to_yaml_text())
    assert TeleopConfig.from_yaml(p) == TeleopConfig()


def test_docs_table_lists_every_setting_with_its_unit_and_default():
    text = (DOCS / "teleop.md").read_text(encoding="utf-8")
    for key, unit, default, _ in parameter_table():
        row = re.search(rf"^\| `{re.escape(key)}` \| ([^|]*) \| ([^|]*) \|", text, re.M)
        assert row, f"docs/teleop.md has no row for {key}"
        assert row.group(1).strip() == unit and row.group(2).strip() == default, key
