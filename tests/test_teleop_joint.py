"""Joint mode (docs/teleop.md §8): the law's joint rates, VELJ on the virtual controller, the supervisor's limits on
joint rates, and a lock-step joint-mode session from device counts to the arm's joints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imuarm import kinematics as kin
from imuarm.demo.cell import truth_calibration
from imuarm.demo.teleop import START_Q_RAD
from imuarm.quaternion import euler_to_quaternion
from imuarm.robot import RobotStatus
from imuarm.sim.arm import STATEMENT_START_S, ArmSim
from imuarm.sim.controller import T_SEG_S
from imuarm.sim.cell import SimCell
from imuarm.sim.controller import TICK_S, ControllerProgram
from imuarm.sim.motion import Hold, Rotate, ScriptedMotion, StaticMotion
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.laws import ControlLaw, JointLaw, joint_rates, make_law
from imuarm.teleop.session import TeleopSession
from imuarm.teleop.supervisor import Code, CommandKind, State, Supervisor, SupervisorInputs, Teleop

D = math.radians
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
Q_HOME = np.radians([0.0, 0.0, 0.0, 0.0, -90.0, 0.0])  # upper arm vertical, forearm horizontal, tool down


def rates_deg(roll=0.0, pitch=0.0, yaw=0.0, cfg=None) -> np.ndarray:
    return np.degrees(joint_rates(np.radians([roll, pitch, yaw]), cfg or TeleopConfig()))


# ------------------------------------------------------------------------------------------------------ the law


def test_each_angle_drives_its_joint_in_proportion_with_the_seed_laws_deadbands_and_saturation():
    # defaults: full speed at 90°; J1 30°/s (yaw), J4 30°/s (roll), J2 20°/s (pitch); deadbands 5°, 5°, 20°
    assert np.all(rates_deg(4.9, -5.0, 20.0) == 0.0)  # all within (or at) their deadbands
    assert rates_deg(yaw=45.0)[0] == pytest.approx(30.0 * 45 / 90, rel=1e-12)
    assert rates_deg(yaw=-45.0)[0] == pytest.approx(-15.0, rel=1e-12)
    assert rates_deg(yaw=90.0)[0] == pytest.approx(30.0, rel=1e-12)  # 90° is full speed ...
    assert rates_deg(yaw=150.0)[0] == pytest.approx(30.0, rel=1e-12)  # ... and beyond it saturates
    # just past the deadband the rate steps to deadband/90 of full, as the report's law: 6/90 of 30°/s
    assert rates_deg(roll=6.0)[3] == pytest.approx(2.0, rel=1e-12)
    qd = rates_deg(pitch=30.0)
    assert qd[1] == pytest.approx(-20.0 / 3.0, rel=1e-12) and qd[2] == pytest.approx(20.0 / 3.0, rel=1e-12)
    # all three at once, each on its own joint; J5 and J6 never move
    qd = rates_deg(roll=-45.0, pitch=-90.0, yaw=60.0)
    assert qd == pytest.approx([20.0, 20.0, -20.0, -15.0, 0.0, 0.0], rel=1e-12)


def test_the_core_joint_law_agrees_with_the_oracle_and_the_streaming_law_with_both():
    from oracles import law as oracle

    rng = np.random.default_rng(15)
    cfg = TeleopConfig(joint_speed_yaw_rad_s=D(40.0), joint_speed_roll_rad_s=D(12.5), deadband_yaw_rad=D(10.0))
    for angles in np.radians(rng.uniform(-180.0, 180.0, (500, 3))):
        angles[1] /= 2.0  # pitch in [-90°, 90°]
        assert np.array_equal(joint_rates(angles, cfg), oracle.joint_rates(angles, cfg))
    for angles in np.radians([[5.0, -5.0, 10.0], [5.0000001, 90.0, -90.0], [0.0, -90.0, 180.0]]):  # the edges
        assert np.array_equal(joint_rates(angles, cfg), oracle.joint_rates(angles, cfg))
    law = JointLaw(cfg)
    law.engage(euler_to_quaternion(np.radians([0.0, 0.0, 33.0])))
    for e in np.radians(rng.uniform(-80.0, 80.0, (200, 3))):
        q = euler_to_quaternion(e)
        qd = law.step(q, 0.01)
        assert np.array_equal(qd, oracle.joint_rates(law.last.angles_rad, cfg))
        assert law.last.angles_rad == pytest.approx(oracle.law_angles(q, D(33.0)), abs=1e-12)


def test_full_speeds_come_from_the_config():
    cfg = TeleopConfig(joint_speed_yaw_rad_s=D(45.0), joint_speed_roll_rad_s=D(10.0), joint_speed_pitch_rad_s=D(9.0))
    assert rates_deg(roll=90.0, pitch=45.0, yaw=90.0, cfg=cfg) == pytest.approx([45, -4.5, 4.5, 10, 0, 0], rel=1e-12)


def test_the_streaming_law_takes_yaw_relative_to_the_yaw_at_engage():
    law = JointLaw()
    law.engage(euler_to_quaternion(np.radians([0.0, 0.0, 170.0])))
    # engaged facing +170°, turned to −145° (= +215°): +45° relative → J1 at 15°/s; rolled 30° → J4 at 10°/s
    qd = np.degrees(law.step(euler_to_quaternion(np.radians([30.0, 0.0, -145.0])), 0.01))
    assert qd == pytest.approx([15.0, 0.0, 0.0, 10.0, 0.0, 0.0], rel=1e-9)
    assert law.last.qdot_rad_s == pytest.approx(np.radians(qd), rel=1e-12)


def test_joint_mode_is_refused_where_a_tcp_velocity_is_wanted_and_bad_input_is_named():
    assert isinstance(make_law(mode="joint"), JointLaw)
    with pytest.raises(ValueError, match="JointLaw"):
        ControlLaw(mode="joint")
    law = JointLaw()
    with pytest.raises(RuntimeError, match="engage"):
        law.step(LEVEL, 0.01)
    law.engage(LEVEL)
    with pytest.raises(ValueError, match="dt_s"):
        law.step(LEVEL, -1.0)
    with pytest.raises(ValueError, match="finite quaternion"):
        law.step(np.array([math.nan, 0.0, 0.0, 0.0]), 0.01)
    with pytest.raises(ValueError, match="shape"):
        law.step([1.0, 0.0, 0.0], 0.01)
    with pytest.raises(ValueError, match="joint_speed_pitch_deg_s"):
        TeleopConfig.from_dict({"joint_speed_pitch_deg_s": 0})
    # at most joint mode's own bound, 10 % of the joint's maximum (J1/J2's 450 °/s, J4's 553 °/s)
    with pytest.raises(ValueError, match="joint_speed_yaw_deg_s: must be at most 45"):
        TeleopConfig.from_dict({"joint_speed_yaw_deg_s": 46})
    assert TeleopConfig.from_dict({"joint_speed_roll_deg_s": 55.3}).joint_speed_roll_rad_s == pytest.approx(D(55.3))


def test_pitch_moves_the_tcp_on_a_circle_about_the_j2_axis_keeping_the_tool_orientation():
    # J3 = −J2: on the C3 (docs/kinematics.md §2: s2 = s3 = −1, J2 ∥ J3) the forearm keeps its direction, so the tool's
    # orientation stays, and the TCP moves like the end of the upper arm (a2 = 250 mm) about the J2 axis
    model = kin.C3Model()
    qd = joint_rates(np.radians([0.0, 30.0, 0.0]), TeleopConfig())
    twist = kin.jacobian(Q_HOME, model) @ qd
    assert np.linalg.norm(twist[3:]) < 1e-12  # no rotation of the tool
    # at Q_HOME the upper arm is vertical: the TCP moves horizontally, away from the base (+y), at a2·|q̇2|
    assert twist[:3] == pytest.approx([0.0, 0.25 * abs(qd[1]), 0.0], abs=1e-12)
    # 10° of it: out by a2 sin 10° = 43.41 mm, down by a2 (1 − cos 10°) = 3.80 mm, the same orientation
    q = Q_HOME + np.radians([0.0, -10.0, 10.0, 0.0, 0.0, 0.0])
    t0, t1 = kin.fk(Q_HOME, model), kin.fk(q, model)
    assert (t1[:3, 3] - t0[:3, 3]) == pytest.approx([0.0, 0.25 * math.sin(D(10)), -0.25 * (1 - math.cos(D(10)))])
    assert t1[:3, :3] == pytest.approx(t0[:3, :3], abs=1e-12)


# ------------------------------------------------------------------------------------------- VELJ on the twin


class Twin:
    """The controller program and its arm stepped as the World runs them (every TICK_S); Power High unless told
    otherwise, as teleoperation runs (TeleopSession.setup_robot)."""

    def __init__(self, q0_deg=None, power_high=True, statement_start_s=STATEMENT_START_S) -> None:
        self.arm = ArmSim(q0_rad=None if q0_deg is None else np.radians(q0_deg), statement_start_s=statement_start_s)
        self.prog = ControllerProgram(self.arm)
        self.t, self.seq = 0.0, 0
        assert self.req("HELLO,1")[1] == "OK" and self.req("MOTOR,ON")[1] == "OK"
        if power_high:
            assert self.req("POWER,HIGH")[1] == "OK"

    def req(self, line: str) -> list[str]:
        self.seq += 1
        self.prog.handle_line(f"{self.seq},{line}", self.t)
        return self.prog.outbox.pop(0).strip().split(",")

    def run(self, seconds: float, velj: str | None = None, period_s: float = 0.025) -> np.ndarray:
        """Step for `seconds`, sending `VELJ,<velj>` every period_s (None: nothing) until one is refused (kept in
        `refused`); returns the arm's history: times and q̇ in deg/s."""
        next_s, t_end = self.t, self.t + seconds
        self.refused = None
        while self.t < t_end - 1e-9:
            if velj is not None and self.t >= next_s - 1e-9:
                reply = self.req(f"VELJ,{velj}")
                if reply[1] != "OK":
                    self.refused, velj = reply, None
                next_s += period_s
            self.t += TICK_S
            self.arm.advance(self.t)
            self.prog.step(self.t)
        t, _, qd, _ = self.arm.history()
        return t, np.degrees(qd)


