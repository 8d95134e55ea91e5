"""The law's lead (TeleopConfig.lead_s, docs/teleop.md §10.4): the attitude carried on along the gyro's rate.

Expectations: scipy's Rotation composes the same rotations independently (a body rate ω for a time τ turns the body
by the rotation vector ω·τ in its own frame, so the attitude τ ahead is R · exp(ω·τ)); the seed law by hand
(speed = angle/90° · 250 mm/s, roll → +x): a roll ramp at a constant rate, led by τ, commands the law's speed at
the roll the ramp reaches τ later.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imuarm.demo.replay import replay_teleop
from imuarm.quaternion import euler_to_quaternion
from imuarm.sim.playback import HandTrack
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.laws import law_angles, lead_attitude
from imuarm.teleop.supervisor import CommandKind, Teleop

from test_teleop_supervisor import robot_at, ticks

G = 9.80665
FIELD_ENU_UT = np.array([0.0, 21.0, -43.0])


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def _rot(q_wxyz) -> Rotation:
    w, x, y, z = q_wxyz
    return Rotation.from_quat([x, y, z, w])


@pytest.mark.parametrize("seed", range(5))
def test_the_lead_is_the_attitude_a_constant_body_rate_reaches_after_the_lead_time(seed):
    rng = np.random.default_rng(seed)
    r0 = Rotation.random(random_state=seed)
    rate = rng.normal(0.0, 2.0, 3)  # rad/s, body frame
    lead_s = 0.03
    got = lead_attitude(_wxyz(r0), rate, lead_s, max_rad=math.pi / 4)
    want = r0 * Rotation.from_rotvec(rate * lead_s)  # body-frame increment: right-multiplied
    assert (_rot(got).inv() * want).magnitude() < 1e-12
    assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-12)


def test_a_roll_rate_from_a_turned_heading_adds_exactly_rate_times_lead_to_the_roll():
    q0 = euler_to_quaternion(np.radians([10.0, 0.0, 45.0]))  # rolled 10°, heading 45°, no pitch
    got = lead_attitude(q0, np.array([0.5, 0.0, 0.0]), 0.03, max_rad=math.radians(10))
    roll, pitch, yaw = law_angles(got, 0.0)
    assert roll == pytest.approx(math.radians(10.0) + 0.015, abs=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(math.radians(45.0), abs=1e-12)


def test_a_flick_is_led_by_at_most_the_cap_and_no_rate_is_no_lead():
    flick = np.array([math.radians(600.0), 0.0, 0.0])  # 600 °/s for 30 ms would be 18°
    roll = law_angles(lead_attitude(np.array([1.0, 0, 0, 0]), flick, 0.03, math.radians(10.0)), 0.0)[0]
    assert math.degrees(roll) == pytest.approx(10.0, abs=1e-9)
    q = euler_to_quaternion(np.radians([3.0, -4.0, 20.0]))
    np.testing.assert_array_equal(lead_attitude(q, np.zeros(3), 0.03, math.radians(10.0)), q)


def test_the_supervisor_engages_on_the_attitude_and_the_law_runs_on_the_led_one():
    """Held level (the engage condition, on the attitude itself) while the led attitude is rolled 30°: the hold
    still engages, and once engaged the command is the law's at 30° (83.3 mm/s along +x)."""
    tel = Teleop()
    tel.engage()
    level, led = np.array([1.0, 0, 0, 0]), euler_to_quaternion(np.radians([30.0, 0.0, 0.0]))
    for t in ticks(0.0, 0.5):
        cmd, st = tel.step(t, level, t, q_law_wxyz=led, robot=robot_at(), robot_t_s=t)
    assert st.engaged_now
    cmd, st = tel.step(0.51, level, 0.51, q_law_wxyz=led, robot=robot_at(), robot_t_s=0.51)
    assert cmd.kind is CommandKind.VEL
    np.testing.assert_allclose(cmd.v_m_s, [0.25 / 3, 0.0, 0.0], rtol=1e-9, atol=1e-15)


def _ramp_track(rate_hz=100.0, rest_s=3.0, ramp_deg_s=20.0, ramp_s=2.0, hold_s=1.0) -> tuple[HandTrack, np.ndarray]:
    """Noise-free readings: level rest, a roll about body x at a constant rate, held (as tests/test_teleop_replay)."""
    n = round((rest_s + ramp_s + hold_s) * rate_hz) + 1
    t = np.arange(n) / rate_hz
    phi = np.clip(t - rest_s, 0.0, ramp_s) * math.radians(ramp_deg_s)
    gx = np.concatenate([[0.0], np.diff(phi) * rate_hz])
    acc = np.column_stack([0 * t, G * np.sin(phi), G * np.cos(phi)])
    fy, fz = FIELD_ENU_UT[1], FIELD_ENU_UT[2]
    mag = np.column_stack([0 * t, fy * np.cos(phi) + fz * np.sin(phi), -fy * np.sin(phi) + fz * np.cos(phi)])
    track = HandTrack(t, np.column_stack([gx, 0 * t, 0 * t]), acc, mag, np.full(n, 25.0), "ramp")
    return track, phi


def test_a_led_roll_ramp_commands_the_speed_of_the_roll_reached_one_lead_later():
    """20 °/s of roll, led by 30 ms: 0.6° ahead, i.e. 0.6/90 · 250 = 1.67 mm/s more than unled while it turns; the
    same command once the hand holds still (no rate, no lead)."""
    track, phi = _ramp_track()
    runs = {lead: replay_teleop(track, "seed", TeleopConfig(lead_s=lead)) for lead in (0.0, 0.03)}
    t = runs[0.0].t_s
    turning = (t > 3.5) & (t < 4.9)  # well out of the deadband, not yet saturating: the law is linear in the roll
    held = t > 5.3
    diff = runs[0.03].cmd_mm_s[:, 0] - runs[0.0].cmd_mm_s[:, 0]
    np.testing.assert_allclose(diff[turning], 0.6 / 90.0 * 250.0, atol=0.05)
    # (the filter's residual rate at rest, its offset estimate settling, leads by µ°: 0.001 mm/s)
    np.testing.assert_allclose(runs[0.03].cmd_mm_s[held], runs[0.0].cmd_mm_s[held], atol=1e-3)
    # and the unled command is the law at the filter's roll of this sample or up to two before (the row holds the
    # last VEL sent, every 10 ms on the step's latest sample), the filter within 0.1° of the ramp (0.3 mm/s)
    k = np.searchsorted(track.t_s, t[turning])
    cmd = runs[0.0].cmd_mm_s[turning, 0]
    assert np.all(cmd >= np.degrees(phi[k - 2]) / 90 * 250 - 0.3) and np.all(cmd <= np.degrees(phi[k]) / 90 * 250 + 0.3)
