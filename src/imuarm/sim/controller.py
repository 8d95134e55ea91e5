"""The virtual controller's program: the SPEL+ program's twin (controller/spel/), protocol lines in, an ArmSim moved.

It mirrors the SPEL+ program's state machine, checks and velocity segmenting, so that what the host sees in
simulation is what the real controller does (docs/controller-protocol.md). No I/O and no clock of its own:
`handle_line(line, t_s)` takes a request, `step(t_s)` runs the program's periodic work (the watchdog, the next
velocity segment, the motion log, replies to WAIT); replies collect in `outbox`. The TCP server around it is
`imuarm.sim.controller_server`.
"""

from __future__ import annotations

import math
import sys
import traceback
from dataclasses import dataclass, field

import numpy as np

from imuarm import kinematics as kin
from imuarm.protocol import controller as cp
from imuarm.protocol.controller import ErrCode, ProtocolError, fmt, number, word
from imuarm.sim.arm import HIGH_TCP_SPEED_CAP_M_S, ROT_SPEED_MAX_RAD_S, ArmSim, MotionRejected
from imuarm.sim.gripper import SimGripper

MM = 1e-3
T_SEG_S = 0.05  # velocity streaming segment (docs/controller-protocol.md §3: chosen from bench/controller_latency.py)
LOG_PERIOD_S = 0.01  # motion log and monitor: 100 Hz
LOG_CAPACITY = 10_000  # 100 s at 100 Hz: the RC180's global array limit; older entries are overwritten
LOG_MAX = 120_000  # entries per LOG,START (20 min): then recording stops, as the SPEL+ program's LOG_MAX
WRIST_SINGULAR_RAD = math.radians(5.0)  # streaming refuses to end a segment closer to J5 = 0
TICK_S = 0.005  # how often the program's tasks run (World.add_task period)
ROTATION_ACCEL_RAD_S2 = (math.radians(720.0), math.radians(720.0))  # AccelR of rotating segments (spec §3; imuarm.inc)
# |ω| of VEL in Power Low: SPEL+ does not clamp SpeedR there (Power, ref. p639, names Speed, Accel, SpeedS, AccelS;
# SpeedR takes 0.1..1000 °/s, p783), so the protocol sets its own: 10 % of the slowest wrist joint's maximum
# (J4, J5: 553 °/s), the fraction Power Low allows SPEEDJ (docs/controller-protocol.md §6)
LOW_ANGULAR_CAP_DEG_S = 55.0
HIGH_ANGULAR_CAP_DEG_S = math.degrees(ROT_SPEED_MAX_RAD_S)  # what the arm's SpeedR takes
ACCEL_MIN_MM_S2 = 0.1  # SPEED's acceleration: AccelS's own minimum (SPEL+ ref. p74)
# SPEED's deceleration: at least this, or Power Low's AccelS cap where that is lower (the stop distances of
# docs/controller-protocol.md §3 assume it)
DECEL_MIN_MM_S2 = 1000.0
QUERIES = ("HELLO", "STATUS", "TIME")  # what a connection may send before its HELLO (docs/controller-protocol.md §2)
REASON_OF_CODE = {
    ErrCode.JOINT_LIMIT: "LIMIT",
    ErrCode.UNREACHABLE: "LIMIT",
    ErrCode.WORKSPACE: "WORKSPACE",
    ErrCode.SINGULARITY: "SINGULARITY",
    ErrCode.SPEED_LIMIT: "LIMIT",
}


@dataclass(frozen=True)
class ProgramTiming:
    """When the SPEL+ program's tasks act on a VEL (docs/simulator.md "Controller timing"; the budget in
    docs/teleop.md). A VEL that arrives at t is read at the comm task's next poll (its loop waits ``comm_poll_s``
    when the port is empty: Comm.prg, SPEL+ Wait counts in 0.01 s, ref. p881), parsed in ``parse_s``; the planner
    task then computes the next segment's target (PPls, JRange, limits, trigonometry) in ``plan_s``. The segment
    that starts at a junction uses the newest VEL planned by then; the motion task issues its Move at the running
    segment's deceleration start and the arm starts it ArmSim.statement_start_s later. Estimates from the review
    (its latency table: parse ~5 ms, compute and start 5-15 ms) [to verify on the controller]."""

    comm_poll_s: float = 0.010
    parse_s: float = 0.005
    plan_s: float = 0.010
    t_seg_s: float = T_SEG_S
    # the program's own estimate of the statement start (SS_EST_S in imuarm.inc), used until it has measured the
    # segment period (docs/controller-protocol.md §3 "Segment period"); the arm's real one is ArmSim's
    statement_start_est_s: float = 0.010

    def __post_init__(self) -> None:
        for name in ("comm_poll_s", "parse_s", "plan_s", "statement_start_est_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ProgramTiming.{name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.t_seg_s) and 0.01 <= self.t_seg_s <= 1.0):
            raise ValueError(f"ProgramTiming.t_seg_s must be 0.01..1 s, got {self.t_seg_s!r}")

    def planned_at(self, t_arrival_s: float, t0_s: float = 0.0) -> float:
        """When a VEL that arrived at t_arrival_s is ready for the motion task: read at the comm task's next poll
        (polls at t0 + k·comm_poll_s), parsed, planned."""
        t = t_arrival_s
        if self.comm_poll_s > 0:
            k = math.ceil((t_arrival_s - t0_s) / self.comm_poll_s - 1e-9)
            t = t0_s + k * self.comm_poll_s
        return t + self.parse_s + self.plan_s


@dataclass
class Settings:
    """What the host sets; MOTOR,ON and POWER,LOW restore these defaults (docs/controller-protocol.md §6): the
    controller's own defaults, which are what Power Low allows (ArmSim.low_caps)."""

    power_high: bool = False
    speed_mm_s: float = 50.0
    accel_mm_s2: float = 200.0
    decel_mm_s2: float = 200.0
    speedj_pct: tuple = (5.0, 10.0, 10.0)
    watchdog_s: float = 0.2

    @classmethod
    def defaults(cls, arm: ArmSim, watchdog_s: float = 0.2) -> Settings:
        c = arm.low_caps
        pct = (c.speed_frac * 100.0, c.accel_frac * 100.0, c.accel_frac * 100.0)
        a = c.accels_m_s2 / MM
        return cls(False, c.speeds_m_s / MM, a, a, pct, watchdog_s)


@dataclass
class Stream:
    """Velocity streaming: the last VEL (m/s, rad/s) and when it came."""

    v_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    last_vel_s: float = 0.0
    # (ready for the motion task at, v, ω) of the VELs not yet superseded: ProgramTiming.planned_at
    planned: list = field(default_factory=list)
    # (v, ω) of the last segment issued: a segment turning by more than 90° from it waits for rest (Reverses)
    v_seg: tuple = (np.zeros(3), np.zeros(3))
    # the segment clock: when the last segment's Move returned (its junction), whether that segment was issued at
    # its junction without waiting (a clean period follows), and its (|v|, |ω|) as issued (scaled)
    t_return_s: float | None = None
    on_time: bool = False
    rates_seg: tuple = (0.0, 0.0)
    rates_before: tuple = (-1.0, -1.0)

    def velocity_at(self, t_s: float):
        """(v, ω) of the newest VEL planned by t_s, or None if none is yet; older entries are dropped."""
        ready = [i for i, (t, _, _) in enumerate(self.planned) if t <= t_s + 1e-9]
        if not ready:
            return None
        del self.planned[: ready[-1]]
        return self.planned[0][1], self.planned[0][2]


@dataclass
class JointStream:
    """Joint-velocity streaming (VELJ): the last joint rates (rad/s) and when they came. It commands no TCP
    velocity: STATUS reports 0,0,0 (docs/controller-protocol.md §2)."""

    qdot_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(6))
    v_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    last_vel_s: float = 0.0
    # (ready for the motion task at, q̇) of the VELJs not yet superseded: read, parsed and planned as a VEL is
    planned: list = field(default_factory=list)
    # the joint segment clock (JointSegmentClock in Motion.prg): when the last segment's Go returned (its junction), whether
    # that segment was issued at its junction without waiting, its τ and its rates as issued (scaled, rad/s) and
    # the rates of the one before it
    t_return_s: float | None = None
    on_time: bool = False
    tau_seg_s: float = 0.0
    qd_seg: np.ndarray = field(default_factory=lambda: np.zeros(6))
    qd_before: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))

    def rates_at(self, t_s: float):
        """q̇ of the newest VELJ planned by t_s, or None if none is yet; older entries are dropped."""
        ready = [i for i, (t, _) in enumerate(self.planned) if t <= t_s + 1e-9]
        if not ready:
            return None
        del self.planned[: ready[-1]]
        return self.planned[0][1]