def test_velj_reaches_the_joint_rates_and_keeps_their_ratios():
    twin = Twin()
    cmd = np.array([27.0, -9.0, 9.0, 11.0, 0.0, 0.0])
    t, qd = twin.run(1.5, ",".join(f"{x:g}" for x in cmd))
    assert twin.refused is None
    steady = (t > 0.5) & (t < 1.5)
    # SPEEDJ is MOTOR,ON's 5 %, below J1's 27/450 = 6 %: the segments are not sized up (k = 1, never above what is
    # allowed), so each peaks at exactly the rate (acceleration-led segments, docs/controller-protocol.md §3.1) ...
    assert qd[steady].max(axis=0)[[0, 2, 3]] == pytest.approx(cmd[[0, 2, 3]], rel=1e-6)
    assert qd[steady].min(axis=0)[1] == pytest.approx(cmd[1], rel=1e-6)
    # ... and between the peaks the 10 ms statement start costs a·dip, with the ramp a = r/T_seg (to the whole %)
    lead = qd[steady, 0]
    assert lead.min() > 27.0 * (1.0 - 1.2 * STATEMENT_START_S / T_SEG_S) and lead.min() < 27.0 - 1e-3
    # one synchronised motion: every joint at the same fraction of its rate at every instant
    ratio = qd[steady] / np.where(cmd == 0.0, 1.0, cmd)
    assert np.ptp(ratio[:, :4], axis=1).max() < 1e-9
    assert np.all(qd[steady][:, 4:] == 0.0)
    st = twin.req("STATUS")
    assert st[2] == "STREAMING"  # (seq, OK, state, ...)


