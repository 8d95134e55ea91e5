"""Conformance of a controller endpoint to docs/controller-protocol.md (run with --controller HOST:PORT).

Every expectation here is read from the spec; the same suite checks the SPEL+ program on a real RC180 and the
virtual controller in CI.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from imuarm import kinematics as kin
from imuarm.protocol import controller as cp
from imuarm.robot import ConnectionLost, RobotClient, RobotError, RobotStatus, TcpLines

from imuarm.sim.arm import POWER_LOW_CAPS

from .conftest import START_Q_RAD


def raw(client: RobotClient, line: str) -> cp.Reply:
    """Send a raw line and parse the reply (for requests a well-behaved client never sends)."""
    client.lines.send(line)
    text = client.lines.recv_line(2.0)
    assert text is not None, f"no reply to {line!r}"
    return cp.parse_reply(text)


def assert_unchanged(client: RobotClient, before) -> None:
    after = client.status()
    assert after.state == before.state
    np.testing.assert_allclose(after.q_rad, before.q_rad, atol=1e-6)


def test_hello_names_the_protocol_and_robot(robot):
    values = robot.hello()
    assert values[0] == "imuarm-ctrl" and values[1] == str(cp.PROTOCOL_VERSION)
    assert values[2] in ("RC180", "SIM") and values[3] == "C3-A601S"


def test_another_protocol_version_is_refused(robot):
    reply = raw(robot, "7,HELLO,99\r\n")
    assert (reply.seq, reply.ok, reply.code) == (7, False, cp.ErrCode.VERSION)


@pytest.mark.parametrize(
    "line, code, seq",
    [
        ("hello\r\n", cp.ErrCode.MALFORMED, 0),
        (",STATUS\r\n", cp.ErrCode.MALFORMED, 0),
        ("0,STATUS\r\n", cp.ErrCode.MALFORMED, 0),
        ("12,FLY,1,2\r\n", cp.ErrCode.UNKNOWN_COMMAND, 12),
        ("13,GOJ,0,0,0\r\n", cp.ErrCode.FIELD_COUNT, 13),
        ("14,GOJ,0,-30,60,0,-60,1e1\r\n", cp.ErrCode.BAD_FIELD, 14),
        ("15,GOJ,0,-30,60,0,-60,abc\r\n", cp.ErrCode.BAD_FIELD, 15),
        ("16,GOJ,0,-30,60,0,-60,1.1234567\r\n", cp.ErrCode.BAD_FIELD, 16),
        ("17,MOTOR,MAYBE\r\n", cp.ErrCode.BAD_FIELD, 17),
        ("18,VEL,0,0\r\n", cp.ErrCode.FIELD_COUNT, 18),
        ("19,MOVE,1,2,3,4,5,6,XP\r\n", cp.ErrCode.BAD_FIELD, 19),
    ],
)
def test_malformed_requests_are_refused_and_have_no_effect(robot, line, code, seq):
    before = robot.status()
    reply = raw(robot, line)
    assert (reply.seq, reply.ok, reply.code) == (seq, False, code)
    assert "," not in reply.text
    assert_unchanged(robot, before)


def test_status_has_the_documented_fields(robot):
    reply = raw(robot, "5,STATUS\r\n")
    assert reply.ok and len(reply.values) == len(cp.STATUS_FIELDS)
    st = robot.status()
    assert st.state == "IDLE" and st.power == "LOW" and st.error == 0
    np.testing.assert_allclose(st.q_rad, START_Q_RAD, atol=1e-4)
    np.testing.assert_allclose(st.tcp_pose[:3, 3], kin.fk(st.q_rad)[:3, 3], atol=1e-5)


def test_power_low_refuses_settings_above_its_caps_and_power_high_takes_them(robot):
    """docs/controller-protocol.md §6 "Power Low caps": in Power Low SPEL+ limits Speed/Accel/SpeedS/AccelS to the C3's
    defaults (ref. Power p639), so the controller refuses more with ERR,33 instead of running it at another speed; the
    caps themselves, MOTOR,ON's defaults, are accepted; POWER,HIGH takes more. Against a real controller whose
    defaults differ from the spec's table this fails, which is the point: the table (and imuarm.inc) must be fixed."""
    caps = POWER_LOW_CAPS
    before = robot.status()
    refused = [
        lambda: robot.speed(caps.speeds_m_s * 1.2, caps.accels_m_s2, caps.accels_m_s2),
        lambda: robot.speed(caps.speeds_m_s, caps.accels_m_s2 * 1.5, caps.accels_m_s2),
        lambda: robot.speed_joints(caps.speed_frac * 120, caps.accel_frac * 100, caps.accel_frac * 100),
        lambda: robot.speed_joints(caps.speed_frac * 100, caps.accel_frac * 150, caps.accel_frac * 100),
        lambda: robot.vel((caps.speeds_m_s * 1.2, 0.0, 0.0)),
        lambda: robot.sweep(6, np.radians(720.0 * caps.speed_frac * 1.2), np.radians(90.0)),
    ]
    for call in refused:
        with pytest.raises(RobotError) as err:
            call()
        assert err.value.code == cp.ErrCode.SPEED_LIMIT and "POWER HIGH" in str(err.value)
    assert_unchanged(robot, before)
    robot.speed(caps.speeds_m_s, caps.accels_m_s2, caps.accels_m_s2)
    robot.speed_joints(caps.speed_frac * 100, caps.accel_frac * 100, caps.accel_frac * 100)
    robot.power(True)
    robot.speed(0.25, 1.0)
    robot.speed_joints(10, 20, 20)
    robot.motor(True)  # Motor On restores Power Low and the defaults
    assert robot.status().power == "LOW"
    with pytest.raises(RobotError) as err:
        robot.speed(0.25, 1.0)
    assert err.value.code == cp.ErrCode.SPEED_LIMIT


