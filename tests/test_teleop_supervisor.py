"""The safety supervisor (imuarm.teleop.supervisor): engage, watchdogs, latched faults, speed/workspace/joint limits.

The limit tests take ``impl``: the supervisor module (its limit stage is the C core's) or the oracle
(tests/oracles/limits.py: the same state machine with the former Python limit stage), with the same names
``Supervisor`` and ``braking_speed``. Each hand-derived expectation is so checked on both, not only their agreement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from imuarm import kinematics as kin
from imuarm.quaternion import euler_to_quaternion
from imuarm.robot import RobotStatus
from imuarm.teleop import supervisor
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.supervisor import (
    Code,
    Command,
    CommandKind,
    State,
    Supervisor,
    SupervisorInputs,
    SupervisorStatus,
    Teleop,
    braking_speed,
    send,
)

from oracles import limits as oracle

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
TICK = 0.01
Q_HOME = np.radians([0.0, 0.0, 0.0, 0.0, -90.0, 0.0])  # tool pointing down, TCP at (0, 350, 505) mm
IMPLEMENTATIONS = {"core": supervisor, "oracle": oracle}


@pytest.fixture(params=list(IMPLEMENTATIONS))
def impl(request):
    """The limit stage under test: the supervisor module's (the C core) or the oracle's (tests/oracles/limits.py)."""
    return IMPLEMENTATIONS[request.param]


def q_of(roll_deg: float, pitch_deg: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    return euler_to_quaternion(np.radians([roll_deg, pitch_deg, yaw_deg]))


def robot_at(q_rad=Q_HOME, state: str = "IDLE", stop_reason: str = "NONE", error: int = 0) -> RobotStatus:
    q_rad = np.asarray(q_rad, dtype=float)
    return RobotStatus(state, q_rad, kin.fk(q_rad), np.zeros(3), "LOW", error, stop_reason)


def inputs(t: float, v=(0.0, 0.0, 0.0), q=LEVEL, robot=None, **kw) -> SupervisorInputs:
    base = dict(v_m_s=v, q_wxyz=q, sample_t_s=t, robot=robot if robot is not None else robot_at(), robot_t_s=t)
    base.update(kw)
    return SupervisorInputs(**base)


def ticks(t0: float, t1: float):
    """Host times t0, t0 + 10 ms, ... up to t1 inclusive, each an exact multiple of 10 ms."""
    k0, k1 = round(t0 / TICK), round(t1 / TICK)
    return [k / 100.0 for k in range(k0, k1 + 1)]


def engaged_supervisor(cfg: TeleopConfig | None = None, robot=None, impl=supervisor) -> tuple[Supervisor, float]:
    sup = impl.Supervisor(cfg)
    sup.engage()
    for t in ticks(0.0, 0.5):
        _, st = sup.step(inputs(t, robot=robot), t)
    assert sup.state is State.ENGAGED
    return sup, 0.5


# ------------------------------------------------------------------------------------------------ engage


def test_held_level_engages_exactly_after_the_hold_time():
    sup = Supervisor()
    sup.engage()
    for t in ticks(0.0, 0.49):
        cmd, st = sup.step(inputs(t), t)
        assert st.state is State.ARMING and cmd.kind is CommandKind.NONE and st.code is Code.WAITING
    cmd, st = sup.step(inputs(0.5), 0.5)
    assert st.state is State.ENGAGED and st.engaged_now and st.code is Code.ENGAGE
    assert cmd.kind is CommandKind.VEL and np.all(cmd.v_m_s == 0.0)  # never a jump at engage


@pytest.mark.parametrize(
    "untrusted, reason",
    [
        ({"filter_age_s": 0.8}, "attitude filter settling"),  # below engage_filter_age_s = 1 s
        ({"gyro_bias_std_rad_s": math.radians(0.5)}, "gyro offset not known well enough"),  # above 0.2 °/s
        ({"acc_rejected": True}, "rejects the accelerometer"),
    ],
)
def test_an_attitude_the_filter_cannot_trust_is_not_engaged_on(untrusted, reason):
    # issue 12 #9: level, everything else healthy, but the attitude is not to be trusted: waiting, with the reason,
    # for as long as it lasts; the hold starts only once it is trusted
    sup = Supervisor()
    sup.engage()
    for t in ticks(0.0, 2.0):
        cmd, st = sup.step(inputs(t, **untrusted), t)
        assert st.state is State.ARMING and cmd.kind is CommandKind.NONE and st.hold_s == 0.0
        assert st.code is Code.WAITING and any(reason in r for r in st.reasons)
    trusted = {"filter_age_s": 2.0, "gyro_bias_std_rad_s": math.radians(0.2), "acc_rejected": False}
    for t in ticks(2.01, 2.50):
        _, st = sup.step(inputs(t, **trusted), t)
        assert st.state is State.ARMING
    _, st = sup.step(inputs(2.51, **trusted), 2.51)  # 0.5 s of hold on a trusted attitude
    assert st.engaged_now


def test_tilting_out_of_the_deadband_restarts_the_hold():
    sup = Supervisor()
    sup.engage()
    for t in ticks(0.0, 0.29):
        sup.step(inputs(t), t)
    _, st = sup.step(inputs(0.3, q=q_of(6.0)), 0.3)  # roll 6° > 5°
    assert st.state is State.ARMING and st.hold_s == 0.0
    for t in ticks(0.31, 0.80):
        _, st = sup.step(inputs(t, q=q_of(4.0, -4.0)), t)  # within the deadbands again from 0.31 s
        assert st.state is State.ARMING, t
    _, st = sup.step(inputs(0.81, q=q_of(4.0, -4.0)), 0.81)
    assert st.engaged_now


def test_turning_more_than_the_yaw_deadband_during_the_hold_restarts_it():
    sup = Supervisor()
    sup.engage()
    sup.step(inputs(0.0, q=q_of(0, 0, 100.0)), 0.0)
    _, st = sup.step(inputs(0.2, q=q_of(0, 0, 119.0)), 0.2)  # 19° from the yaw at the start of the hold
    assert st.hold_s == pytest.approx(0.2)
    _, st = sup.step(inputs(0.3, q=q_of(0, 0, 121.0)), 0.3)  # 21°: restart, from this yaw
    assert st.hold_s == 0.0
    _, st = sup.step(inputs(0.8, q=q_of(0, 0, 121.0)), 0.8)
    assert st.engaged_now


def test_nothing_happens_without_an_engage_request():
    sup = Supervisor()
    for t in ticks(0.0, 1.0):
        cmd, st = sup.step(inputs(t), t)
        assert cmd.kind is CommandKind.NONE and st.state is State.IDLE


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(sample_t_s=None), "no IMU sample"),
        (dict(robot=None, robot_t_s=None), "no robot state"),
        (dict(link_ok=False), "link"),
        (dict(filter_ok=False), "divergence"),
    ],
)
def test_arming_waits_while_a_precondition_is_missing(kw, words):
    sup = Supervisor()
    sup.engage()
    for t in ticks(0.0, 1.0):
        args = inputs(t)
        args = SupervisorInputs(**{**args.__dict__, **kw})
        cmd, st = sup.step(args, t)
        assert st.state is State.ARMING and cmd.kind is CommandKind.NONE
    assert st.code is Code.WAITING and any(words in r for r in st.reasons)


def test_engaged_sends_vel_every_step_and_zero_as_the_heartbeat():
    sup, t0 = engaged_supervisor()
    for t in ticks(t0 + TICK, t0 + 0.3):
        cmd, st = sup.step(inputs(t), t)
        assert cmd.kind is CommandKind.VEL and np.all(cmd.v_m_s == 0.0) and st.code is Code.OK
    cmd, _ = sup.step(inputs(0.81, v=(0.05, 0, 0)), 0.81)
    np.testing.assert_array_equal(cmd.v_m_s, [0.05, 0, 0])


# ------------------------------------------------------------------------------------- watchdogs and faults


def test_a_stale_imu_stream_stops_the_arm_once_the_gap_exceeds_60_ms():
    sup, t0 = engaged_supervisor()
    last_sample = 1.0
    for t in ticks(t0 + TICK, last_sample):
        sup.step(inputs(t, v=(0.1, 0, 0)), t)
    kinds = {}
    for t in ticks(last_sample + TICK, last_sample + 0.1):  # a 100 ms gap: no new sample
        cmd, st = sup.step(inputs(t, v=(0.1, 0, 0), sample_t_s=last_sample), t)
        kinds[round((t - last_sample) * 1000)] = (cmd.kind, st)
    assert all(kinds[ms][0] is CommandKind.VEL for ms in range(10, 61, 10))  # 60 ms is not "more than 60 ms"
    kind, st = kinds[70]
    assert kind is CommandKind.STOP and st.state is State.FAULT and st.code is Code.STALE_INPUT
    assert "70 ms" in st.reasons[0]
    assert all(kinds[ms][0] is CommandKind.NONE for ms in (80, 90, 100))  # STOP once, then nothing


def test_a_latched_fault_refuses_to_engage_until_reset():
    sup, t0 = engaged_supervisor()
    sup.step(inputs(0.6, sample_t_s=0.5), 0.6)  # 100 ms stale
    assert sup.state is State.FAULT
    sup.engage()
    cmd, st = sup.step(inputs(0.61), 0.61)  # the stream is fresh again: still latched
    assert cmd.kind is CommandKind.NONE and st.code is Code.REFUSED and "reset()" in st.reasons[0]
    assert st.latched.startswith("IMU stream stale")
    sup.reset()
    sup.engage()
    for t in ticks(0.62, 1.11):
        _, st = sup.step(inputs(t), t)
        assert st.state is State.ARMING
    _, st = sup.step(inputs(1.12), 1.12)
    assert st.engaged_now


@pytest.mark.parametrize(
    "kw, code",
    [
        (dict(filter_ok=False), Code.FILTER_DIVERGED),
        (dict(attitude_std_rad=math.radians(15.0)), Code.FILTER_DIVERGED),
        (dict(q=np.array([np.nan, 0, 0, 0])), Code.FILTER_DIVERGED),
        (dict(link_ok=False), Code.LINK_LOST),
        (dict(v=(np.nan, 0.0, 0.0)), Code.BAD_COMMAND),
        (dict(robot=robot_at(state="ERROR", stop_reason="WORKSPACE", error=31)), Code.CONTROLLER_FAULT),
        (dict(robot=robot_at(state="OFF")), Code.CONTROLLER_FAULT),
        (dict(robot=robot_at(state="IDLE", stop_reason="WATCHDOG")), Code.CONTROLLER_FAULT),
    ],
)
def test_each_health_fault_stops_the_arm_at_once_and_latches(kw, code):
    sup, t0 = engaged_supervisor()
    cmd, st = sup.step(inputs(0.51, **kw), 0.51)
    assert cmd.kind is CommandKind.STOP and st.state is State.FAULT and st.code is code
    assert st.reasons and st.latched == st.reasons[0]


def test_an_old_robot_state_stops_the_arm():
    sup, t0 = engaged_supervisor()
    cmd, st = sup.step(inputs(0.8, robot_t_s=0.5), 0.8)  # 300 ms > 250 ms
    assert cmd.kind is CommandKind.STOP and st.code is Code.ROBOT_STATE_STALE


def test_a_robot_state_that_is_not_finite_stops_the_arm_instead_of_crashing_the_loop():
    # a garbled STATUS ("nan" parses as a float): the limits cannot be checked, so it is a fault, not an exception
    sup, _ = engaged_supervisor()
    bad = robot_at(np.array([0.1, float("nan"), 0.2, 0.0, 0.3, 0.0]))
    sup.prime(bad)  # what the host does when a state arrives: must not raise either
    cmd, st = sup.step(inputs(0.51, v=(0.1, 0.0, 0.0), robot=bad), 0.51)
    assert cmd.kind is CommandKind.STOP and st.state is State.FAULT and st.code is Code.ROBOT_STATE_STALE
    assert "not finite" in st.latched


def test_a_normal_command_stop_of_the_controller_is_not_a_fault():
    sup, _ = engaged_supervisor()
    cmd, st = sup.step(inputs(0.51, robot=robot_at(stop_reason="CMD")), 0.51)  # VEL 0 ended the stream
    assert cmd.kind is CommandKind.VEL and st.state is State.ENGAGED


def test_robot_state_is_required_with_its_time():
    with pytest.raises(ValueError, match="robot_t_s"):
        Supervisor().step(inputs(0.0, robot_t_s=None), 0.0)


# --------------------------------------------------------------------------------------- operator commands


def test_disengage_stops_once_and_does_not_latch():
    sup, _ = engaged_supervisor()
    sup.disengage()
    cmd, st = sup.step(inputs(0.51), 0.51)
    assert cmd.kind is CommandKind.STOP and st.state is State.IDLE and st.code is Code.DISENGAGE
    cmd, st = sup.step(inputs(0.52), 0.52)
    assert cmd.kind is CommandKind.NONE and st.latched is None
    sup.engage()
    for t in ticks(0.53, 1.03):
        _, st = sup.step(inputs(t), t)
    assert st.engaged_now


def test_emergency_stop_stops_and_latches_until_reset():
    sup, _ = engaged_supervisor()
    sup.estop()
    cmd, st = sup.step(inputs(0.51, v=(0.1, 0, 0)), 0.51)
    assert cmd.kind is CommandKind.STOP and st.state is State.ESTOP and st.code is Code.ESTOP
    sup.engage()
    _, st = sup.step(inputs(0.52), 0.52)
    assert st.code is Code.REFUSED and st.state is State.ESTOP
    sup.reset()
    assert sup.state is State.IDLE


# ------------------------------------------------------------------------------------------------- limits


def test_speed_is_clamped_to_250_mm_s_keeping_the_direction(impl):
    sup, _ = engaged_supervisor(impl=impl)
    cmd, st = sup.step(inputs(0.51, v=(0.3, 0.4, 0.0)), 0.51)  # 500 mm/s
    np.testing.assert_allclose(cmd.v_m_s, [0.15, 0.2, 0.0], rtol=1e-12)
    assert st.code is Code.SPEED_CLAMP and st.interventions[0].scale == pytest.approx(0.5)


def test_braking_speed_stops_exactly_within_the_distance(impl):
    v = impl.braking_speed(0.03, 1.0, 0.1)
    assert v * 0.1 + v * v / 2.0 == pytest.approx(0.03, rel=1e-12)
    assert impl.braking_speed(0.01, 1.0, 0.0) == pytest.approx(math.sqrt(0.02), rel=1e-12)
    assert impl.braking_speed(0.0, 1.0, 0.1) == 0.0 and impl.braking_speed(-0.01, 1.0, 0.1) == 0.0


def _near_x_wall(d_m: float, reaction_s: float = 0.0, impl=supervisor) -> tuple[Supervisor, TeleopConfig]:
    x_tcp = float(kin.fk(Q_HOME)[0, 3])
    cfg = TeleopConfig(workspace_max_m=(x_tcp + d_m, 0.68, 0.78), brake_decel_m_s2=1.0, reaction_time_s=reaction_s)
    return engaged_supervisor(cfg, impl=impl)[0], cfg


def test_velocity_toward_a_wall_is_scaled_so_it_stops_at_the_wall(impl):
    sup, _ = _near_x_wall(0.01, impl=impl)
    cmd, st = sup.step(inputs(0.51, v=(0.2, 0.05, 0.0)), 0.51)
    # 0.2 m/s would need 20 mm at 1 m/s²; 10 mm allows √(2·1·0.01) = 141.4 mm/s, which stops in exactly 10 mm
    assert cmd.v_m_s[0] == pytest.approx(math.sqrt(0.02), rel=1e-12)
    assert cmd.v_m_s[0] ** 2 / 2.0 == pytest.approx(0.01, rel=1e-12)
    assert cmd.v_m_s[1] == 0.05  # the component along the wall is untouched
    assert st.code is Code.WORKSPACE_SLOWDOWN and "x max" in st.reasons[0]


def test_velocity_toward_a_wall_far_enough_away_and_away_from_it_is_untouched(impl):
    sup, _ = _near_x_wall(0.05, impl=impl)
    cmd, st = sup.step(inputs(0.51, v=(0.2, 0, 0)), 0.51)  # needs 20 mm, has 50
    assert cmd.v_m_s[0] == 0.2 and st.code is Code.OK
    sup, _ = _near_x_wall(0.0, impl=impl)
    cmd, st = sup.step(inputs(0.51, v=(-0.2, 0, 0)), 0.51)
    assert cmd.v_m_s[0] == -0.2


def test_at_the_wall_the_component_toward_it_is_zero(impl):
    sup, _ = _near_x_wall(0.0, impl=impl)
    cmd, st = sup.step(inputs(0.51, v=(0.2, 0, 0)), 0.51)
    assert cmd.v_m_s[0] == 0.0 and st.code is Code.WORKSPACE_HALT


def test_driving_into_a_wall_with_the_reaction_time_stops_at_the_wall_not_after(impl):
    sup, cfg = _near_x_wall(0.05, reaction_s=0.1, impl=impl)
    wall = cfg.workspace_max_m[0]
    q = Q_HOME.copy()
    x = float(kin.fk(q)[0, 3])
    t = 0.5
    for _ in range(300):  # 3 s at 250 mm/s demanded; the TCP follows the command exactly
        t = round(t + TICK, 2)
        pose = kin.fk(q)
        pose[0, 3] = x
        robot = RobotStatus("STREAMING", q, pose, np.zeros(3), "LOW", 0, "NONE")
        cmd, _ = sup.step(inputs(t, v=(0.25, 0, 0), robot=robot), t)
        x += cmd.v_m_s[0] * TICK
        assert x <= wall
    assert wall - x < 1e-3


def test_a_joint_approaching_its_limit_is_slowed_and_stops_at_the_margin(impl):
    # J1 at 160°, 10° from its +170° limit; tool down, so a horizontal TCP velocity tangent to the circle of
    # radius r = 0.35 m about the J1 axis turns J1 alone (J6 counter-turns): q̇1 = |v|/r.
    q1 = math.radians(160.0)
    q = Q_HOME.copy()
    q[0] = q1
    r = 0.35
    tangent = np.array([-math.cos(q1), -math.sin(q1), 0.0])  # direction of +q̇1
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    cmd, st = sup.step(inputs(0.51, v=0.1 * tangent, robot=robot_at(q)), 0.51)
    q1dot = 0.1 / r
    allowed = math.radians(10.0 - 5.0) / 0.5  # (margin left − joint_margin) / horizon
    np.testing.assert_allclose(cmd.v_m_s, 0.1 * tangent * allowed / q1dot, rtol=1e-9)
    assert st.code is Code.JOINT_LIMIT_SLOWDOWN and "J1 10.0° from its +170° limit" in st.reasons[0]
    # turning away from the limit is not slowed
    cmd, st = sup.step(inputs(0.52, v=-0.1 * tangent, robot=robot_at(q)), 0.52)
    np.testing.assert_allclose(cmd.v_m_s, -0.1 * tangent, rtol=1e-12)
    # at the margin (5° from the limit) the joint is held
    q[0] = math.radians(165.0)
    cmd, st = sup.step(inputs(0.53, v=0.1 * np.array([-math.cos(q[0]), -math.sin(q[0]), 0.0]), robot=robot_at(q)), 0.53)
    assert np.all(cmd.v_m_s == 0.0) and st.code is Code.JOINT_LIMIT_HALT


def _toward_wrist_singularity(q: np.ndarray) -> tuple[np.ndarray, float]:
    """A unit TCP velocity (orientation fixed) that turns J5 toward 0, and its q̇5."""
    jac = kin.jacobian(q)
    candidates = [s * e for e in np.eye(3) for s in (1.0, -1.0)]
    v = max(candidates, key=lambda c: np.linalg.solve(jac, np.r_[c, 0, 0, 0])[4] * -np.sign(q[4]))
    return v, float(np.linalg.solve(jac, np.r_[v, 0, 0, 0])[4])


def test_approaching_the_wrist_singularity_slows_down(impl):
    q = np.radians([0.0, 0.0, 0.0, 0.0, -20.0, 0.0])
    v, q5dot = _toward_wrist_singularity(q)
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    cmd, st = sup.step(inputs(0.51, v=0.1 * v, robot=robot_at(q)), 0.51)
    # measure |sin q5| closes at cos(q5)·|q̇5|; it may take horizon_s to reach sin 10°
    mdot = math.cos(q[4]) * abs(0.1 * q5dot)
    expected = (math.sin(math.radians(20.0)) - math.sin(math.radians(10.0))) / (mdot * 0.5)
    assert expected < 1.0
    np.testing.assert_allclose(cmd.v_m_s, 0.1 * v * expected, rtol=1e-5)
    assert st.code is Code.SINGULARITY_SLOWDOWN and "wrist" in st.reasons[0]


def test_at_the_wrist_singularity_threshold_the_speed_goes_to_zero(impl):
    q = np.radians([0.0, 0.0, 0.0, 0.0, -10.0, 0.0])
    v, _ = _toward_wrist_singularity(q)
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    cmd, st = sup.step(inputs(0.51, v=0.1 * v, robot=robot_at(q)), 0.51)
    assert np.all(cmd.v_m_s == 0.0) and st.code is Code.SINGULARITY_HALT
    cmd, st = sup.step(inputs(0.52, v=-0.1 * v, robot=robot_at(q)), 0.52)  # leaving it is allowed
    np.testing.assert_allclose(cmd.v_m_s, -0.1 * v)


def test_at_the_wrist_singularity_itself_the_arm_is_held(impl):
    q = np.zeros(6)  # J5 = 0: J4 ∥ J6
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    for i, v in enumerate(np.eye(3) * 0.1):
        cmd, st = sup.step(inputs(0.51 + i / 100, v=v, robot=robot_at(q)), 0.51 + i / 100)
        assert np.all(cmd.v_m_s == 0.0) and st.code is Code.SINGULARITY_HALT


def test_stretching_the_arm_toward_the_elbow_singularity_slows_down(impl):
    q = np.radians([0.0, 0.0, 70.0, 0.0, -90.0, 0.0])  # J3 20° from the stretched 90°
    jac = kin.jacobian(q)
    outward = kin.wrist_centre(q)[:3] - kin.fk_all(q)[1, :3, 3]  # stretch along J2 → wrist centre
    v = 0.1 * outward / np.linalg.norm(outward)
    q3dot = float(np.linalg.solve(jac, np.r_[v, 0, 0, 0])[2])
    assert q3dot > 0.0
    assert kin.fk(q)[2, 3] > 0.78  # above the default box: widen it, this test is about the elbow
    sup, _ = engaged_supervisor(TeleopConfig(workspace_max_m=(0.68, 0.68, 1.0)), robot=robot_at(q), impl=impl)
    cmd, st = sup.step(inputs(0.51, v=v, robot=robot_at(q)), 0.51)
    # |cos q3| closes at sin(q3)·q̇3
    expected = (math.cos(math.radians(70.0)) - math.sin(math.radians(5.0))) / (math.sin(q[2]) * q3dot * 0.5)
    assert expected < 1.0
    np.testing.assert_allclose(cmd.v_m_s, v * expected, rtol=1e-5)
    assert st.code is Code.SINGULARITY_SLOWDOWN and "elbow" in st.reasons[0]


def test_approaching_the_shoulder_singularity_slows_down(impl):
    q = np.radians([0.0, -30.0, 155.0, 0.0, -60.0, 0.0])  # wrist centre ≈ 80 mm in front of the J1 axis (+y)
    wc = kin.wrist_centre(q)
    rho = math.hypot(wc[0], wc[1])
    assert 0.06 < rho < 0.1 and wc[1] > 0.0
    # with ω = 0 the wrist centre moves with the TCP: toward the axis at 100 mm/s, ρ closes at 0.1 m/s
    v = np.array([0.0, -0.1, 0.0])
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    cmd, st = sup.step(inputs(0.51, v=v, robot=robot_at(q)), 0.51)
    expected = (rho - 0.05) / (0.1 * 0.5)
    np.testing.assert_allclose(cmd.v_m_s, v * expected, rtol=1e-5)
    assert st.code is Code.SINGULARITY_SLOWDOWN and "shoulder" in st.reasons[0]


def test_every_intervention_carries_a_reason(impl):
    sup, _ = _near_x_wall(0.01, impl=impl)
    _, st = sup.step(inputs(0.51, v=(0.4, 0.0, 0.0)), 0.51)
    assert [i.code for i in st.interventions] == [Code.SPEED_CLAMP, Code.WORKSPACE_SLOWDOWN]
    assert st.code is Code.WORKSPACE_SLOWDOWN  # the most severe
    assert all(i.reason and any(c.isdigit() for c in i.reason) for i in st.interventions)


# ------------------------------------------------------------------------------------- Teleop and send


def test_teleop_engages_with_the_yaw_reference_and_streams_the_law():
    tel = Teleop()
    tel.engage()
    for t in ticks(0.0, 0.5):
        cmd, st = tel.step(t, q_of(0, 0, 170.0), t, robot=robot_at(), robot_t_s=t)
    assert st.engaged_now and tel.law.yaw_ref_rad == pytest.approx(math.radians(170.0))
    cmd, st = tel.step(0.51, q_of(-30.0, 0, 170.0), 0.51, robot=robot_at(), robot_t_s=0.51)
    np.testing.assert_allclose(cmd.v_m_s, [-0.25 / 3, 0, 0], rtol=1e-9)
    assert st.law.axis == "roll"
    cmd, st = tel.step(0.52, q_of(0.0, 0, -160.0), 0.52, robot=robot_at(), robot_t_s=0.52)  # +30° through ±180°
    np.testing.assert_allclose(cmd.v_m_s, [0, 0, 0.25 / 3], rtol=1e-9, atol=1e-15)
    cmd, st = tel.step(0.6, q_of(0.0, 0, -160.0), 0.52, robot=robot_at(), robot_t_s=0.6)  # 80 ms stale
    assert cmd.kind is CommandKind.STOP and not tel.law.engaged


class _SpyRobot:
    def __init__(self):
        self.calls = []

    def vel(self, v, omega=None):
        self.calls.append(("vel", tuple(v), omega))

    def stop(self):
        self.calls.append(("stop",))


def test_send_turns_commands_into_robot_client_calls():
    spy = _SpyRobot()
    send(spy, Command(CommandKind.VEL, np.array([0.1, 0, 0])))
    send(spy, Command(CommandKind.NONE))
    send(spy, Command(CommandKind.STOP))
    assert spy.calls == [("vel", (0.1, 0.0, 0.0), None), ("stop",)]


def test_angular_velocity_is_clamped_and_passed_with_the_command(impl):
    sup, _ = engaged_supervisor(impl=impl)
    cmd, st = sup.step(inputs(0.51, omega_rad_s=(0.0, 0.0, math.radians(90.0))), 0.51)
    np.testing.assert_allclose(cmd.omega_rad_s, [0, 0, math.radians(45.0)], rtol=1e-12)
    assert st.code is Code.SPEED_CLAMP and "angular" in st.reasons[0]


def test_teleop_in_continuous_mode_with_orientation_control_sends_omega():
    tel = Teleop(TeleopConfig(mode="continuous", orientation_control=True))
    tel.engage()
    for t in ticks(0.0, 0.5):
        cmd, st = tel.step(t, LEVEL, t, robot=robot_at(), robot_t_s=t)
    assert st.engaged_now and cmd.omega_rad_s is not None and np.all(cmd.omega_rad_s == 0.0)
    tel.select("orientation")
    cmd, st = tel.step(0.51, q_of(0.0, 0.0, 60.0), 0.51, robot=robot_at(), robot_t_s=0.51)
    assert cmd.omega_rad_s[2] == pytest.approx(math.radians(90.0) * 0.01)  # ramping at the angular limit
    assert np.all(cmd.v_m_s == 0.0)


# ------------------------------------------------------------------ the C limit stage against the Python reference


_LIMIT_CONFIGS = [
    TeleopConfig(),
    TeleopConfig(
        reaction_time_s=0.0,
        brake_decel_m_s2=2.5,
        horizon_s=0.3,
        joint_margin_rad=math.radians(2.0),
        wrist_singularity_rad=math.radians(15.0),
        elbow_singularity_rad=math.radians(8.0),
        shoulder_singularity_m=0.08,
        speed_limit_m_s=0.1,
        angular_speed_limit_rad_s=math.radians(20.0),
        workspace_min_m=(-0.4, -0.5, -0.1),
        workspace_max_m=(0.5, 0.45, 0.6),
    ),
]
_LIMIT_CODES = {
    Code.SPEED_CLAMP,
    Code.WORKSPACE_SLOWDOWN,
    Code.WORKSPACE_HALT,
    Code.JOINT_LIMIT_SLOWDOWN,
    Code.JOINT_LIMIT_HALT,
    Code.SINGULARITY_SLOWDOWN,
    Code.SINGULARITY_HALT,
}


def _random_q(rng: np.random.Generator, cfg: TeleopConfig, model: kin.C3Model) -> np.ndarray:
    """Joints anywhere, or with one joint near, at or past its margin, or near (or at) a singularity."""
    lo, hi = model.q_min, model.q_max
    q = rng.uniform(lo + 0.2, hi - 0.2)
    kind = rng.integers(6)
    if kind == 1:  # a joint within a few degrees of its margin, on either side of it, or exactly at it
        j, off = rng.integers(6), (0.0 if rng.random() < 0.2 else math.radians(rng.uniform(-3.0, 12.0)))
        q[j] = hi[j] - cfg.joint_margin_rad - off if rng.random() < 0.5 else lo[j] + cfg.joint_margin_rad + off
    elif kind == 2:  # the wrist: J5 near 0, sometimes exactly 0 (singular)
        q[4] = 0.0 if rng.random() < 0.1 else math.radians(rng.uniform(-25.0, 25.0))
    elif kind == 3:  # the elbow: J3 near 90° (stretched)
        q[2] = math.radians(90.0 + rng.uniform(-15.0, 15.0))
    elif kind == 4:  # the shoulder: wrist centre a few cm from the J1 axis
        q[1:5] = np.radians([-30.0, 155.0, 0.0, -60.0]) + np.radians(rng.uniform(-6.0, 6.0, 4))
    return q


def _random_p(rng: np.random.Generator, cfg: TeleopConfig) -> np.ndarray:
    """A TCP position inside the box, near a wall, on it or beyond it."""
    lo, hi = np.array(cfg.workspace_min_m), np.array(cfg.workspace_max_m)
    p = rng.uniform(lo, hi)
    for i in np.nonzero(rng.random(3) < 0.5)[0]:
        d = 0.0 if rng.random() < 0.1 else rng.uniform(-0.05, 0.1)  # distance inside the wall (< 0: beyond)
        p[i] = hi[i] - d if rng.random() < 0.5 else lo[i] + d
    return p


def _random_vector(rng: np.random.Generator, max_norm: float) -> np.ndarray:
    """A random direction and size up to max_norm, some components exactly zero (sometimes all)."""
    x = rng.normal(size=3)
    x *= rng.uniform(0.0, max_norm) / np.linalg.norm(x)
    x[rng.random(3) < 0.25] = 0.0
    return x


@pytest.mark.parametrize("cfg", _LIMIT_CONFIGS, ids=["defaults", "tight"])
def test_the_c_limit_stage_equals_the_python_reference_on_random_inputs(cfg):
    """The C stage against the arithmetic it replaced (tests/oracles/limits.py): the same interventions with
    the same codes and reason texts, the same scales and commands. Equal to the bit except where the two sum in
    another order: q̇ = J⁻¹·[v; ω] and ṁ = ∇m·q̇ (numpy's BLAS, FMA included, against C's plain loops), and
    t_r² (Python's ``** 2`` is libm's pow, C's is t_r·t_r): an ulp or two, far inside 1e-12."""
    rng = np.random.default_rng(20240617)
    model = kin.C3Model()
    sup, t = engaged_supervisor(cfg)
    ref = oracle.Limits(cfg, model)
    seen = set()
    for _ in range(250):
        q = _random_q(rng, cfg, model)
        for _ in range(8):
            t = round(t + TICK, 2)
            p = _random_p(rng, cfg)
            v = _random_vector(rng, 2.0 * cfg.speed_limit_m_s)
            w = None if rng.random() < 0.5 else _random_vector(rng, 2.0 * cfg.angular_speed_limit_rad_s)
            pose = kin.fk(q, model)
            pose[:3, 3] = p
            robot = RobotStatus("STREAMING", q, pose, np.zeros(3), "LOW", 0, "NONE")
            cmd, st = sup.step(inputs(t, v=v, robot=robot, omega_rad_s=w), t)
            v_ref, w_ref, iv_ref = ref.limit(q, p, v, w)
            case = f"q={q.tolist()} p={p.tolist()} v={v.tolist()} w={None if w is None else w.tolist()}"
            assert cmd.kind is CommandKind.VEL and st.state is State.ENGAGED, case
            assert [(i.code, i.reason) for i in st.interventions] == [(i.code, i.reason) for i in iv_ref], case
            np.testing.assert_allclose(
                [i.scale for i in st.interventions], [i.scale for i in iv_ref], rtol=0, atol=1e-12, err_msg=case
            )
            np.testing.assert_allclose(cmd.v_m_s, v_ref, rtol=0, atol=1e-12, err_msg=case)
            assert (cmd.omega_rad_s is None) == (w_ref is None), case
            if w_ref is not None:
                np.testing.assert_allclose(cmd.omega_rad_s, w_ref, rtol=0, atol=1e-12, err_msg=case)
            assert st.code == max((i.code for i in iv_ref), default=Code.OK), case
            seen |= {i.code for i in iv_ref}
    assert seen == _LIMIT_CODES  # every limit acted, slowing and halting, somewhere in the sample


def test_the_oracle_supervisor_limits_with_the_oracle_stage_not_the_c_one():
    # oracles.limits.Supervisor overrides Supervisor._limit: should the state machine stop calling it, the [oracle]
    # limit tests would silently test the C stage a second time
    sup, _ = engaged_supervisor(impl=oracle)
    cmd, st = sup.step(inputs(0.51, v=(0.3, 0.4, 0.0)), 0.51)
    assert isinstance(sup._oracle, oracle.Limits) and sup._limits is None  # the C stage was never built
    assert st.code is Code.SPEED_CLAMP


def test_a_tcp_position_that_is_not_finite_is_a_latched_fault():
    # (the C limit stage would also halt every moving component on it: core/test/test_limits.c; the health check
    # comes first and stops the arm)
    sup, _ = engaged_supervisor()
    pose = kin.fk(Q_HOME)
    pose[0, 3] = np.nan
    robot = RobotStatus("STREAMING", Q_HOME, pose, np.zeros(3), "LOW", 0, "NONE")
    cmd, st = sup.step(inputs(0.51, v=(0.1, 0.0, 0.0), robot=robot), 0.51)
    assert cmd.kind is CommandKind.STOP and st.state is State.FAULT and st.code is Code.ROBOT_STATE_STALE


def test_a_config_replaced_on_a_running_supervisor_applies_to_its_limits(impl):
    sup, _ = engaged_supervisor(impl=impl)
    sup.step(inputs(0.51, v=(0.2, 0.0, 0.0)), 0.51)
    sup.config = TeleopConfig(speed_limit_m_s=0.1)
    cmd, st = sup.step(inputs(0.52, v=(0.2, 0.0, 0.0)), 0.52)
    np.testing.assert_allclose(cmd.v_m_s, [0.1, 0.0, 0.0], rtol=1e-12)
    assert st.code is Code.SPEED_CLAMP


def _field_names(obj) -> set[str]:
    return {f.name for f in dataclasses.fields(obj)}


def test_every_status_and_command_of_a_step_carries_all_its_fields():
    sup = Supervisor()
    sup.engage()
    built = [sup.step(inputs(0.0), 0.0)]  # arming
    for t in ticks(0.01, 0.5):
        built.append(sup.step(inputs(t), t))  # ... engaging
    built += [
        sup.step(inputs(0.51, v=(0.0, 0.0, 0.0)), 0.51),  # engaged, no motion
        sup.step(inputs(0.52, v=(0.4, 0.0, 0.0)), 0.52),  # engaged, clamped
        sup.step(inputs(0.53, v=(0.1, 0.0, 0.0), omega_rad_s=(0.0, 0.1, 0.0)), 0.53),
    ]
    for cmd, st in built:
        assert vars(cmd).keys() == _field_names(Command) and vars(st).keys() == _field_names(SupervisorStatus)
        assert dataclasses.replace(st, hold_s=1.0).hold_s == 1.0 and st.law is None
        with pytest.raises(dataclasses.FrozenInstanceError):
            st.code = Code.OK


def test_teleop_hands_the_supervisor_complete_inputs():
    tel = Teleop()
    seen = []
    step = tel.supervisor.step
    tel.supervisor.step = lambda inp, t: (seen.append(inp), step(inp, t))[1]
    tel.engage()
    for t in ticks(0.0, 0.5):
        tel.step(t, LEVEL, t, robot=robot_at(), robot_t_s=t)
    for t in (0.51, 0.52):
        tel.step(t, q_of(-30.0), t, robot=robot_at(), robot_t_s=t)
    assert all(vars(inp).keys() == _field_names(SupervisorInputs) for inp in seen)
    np.testing.assert_allclose(seen[-1].v_m_s, [-0.25 / 3, 0, 0], rtol=1e-9)
    assert seen[-1].v_m_s is not seen[-2].v_m_s  # the law's fresh output of each new sample
    with pytest.raises(dataclasses.FrozenInstanceError):
        seen[-1].link_ok = False


def test_a_model_replaced_on_a_running_supervisor_applies_to_its_joint_limits(impl):
    # a tool 0.1 m off the flange axis changes the joint rates of a twist with a rotation (a translation alone
    # moves every point of the tool alike): the slowdown must be the new model's, as a supervisor built with that
    # model gives it (a kinematics cache keyed on q alone would keep the old model's)
    q = Q_HOME.copy()
    q[0] = math.radians(160.0)
    v = 0.1 * np.array([-math.cos(q[0]), -math.sin(q[0]), 0.0])
    w = np.array([0.0, 0.0, 0.3])
    tooled = kin.C3Model().with_tool(np.array([[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0.05], [0, 0, 0, 1.0]]))
    sup, _ = engaged_supervisor(robot=robot_at(q), impl=impl)
    before, _ = sup.step(inputs(0.51, v=v, omega_rad_s=w, robot=robot_at(q)), 0.51)
    sup.model = tooled
    cmd, _ = sup.step(inputs(0.52, v=v, omega_rad_s=w, robot=robot_at(q)), 0.52)
    fresh = impl.Supervisor(model=tooled)
    fresh.state = State.ENGAGED
    want, _ = fresh.step(inputs(0.52, v=v, omega_rad_s=w, robot=robot_at(q)), 0.52)
    assert not np.allclose(before.v_m_s, want.v_m_s)  # the tool does change the answer
    np.testing.assert_array_equal(cmd.v_m_s, want.v_m_s)