def _whole_periods(t, qd, peak, t_from):
    """(t_a, t_b) of the first peak after t_from and the last one before the end: the lead rate is periodic, one
    segment's displacement per period between two of its peaks (the junctions)."""
    at_peak = np.flatnonzero((qd >= peak * (1 - 1e-6)) & (t >= t_from))
    return at_peak[0], at_peak[-1]


def test_velj_segments_are_scaled_by_k_and_keep_the_joint_ratios():
    # J1 27°/s leads (27/450 > 11/553): 100·27/(0.05 s · 2250°/s²) = 24 % exactly, τ = 27/(0.24·2250) = 50 ms, and
    # with the 10 ms statement start k = (50 + 10)/50 = 1.2: every joint peaks at 1.2 times its rate, synchronised
    twin = Twin()
    assert twin.req("SPEEDJ,10,100,100")[1] == "OK"  # as TeleopSession.setup_robot: 1.2·27 = 7.2 % < 10 %
    cmd = np.array([27.0, -9.0, 9.0, 11.0, 0.0, 0.0])
    t, qd = twin.run(1.5, ",".join(f"{x:g}" for x in cmd))
    assert twin.refused is None
    steady = (t > 0.5) & (t < 1.5)
    assert qd[steady].max(axis=0)[[0, 2, 3]] == pytest.approx(1.2 * cmd[[0, 2, 3]], rel=1e-6)
    assert qd[steady].min(axis=0)[1] == pytest.approx(1.2 * cmd[1], rel=1e-6)
    ratio = qd[steady] / np.where(cmd == 0.0, 1.0, cmd)
    assert np.ptp(ratio[:, :4], axis=1).max() < 1e-9