def test_targets_outside_limits_reach_or_workspace_are_refused_without_moving(robot):
    before = robot.status()
    beyond_j1 = START_Q_RAD + np.radians([175.0, 0, 0, 0, 0, 0])
    far = _pose_m(2000, 0, 300, 0, 180, 0)  # 2 m away: beyond the C3's 0.665 m reach
    for call, code in [
        (lambda: robot.go_joints(beyond_j1), cp.ErrCode.JOINT_LIMIT),
        (lambda: robot.go_pose(far), cp.ErrCode.UNREACHABLE),
    ]:
        with pytest.raises(RobotError) as err:
            call()
        assert err.value.code == code
    robot.workspace((-0.7, -0.7, -0.2), (0.7, 0.7, 0.8))
    target = before.tcp_pose.copy()
    target[2, 3] = -0.5
    with pytest.raises(RobotError) as err:
        robot.move(target)
    assert err.value.code in (cp.ErrCode.WORKSPACE, cp.ErrCode.UNREACHABLE)
    assert_unchanged(robot, before)


def _pose_m(x_mm, y_mm, z_mm, u, v, w) -> np.ndarray:
    return kin.xyzuvw_to_pose(x_mm, y_mm, z_mm, u, v, w)


def test_point_motion_reaches_its_target_and_wait_reports_idle(robot):
    q = START_Q_RAD + np.radians([5.0, 0, 0, 0, 3.0, 0])
    robot.go_joints(q)
    assert robot.wait(10.0) == "IDLE"
    np.testing.assert_allclose(robot.status().q_rad, q, atol=1e-3)


def test_linear_move_ends_at_the_cartesian_target(robot):
    target = robot.status().tcp_pose.copy()
    target[:3, 3] += (0.02, -0.01, 0.015)
    robot.move(target)
    assert robot.wait(10.0) == "IDLE"
    np.testing.assert_allclose(robot.status().tcp_pose[:3, 3], target[:3, 3], atol=2e-4)


def test_only_one_motion_may_be_queued_behind_the_running_one(robot):
    pose = robot.status().tcp_pose
    steps = [pose.copy() for _ in range(3)]
    for i, p in enumerate(steps):
        p[0, 3] += 0.03 * (i + 1)
    robot.move(steps[0], cp_blend=True)
    robot.move(steps[1], cp_blend=True)
    with pytest.raises(RobotError) as err:
        robot.move(steps[2], cp_blend=True)
    assert err.value.code == cp.ErrCode.BUSY
    assert robot.wait(10.0) == "IDLE"