def whole_percent(x: float) -> int:
    """SPEL+ Speed and Accel take whole percent 1..100 (the SPEL+ program's WholePct): x rounded, within 1..100."""
    return min(100, max(1, math.floor(x + 0.5)))


def joint_segment_timing(
    r_rad_s: float, vmax_rad_s: float, amax_rad_s2: float, accel_cap_pct: int = 100
) -> tuple[int, int, float]:
    """(Speed %, Accel %, τ s) of an acceleration-led joint segment whose lead joint (maximum speed vmax, maximum
    acceleration amax) peaks at r (NextJointSegment in Motion.prg): Speed r/vmax rounded up to a whole percent,
    Accel = Decel = A = r/(T_seg·amax) as a whole percent, at most accel_cap_pct (Power Low's Accel cap:
    JointSegmentAccel; held there the segment is longer than T_seg, at the same rate), τ = r/a with a = A % of amax."""
    speed_pct = whole_percent(math.ceil(100.0 * r_rad_s / vmax_rad_s - 1e-9))
    accel_pct = min(whole_percent(100.0 * r_rad_s / (T_SEG_S * amax_rad_s2)), accel_cap_pct)
    return speed_pct, accel_pct, r_rad_s / (accel_pct / 100.0 * amax_rad_s2)


class ControllerProgram:
    """The SPEL+ program's twin (same command names, states, codes and defaults)."""

    DIALECT = "SIM"

    def __init__(
        self, arm: ArmSim, t0_s: float = 0.0, timing: ProgramTiming | None = None, gripper: SimGripper | None = None
    ) -> None:
        self.arm = arm
        self.timing = timing or ProgramTiming()
        self._t0_s = t0_s
        self.gripper = gripper if gripper is not None else SimGripper()  # on the I/O (spec §7)
        self._grip: tuple[int, str, float] | None = None  # the GRIP not confirmed yet: (seq, want, deadline)
        self.state = "OFF"
        self.error = 0
        self.stop_reason = "NONE"
        self.settings = Settings.defaults(arm)
        self.stream: Stream | None = None
        self.outbox: list[str] = []
        self.log: list[tuple] = []
        self.logging = False
        self._log_total = 0  # entries logged since LOG,START (indices of LOGGET count from there)
        self._next_log_s = t0_s
        self._waits: list[tuple[int, float]] = []  # (seq, deadline) of the WAIT not answered yet
        self._held: list[str] = []  # request lines read while a WAIT is pending: they run after its reply
        self._after_stop = "IDLE"  # the state once the arm is at rest: IDLE, or ERROR after a fault
        self._t_s = t0_s
        self.greeted = False  # this connection said HELLO: until then only QUERIES are served
        self.link_settling = False  # the link dropped: Power Low and the defaults once the arm is at rest
        self.internal_errors = 0  # requests whose handling raised (a bug): answered ERR 40, reported on stderr
        # the measured period between two segment junctions (SegmentClock in Motion.prg): starts at the estimate
        self.segment_period_s = self.timing.t_seg_s + self.timing.statement_start_est_s
        # the measured excess of a joint segment's period over its τ (JointSegmentClock): starts at the estimate
        self.joint_excess_s = self.timing.statement_start_est_s
        self._workspace_mm = (-700.0, 700.0, -700.0, 700.0, -200.0, 800.0)
        self._apply_settings()
        self.arm.set_workspace(np.array(self._workspace_mm[0::2]) * MM, np.array(self._workspace_mm[1::2]) * MM)

    # ---- requests --------------------------------------------------------------------------------------------

    def handle_line(self, line: str, t_s: float) -> None:
        """Execute one request line (if it is entirely valid) and queue its reply; never raises.

        While a WAIT is pending the line is kept and runs after WAIT's reply, so replies stay in request order
        (docs/controller-protocol.md §2); a STOP or MOTOR,OFF among the kept lines also acts at once, as the SPEL+
        program's HoldLine does (both are harmless when they run again in their turn).
        """
        self._t_s = t_s
        if self._waits or self._grip:
            self._held.append(line)
            self._act_at_once(line, t_s)
            return
        self._run_line(line, t_s)

    def _act_at_once(self, line: str, t_s: float) -> None:
        """A STOP or MOTOR,OFF read during a WAIT: stop (or brake) the arm now, not when WAIT has been answered."""
        try:
            req = cp.parse_request(line)
        except ProtocolError:
            return  # answered (refused) in its turn
        if req.command == "STOP" and self.state in ("MOVING", "STREAMING"):
            self._stop("CMD", t_s)
        elif req.command == "MOTOR" and req.args == ("OFF",):
            self.arm.halt()
            self.stream, self.state = None, "OFF"
            self._answer_waits("OFF")
            self._run_held(t_s)

    def _run_held(self, t_s: float) -> None:
        """Run the lines kept during a WAIT, oldest first; a kept WAIT that pends keeps the rest."""
        while self._held and not self._waits and not self._grip:
            self._run_line(self._held.pop(0), t_s)

    def _run_line(self, line: str, t_s: float) -> None:
        try:
            self._handle(line, t_s)
        except Exception as exc:  # noqa: BLE001 - a bug must not end the controller: answer, report, stay safe
            self._internal_error(line, exc, t_s)

    def _handle(self, line: str, t_s: float) -> None:
        try:
            req = cp.parse_request(line)
            if not self.greeted and req.command not in QUERIES:
                raise ProtocolError(ErrCode.HELLO_FIRST, f"send HELLO first: {req.command} needs it on a connection")
        except ProtocolError as exc:
            self.outbox.append(cp.format_err(cp.request_seq(line), exc.code, str(exc)))
            return
        try:
            values = getattr(self, "_cmd_" + req.command.lower())(req, t_s)
        except ProtocolError as exc:
            self.outbox.append(cp.format_err(req.seq, exc.code, str(exc)))
            return
        except MotionRejected as exc:
            self.outbox.append(cp.format_err(req.seq, exc.code, str(exc)))
            return
        if values is not None:  # None: the reply comes later (WAIT)
            self.outbox.append(cp.format_ok(req.seq, *values))

    def _internal_error(self, line: str, exc: Exception, t_s: float) -> None:
        """A request raised inside the program: stop a moving arm (code 40, reason ERROR), answer ERR 40."""
        self.internal_errors += 1
        if self.internal_errors == 1:
            print(
                f"imuarm controller: internal error on request {line[:80]!r} (a bug; please report it):",
                file=sys.stderr,
            )
            traceback.print_exception(exc, file=sys.stderr)
        else:
            print(f"imuarm controller: internal error #{self.internal_errors}: {exc!r}", file=sys.stderr)
        if self.state in ("MOVING", "STREAMING"):
            try:
                self._fault(ErrCode.FAULT, "ERROR", t_s)
            except Exception:  # noqa: BLE001 - the arm refused even a stop: halt it (a category 0 stop)
                self.arm.halt()
                self.stream, self.state, self.error, self.stop_reason = None, "ERROR", int(ErrCode.FAULT), "ERROR"
        self.outbox.append(cp.format_err(cp.request_seq(line), ErrCode.FAULT, "internal error of the controller"))

    def _require_motion_allowed(self, streaming_ok: bool = False) -> None:
        if self.state == "OFF":
            raise ProtocolError(ErrCode.MOTORS_OFF, "motors are off: send MOTOR,ON")
        if self.state == "ERROR":  # STOPPING, also after a fault, is not ERROR: 24 below, as the SPEL+ program
            raise ProtocolError(ErrCode.ERROR_STATE, f"in error state (code {self.error}): send RESET")
        if self.state in ("STREAMING", "STOPPING") and not streaming_ok:
            raise ProtocolError(ErrCode.MOVING, f"not allowed while {self.state}")

    def _require_at_rest(self) -> None:
        if self.state in ("MOVING", "STREAMING", "STOPPING"):
            raise ProtocolError(ErrCode.MOVING, f"not allowed while {self.state}: STOP and WAIT first")

    def _cmd_hello(self, req, t_s):
        if number(req.args[0], "version", 0, 999) != cp.PROTOCOL_VERSION:
            raise ProtocolError(ErrCode.VERSION, f"this controller speaks protocol {cp.PROTOCOL_VERSION}")
        self.greeted = True
        return ("imuarm-ctrl", cp.PROTOCOL_VERSION, self.DIALECT, "C3-A601S")

    def _cmd_motor(self, req, t_s):
        on = word(req.args[0], "motor", ("ON", "OFF")) == "ON"
        if not on:
            self.arm.halt()
            self.stream, self.state = None, "OFF"
            self._answer_waits("OFF")
            return ()
        self._require_at_rest()
        # As SPEL+ Motor On: Power Low, default speeds and accelerations, CP off, error cleared.
        self.settings = Settings.defaults(self.arm, self.settings.watchdog_s)
        self.arm.clear_fault()
        self._apply_settings()
        self.state, self.error, self.stop_reason = "IDLE", 0, "NONE"
        return ()

    def _cmd_power(self, req, t_s):
        high = word(req.args[0], "power", ("LOW", "HIGH")) == "HIGH"
        self._require_at_rest()
        if not high:
            self.settings = Settings.defaults(self.arm, self.settings.watchdog_s)  # Power Low restores the defaults
        self.settings.power_high = high
        self._apply_settings()
        return ()

    def _cmd_speed(self, req, t_s):
        s = [
            number(req.args[0], "speed", 0.001, 1e6),
            number(req.args[1], "accel", ACCEL_MIN_MM_S2, 1e6),
            number(req.args[2], "decel", 0.1, 1e6),
        ]
        decel_min = self.decel_min_mm_s2()
        if s[2] < decel_min - 1e-9:
            raise ProtocolError(
                ErrCode.BAD_FIELD, f"decel: at least {decel_min:.0f} mm/s2 (the stop distances assume it)"
            )
        self.arm.set_cartesian_speed(s[0] * MM, s[1] * MM, s[2] * MM)  # raises MotionRejected(33) above caps
        self.settings.speed_mm_s, self.settings.accel_mm_s2, self.settings.decel_mm_s2 = s
        return ()

    def _cmd_speedj(self, req, t_s):
        p = tuple(number(a, n, 1, 100) for a, n in zip(req.args, ("speed", "accel", "decel")))
        self.arm.set_joint_speed(*(x / 100.0 for x in p))
        self.settings.speedj_pct = p
        return ()

    def _apply_settings(self) -> None:
        s = self.settings
        self.arm.set_power(s.power_high)
        self.arm.set_cartesian_speed(s.speed_mm_s * MM, s.accel_mm_s2 * MM, s.decel_mm_s2 * MM)
        self.arm.set_joint_speed(*(x / 100.0 for x in s.speedj_pct))

    # ---- point motions ---------------------------------------------------------------------------------------

    def _start_motion(self, submit) -> tuple:
        self._require_motion_allowed()
        if not self.arm.queue_free():
            raise ProtocolError(ErrCode.BUSY, "a motion is already queued")
        result = submit()
        self.state, self.stop_reason = "MOVING", "NONE"
        return result

    def _cmd_goj(self, req, t_s):
        q = np.radians([number(a, f"j{i + 1}", -720, 720) for i, a in enumerate(req.args)])
        return self._start_motion(lambda: self.arm.go_joints(q) or ())

    def _pose(self, args) -> np.ndarray:
        v = [number(a, n, -1e5, 1e5) for a, n in zip(args[:6], ("x", "y", "z", "u", "v", "w"))]
        return kin.xyzuvw_to_pose(*v)  # mm, deg → 4×4 in m

    def _cmd_go(self, req, t_s):
        pose = self._pose(req.args)
        flags = _check_flags(req.args[6]) if len(req.args) == 7 else None
        return self._start_motion(lambda: self.arm.go_pose(pose, flags) or ())

    def _cmd_move(self, req, t_s):
        pose = self._pose(req.args)
        blend = len(req.args) == 7 and word(req.args[6], "cp", ("CP",)) == "CP"
        return self._start_motion(lambda: self.arm.move_linear(pose, cp=blend) or ())

    def _cmd_sweep(self, req, t_s):
        joint = number(req.args[0], "joint", 1, 6)
        if joint != int(joint):
            raise ProtocolError(ErrCode.BAD_FIELD, "joint: expected 1..6")
        rate = math.radians(number(req.args[1], "rate", 0.001, 1000))
        angle = math.radians(number(req.args[2], "angle", -720, 720))
        return self._start_motion(lambda: self.arm.sweep(int(joint), rate, angle))

    # ---- velocity streaming ----------------------------------------------------------------------------------

    def _cmd_vel(self, req, t_s):
        v = np.array([number(a, "v", -5000, 5000) for a in req.args[:3]]) * MM
        w = np.radians([number(a, "w", -720, 720) for a in req.args[3:]]) if len(req.args) == 6 else np.zeros(3)
        excess = self._twist_excess(v, w, self.arm.commanded_target()[:3, :3])
        if not excess and float(np.linalg.norm(v)) / MM > self.settings.speed_mm_s + 1e-9:
            # the SPEED speed is the host's own cap, kept also in Power High (docs/controller-protocol.md §3)
            excess = f"|v| above the SPEED speed of {self.settings.speed_mm_s:.1f} mm/s: raise SPEED first"
        if excess:
            raise ProtocolError(ErrCode.SPEED_LIMIT, excess)
        self._require_motion_allowed(streaming_ok=True)
        if self.state == "MOVING":
            raise ProtocolError(ErrCode.MOVING, "a point motion is running: WAIT or STOP first")
        if isinstance(self.stream, JointStream):
            raise ProtocolError(ErrCode.MOVING, "joint streaming (VELJ) is running: VELJ 0 or STOP first")
        if self.stream is None:
            if not np.any(v) and not np.any(w):
                return ()  # VEL 0 while not streaming: nothing to do
            if self.state == "STOPPING":
                raise ProtocolError(ErrCode.MOVING, "still stopping: send VEL again once at rest")
            self.stream = Stream()
            self.state, self.stop_reason = "STREAMING", "NONE"
        elif not np.any(v) and not np.any(w):
            self._stop("CMD", t_s)
            return ()
        self.stream.v_m_s, self.stream.w_rad_s, self.stream.last_vel_s = v, w, t_s
        self.stream.planned.append((self.timing.planned_at(t_s, self._t0_s), v, w))
        return ()

    # ---- joint-velocity streaming (VELJ): parallel to VEL, segments of joint motion (Go … CP) ----------------

    def _cmd_velj(self, req, t_s):
        qd = np.radians([number(a, f"j{i + 1}", -1000, 1000) for i, a in enumerate(req.args)])
        excess = self._joint_rate_excess(qd)
        if excess:
            raise ProtocolError(ErrCode.SPEED_LIMIT, excess)
        self._require_motion_allowed(streaming_ok=True)
        if self.state == "MOVING":
            raise ProtocolError(ErrCode.MOVING, "a point motion is running: WAIT or STOP first")
        if isinstance(self.stream, Stream):
            raise ProtocolError(ErrCode.MOVING, "velocity streaming (VEL) is running: VEL 0 or STOP first")
        moving = bool(np.any(qd))
        if self.stream is None:
            if not moving:
                return ()  # VELJ 0 while not streaming: nothing to do
            if self.state == "STOPPING":
                raise ProtocolError(ErrCode.MOVING, "still stopping: send VELJ again once at rest")
            self.stream = JointStream()
            self.state, self.stop_reason = "STREAMING", "NONE"
        elif not moving:
            self._stop("CMD", t_s)
            return ()
        self.stream.last_vel_s = t_s
        self.stream.planned.append((self.timing.planned_at(t_s, self._t0_s), qd))
        return ()

    def _joint_rate_excess(self, qd: np.ndarray) -> str:
        """Why the joint rates break the power mode's joint caps (SPEEDJ's: Low 10 % of each joint's maximum,
        High 100 %), or "" if they do not."""
        frac = self.arm.joint_caps()[0]
        vmax = np.array(self.arm.model.joint_speed_max_rad_s)
        for j in range(6):
            if abs(qd[j]) > frac * vmax[j] * (1 + 1e-9):
                return (
                    f"J{j + 1} rate {math.degrees(abs(qd[j])):.1f} deg/s above the cap "
                    f"{math.degrees(frac * vmax[j]):.1f} deg/s of Power {'High' if self.settings.power_high else 'Low'}"
                )
        return ""

    def _next_joint_segment(self, t_s: float) -> None:
        """Queue the next `Go P_cmd CP` joint segment from the commanded joints (never the measured ones).

        SPEL+ Speed and Accel take whole percent, so a segment cannot cruise at any rate; it is *acceleration-led*
        instead (docs/controller-protocol.md §3.1): Accel = Decel = A % of the lead joint's maximum (A whole, so
        that the ramp to the rate r takes about T_seg), Speed above r, and the segment q̇·τ with τ = r/a. Such a
        segment is a triangle that peaks at exactly r when it starts to decelerate; the next one blends in there
        and ramps up while this one ramps down, so the chain runs at r, whatever the whole percents. The next starts
        the statement start e later, so the period is τ + e: the rates are scaled by k (joint_segment_scale), the
        percents and τ' follow from the scaled lead rate k·r, and the segment is q̇·k·τ'."""
        st = self.stream
        s = self.settings
        m = self.arm.model
        lead = int(np.argmax(np.abs(st.qdot_rad_s) / np.array(m.joint_speed_max_rad_s)))
        k = self.joint_segment_scale(st.qdot_rad_s)
        qd = k * st.qdot_rad_s
        speed_pct, accel_pct, tau = joint_segment_timing(
            abs(qd[lead]), m.joint_speed_max_rad_s[lead], m.joint_accel_max_rad_s2[lead], self._joint_accel_cap_pct()
        )
        target = self.arm.commanded_joints() + qd * tau
        try:
            excess = self._joint_rate_excess(st.qdot_rad_s)
            if excess:  # accepted in another power mode: cannot happen while streaming, checked as SPEL+ does
                raise MotionRejected(int(ErrCode.SPEED_LIMIT), excess)
            if abs(target[4]) < WRIST_SINGULAR_RAD:
                raise MotionRejected(
                    34, f"the segment would end at a wrist singularity (J5 {math.degrees(target[4]):.1f} deg)"
                )
            self.arm.set_joint_speed(speed_pct / 100.0, accel_pct / 100.0, accel_pct / 100.0)
            self.arm.go_joints(target, cp=True)  # joint limits (30), the TCP in the workspace box (31)
            st.qd_before, st.qd_seg, st.tau_seg_s = st.qd_seg, qd, tau
        except MotionRejected as exc:
            self._refuse_segment(exc.code, REASON_OF_CODE.get(ErrCode(exc.code), "ERROR"))
        finally:
            self.arm.set_joint_speed(*(x / 100.0 for x in s.speedj_pct))

    def joint_segment_scale(self, qd: np.ndarray) -> float:
        """k ≥ 1: the joint segment sized for the period it really takes (ScaleJointSegment in Motion.prg). A segment of
        q̇·τ peaks at r as it starts to decelerate and the next starts e later (the measured joint_excess_s), so
        over its period τ + e the mean rate is r·τ/(τ + e): k = (τ + e)/τ gives r. Never above the rate allowed:
        k·|q̇_j| within the power mode's joint cap and the SPEEDJ speed (both a fraction of each joint's maximum,
        so the lead joint binds); the Accel stays within Power Low's cap (joint_segment_timing: a longer segment,
        never a refusal). Near the cap the mean falls short of r."""
        m = self.arm.model
        ratio = np.abs(qd) / np.array(m.joint_speed_max_rad_s)
        lead = int(np.argmax(ratio))
        r, vmax, amax = abs(qd[lead]), m.joint_speed_max_rad_s[lead], m.joint_accel_max_rad_s2[lead]
        if r == 0.0:
            return 1.0
        tau = joint_segment_timing(r, vmax, amax, self._joint_accel_cap_pct())[2]
        k = (tau + self.joint_excess_s) / tau
        speed_frac = self.arm.joint_caps()[0]
        k = min(k, min(speed_frac, self.settings.speedj_pct[0] / 100.0) * vmax / r)
        return max(k, 1.0)

    def _joint_accel_cap_pct(self) -> int:
        """The most Accel a joint segment is given: Power Low's cap (10 %), 100 in Power High (JointSegmentAccel)."""
        return round(self.arm.joint_caps()[1] * 100.0)

    def arm_speed_cap_mm_s(self) -> float:
        """|v| of VEL (TCP and flange): SpeedS's cap in the power mode (Power Low: the C3's default SpeedS)."""
        return (HIGH_TCP_SPEED_CAP_M_S if self.settings.power_high else self.arm.low_caps.speeds_m_s) / MM

    def decel_min_mm_s2(self) -> float:
        """SPEED's lowest deceleration: DECEL_MIN_MM_S2, or Power Low's AccelS cap where that is lower."""
        return min(DECEL_MIN_MM_S2, self.arm.cartesian_caps()[1] / MM)

    def angular_cap_deg_s(self) -> float:
        return HIGH_ANGULAR_CAP_DEG_S if self.settings.power_high else LOW_ANGULAR_CAP_DEG_S

    def _twist_excess(self, v_m_s: np.ndarray, w_rad_s: np.ndarray, r_tcp: np.ndarray) -> str:
        """Why streaming (v, ω) from the orientation r_tcp breaks the power mode's caps, or "" if it does not.

        Caps: |v| (the TCP), |ω|, and the flange. With the tool offset t (flange frame), the flange moves at
        v_f = v − ω × (R t). Turning about the fixed axis k = ω/|ω| keeps |ω × R t| = ρ and turns ω × R t round a
        circle normal to k, so over any run of segments max |v_f| = √(v_k² + (|v − v_k k| + ρ)²), v_k = v·k.
        """
        mode, cap = ("High" if self.settings.power_high else "Low"), self.arm_speed_cap_mm_s()
        speed, w_deg = float(np.linalg.norm(v_m_s)) / MM, math.degrees(float(np.linalg.norm(w_rad_s)))
        if speed > cap:
            why = " (the C3's default SpeedS: send POWER HIGH for more)" if mode == "Low" else ""
            return f"|v| {speed:.1f} mm/s above the cap {cap:.0f} mm/s of Power {mode}{why}"
        if w_deg > self.angular_cap_deg_s() + 1e-9:
            return f"|w| {w_deg:.1f} deg/s above the cap {self.angular_cap_deg_s():.0f} deg/s of Power {mode}"
        if w_deg == 0.0:
            return ""
        k = w_rad_s / np.linalg.norm(w_rad_s)
        rho = float(np.linalg.norm(np.cross(w_rad_s, r_tcp @ self.arm.model.tool[:3, 3])))
        v_k = float(v_m_s @ k)
        flange = math.hypot(v_k, float(np.linalg.norm(v_m_s - v_k * k)) + rho) / MM
        if flange > cap + 1e-6:
            return f"the flange would move at {flange:.1f} mm/s (the tool turning): above the cap {cap:.0f} mm/s"
        return ""

    def _next_segment(self, v_m_s: np.ndarray, w_rad_s: np.ndarray) -> None:
        """Issue the next `Move P_next CP` segment, planned from the commanded target (never the measured pose) with
        the VEL (v, ω) the planner task had planned by the junction (Stream.velocity_at), scaled by segment_scale."""
        t_seg = self.timing.t_seg_s
        s = self.settings
        try:
            r_now = self.arm.commanded_target()[:3, :3]
            excess = self._twist_excess(v_m_s, w_rad_s, r_now)
            if excess:  # the VEL passed at acceptance, from an orientation one segment older than this one
                raise MotionRejected(int(ErrCode.SPEED_LIMIT), excess)
            # sized for the measured period (segment_scale); a scaled twist the caps refuse (the flange) is not
            # scaled, as the planner falls back to the VEL itself
            k = self.segment_scale(v_m_s, w_rad_s)
            if k > 1.0 and self._twist_excess(k * v_m_s, k * w_rad_s, r_now):
                k = 1.0
            v_m_s, w_rad_s = k * v_m_s, k * w_rad_s
            target = np.array(self.arm.commanded_target(), dtype=float)
            target[:3, 3] += v_m_s * t_seg
            if np.any(w_rad_s):
                angle = np.linalg.norm(w_rad_s) * t_seg
                target[:3, :3] = _axis_angle(w_rad_s / np.linalg.norm(w_rad_s), angle) @ target[:3, :3]
            self.stream.rates_before = self.stream.rates_seg
            self.stream.rates_seg = (float(np.linalg.norm(v_m_s)) / MM, math.degrees(float(np.linalg.norm(w_rad_s))))
            self._check_segment_end(target)
            # SpeedS = k|v| (SpeedS's minimum 0.1 mm/s), SpeedR = k|ω|, so that the segment takes T_seg at cruise
            v, w = float(np.linalg.norm(v_m_s)), float(np.linalg.norm(w_rad_s))
            self.arm.set_cartesian_speed(max(v, 0.1 * MM), s.accel_mm_s2 * MM, s.decel_mm_s2 * MM)
            if w > 0:
                self.arm.set_rotation_speed(w, *ROTATION_ACCEL_RAD_S2)
            self.arm.move_linear(target, cp=True, rot=rotation_led(v, w, s.accel_mm_s2 * MM, s.decel_mm_s2 * MM))
        except MotionRejected as exc:
            self._refuse_segment(exc.code, REASON_OF_CODE.get(ErrCode(exc.code), "ERROR"))
        finally:
            self.arm.set_cartesian_speed(s.speed_mm_s * MM, s.accel_mm_s2 * MM, s.decel_mm_s2 * MM)

    def _refuse_segment(self, code: int, reason: str) -> None:
        """A segment beyond a limit is not started: the running one ends at its target, decelerating as planned (the
        last good target, docs/controller-protocol.md §3), rather than braking at once; then ERROR with the code."""
        self.stream = None
        self.state, self.stop_reason, self.error, self._after_stop = "STOPPING", reason, int(code), "ERROR"

    def _check_segment_end(self, target: np.ndarray) -> None:
        """A segment must not end at a wrist singularity (|J5| < 5°, docs/controller-protocol.md §3)."""
        try:
            q = kin.ik_nearest(target, self.arm.commanded_joints(), self.arm.model).q_rad
        except kin.KinematicsError as exc:
            raise MotionRejected(32, str(exc)) from None
        if abs(q[4]) < WRIST_SINGULAR_RAD:
            raise MotionRejected(34, f"the segment would end at a wrist singularity (J5 {math.degrees(q[4]):.1f} deg)")

    # ---- stopping, errors, waiting ---------------------------------------------------------------------------

    def _cmd_stop(self, req, t_s):
        if self.state in ("MOVING", "STREAMING"):
            self._stop("CMD", t_s)
        return ()

    def _stop(self, reason: str, t_s: float) -> None:
        self.arm.stop(reason)
        self.stream = None
        self.stop_reason = reason
        self.state = "STOPPING"

    def _fault(self, code: int, reason: str, t_s: float) -> None:
        self._stop(reason, t_s)
        self.error = int(code)
        self._after_stop = "ERROR"

    def _cmd_watchdog(self, req, t_s):
        self.settings.watchdog_s = number(req.args[0], "timeout", 0.05, 1.0)
        return ()

    def _cmd_wait(self, req, t_s):
        timeout = number(req.args[0], "timeout", 0, 3600)
        if self.state in ("IDLE", "ERROR", "OFF"):
            return (self.state,)
        self._waits.append((req.seq, t_s + timeout))
        return None

    def _answer_waits(self, state: str) -> None:
        self.outbox += [cp.format_ok(seq, state) for seq, _ in self._waits]
        self._waits = []

    def _cmd_reset(self, req, t_s):
        self._require_at_rest()
        if self.state == "ERROR":
            self.arm.clear_fault()
            self.state, self.error = "IDLE", 0
        return ()

    def connect(self, t_s: float) -> None:
        """A new command connection: it must say HELLO before anything but a query (ERR 15)."""
        self.greeted = False
        self._waits, self._held, self._grip = [], [], None

    def disconnect(self, t_s: float) -> None:
        """The command connection dropped: stop the arm (reason LINK), then Power Low once it is at rest.

        As the SPEL+ program does. The motors stay on (turning them off mid-stop would be a category 0 stop), but
        no later connection inherits Power High or a previous host's speeds: it gets what POWER,LOW gives.
        """
        self._waits, self._held, self._grip = [], [], None
        self.greeted = False
        if self.state in ("MOVING", "STREAMING"):
            self._stop("LINK", t_s)
        self.link_settling = True
        self._settle_link_loss()

    def _settle_link_loss(self) -> None:
        if self.link_settling and self.state in ("IDLE", "ERROR", "OFF"):
            self.settings = Settings.defaults(self.arm, self.settings.watchdog_s)  # what Power Low restores
            self._apply_settings()
            self.link_settling = False

    # ---- queries and settings --------------------------------------------------------------------------------

    def status_values(self, measured: bool = False) -> tuple:
        """The 19 STATUS values (monitor lines use the measured TCP velocity)."""
        a = self.arm.state
        if measured:
            v = a.tcp_vel_m_s
        else:
            v = self.stream.v_m_s if self.stream is not None else np.zeros(3)
        return (
            self.state,
            *np.degrees(a.q_rad),
            *kin.pose_to_xyzuvw(a.tcp_pose),
            *(np.asarray(v) / MM),
            "HIGH" if self.settings.power_high else "LOW",
            self.error,
            self.stop_reason,
        )

    def _cmd_status(self, req, t_s):
        return self.status_values()

    def _cmd_time(self, req, t_s):
        return (t_s,)

    def _cmd_log(self, req, t_s):
        if word(req.args[0], "log", ("START", "STOP")) == "START":
            self.log, self.logging, self._next_log_s, self._log_total = [], True, t_s, 0
        else:
            self.logging = False
        return ()

    def _cmd_logget(self, req, t_s):
        first = number(req.args[0], "first", 0, 999_999)
        count = number(req.args[1], "count", 0, 12)
        oldest = self._log_total - len(self.log)
        if first != int(first) or count != int(count) or first < oldest:
            raise ProtocolError(ErrCode.BAD_FIELD, f"first: entries before {oldest} were overwritten")
        rows = self.log[int(first) - oldest : int(first) - oldest + int(count)]
        return (self._log_total, len(rows), *[x for row in rows for x in row])

    def _cmd_workspace(self, req, t_s):
        box = [number(a, n, -5000, 5000) for a, n in zip(req.args, ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"))]
        if any(lo >= hi for lo, hi in zip(box[0::2], box[1::2])):
            raise ProtocolError(ErrCode.BAD_FIELD, "workspace: each min must be below its max")
        self._require_at_rest()
        self.arm.set_workspace(np.array(box[0::2]) * MM, np.array(box[1::2]) * MM)
        self._workspace_mm = tuple(box)
        return ()

    def _cmd_tool(self, req, t_s):
        offset = [number(a, n, -500, 500) for a, n in zip(req.args, ("x", "y", "z"))]
        self._require_at_rest()
        self.arm.set_tool(np.array(offset) * MM)
        return ()

    # ---- the program's periodic work -------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        """Run the program's tasks up to t_s (call after the arm was advanced to t_s)."""
        self._t_s = t_s
        fault = self.arm.fault
        if fault and self.state in ("MOVING", "STREAMING", "STOPPING") and self.error == 0:
            self.stream = None
            self.state, self.error, self.stop_reason = "STOPPING", int(ErrCode.FAULT), "ERROR"
            self._after_stop = "ERROR"
        if self.state == "STREAMING":
            self._stream_step(t_s)
        if self.state in ("MOVING", "STOPPING") and not self.arm.moving and self.arm.queue_free():
            self.state, self._after_stop = self._after_stop, "IDLE"
        self._settle_link_loss()
        self._log_step(t_s)
        self._wait_step(t_s)
        self._grip_step(t_s)

    def _stream_step(self, t_s: float) -> None:
        if t_s - self.stream.last_vel_s > self.settings.watchdog_s:
            self._stop("WATCHDOG", t_s)
            return
        # the segment is queued up to a tick ahead of its junction, with the VEL planned by the junction itself
        if self.arm.segment_due(t_s, lead_s=TICK_S):
            if isinstance(self.stream, JointStream):
                rates = self.stream.rates_at(self.arm.next_issue_time())
                if rates is None:  # the first VELJ is not planned yet
                    return
                # a blend cannot reverse: the program waits for rest (WaitPos), so that Go is not issued at a junction
                reverses = float(rates @ self.stream.qdot_rad_s) < 0.0
                self._clock_joint_junction(t_s, reverses)
                self.stream.qdot_rad_s = rates
                self._next_joint_segment(t_s)
                return
            velocity = self.stream.velocity_at(self.arm.next_issue_time())
            if velocity is None:  # the first VEL is not planned yet
                return
            v_prev, w_prev = self.stream.v_seg
            if (velocity[0] @ v_prev < 0 or velocity[1] @ w_prev < 0) and self.arm.moving:
                self.stream.on_time = False  # the Move after WaitPos is not issued at a junction
                return  # a CP blend cannot reverse: the program waits for rest (WaitPos), then issues the Move
            self._clock_junction(t_s)
            self.stream.v_seg = velocity
            self._next_segment(*velocity)

    def _clock_junction(self, t_s: float) -> None:
        """The motion task's segment clock (Motion.prg SegmentClock): at the junction where the next Move is issued,
        the time since the previous junction is one segment period, if the returning segment was itself issued at
        its junction and ran at the rates of the one before it (a slower segment starts later, so its period says
        nothing of the statement start). A clean period, clamped to T_seg..2·T_seg, moves the estimate half-way."""
        st, t_seg = self.stream, self.timing.t_seg_s
        t_ret = self.arm.tail_return_time()
        issued_late = t_ret is None or t_ret < t_s - TICK_S - 1e-9  # the plan came after the junction
        if st.t_return_s is not None and t_ret is not None and st.on_time:
            v_now, w_now = st.rates_seg
            v_before, w_before = st.rates_before
            if abs(v_now - v_before) <= 0.05 * max(v_now, 1e-9) and abs(w_now - w_before) <= 0.05 * max(w_now, 1e-9):
                period = min(max(t_ret - st.t_return_s, t_seg), 2.0 * t_seg)
                self.segment_period_s += 0.5 * (period - self.segment_period_s)
        st.t_return_s = None if issued_late else t_ret
        st.on_time = not issued_late

    def _clock_joint_junction(self, t_s: float, reverses: bool) -> None:
        """The motion task's joint segment clock (Motion.prg JointSegmentClock), as _clock_junction: at the junction where
        the next Go is issued, the time since the previous junction is the returning segment's τ plus the excess e
        (the statement start, and on the controller the planning between two Go), if that segment was issued at its
        junction without waiting and ran within 5 % of the rates of the one before it. A clean e, clamped to
        0..T_seg, moves the estimate half-way."""
        st = self.stream
        t_ret = self.arm.tail_return_time()
        issued_late = t_ret is None or t_ret < t_s - TICK_S - 1e-9 or reverses
        if st.t_return_s is not None and t_ret is not None and st.on_time:
            if float(np.sum((st.qd_seg - st.qd_before) ** 2)) <= 0.0025 * float(np.sum(st.qd_seg**2)):
                e = min(max(t_ret - st.t_return_s - st.tau_seg_s, 0.0), T_SEG_S)
                self.joint_excess_s += 0.5 * (e - self.joint_excess_s)
        st.t_return_s = None if issued_late else t_ret
        st.on_time = not issued_late

    def segment_scale(self, v_m_s: np.ndarray, w_rad_s: np.ndarray) -> float:
        """k ≥ 1: the planner sizes a segment for the period it really takes. A segment of k·v·T_seg at SpeedS = k|v|
        cruises T_seg and then waits the statement start for the next, so over the measured period P it moves at
        the mean k·|v|·T_seg/P: k = P/T_seg gives |v|. The SPEED speed stays the hard cap on k|v| (and the
        angular cap on k|ω|): near the cap k is lower and the mean falls short of |v| (docs/controller-protocol.md
        §3)."""
        k = self.segment_period_s / self.timing.t_seg_s
        v, w = float(np.linalg.norm(v_m_s)) / MM, math.degrees(float(np.linalg.norm(w_rad_s)))
        if v > 0:
            k = min(k, self.settings.speed_mm_s / v)
        if w > 0:
            k = min(k, self.angular_cap_deg_s() / w)
        return max(k, 1.0)

    def _log_step(self, t_s: float) -> None:
        while self.logging and self._next_log_s <= t_s:
            if self._log_total >= LOG_MAX:  # the program records no more (Log.prg); LOGGET serves what it has
                self._next_log_s = t_s + LOG_PERIOD_S
                break
            q = self.arm.state_at(self._next_log_s).q_rad
            self.log.append((round(self._next_log_s, 6), *np.round(np.degrees(q), 6)))
            self._log_total += 1
            if len(self.log) > LOG_CAPACITY:
                del self.log[0]
            self._next_log_s += LOG_PERIOD_S

    def _wait_step(self, t_s: float) -> None:
        if not self._waits:
            return
        if self.state in ("IDLE", "ERROR", "OFF"):
            self._answer_waits(self.state)
            self._run_held(t_s)
            return
        for seq, deadline in [w for w in self._waits if w[1] <= t_s]:
            self.outbox.append(cp.format_err(seq, ErrCode.WAIT_TIMEOUT, "the arm did not come to rest in time"))
        self._waits = [w for w in self._waits if w[1] > t_s]
        self._run_held(t_s)

    # ---- the gripper (spec §7) -------------------------------------------------------------------------------

    def _cmd_grip(self, req, t_s):
        what = word(req.args[0], "grip", ("OPEN", "CLOSE", "STATE"))
        self.gripper.update(t_s, self.arm.state.tcp_pose)
        if what == "STATE":
            return (self.gripper.state_name(),)
        self._require_motion_allowed()
        self._require_at_rest()
        want = "CLOSED" if what == "CLOSE" else "OPEN"
        # as the SPEL+ program: Off the other output first, then On this one (never both on)
        if what == "CLOSE":
            self.gripper.set_outputs(False, False, t_s, self.arm.state.tcp_pose)
            self.gripper.set_outputs(True, False, t_s, self.arm.state.tcp_pose)
        else:
            self.gripper.set_outputs(False, False, t_s, self.arm.state.tcp_pose)
            self.gripper.set_outputs(False, True, t_s, self.arm.state.tcp_pose)
        self._grip = (req.seq, want, t_s + cp.GRIP_TIMEOUT_S)
        self._grip_step(t_s)
        return None  # answered by _grip_step

    def _grip_step(self, t_s: float) -> None:
        """Move the gripper; answer a pending GRIP once its input confirms it, or ERR 41 (and ERROR) at its time-out."""
        self.gripper.update(t_s, self.arm.state.tcp_pose)
        if self._grip is None:
            return
        seq, want, deadline = self._grip
        g = self.gripper
        confirmed = (
            (g.input_closed() and not g.input_open()) if want == "CLOSED" else (g.input_open() and not g.input_closed())
        )
        if confirmed:
            self._grip = None
            self.outbox.append(cp.format_ok(seq, want))
        elif t_s >= deadline:
            self._grip = None
            if self.state == "IDLE":
                self.state, self.error = "ERROR", int(ErrCode.GRIP)
            self.outbox.append(
                cp.format_err(seq, ErrCode.GRIP, f"the gripper did not confirm {want} within {cp.GRIP_TIMEOUT_S:g} s")
            )
        else:
            return
        self._run_held(t_s)

    def monitor_line(self, t_s: float) -> str:
        return ",".join(["MON", fmt(t_s), *(fmt(v) for v in self.status_values(measured=True))]) + "\r\n"


def rotation_led(v_m_s: float, w_rad_s: float, accel_m_s2: float, decel_m_s2: float) -> bool:
    """Whether a streaming segment of |v|, |ω| is a `Move … ROT` (its timing from SpeedR/AccelR): when it turns and
    the rotation's ramp is the longer, |ω|/AccelR > |v|/AccelS, or |v| is below SpeedS's minimum 0.1 mm/s (Move
    refuses an orientation-only change without ROT, ref. p551). Otherwise the translation leads and the rotation
    follows within the same time. The SPEL+ program's MoveSegment (Motion.prg) decides the same way."""
    if w_rad_s <= 0.0:
        return False
    if v_m_s < 0.1 * MM:
        return True
    return bool(w_rad_s / ROTATION_ACCEL_RAD_S2[0] > v_m_s / min(accel_m_s2, decel_m_s2))


def _check_flags(text: str) -> str:
    """SPEL+ configuration flags: /L or /R, /A or /B, /F or /NF, concatenated (the program's ParseFlags)."""
    try:
        kin.parse_flags(text, turns=False)
    except ValueError:
        raise ProtocolError(ErrCode.BAD_FIELD, f"flags: expected e.g. /R/A/NF, got {text[:20]!r}") from None
    return text


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of `angle` about a unit `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


class ProgramLines:
    """A lock-step LineTransport to a ControllerProgram inside a World: waiting for a reply moves world time.

    RobotClient over it runs exactly as over TCP, deterministically and as fast as the CPU allows. Each one is a
    new connection (it must say HELLO); after a lost link it opens once the arm is at rest, as the server accepts.
    """

    def __init__(self, program: ControllerProgram, world, settle_timeout_s: float = 30.0) -> None:
        self.program = program
        self.world = world
        self.closed = False
        t_end = world.now() + settle_timeout_s
        while program.link_settling and world.now() < t_end:
            world.advance(min(t_end, world.now() + TICK_S))
        program.connect(world.now())

    def send(self, line: str) -> None:
        if self.closed:
            from imuarm.robot import ConnectionLost

            raise ConnectionLost("simulated controller link is closed")
        self.program.handle_line(line, self.world.now())

    def recv_line(self, timeout_s: float) -> str | None:
        t_end = self.world.now() + timeout_s
        while not self.program.outbox:
            if self.world.now() >= t_end:
                return None
            self.world.advance(min(t_end, self.world.now() + TICK_S))
        return self.program.outbox.pop(0).rstrip("\r\n")

    def now(self) -> float:
        return self.world.now()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.program.disconnect(self.world.now())