@pytest.mark.parametrize(
    "ss_s, a_scaled_pct",
    [(0.004, 26), (0.010, 29), (0.020, 34)],  # A' = round(24·k) for k = 1.08, 1.2, 1.4
)
def test_velj_sized_for_the_measured_period_streams_the_commanded_mean_rate(ss_s, a_scaled_pct):
    # docs/controller-protocol.md §3.1: the program assumes a 10 ms statement start (SS_EST_S) until its joint
    # segment clock has measured the excess e of the period over τ; the arm's real one is 4, 10 or 20 ms here.
    # J1 at 27°/s: A = 24 % exactly, τ = 50 ms, so k = (τ + e)/τ = 1 + ss/50 ms. The scaled lead rate 27k needs
    # A' = round(100·27k/(0.05·2250)) %, and τ' = 27k/(A' % of 2250°/s²); one segment (27k·τ') per period τ' + ss, so
    # the mean rate over whole periods is 27k·τ'/(τ' + ss). Only the rounding of A' keeps it from 27: τ' is within
    # T_seg·(1 ± 1/(2A')), so |mean − 27| ≤ 27·(ss/T_seg)/(2·A'·k).
    twin = Twin(statement_start_s=ss_s)
    assert twin.req("SPEEDJ,10,100,100")[1] == "OK"  # J1's cap 45°/s: 27·1.4 = 37.8 fits
    t, qd = twin.run(3.0, "27,0,0,0,0,0")
    assert twin.refused is None
    k = 1.0 + ss_s / 0.05
    tau_s = 27.0 * k / (a_scaled_pct / 100.0 * 2250.0)
    expected = 27.0 * k * tau_s / (tau_s + ss_s)
    assert twin.prog.joint_excess_s == pytest.approx(ss_s, abs=1e-6)
    # each clean period halves the estimate's error: after 1.5 s (≥ 20 periods) k is the converged one to 1e-6
    steady = t > 1.5
    assert qd[steady, 0].max() == pytest.approx(27.0 * k, rel=1e-6) and qd[steady, 0].max() <= 45.0
    _, q, _, _ = twin.arm.history()
    a, b = _whole_periods(t, qd[:, 0], 27.0 * k, 1.5)
    mean = math.degrees(q[b, 0] - q[a, 0]) / (t[b] - t[a])
    assert t[b] - t[a] > 1.0 and mean == pytest.approx(expected, rel=1e-5)
    assert abs(mean - 27.0) <= 27.0 * (ss_s / 0.05) / (2 * a_scaled_pct * k)
    # without the scaling the mean would be 27·τ/(τ + ss): 25.0, 22.5, 19.3°/s
    assert abs(mean - 27.0 * 0.05 / (0.05 + ss_s)) > 1.5


def test_velj_near_the_cap_is_scaled_only_up_to_it_and_the_mean_falls_short():
    # SPEEDJ 10 %: J1's cap 45°/s. At 42°/s k = 1.2 would peak at 50.4, so k = 45/42: the peak is the cap itself,
    # A' = 100·45/(0.05·2250) = 40 %, τ' = 45/(0.40·2250) = 50 ms, and the mean 45·50/(50 + 10) = 37.5°/s, 4.5°/s short
    twin = Twin()
    assert twin.req("SPEEDJ,10,100,100")[1] == "OK"
    t, qd = twin.run(2.0, "42,0,0,0,0,0")
    assert twin.refused is None
    assert qd[:, 0].max() == pytest.approx(45.0, rel=1e-9) and qd[:, 0].max() <= 45.0 * (1 + 1e-12)
    _, q, _, _ = twin.arm.history()
    a, b = _whole_periods(t, qd[:, 0], 45.0, 0.8)
    assert math.degrees(q[b, 0] - q[a, 0]) / (t[b] - t[a]) == pytest.approx(37.5, rel=1e-6)


def test_in_power_low_a_segments_accel_is_held_at_the_cap_so_it_is_longer_at_the_same_rate():
    # Power Low: Accel at most 10 %. J1 at 10°/s: A = round(8.9) = 9 %, τ = 10/(0.09·2250) = 49.38 ms, k = (τ +
    # 10 ms)/τ = 1.2025, so k·r = 12.025°/s, which would need A' = round(10.69) = 11 %: held at 10 %, a = 225°/s²,
    # τ' = 12.025/225 = 53.44 ms (longer than T_seg, the same peak rate). The mean 12.025·τ'/(τ' + 10 ms) = 10.13°/s
    twin = Twin(power_high=False)
    t, qd = twin.run(2.0, "10,0,0,0,0,0")
    assert twin.refused is None and twin.req("STATUS")[2] == "STREAMING"
    tau = 10.0 / (0.09 * 2250.0)
    peak = 10.0 * (tau + 0.010) / tau
    tau_s = peak / 225.0
    assert qd[:, 0].max() == pytest.approx(peak, rel=1e-9)
    _, q, _, _ = twin.arm.history()
    a, b = _whole_periods(t, qd[:, 0], peak, 0.8)
    assert math.degrees(q[b, 0] - q[a, 0]) / (t[b] - t[a]) == pytest.approx(peak * tau_s / (tau_s + 0.010), rel=1e-6)