def test_velocity_stream_moves_the_tcp_along_the_commanded_direction(robot):
    p0 = robot.status().tcp_pose[:3, 3]
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        robot.vel((0.05, 0.0, 0.0))
        time.sleep(0.05)
    robot.vel((0.0, 0.0, 0.0))
    assert robot.wait(5.0) == "IDLE"
    d = robot.status().tcp_pose[:3, 3] - p0
    assert 0.01 < d[0] < 0.04 and abs(d[1]) < 2e-3 and abs(d[2]) < 2e-3


def test_watchdog_stops_a_stream_that_is_not_fed(robot, monitor):
    robot.watchdog(0.2)
    robot.vel((0.05, 0.0, 0.0))
    t_sent = time.monotonic()
    assert robot.wait(5.0) == "IDLE"
    st = robot.status()
    assert st.stop_reason == "WATCHDOG" and st.error == 0
    # at rest no later than the timeout plus a segment plus the deceleration (50 mm/s at 1000 mm/s²) plus slack
    assert time.monotonic() - t_sent < 0.2 + 0.1 + 0.05 + 0.5


def test_joint_stream_turns_the_joints_it_names_and_keeps_the_others(robot):
    # spec §3.1: VELJ streams joint rates; J1 at 10°/s for ≈ 0.6 s turns J1 by a few degrees, nothing else moves
    q0 = robot.status().q_rad
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        robot.velj(np.radians([10.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        time.sleep(0.05)
    robot.velj(np.zeros(6))
    assert robot.wait(5.0) == "IDLE"
    st = robot.status()
    dq = np.degrees(st.q_rad - q0)
    assert 2.0 < dq[0] < 10.0 and np.all(np.abs(dq[1:]) < 1e-3) and st.stop_reason == "CMD"


def test_joint_stream_watchdog_caps_and_field_count(robot):
    # the watchdog of §3 also stops VELJ; a rate above Power Low's joint cap (the C3's default Speed, 5 % of J2's
    # 450 °/s: 22.5 °/s; 46 is above it) is ERR,33 and moves nothing; VELJ takes exactly six fields
    robot.watchdog(0.2)
    robot.velj(np.radians([0.0, 0.0, 0.0, 0.0, 0.0, 10.0]))
    assert robot.wait(5.0) == "IDLE"
    assert robot.status().stop_reason == "WATCHDOG"
    before = robot.status()
    with pytest.raises(RobotError) as err:
        robot.velj(np.radians([0.0, 46.0, 0.0, 0.0, 0.0, 0.0]))
    assert err.value.code == cp.ErrCode.SPEED_LIMIT
    reply = raw(robot, "21,VELJ,1,2,3\r\n")
    assert (reply.seq, reply.ok, reply.code) == (21, False, cp.ErrCode.FIELD_COUNT)
    assert_unchanged(robot, before)


def test_watchdog_timeout_outside_its_range_is_refused(robot):
    for bad in (0.01, 2.0):
        with pytest.raises(RobotError) as err:
            robot.watchdog(bad)
        assert err.value.code == cp.ErrCode.BAD_FIELD


def test_a_dropped_command_connection_stops_the_arm(endpoint, monitor):
    client = RobotClient.connect(endpoint[0])
    client.motor(True)
    client.vel((0.04, 0.0, 0.0))
    client.close()
    deadline = time.monotonic() + 3.0
    seen = None
    while time.monotonic() < deadline:
        seen = monitor.read(1.0)
        if seen and seen.state == "IDLE" and seen.stop_reason == "LINK":
            break
    assert seen is not None and seen.state == "IDLE" and seen.stop_reason == "LINK"


def test_monitor_streams_state_at_100_hz_to_every_observer(endpoint, monitor):
    from imuarm.robot import Monitor

    second = Monitor.connect(endpoint[1])
    try:
        times = [monitor.read(1.0).t_s for _ in range(60)]
        other = second.read(1.0)
    finally:
        second.close()
    rate = (len(times) - 1) / (times[-1] - times[0])
    # 100 Hz nominal; a loaded controller (or CI machine) may skip a period now and then, never run fast
    assert 85.0 < rate < 105.0
    assert other is not None and other.state in cp.STATES


def test_motion_log_records_joint_angles_at_100_hz(robot):
    robot.log_start()
    robot.go_joints(START_Q_RAD + np.radians([4.0, 0, 0, 0, 0, 0]))
    robot.wait(10.0)
    robot.log_stop()
    t, q = robot.log_fetch()
    assert len(t) >= 10 and np.allclose(np.diff(t), 0.01, atol=2e-3)
    assert q[-1, 0] == pytest.approx(START_Q_RAD[0] + np.radians(4.0), abs=1e-3)


def test_sweep_turns_one_joint_and_reports_its_constant_rate_window(robot):
    robot.log_start()
    t0, t1 = robot.sweep(6, np.radians(30.0), np.radians(20.0))
    robot.wait(10.0)
    robot.log_stop()
    t, q = robot.log_fetch()
    assert 0.3 < t1 - t0 <= 20.0 / 30.0  # the constant-rate part is most of the 0.67 s sweep
    inside = (t > t0 + 0.02) & (t < t1 - 0.02)
    rate = np.diff(q[inside, 5]) / np.diff(t[inside])
    assert np.allclose(rate, np.radians(30.0), rtol=0.02)
    assert np.allclose(q[-1, :5], START_Q_RAD[:5], atol=1e-4)


def test_time_runs_forward(robot):
    a = robot.time()
    time.sleep(0.05)
    assert robot.time() > a


def test_a_second_command_client_is_turned_away(endpoint, robot):
    with pytest.raises((RobotError, ConnectionLost)):
        RobotClient.connect(endpoint[0])
    assert robot.status().state == "IDLE"


def test_error_state_needs_reset_before_motion(robot):
    # stream into the workspace wall: the controller stops at the last good target and enters ERROR
    p = robot.status().tcp_pose[:3, 3]
    robot.workspace(p - 0.2, p + (0.01, 0.2, 0.2))
    deadline = time.monotonic() + 2.0
    with pytest.raises(RobotError) as err:  # once the wall is hit, VEL is refused: error state
        while time.monotonic() < deadline:
            robot.vel((0.05, 0.0, 0.0))
            time.sleep(0.05)
    # STOPPING, also after a fault → ERR,24; at rest in ERROR → ERR,21 (docs/controller-protocol.md §2, §4)
    assert err.value.code in (cp.ErrCode.MOVING, cp.ErrCode.ERROR_STATE)
    robot.wait(5.0)
    st = robot.status()
    assert (st.state, st.error, st.stop_reason) == ("ERROR", cp.ErrCode.WORKSPACE, "WORKSPACE")
    assert st.tcp_pose[0, 3] <= p[0] + 0.01 + 1e-4
    with pytest.raises(RobotError) as err:
        robot.go_joints(START_Q_RAD)
    assert err.value.code == cp.ErrCode.ERROR_STATE
    robot.reset()
    robot.workspace((-0.7, -0.7, -0.2), (0.7, 0.7, 0.8))
    assert robot.status().state == "IDLE"


# ---- what a network peer can do (docs/safety.md, "What a network peer can and cannot do") -------------------------------


def _fresh_lines(endpoint) -> TcpLines:
    host, port = endpoint[0].rsplit(":", 1)
    return TcpLines(host, int(port), 3.0)


def _raw_reply(lines: TcpLines, line: str) -> cp.Reply:
    lines.send(line)
    text = lines.recv_line(3.0)
    assert text is not None, f"no reply to {line!r}"
    return cp.parse_reply(text)


def test_a_new_connection_must_say_hello_before_it_moves_or_configures_the_arm(endpoint):
    lines = _fresh_lines(endpoint)
    try:
        for n, line in enumerate(("MOTOR,ON", "VEL,10,0,0", "POWER,HIGH", "SPEED,100,1000,1000", "GOJ,0,0,0,0,-90,0")):
            reply = _raw_reply(lines, f"{n + 1},{line}\r\n")
            assert (reply.seq, reply.ok, reply.code) == (n + 1, False, cp.ErrCode.HELLO_FIRST), line
        assert _raw_reply(lines, "20,STATUS\r\n").ok and _raw_reply(lines, "21,TIME\r\n").ok
        assert _raw_reply(lines, "22,HELLO,1\r\n").ok
        assert _raw_reply(lines, "23,SPEED,50,200,200\r\n").ok  # within Power Low's caps (§6)
    finally:
        lines.close()


def test_an_over_long_line_gets_one_err_10_and_its_tail_never_runs(robot):
    before = robot.status()
    robot.lines.send("1" * 5000 + ",VEL,20,0,0\r\n")
    reply = cp.parse_reply(robot.lines.recv_line(3.0))
    assert (reply.seq, reply.ok, reply.code) == (0, False, cp.ErrCode.MALFORMED)
    assert robot.time() > 0  # the next reply is this request's: nothing else was answered
    time.sleep(0.3)
    assert_unchanged(robot, before)
    assert robot.status().stop_reason == before.stop_reason


def test_power_low_refuses_a_wrist_turn_above_its_angular_cap(robot):
    before = robot.status()
    with pytest.raises(RobotError) as err:
        robot.vel((0.0, 0.0, 0.0), np.radians((0.0, 0.0, 56.0)))
    assert err.value.code == cp.ErrCode.SPEED_LIMIT
    robot.tool((0.0, 0.0, 0.3))  # the TCP 300 mm from the flange: 50 °/s about x swings the flange at 262 mm/s
    try:
        with pytest.raises(RobotError) as err:
            robot.vel((0.0, 0.0, 0.0), np.radians((50.0, 0.0, 0.0)))
        assert err.value.code == cp.ErrCode.SPEED_LIMIT
    finally:
        robot.tool((0.0, 0.0, 0.0))
    assert_unchanged(robot, before)


def test_speed_refuses_a_deceleration_below_1000_mm_s2(robot):
    robot.power(True)  # in Power Low the floor is its AccelS cap (§6), tested above
    with pytest.raises(RobotError) as err:
        robot.speed(0.1, 1.0, 0.000001)
    assert err.value.code == cp.ErrCode.BAD_FIELD
    robot.speed(0.1, 1.0, 1.0)
    robot.power(False)


def test_a_lost_link_leaves_power_low_for_the_next_connection(endpoint):
    first = RobotClient.connect(endpoint[0])
    first.motor(True)
    first.power(True)
    first.close()
    deadline = time.monotonic() + 5.0
    while True:
        try:
            second = RobotClient.connect(endpoint[0])
            break
        except (RobotError, ConnectionLost):  # the controller takes a new client once it settled
            assert time.monotonic() < deadline
            time.sleep(0.1)
    try:
        assert second.status().power == "LOW"
    finally:
        second.close()


# ---- what the review of the SPEL+ program found (issue 14, ../shared/reference/spel-review.md) ----------------------
# Each case settles one item of controller/spel/README.md, "Unverified: check on the real controller", or one
# finding of the review, on whatever controller the suite is pointed at.

DEFAULT_BOX_M = ((-0.7, -0.7, -0.2), (0.7, 0.7, 0.8))  # docs/controller-protocol.md §6


def _replies_in_turn(client: RobotClient, n: int, timeout_s: float) -> list[cp.Reply]:
    out = []
    for _ in range(n):
        text = client.lines.recv_line(timeout_s)
        assert text is not None, f"only {len(out)} of {n} replies: {out}"
        out.append(cp.parse_reply(text))
    return out


def test_an_unreachable_go_target_is_err_32_and_the_connection_stays(robot):
    # review 4: an IK error inside LJM (no wrist flag) or PPls (flags given) must be ERR,32, not a dropped link
    robot.workspace(*DEFAULT_BOX_M)
    before = robot.status()
    out_of_reach = _pose_m(600, 600, 300, 0, 180, 0)  # inside the box, 849 mm from J1's axis: the C3 reaches 665
    for flags in (None, "/R/A/NF", "/L/B/F"):
        with pytest.raises(RobotError) as err:
            robot.go_pose(out_of_reach, flags)
        assert not isinstance(err.value, ConnectionLost), f"GO with flags {flags}: the link dropped ({err.value})"
        assert err.value.code == cp.ErrCode.UNREACHABLE, flags
        assert robot.time() > 0  # the next request on the same connection is answered
    assert_unchanged(robot, before)
    assert robot.status().stop_reason == before.stop_reason  # no LINK stop
    q = START_Q_RAD + np.radians([3.0, 0, 0, 0, 0, 0])
    robot.go_joints(q)  # and the arm still moves on command
    assert robot.wait(10.0) == "IDLE"
    np.testing.assert_allclose(robot.status().q_rad, q, atol=1e-3)


def _start_slow_goj(robot: RobotClient) -> np.ndarray:
    """A GOJ of J1 by 10° at SPEEDJ 1 % (J1 at 4.5 °/s: over 2 s), started; returns its target."""
    robot.speed_joints(1.0, 1.0, 1.0)
    target = START_Q_RAD + np.radians([10.0, 0, 0, 0, 0, 0])
    robot.go_joints(target)
    time.sleep(0.3)
    return target


def test_a_stop_during_a_long_wait_stops_the_arm_at_once_and_wait_answers_first(robot):
    # review 10; docs/controller-protocol.md §2: requests read during a WAIT are held and answered after it, in
    # order; a STOP among them also acts at once
    target = _start_slow_goj(robot)
    robot.lines.send("901,WAIT,30\r\n")
    robot.lines.send("902,STATUS\r\n")
    assert robot.lines.recv_line(0.2) is None  # STATUS is held behind the WAIT
    robot.lines.send("903,STOP\r\n")
    wait, status, stop = _replies_in_turn(robot, 3, 10.0)
    assert [r.seq for r in (wait, status, stop)] == [901, 902, 903]
    assert wait.ok and wait.values == ("IDLE",) and stop.ok
    st = RobotStatus.from_fields(status.values)
    assert st.state == "IDLE" and st.stop_reason == "CMD"
    # stopped about 0.5 s into a 2.4 s motion: far short of the target (a STOP read only once the WAIT ended
    # would come after the GOJ had arrived)
    travelled = st.q_rad[0] - START_Q_RAD[0]
    assert 0.0 < travelled < 0.5 * (target[0] - START_Q_RAD[0])


def test_motor_off_during_a_long_wait_acts_at_once_and_the_next_motor_on_moves_again(robot):
    # review 8 and 10: MOTOR,OFF during a WAIT brakes at once and WAIT answers OFF; the motion task restarted by
    # MOTOR,ON runs the next motion (README: StartMotionTask waits for the old task to end). A category 0 stop:
    # at 4.5 °/s here.
    target = _start_slow_goj(robot)
    robot.lines.send("911,WAIT,30\r\n")
    robot.lines.send("912,TIME\r\n")
    robot.lines.send("913,MOTOR,OFF\r\n")
    wait, clock, off = _replies_in_turn(robot, 3, 10.0)
    assert [r.seq for r in (wait, clock, off)] == [911, 912, 913]
    assert wait.ok and wait.values == ("OFF",) and clock.ok and off.ok
    st = robot.status()
    assert st.state == "OFF" and st.q_rad[0] - START_Q_RAD[0] < 0.5 * (target[0] - START_Q_RAD[0])
    robot.motor(True)
    robot.go_joints(START_Q_RAD)
    assert robot.wait(10.0) == "IDLE"
    np.testing.assert_allclose(robot.status().q_rad, START_Q_RAD, atol=1e-3)


def test_logget_refuses_a_fraction_or_an_index_out_of_range_with_err_13(robot):
    # review 15; docs/controller-protocol.md, LOGGET: first 0..999999 and count 0..12, whole numbers
    robot.log_start()
    time.sleep(0.2)
    robot.log_stop()
    for first, count in (("3.5", "2"), ("2", "1.5"), ("-1", "2"), ("1000000", "1"), ("0", "13")):
        with pytest.raises(RobotError) as err:
            robot.request("LOGGET", first, count)
        assert err.value.code == cp.ErrCode.BAD_FIELD, (first, count)
    v = robot.request("LOGGET", "3", "2")
    assert int(v[0]) >= 5 and int(v[1]) == 2


def test_a_rotation_with_a_tiny_linear_velocity_turns_at_the_commanded_rate(robot):
    # review 7: |v| below SpeedS's 0.1 mm/s minimum with ω ≠ 0 must not shorten the segment (its rotation would
    # overspeed the joints and the motors go off): the segment is timed by its rotation (SPEL+ Move ROT)
    before = robot.status()
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        robot.vel((1e-6, 0.0, 0.0), np.radians((0.0, 0.0, 20.0)))  # VEL,0.001,0,0,0,0,20
        time.sleep(0.05)
    robot.vel((0.0, 0.0, 0.0))
    assert robot.wait(5.0) == "IDLE"
    st = robot.status()
    assert (st.error, st.stop_reason) == (0, "CMD")
    turn = before.tcp_pose[:3, :3].T @ st.tcp_pose[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
    assert 4.0 < angle < 16.0  # 20 °/s for 0.6 s: 12°, less the latency of a segment, plus the last one
    np.testing.assert_allclose(st.tcp_pose[:3, 3], before.tcp_pose[:3, 3], atol=1e-4)


def test_while_stopping_after_a_refused_segment_motion_is_err_24_and_at_rest_err_21(robot):
    # review 14; docs/controller-protocol.md §4: STOPPING, also after a fault → ERR,24; at rest in ERROR → ERR,21.
    # STATUS, GOJ, STATUS in one write: when both STATUS replies give the same state, the GOJ between ran in it.
    p = robot.status().tcp_pose[:3, 3]
    robot.workspace(p - 0.2, p + (0.01, 0.2, 0.2))
    try:
        deadline = time.monotonic() + 2.0
        with pytest.raises(RobotError):  # streaming into the wall: VEL is refused once the segment is refused
            while time.monotonic() < deadline:
                robot.vel((0.05, 0.0, 0.0))
                time.sleep(0.05)
        code_in, seq = {}, 800
        while "ERROR" not in code_in and seq < 2000:
            robot.lines.send(
                cp.format_request(seq, "STATUS")
                + cp.format_request(seq + 1, "GOJ", *np.degrees(START_Q_RAD))
                + cp.format_request(seq + 2, "STATUS")
            )
            before, goj, after = _replies_in_turn(robot, 3, 2.0)
            states = RobotStatus.from_fields(before.values).state, RobotStatus.from_fields(after.values).state
            if states[0] == states[1]:
                assert not goj.ok, f"GOJ accepted in {states[0]}"
                code_in.setdefault(states[0], goj.code)
            seq += 3
        assert code_in == {"STOPPING": cp.ErrCode.MOVING, "ERROR": cp.ErrCode.ERROR_STATE}
        assert RobotStatus.from_fields(after.values).error == cp.ErrCode.WORKSPACE
    finally:
        robot.reset()
        robot.workspace(*DEFAULT_BOX_M)


def _tcp_speeds_near(t: np.ndarray, q: np.ndarray, point: np.ndarray) -> tuple[float, float]:
    """(TCP speed at the log sample nearest `point`, the highest TCP speed), from the motion log's joints."""
    p = np.array([kin.fk(qi)[:3, 3] for qi in q])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    mid = 0.5 * (p[1:] + p[:-1])
    return float(speed[np.argmin(np.linalg.norm(mid - point, axis=1))]), float(speed.max())


def test_a_move_cp_blends_into_a_move_and_comes_to_rest_before_a_point_to_point_motion(robot):
    # review 19; SPEL+ ref. CP p250: after a CP motion a PTP motion starts from rest; docs/controller-protocol.md,
    # MOVE row. Judged from the motion log (TCP speed from the logged joints at 100 Hz) where the two meet.
    start = robot.status().tcp_pose
    a, b = start.copy(), start.copy()
    a[:3, 3] += (0.03, 0.0, 0.0)
    b[:3, 3] += (0.06, 0.0, 0.0)
    q_b = kin.ik_nearest(b, START_Q_RAD).q_rad  # on to b either way: a reversal would stop a blend too
    speeds = {}
    for name, second in (("MOVE", lambda: robot.move(b)), ("GOJ", lambda: robot.go_joints(q_b))):
        robot.log_start()
        robot.move(a, cp_blend=True)
        second()
        assert robot.wait(10.0) == "IDLE"
        robot.log_stop()
        t, q = robot.log_fetch()
        speeds[name] = _tcp_speeds_near(t, q, a[:3, 3])
        robot.go_joints(START_Q_RAD)
        assert robot.wait(10.0) == "IDLE"
    at_a, top = speeds["MOVE"]
    assert at_a > 0.5 * top  # blended: through the junction at speed
    at_a, top = speeds["GOJ"]
    assert at_a < 0.15 * top  # at rest at the junction (within one 10 ms sample of the stop)


# ---- the gripper (spec §2 GRIP, §7) -------------------------------------------------------------------------------
# Against a real controller these actuate the gripper wired as imuarm.inc says: keep the fingers clear.


def test_grip_closes_and_opens_and_state_reads_the_inputs(robot):
    assert robot.grip_state() in cp.GRIP_STATES
    assert robot.grip(True) == "CLOSED"
    assert robot.grip_state() == "CLOSED"
    assert robot.grip(False) == "OPEN"
    assert robot.grip_state() == "OPEN"
    assert robot.status().state == "IDLE"


@pytest.mark.parametrize(
    "line, code",
    [
        ("31,GRIP\r\n", cp.ErrCode.FIELD_COUNT),
        ("32,GRIP,SHUT\r\n", cp.ErrCode.BAD_FIELD),
        ("33,GRIP,open\r\n", cp.ErrCode.BAD_FIELD),
    ],
)
def test_a_malformed_grip_is_refused_without_effect(robot, line, code):
    before = robot.grip_state()
    reply = raw(robot, line)
    assert (reply.ok, reply.code) == (False, code)
    assert robot.grip_state() == before


def test_grip_is_refused_while_moving_and_with_motors_off(robot):
    robot.speed_joints(5, 10)
    robot.go_joints(START_Q_RAD + np.radians([10.0, 0, 0, 0, 0, 0]))
    with pytest.raises(RobotError) as moving:
        robot.grip(True)
    assert moving.value.code == cp.ErrCode.MOVING
    robot.stop()
    robot.wait(10.0)
    robot.go_joints(START_Q_RAD)
    robot.wait(20.0)
    robot.motor(False)
    try:
        with pytest.raises(RobotError) as off:
            robot.grip(True)
        assert off.value.code == cp.ErrCode.MOTORS_OFF
        assert robot.grip_state() in cp.GRIP_STATES  # STATE in any state
    finally:
        robot.motor(True)


def test_requests_behind_a_grip_are_answered_after_it_in_order(robot):
    robot.grip(False)
    lines = robot.lines
    lines.send("41,GRIP,CLOSE\r\n")
    lines.send("42,GRIP,STATE\r\n")  # runs after the GRIP's reply: the fingers have closed by then
    lines.send("43,TIME\r\n")
    replies = [cp.parse_reply(lines.recv_line(5.0)) for _ in range(3)]
    assert [r.seq for r in replies] == [41, 42, 43]
    assert replies[0].values == ("CLOSED",) and replies[1].values == ("CLOSED",)
    robot.grip(False)


def test_a_grip_that_is_not_confirmed_is_err_41_and_the_error_state(robot, virtual_gripper):
    robot.grip(False)
    virtual_gripper.stuck = True  # no air: the fingers do not move, no input confirms
    with pytest.raises(RobotError) as exc:
        robot.grip(True)
    assert exc.value.code == cp.ErrCode.GRIP
    st = robot.status()
    assert (st.state, st.error) == ("ERROR", 41)
    with pytest.raises(RobotError) as refused:
        robot.go_joints(START_Q_RAD)
    assert refused.value.code == cp.ErrCode.ERROR_STATE
    assert robot.grip_state() == "OPEN"  # the fingers never left the open end
    virtual_gripper.stuck = False
    robot.reset()
    assert robot.status().state == "IDLE"
    assert robot.grip(False) == "OPEN"


def test_a_held_block_moves_with_the_tcp_and_is_put_down_on_opening(robot, virtual_gripper):
    from imuarm.sim.gripper import Block

    robot.grip(False)
    tcp = robot.status().tcp_pose
    block = Block(tcp[:3, 3])  # a 30 mm cube right between the fingers
    virtual_gripper.blocks.append(block)
    assert robot.grip(True) == "CLOSED" and virtual_gripper.holding is block
    target = tcp.copy()
    target[:3, 3] += [0.03, -0.02, 0.04]
    robot.move(target)
    assert robot.wait(20.0) == "IDLE"
    np.testing.assert_allclose(block.pos_m, target[:3, 3], atol=1e-4)  # held at the TCP
    assert robot.grip(False) == "OPEN" and virtual_gripper.holding is None
    # put down where it was let go: straight below, resting on the table (z = half its edge)
    np.testing.assert_allclose(block.pos_m, [target[0, 3], target[1, 3], block.size_m / 2], atol=1e-6)