def test_in_power_low_a_rate_at_the_speed_cap_streams_with_the_accel_held_at_its_cap():
    # J6 at 36°/s, Power Low's Speed cap (5 % of 720°/s): its 50 ms ramp would need Accel 20 %; held at 10 % (a =
    # 360°/s²), τ = 36/360 = 0.1 s; k = 1.1 would go above the cap, so k = 1: the peak 36°/s, the mean 36·0.1/0.11
    twin = Twin(power_high=False)
    t, qd = twin.run(2.0, "0,0,0,0,0,36")
    assert twin.refused is None and twin.req("STATUS")[2] == "STREAMING"
    assert qd[:, 5].max() == pytest.approx(36.0, rel=1e-9)
    _, q, _, _ = twin.arm.history()
    a, b = _whole_periods(t, qd[:, 5], 36.0, 0.8)
    assert math.degrees(q[b, 5] - q[a, 5]) / (t[b] - t[a]) == pytest.approx(36.0 * 0.1 / 0.11, rel=1e-6)


def test_the_limits_are_checked_at_the_scaled_segments_end():
    # J1 1.5° below its 170° limit, 27°/s: the unscaled segment would end at 168.5 + 27·0.05 = 169.85°, inside; the
    # scaled one (k = 1.2, A' = 29 %, τ' = 32.4/(0.29·2250) = 49.66 ms) at 168.5 + 32.4·0.04966 = 170.11°: refused
    # (30) before it starts, and the arm never moves
    twin = Twin(q0_deg=(168.5, 0, 0, 0, -90, 0))
    assert twin.req("SPEEDJ,10,100,100")[1] == "OK"
    twin.run(0.5, "27,0,0,0,0,0")
    st = twin.req("STATUS")
    assert st[2] == "ERROR" and st[-2] == "30" and st[-1] == "LIMIT"
    assert np.degrees(twin.arm.state.q_rad[0]) == pytest.approx(168.5, abs=1e-12)


def test_velj_stops_on_its_watchdog_and_on_velj_zero():
    twin = Twin()
    twin.run(0.5, "20,0,0,0,0,0")
    twin.run(0.4)  # no VELJ for 0.4 s: the 0.2 s default watchdog stops the arm
    st = twin.req("STATUS")
    assert st[2] == "IDLE" and st[-1] == "WATCHDOG"
    assert np.all(twin.arm.state.qd_rad_s == 0.0)
    twin.run(0.5, "20,0,0,0,0,0")
    assert twin.req("VELJ,0,0,0,0,0,0")[1] == "OK"
    twin.run(0.3)
    st = twin.req("STATUS")
    assert st[2] == "IDLE" and st[-1] == "CMD"


def test_velj_refuses_rates_above_the_power_modes_joint_caps_and_bad_lines():
    twin = Twin(power_high=False)
    # Power Low: the C3's default Speed, 5 % of each joint's maximum (J2 450°/s → 22.5°/s; J6 720°/s → 36°/s)
    err = twin.req("VELJ,0,22.6,0,0,0,0")
    assert err[1:3] == ["ERR", "33"] and "J2" in err[3]
    assert twin.req("VELJ,0,0,0,0,0,36")[1] == "OK"
    assert twin.req("VELJ,0,0,0,0,0,0")[1] == "OK"
    assert twin.req("VELJ,1,2,3")[1:3] == ["ERR", "12"]
    assert twin.req("VELJ,1,2,3,4,5,x")[1:3] == ["ERR", "13"]
    assert Twin(power_high=True).req("VELJ,0,45.1,0,0,0,0")[1] == "OK"


def test_velj_and_vel_do_not_mix():
    twin = Twin()
    twin.run(0.2, "10,0,0,0,0,0")
    assert twin.req("VEL,10,0,0")[1:3] == ["ERR", "24"]
    assert twin.req("STOP")[1] == "OK"
    twin.run(0.3)
    twin.req("SPEED,250,2500,2500")
    assert twin.req("VEL,10,0,0")[1] == "OK"
    assert twin.req("VELJ,10,0,0,0,0,0")[1:3] == ["ERR", "24"]


@pytest.mark.parametrize(
    "q0, velj, code, reason",
    [
        ((0, 0, -40, 0, -90, 0), "0,20,-20,0,0,0", 30, "LIMIT"),  # J3 toward its −51° limit
        ((0, 0, 0, 0, -12, 0), "0,0,0,0,20,0", 34, "SINGULARITY"),  # J5 toward 0 (a segment ending at |J5| < 5°)
        (None, "0,-20,20,0,0,0", 31, "WORKSPACE"),  # pitch: the TCP out along +y through a box ending at y 400 mm
    ],
)
def test_a_segment_beyond_a_limit_is_not_started_and_the_arm_stops_in_error(q0, velj, code, reason):
    twin = Twin(q0_deg=q0)
    if code == 31:
        assert twin.req("WORKSPACE,-700,700,-700,400,-200,800")[1] == "OK"
    twin.run(3.0, velj)
    assert twin.refused is not None and twin.refused[2] in ("21", "24")  # VELJ after the fault: stopping, error
    assert twin.arm.state.tcp_pose[1, 3] <= 0.4 + 1e-9 or code != 31
    st = twin.req("STATUS")
    assert st[2] == "ERROR" and st[-2] == str(code) and st[-1] == reason
    q = twin.arm.state.q_rad
    assert kin.within_limits(q, twin.arm.model) and abs(q[4]) >= D(5.0) - 1e-9
    assert np.all(twin.arm.state.qd_rad_s == 0.0)


# ------------------------------------------------------------------------------------- the supervisor's limits


def robot_at(q_rad) -> RobotStatus:
    q_rad = np.asarray(q_rad, dtype=float)
    return RobotStatus("STREAMING", q_rad, kin.fk(q_rad), np.zeros(3), "LOW", 0, "NONE")


def engaged(cfg=None, q=Q_HOME) -> Supervisor:
    sup = Supervisor(cfg)
    sup.engage()
    for k in range(51):
        t = k / 100
        sup.step(
            SupervisorInputs(qdot_rad_s=np.zeros(6), q_wxyz=LEVEL, sample_t_s=t, robot=robot_at(q), robot_t_s=t), t
        )
    assert sup.state is State.ENGAGED
    return sup


def step(sup: Supervisor, qdot_deg, q=Q_HOME):
    inp = SupervisorInputs(
        qdot_rad_s=np.radians(qdot_deg), q_wxyz=LEVEL, sample_t_s=0.51, robot=robot_at(q), robot_t_s=0.51
    )
    return sup.step(inp, 0.51)


def test_free_joint_rates_pass_unchanged_as_velj():
    cmd, st = step(engaged(), [10.0, -5.0, 5.0, 8.0, 0.0, 0.0])
    assert cmd.kind is CommandKind.VELJ and st.code is Code.OK
    assert np.degrees(cmd.qdot_rad_s) == pytest.approx([10.0, -5.0, 5.0, 8.0, 0.0, 0.0], rel=1e-12)


def test_a_joint_closing_on_its_limit_is_slowed_so_that_it_keeps_its_margin_over_the_horizon():
    # J3 2° short of its −51° limit's 5° margin, closing at 10°/s: (2°)/(10°/s · 0.5 s) = 0.4 of the rates, all joints
    q = Q_HOME.copy()
    q[2] = D(-51.0 + 5.0 + 2.0)
    cmd, st = step(engaged(q=q), [0.0, 10.0, -10.0, 6.0, 0.0, 0.0], q)
    assert np.degrees(cmd.qdot_rad_s) == pytest.approx([0.0, 4.0, -4.0, 2.4, 0.0, 0.0], rel=1e-9)
    assert st.code is Code.JOINT_LIMIT_SLOWDOWN and len(st.reasons) == 1 and "J3" in st.reasons[0]
    # at the margin: held
    q[2] = D(-46.0)
    cmd, st = step(engaged(q=q), [0.0, 10.0, -10.0, 0.0, 0.0, 0.0], q)
    assert np.all(cmd.qdot_rad_s == 0.0) and st.code is Code.JOINT_LIMIT_HALT


def test_the_elbow_singularity_slows_pitch_near_the_stretched_arm():
    # J3 = 80°: |cos q3| = sin 10°; threshold sin 5°; q̇3 = +20°/s toward 90° closes it at sin(80°)·20°/s per s
    q = Q_HOME.copy()
    q[2] = D(80.0)
    cmd, st = step(engaged(q=q), [0.0, -20.0, 20.0, 0.0, 0.0, 0.0], q)
    mdot = math.sin(D(80.0)) * D(20.0)
    s = (math.sin(D(10.0)) - math.sin(D(5.0))) / (mdot * 0.5)
    assert s < 1.0 and cmd.qdot_rad_s[2] == pytest.approx(D(20.0) * s, rel=1e-4)
    assert st.code is Code.SINGULARITY_SLOWDOWN and "elbow" in st.reasons[0]


def test_the_tcp_speed_of_joint_rates_is_clamped_and_the_joints_keep_their_ratios():
    # J1 at 45°/s moves the TCP at Q_HOME (350 mm from the J1 axis) at 0.35·0.785 = 275 mm/s: clamped to 250
    cmd, st = step(engaged(), [45.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert np.degrees(cmd.qdot_rad_s[0]) == pytest.approx(45.0 * 0.25 / (0.35 * D(45.0)), rel=1e-9)
    assert st.code is Code.SPEED_CLAMP and np.linalg.norm(st.v_out_m_s) == pytest.approx(0.25, rel=1e-9)


def test_a_wall_slows_all_the_joints_by_one_factor():
    # the TCP 10 mm from the x max wall; at Q_HOME (TCP at y 350 mm) −J1 moves it toward +x at 0.35 m·|q̇1|, and
    # pitch (J2 = −J3) along y only
    x = float(kin.fk(Q_HOME)[0, 3])
    cfg = TeleopConfig(workspace_max_m=(x + 0.01, 0.68, 0.78), brake_decel_m_s2=1.0, reaction_time_s=0.0)
    cmd, st = step(engaged(cfg), [-20.0, -5.0, 5.0, 0.0, 0.0, 0.0])
    vx = 0.35 * D(20.0)  # 122 mm/s toward the wall; 10 mm at 1 m/s² allows √(2·1·0.01) = 141 mm/s: no change
    assert st.code is Code.OK and vx < math.sqrt(0.02)
    cmd, st = step(engaged(cfg), [-30.0, -5.0, 5.0, 0.0, 0.0, 0.0])
    f = math.sqrt(0.02) / (0.35 * D(30.0))
    assert np.degrees(cmd.qdot_rad_s) == pytest.approx([-30.0 * f, -5.0 * f, 5.0 * f, 0, 0, 0], rel=1e-9)
    assert st.code is Code.WORKSPACE_SLOWDOWN


# ------------------------------------------------------------------------------------------ the whole host loop


def test_a_joint_mode_session_pitches_the_arm_on_its_elbow_and_yaws_it_on_j1():
    # the host loop from device counts: the handheld held level (engages after 1 s of filter and a 0.5 s hold),
    # pitched nose down by 30° and held, then also yawed by 45°: J2 −20/3 °/s and J3 +20/3 °/s, then J1 +15°/s
    cell = SimCell.create(seed=2)
    cal = truth_calibration(cell)
    robot, link = cell.robot(), cell.device_link()
    robot.motor(True)
    robot.go_joints(START_Q_RAD)
    robot.wait(30.0)
    cell.world.take_in_hand(StaticMotion(LEVEL))
    link.identify()
    link.start_stream()
    session = TeleopSession(link, robot, cal, TeleopConfig(), "joint", model=cell.arm.model)
    session.setup_robot(np.array([-0.68, -0.68, -0.18]), np.array([0.68, 0.68, 0.78]))
    session.teleop.engage()
    t0 = cell.world.now()
    script = [
        Hold(2.0),
        Rotate((0, 1, 0), D(30.0), D(60.0), ramp_s=0.2),
        Hold(2.0),
        Rotate((0, 0, 1), D(45.0), D(60.0), ramp_s=0.2, frame="earth"),
        Hold(5.0),
    ]
    cell.world.take_in_hand(ScriptedMotion(script, t0_s=t0))
    r0 = cell.arm.state.tcp_pose[:3, :3].copy()

    def run_until(t_rel):
        while cell.world.now() < t0 + t_rel:
            session.tick(0.005)

    run_until(3.9)
    assert session.engaged and session.status.state is State.ENGAGED
    qd = np.degrees(session.status.qdot_out_rad_s)
    # the filter's attitude is within a degree of 30°: 20/90 °/s per degree
    assert qd[1] == pytest.approx(-20.0 / 3.0, abs=0.25) and qd[2] == -qd[1]
    assert qd[[0, 3, 4, 5]] == pytest.approx(np.zeros(4), abs=1e-12)
    arm_qd = np.degrees(cell.arm.state.qd_rad_s)
    # the segments are sized for their period (docs/controller-protocol.md §3.1): they peak at k·r, k = 1 + ss/τ,
    # and τ is within 10 % of T_seg at Accel ≥ 5 % (J2 at 6.7°/s: 6 %; J1 at 15-18°/s: 13-16 %), so k ≤ 1 + ss/(0.9
    # T_seg); between the peaks a junction's dip, the ramp k·r/τ' for the statement start, at most ss/(0.9 T_seg) of it
    low, high = 1.0 - STATEMENT_START_S / (0.9 * T_SEG_S), 1.0 + STATEMENT_START_S / (0.9 * T_SEG_S)
    assert arm_qd[2] == pytest.approx(-arm_qd[1], rel=1e-9) and low * qd[2] <= arm_qd[2] <= high * qd[2]
    # J3 = −J2 kept the tool's orientation
    assert cell.arm.state.tcp_pose[:3, :3] == pytest.approx(r0, abs=1e-9)
    run_until(6.5)
    roll, pitch, yaw = np.degrees(session.status.law.angles_rad)
    qd = np.degrees(session.status.qdot_out_rad_s)
    # the yaw the filter reads relative to engage: 45° right after the turn, then its heading creeps (on this cell
    # about 8° in the 5 s after the turn: the uncalibrated magnetometer's hard iron pulls the heading, not the
    # law; docs/teleop.md §8): within 10°; J1 follows the law on the angle the filter reads
    assert yaw == pytest.approx(45.0, abs=10.0)
    assert qd[0] == pytest.approx(30.0 * yaw / 90.0, rel=1e-9) and qd[1] == pytest.approx(-20.0 / 3.0, abs=0.25)
    run_until(6.9)
    assert low * qd[0] <= np.degrees(cell.arm.state.qd_rad_s[0]) <= high * qd[0]
    assert session.stats.stops == 0 and cell.program.state == "STREAMING"


# --------------------------------------------------------------------------------------- over the real endpoints

SCREEN_TIMEOUT_S = 30.0  # the longest wait for a screen the test expects (a loaded 2-core machine)


def test_imuarm_teleop_in_joint_mode_drives_the_served_cell_with_velj(tmp_path):
    # the served cell (pseudo-terminal + TCP, real time, this process) and `imuarm teleop --mode joint` in a child
    # process, its keyboard a pseudo-terminal; once engaged, the handheld is pitched nose down by 30°
    import os
    import re
    import subprocess
    import sys
    import time

    from imuarm.calibration import file as calfile

    cfg = tmp_path / "teleop.yaml"  # the loaded machine's stalls (as tests/test_teleop_shutdown.py)
    cfg.write_text("stale_timeout_s: 0.1\nrobot_state_timeout_s: 1.0\n")
    cell = SimCell.create(seed=4)
    cal = tmp_path / "cal.yaml"  # what a perfect calibration of this device finds (as tests/test_cli.py)
    calfile.save(truth_calibration(cell), cal)
    with cell.serve(port=0, monitor_port=0, pty_link=str(tmp_path / "dev")) as rt:
        keys, keyboard = os.openpty()
        proc = subprocess.Popen(
            [sys.executable, "-m", "imuarm.cli", "teleop", "--port", rt.port_path, "--robot",
             f"127.0.0.1:{rt.server.port}", "--calibration", str(cal), "--engage", "--mode", "joint", "--seconds", "90",
             "--config", str(cfg)],
            stdin=keyboard, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        os.close(keyboard)
        try:

            def wait_for(pattern: str) -> re.Match:
                deadline = time.monotonic() + SCREEN_TIMEOUT_S
                while time.monotonic() < deadline:
                    line = proc.stdout.readline()
                    if not line:
                        pytest.fail(f"imuarm teleop ended early: {proc.wait()} {proc.stderr.read()}")
                    found = re.search(pattern, line)
                    if found:
                        return found
                pytest.fail(f"no screen matching {pattern!r} within {SCREEN_TIMEOUT_S} s")

            wait_for(r"^state\s+engaged")
            cell.world.take_in_hand(
                ScriptedMotion([Rotate((0, 1, 0), D(30.0), D(60.0), ramp_s=0.2), Hold(60.0)], t0_s=rt.sim_time())
            )
            # the view's joint rates: J2 ≈ −20/3 °/s, J3 the opposite (the filter's attitude: ±2°)
            joints = r"^joints\s+sent" + r"\s+([+-]\d+\.\d)" * 6 + " °/s"
            t_tilt = time.monotonic()
            found = wait_for(joints)
            while time.monotonic() < t_tilt + 1.5:  # the tilt takes 0.7 s: a screen drawn after it has settled
                found = wait_for(joints)
            shown = [float(found.group(i)) for i in range(1, 7)]
            assert shown[1] == pytest.approx(-20.0 / 3.0, abs=0.5) and shown[2] == pytest.approx(-shown[1], abs=0.1)
            assert shown[0] == shown[3] == shown[4] == shown[5] == 0.0
            # the arm turns J2 and J3 against each other, nothing else (sampled for 1 s: a stall of the loaded
            # machine longer than the 0.1 s watchdog may stop it on the way, which the supervisor then latches)
            rates = []
            for _ in range(50):
                rates.append(np.degrees(cell.arm.state.qd_rad_s))
                time.sleep(0.02)
            rates = np.array(rates)
            assert rates[:, 1].min() < -3.0
            assert rates[:, 2] == pytest.approx(-rates[:, 1], abs=1e-6) and np.all(rates[:, [0, 3, 4, 5]] == 0.0)
            os.write(keys, b"q")
            _, err = proc.communicate(timeout=SCREEN_TIMEOUT_S)
            assert proc.returncode == 0, err
            time.sleep(0.5)
            assert not cell.arm.moving and cell.program.state == "IDLE"  # stopped on the way out (or by a stall)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
            os.close(keys)
