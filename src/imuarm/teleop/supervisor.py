"""The safety supervisor between the control law and the controller: engage, watchdogs, speed/workspace/joint limits.

A pure step function in the manner of MoveIt Servo: ``Supervisor.step(inputs, t_s) -> (Command, SupervisorStatus)``
with the time passed in, an enumerated state and status code, and every intervention listed with its reason.
docs/safety.md describes each intervention, its trigger, what the arm does and the numbers. ``Teleop`` wires the
law and the supervisor the way the host runs them; ``send`` turns a Command into RobotClient calls.

The numeric limits (speed clamp, workspace braking, joint limits and singularities) run in the C core
(core/src/limits.c, bound as ``imuarm._core.Limits``); this module computes their kinematic terms once per robot state
and writes the reasons of the limits that acted. Everything on the per-sample path avoids allocations it does not need.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from imuarm import _core
from imuarm import kinematics as kin
from imuarm.robot import RobotStatus
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.laws import LawOutput, law_angles, make_law

__all__ = [
    "State",
    "Code",
    "CommandKind",
    "Command",
    "Intervention",
    "SupervisorInputs",
    "SupervisorStatus",
    "Supervisor",
    "Teleop",
    "send",
    "braking_speed",
]

_TIME_EPS_S = 1e-9  # times closer than this count as equal (hold timers on a 10 ms grid of floats)
_TWO_PI = 2.0 * math.pi
_COND_SINGULAR = 1e6  # cond(J) above this: the joint rates are meaningless, the arm is held
_FAULT_STOP_REASONS = ("WATCHDOG", "LINK", "LIMIT", "WORKSPACE", "SINGULARITY", "ERROR")
_F64 = np.dtype(np.float64)
_isfinite = math.isfinite
_new, _set = object.__new__, object.__setattr__
# what the C stage reports (core/limits.h): one bit per limit that acted
_L_SPEED, _L_ANGULAR, _L_WALL_X = _core.LIMITS_SPEED, _core.LIMITS_ANGULAR_SPEED, _core.LIMITS_WALL_X
_L_SINGULAR, _L_JOINT_0, _L_WRIST = _core.LIMITS_SINGULAR, _core.LIMITS_JOINT_0, _core.LIMITS_WRIST


class State(enum.Enum):
    """Where the supervisor is. FAULT and ESTOP are latched: only ``reset()`` leaves them."""

    IDLE = "idle"  # not controlling; the arm is at rest or stopping
    ARMING = "arming"  # engage requested: waiting for the device to be held within the deadbands
    ENGAGED = "engaged"  # streaming VEL every step
    FAULT = "fault"  # stopped by a watchdog or health check; refuses to engage until reset()
    ESTOP = "estop"  # stopped by estop(); refuses to engage until reset()


class Code(enum.IntEnum):
    """What the supervisor did in a step, by increasing severity; ``SupervisorStatus.code`` is the most severe."""

    OK = 0
    WAITING = 1  # arming: preconditions not met or not yet held level for engage_hold_s
    ENGAGE = 2  # engaged in this step; the law's yaw reference is the current yaw
    SPEED_CLAMP = 10  # |v| or |ω| above its limit, scaled down (direction kept)
    WORKSPACE_SLOWDOWN = 11  # a component toward a wall scaled to stop at the wall
    WORKSPACE_HALT = 12  # a component toward a wall zeroed: at (or outside) the wall
    JOINT_LIMIT_SLOWDOWN = 13
    JOINT_LIMIT_HALT = 14
    SINGULARITY_SLOWDOWN = 15
    SINGULARITY_HALT = 16
    DISENGAGE = 20  # the operator disengaged: STOP
    REFUSED = 21  # engage refused: a fault or an e-stop is latched
    STALE_INPUT = 30  # no fresh IMU sample
    FILTER_DIVERGED = 31  # filter flag, attitude uncertainty, or a non-finite attitude
    LINK_LOST = 32  # the command connection to the controller is down
    ROBOT_STATE_STALE = 33  # no fresh robot state: the limits cannot be checked
    CONTROLLER_FAULT = 34  # the controller stopped the arm itself (error state, watchdog, ...) or motors off
    BAD_COMMAND = 35  # the law produced a non-finite velocity
    ESTOP = 40


class CommandKind(enum.Enum):
    """What the host sends to the controller this step."""

    NONE = "none"  # nothing (not controlling)
    VEL = "vel"  # VEL with v (and ω when given): every step while engaged, zero as the heartbeat
    STOP = "stop"  # STOP: once, on the step that ends control
    VELJ = "velj"  # joint mode: VELJ with the joint rates every step while engaged, zero as the heartbeat


@dataclass(frozen=True)
class Command:
    """What to send: ``send(robot, command)`` does it (VEL takes v in m/s and ω in rad/s, robot frame)."""

    kind: CommandKind
    v_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega_rad_s: np.ndarray | None = None  # None: send VEL with the three linear fields only
    qdot_rad_s: np.ndarray | None = None  # VELJ: the six joint rates, rad/s


@dataclass(frozen=True)
class Intervention:
    """One thing the supervisor did or refused in a step, and why (the reason names the numbers)."""

    code: Code
    reason: str
    scale: float | None = None  # the factor applied to the velocity (or its component), where one was


@dataclass(frozen=True)
class SupervisorInputs:
    """Everything one step looks at. Times are host clock seconds, like ``t_s``."""

    v_m_s: ArrayLike = (0.0, 0.0, 0.0)  # the law's TCP velocity, robot frame
    omega_rad_s: ArrayLike | None = None  # the law's TCP angular velocity (orientation control), or None
    qdot_rad_s: ArrayLike | None = None  # joint mode: the law's joint rates (6,); v and ω are then not used
    q_wxyz: ArrayLike | None = None  # the latest attitude (body→ENU), for the engage check
    sample_t_s: float | None = None  # host time the latest IMU sample arrived
    filter_ok: bool = True  # False: the filter reports divergence
    attitude_std_rad: float | None = None  # the filter's attitude standard deviation, where it has one
    gyro_bias_std_rad_s: float | None = None  # the filter's gyro-bias standard deviation (engage check), if known
    filter_age_s: float | None = None  # how long the filter has run (engage check), if known
    acc_rejected: bool = False  # the filter is skipping its inclination correction (engage check)
    link_ok: bool = True  # False: the controller connection is down (ConnectionLost)
    robot: RobotStatus | None = None  # the arm's last known state (STATUS or monitor line)
    robot_t_s: float | None = None  # host time ``robot`` was received; required with robot


@dataclass(frozen=True)
class SupervisorStatus:
    """The outcome of a step, for the host and for displays."""

    state: State
    code: Code
    interventions: tuple[Intervention, ...]
    engaged_now: bool = False  # this step engaged: capture the law's reference now
    v_in_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v_out_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega_out_rad_s: np.ndarray | None = None
    qdot_out_rad_s: np.ndarray | None = None  # joint mode: the joint rates sent
    latched: str | None = None  # the reason of the latched fault or e-stop
    hold_s: float = 0.0  # arming: how long the device has been held within the deadbands
    health: tuple[str, ...] = ()  # every fault condition present now, whatever the state (for displays)
    law: LawOutput | None = None  # filled in by Teleop

    @property
    def reasons(self) -> list[str]:
        return [i.reason for i in self.interventions]


def _all_finite(x) -> bool:
    """np.all(np.isfinite(x)) for a small vector, without the ufunc overhead."""
    if type(x) is np.ndarray and x.dtype is _F64:
        for e in x.ravel().tolist():
            if not _isfinite(e):
                return False
        return True
    return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


def _frozen(cls, fields: dict):
    """``cls(**fields)`` for one of this module's frozen dataclasses, fields naming every field, without the
    generated __init__ and its object.__setattr__ per field: the per-step path builds three of these each step."""
    obj = _new(cls)
    _set(obj, "__dict__", fields)
    return obj


def braking_speed(distance_m: float, decel_m_s2: float, reaction_time_s: float) -> float:
    """Largest speed that stops within distance_m: v·t_r + v²/(2a) = d, v = 2d/(t_r + √(t_r² + 2d/a)); 0 if d ≤ 0.

    The C core's ``imu_limits_braking_speed`` (core/src/limits.c), the function the workspace limit uses; a distance
    that is not finite (a broken pose) also gives 0.
    """
    return _core.limits_braking_speed(distance_m, decel_m_s2, reaction_time_s)


def _limits_settings(cfg: TeleopConfig, model: kin.C3Model) -> dict:
    """The fields of the C stage's ImuLimitsSettings, from the config and the arm's joint limits."""
    return dict(
        speed_limit_m_s=cfg.speed_limit_m_s,
        angular_speed_limit_rad_s=cfg.angular_speed_limit_rad_s,
        workspace_min_m=tuple(cfg.workspace_min_m),
        workspace_max_m=tuple(cfg.workspace_max_m),
        brake_decel_m_s2=cfg.brake_decel_m_s2,
        reaction_time_s=cfg.reaction_time_s,
        horizon_s=cfg.horizon_s,
        joint_margin_rad=cfg.joint_margin_rad,
        wrist_singularity_rad=cfg.wrist_singularity_rad,
        elbow_singularity_rad=cfg.elbow_singularity_rad,
        shoulder_singularity_m=cfg.shoulder_singularity_m,
        joint_min_rad=tuple(model.joint_min_rad),
        joint_max_rad=tuple(model.joint_max_rad),
    )


def _clamp_intervention(what: str, n: float, limit: float, unit_scale: float, unit: str, scale: float):
    return Intervention(
        Code.SPEED_CLAMP, f"{what} {n * unit_scale:.0f} {unit} clamped to {limit * unit_scale:.0f} {unit}", scale
    )


@dataclass(frozen=True)
class _Kinematics:
    jac_inv: np.ndarray | None  # None at a singularity (cond J ≥ _COND_SINGULAR)
    jac_v: np.ndarray  # (3, 6): the TCP's linear rows of J (joint mode: v_tcp = J_v·q̇)
    cond: float
    measures: kin.SingularityMeasures
    measure_grads: np.ndarray  # (3, 6): ∂(wrist, elbow, shoulder_m)/∂q


class Supervisor:
    """Engage/disengage, watchdogs and limits between the ControlLaw and the RobotClient (docs/safety.md)."""

    def __init__(self, config: TeleopConfig | None = None, model: kin.C3Model | None = None) -> None:
        self.config = config if config is not None else TeleopConfig()
        self.model = model if model is not None else kin.C3Model()
        self.state = State.IDLE
        self.latched: str | None = None
        self._requests: set[str] = set()
        self._hold_start_s: float | None = None
        self._hold_yaw_rad = 0.0
        self._stop_reason_seen = "NONE"
        self._checked_state: RobotStatus | None = None  # the robot state _state_finite is of (checked once each)
        self._state_finite = True
        self._health_now: tuple[str, ...] = ()
        # the C limit stage, for (config, model); the q whose kinematic terms it holds
        self._limits: _core.Limits | None = None
        self._limits_for: tuple[TeleopConfig, kin.C3Model] | None = None
        self._limits_q: tuple[bytes, _Kinematics] | None = None

    # ---- operator requests, acted on at the next step --------------------------------------------------------

    def engage(self) -> None:
        """Ask to engage: the next steps arm, and engage once the device is held level for engage_hold_s."""
        self._requests.add("engage")

    def disengage(self) -> None:
        """Stop controlling: STOP at the next step (a controlled stop; not latched)."""
        self._requests.add("disengage")

    def estop(self) -> None:
        """Emergency stop: STOP at the next step and latch; engage is refused until reset()."""
        self._requests.add("estop")

    def reset(self) -> None:
        """Clear a latched fault or e-stop (now); engaging needs a new engage() and a new hold."""
        if self.state in (State.FAULT, State.ESTOP):
            self.state, self.latched = State.IDLE, None
        self._requests.discard("engage")

    # ---- the step ----------------------------------------------------------------------------------------------

    def step(self, inputs: SupervisorInputs, t_s: float) -> tuple[Command, SupervisorStatus]:
        """One supervision step at host time t_s. Call it every 10–20 ms, also when no sample arrived."""
        if inputs.robot is not None and inputs.robot_t_s is None:
            raise ValueError("SupervisorInputs.robot_t_s is required with robot (the host time it was received)")
        requests = self._requests
        if requests:
            self._requests = set()
        v_in = inputs.v_m_s
        if not (type(v_in) is np.ndarray and v_in.shape == (3,) and v_in.dtype is _F64):
            v_in = np.asarray(v_in, dtype=float).reshape(3)
        if "estop" in requests:  # always honoured, in every state; STOP even if idle (it costs nothing)
            self.state, self.latched = State.ESTOP, "emergency stop"
            return Command(CommandKind.STOP), self._status([Intervention(Code.ESTOP, "emergency stop requested")], v_in)
        v_list = v_in.tolist()
        faults = self._health(inputs, t_s, v_list)
        self._health_now = tuple([f.reason for f in faults]) if faults else ()
        if self.state is State.ENGAGED and not faults and not requests:  # the per-sample case, as decided below
            return self._limit(inputs, v_in, v_list)
        if self.state in (State.FAULT, State.ESTOP):
            iv = (
                [Intervention(Code.REFUSED, f"not engaging: {self.latched} is latched; reset() first")]
                if "engage" in requests
                else []
            )
            return Command(CommandKind.NONE), self._status(iv, v_in)
        if self.state is State.ENGAGED and faults:
            self.state, self.latched = State.FAULT, faults[0].reason
            return Command(CommandKind.STOP), self._status(faults, v_in)
        if "disengage" in requests and self.state in (State.ENGAGED, State.ARMING):
            kind = CommandKind.STOP if self.state is State.ENGAGED else CommandKind.NONE
            self.state = State.IDLE
            return Command(kind), self._status([Intervention(Code.DISENGAGE, "disengaged by the operator")], v_in)
        if "engage" in requests and self.state is State.IDLE:
            self.state, self._hold_start_s = State.ARMING, None
        if self.state is State.ARMING:
            return self._arm(inputs, t_s, faults, v_in)
        if self.state is State.ENGAGED:
            return self._limit(inputs, v_in, v_list)
        return Command(CommandKind.NONE), self._status([], v_in)

    def _status(self, iv, v_in, v_out=None, w_out=None, engaged_now=False, hold_s=0.0, qd_out=None) -> SupervisorStatus:
        return _frozen(
            SupervisorStatus,
            {
                "state": self.state,
                "code": max([i.code for i in iv]) if iv else Code.OK,
                "interventions": tuple(iv) if iv else (),
                "engaged_now": engaged_now,
                "v_in_m_s": v_in,
                "v_out_m_s": np.zeros(3) if v_out is None else v_out,
                "omega_out_rad_s": w_out,
                "qdot_out_rad_s": qd_out,
                "latched": self.latched,
                "hold_s": hold_s,
                "health": self._health_now,
                "law": None,
            },
        )

    # ---- health: the watchdogs ---------------------------------------------------------------------------------

    def _health(self, inp: SupervisorInputs, t_s: float, v: list[float]) -> list[Intervention]:
        """Every fault condition present now, most important first; v is the law's velocity as floats."""
        cfg, out = self.config, []
        if inp.sample_t_s is None:
            out.append(Intervention(Code.STALE_INPUT, "no IMU sample yet"))
        elif t_s - inp.sample_t_s > cfg.stale_timeout_s + _TIME_EPS_S:
            gap_ms, limit_ms = (t_s - inp.sample_t_s) * 1e3, cfg.stale_timeout_s * 1e3
            out.append(
                Intervention(
                    Code.STALE_INPUT, f"IMU stream stale: no sample for {gap_ms:.0f} ms (limit {limit_ms:.0f} ms)"
                )
            )
        std = inp.attitude_std_rad
        if not (
            inp.filter_ok
            and (std is None or std <= cfg.max_attitude_std_rad)
            and inp.q_wxyz is not None
            and _all_finite(inp.q_wxyz)
        ):
            out.append(self._filter_fault(inp))
        if not inp.link_ok:
            out.append(Intervention(Code.LINK_LOST, "controller link lost"))
        self._robot_health(inp, t_s, out)
        if not (_isfinite(v[0]) and _isfinite(v[1]) and _isfinite(v[2])) or (
            inp.omega_rad_s is not None and not _all_finite(inp.omega_rad_s)
        ):
            out.append(Intervention(Code.BAD_COMMAND, "the control law produced a non-finite velocity"))
        elif inp.qdot_rad_s is not None and not _all_finite(inp.qdot_rad_s):
            out.append(Intervention(Code.BAD_COMMAND, "the control law produced non-finite joint rates"))
        return out

    def _filter_fault(self, inp: SupervisorInputs) -> Intervention:
        """The filter's fault, once _health found one."""
        if not inp.filter_ok:
            return Intervention(Code.FILTER_DIVERGED, "attitude filter reports divergence")
        if inp.attitude_std_rad is not None and not inp.attitude_std_rad <= self.config.max_attitude_std_rad:
            return Intervention(
                Code.FILTER_DIVERGED,
                f"attitude uncertainty {math.degrees(inp.attitude_std_rad):.1f}°"
                f" above {math.degrees(self.config.max_attitude_std_rad):.1f}°",
            )
        if inp.q_wxyz is None:
            return Intervention(Code.FILTER_DIVERGED, "no attitude yet")
        return Intervention(Code.FILTER_DIVERGED, "attitude is not finite (filter diverged)")

    def _robot_health(self, inp: SupervisorInputs, t_s: float, out: list[Intervention]) -> None:
        r = inp.robot
        if r is None:
            out.append(Intervention(Code.ROBOT_STATE_STALE, "no robot state yet"))
            return
        if r is not self._checked_state:  # once per robot state, not per step: is it numbers at all?
            self._checked_state = r
            self._state_finite = _all_finite(r.q_rad) and _all_finite(r.tcp_pose)
        if not self._state_finite:
            out.append(
                Intervention(
                    Code.ROBOT_STATE_STALE,
                    "robot state is not finite (joints or TCP pose): the limits cannot be checked",
                )
            )
            return
        if t_s - inp.robot_t_s > self.config.robot_state_timeout_s + _TIME_EPS_S:
            out.append(
                Intervention(
                    Code.ROBOT_STATE_STALE,
                    f"robot state {(t_s - inp.robot_t_s) * 1e3:.0f} ms old "
                    f"(limit {self.config.robot_state_timeout_s * 1e3:.0f} ms)",
                )
            )
        if r.state in ("ERROR", "OFF"):
            what = "motors are off" if r.state == "OFF" else f"error {r.error}, stop reason {r.stop_reason}"
            out.append(Intervention(Code.CONTROLLER_FAULT, f"controller in {r.state}: {what}"))
        elif (
            self.state is State.ENGAGED
            and r.stop_reason != self._stop_reason_seen
            and r.stop_reason in _FAULT_STOP_REASONS
        ):
            out.append(Intervention(Code.CONTROLLER_FAULT, f"the controller stopped the arm (reason {r.stop_reason})"))
        self._stop_reason_seen = r.stop_reason

    # ---- arming ------------------------------------------------------------------------------------------------

    def _arm(self, inp: SupervisorInputs, t_s: float, faults, v_in) -> tuple[Command, SupervisorStatus]:
        """Engage once the device has been within the deadbands for engage_hold_s (yaw within its deadband of the
        yaw at the start of the hold); any fault or excursion restarts the hold."""
        if faults:
            self._hold_start_s = None
            iv = [Intervention(Code.WAITING, f"waiting: {f.reason}") for f in faults]
            return Command(CommandKind.NONE), self._status(iv, v_in)
        cfg = self.config
        untrusted = self._untrusted(inp)
        if untrusted is not None:
            self._hold_start_s = None
            return Command(CommandKind.NONE), self._status([Intervention(Code.WAITING, untrusted)], v_in)
        roll, pitch, yaw = law_angles(inp.q_wxyz, 0.0).tolist()
        # level: roll and pitch within their deadbands (within_deadbands on plain floats: the same comparisons)
        level = abs(roll) <= cfg.deadband_roll_rad and abs(pitch) <= cfg.deadband_pitch_rad
        # held: level, and the yaw within its deadband of the yaw at the start of the hold (wrap_angle's
        # (a + π) mod 2π − π: Python's float % is numpy's np.mod, the sign of the divisor)
        if self._hold_start_s is not None and not (
            level and abs((yaw - self._hold_yaw_rad + math.pi) % _TWO_PI - math.pi) <= cfg.deadband_yaw_rad
        ):
            self._hold_start_s = None
        if self._hold_start_s is None and level:
            self._hold_start_s, self._hold_yaw_rad = t_s, yaw
        if self._hold_start_s is None:
            iv = [
                Intervention(
                    Code.WAITING,
                    f"hold the device level: roll {math.degrees(roll):+.1f}°, "
                    f"pitch {math.degrees(pitch):+.1f}° (deadbands "
                    f"±{math.degrees(self.config.deadband_roll_rad):g}°/"
                    f"±{math.degrees(self.config.deadband_pitch_rad):g}°)",
                )
            ]
            return Command(CommandKind.NONE), self._status(iv, v_in)
        held_s = t_s - self._hold_start_s
        if held_s < self.config.engage_hold_s - _TIME_EPS_S:
            iv = [Intervention(Code.WAITING, f"hold still: {held_s:.2f} of {self.config.engage_hold_s:.2f} s")]
            return Command(CommandKind.NONE), self._status(iv, v_in, hold_s=held_s)
        self.state = State.ENGAGED
        iv = [Intervention(Code.ENGAGE, "engaged: yaw reference captured")]
        if inp.qdot_rad_s is not None:  # joint mode: the first VELJ is the zero heartbeat
            cmd = _frozen(
                Command,
                {"kind": CommandKind.VELJ, "v_m_s": np.zeros(3), "omega_rad_s": None, "qdot_rad_s": np.zeros(6)},
            )
            return cmd, self._status(iv, v_in, np.zeros(3), None, engaged_now=True, qd_out=np.zeros(6))
        w = None if inp.omega_rad_s is None else np.zeros(3)
        return Command(CommandKind.VEL, np.zeros(3), w), self._status(iv, v_in, np.zeros(3), w, engaged_now=True)

    def _untrusted(self, inp: SupervisorInputs) -> str | None:
        """Why the attitude cannot be trusted to engage on yet (docs/safety.md §2), or None. A gyro offset the
        filter has not estimated tilts the attitude of a handheld at rest and moves the arm; so does a filter that
        has not settled."""
        cfg = self.config
        if inp.filter_age_s is not None and inp.filter_age_s < cfg.engage_filter_age_s - _TIME_EPS_S:
            return f"waiting: attitude filter settling ({inp.filter_age_s:.1f} of {cfg.engage_filter_age_s:.1f} s)"
        if inp.acc_rejected:
            return (
                "waiting: the filter rejects the accelerometer (its specific force is not g: an uncalibrated "
                "accelerometer, or the handheld is being accelerated): roll and pitch are not corrected; calibrate"
            )
        std = inp.gyro_bias_std_rad_s
        if std is not None and not std <= cfg.engage_gyro_bias_std_rad_s:
            return (
                f"waiting: gyro offset not known well enough (σ {math.degrees(std):.2f}°/s, engage needs "
                f"≤ {math.degrees(cfg.engage_gyro_bias_std_rad_s):.2f}°/s): let the handheld rest until the filter "
                "has measured it, or calibrate the gyro"
            )
        return None

    # ---- limits ------------------------------------------------------------------------------------------------

    def _limit(self, inp: SupervisorInputs, v_in: np.ndarray, v: list[float]) -> tuple[Command, SupervisorStatus]:
        """Speed clamp, then the workspace box per component, then one factor for joints and singularities: the C
        core's limit stage (core/src/limits.c). The reasons are written here, only for the limits that acted."""
        if inp.qdot_rad_s is not None:
            return self._limit_joint(inp, v_in)
        w_in = inp.omega_rad_s
        if w_in is not None and not (type(w_in) is np.ndarray and w_in.shape == (3,) and w_in.dtype is _F64):
            w_in = np.asarray(w_in, dtype=float).reshape(3)
        w = None if w_in is None else w_in.tolist()
        if not (v[0] or v[1] or v[2] or (w is not None and (w[0] or w[1] or w[2]))):
            # no motion asked: no limit can act, and the stage would return the input (signed zeros included)
            v_out, w_out = v_in.copy(), None if w_in is None else w_in.copy()
            return _frozen(
                Command, {"kind": CommandKind.VEL, "v_m_s": v_out, "omega_rad_s": w_out, "qdot_rad_s": None}
            ), self._status((), v_in, v_out, w_out)
        robot = inp.robot
        limits = self._limits_at(np.asarray(robot.q_rad, dtype=float))
        pose = robot.tcp_pose if type(robot.tcp_pose) is np.ndarray else np.asarray(robot.tcp_pose, dtype=float)
        acted, vx, vy, vz, wx, wy, wz = limits.apply(v, w, pose[:3, 3].tolist())
        v_out = np.array((vx, vy, vz))
        w_out = None if w is None else np.array((wx, wy, wz))
        iv = self._interventions(acted, limits.report()) if acted else ()
        return _frozen(
            Command, {"kind": CommandKind.VEL, "v_m_s": v_out, "omega_rad_s": w_out, "qdot_rad_s": None}
        ), self._status(iv, v_in, v_out, w_out)

    def _limit_joint(self, inp: SupervisorInputs, v_in: np.ndarray) -> tuple[Command, SupervisorStatus]:
        """Joint mode: the same limits as one factor on the joint rates (core/src/limits.c imu_limits_apply_joint):
        the speed clamp and the walls on the TCP velocity J_v·q̇ they give, then the joint limits and the
        singularity measures along q̇. The joints keep their ratios, so the mode stays a joint mode."""
        qd_in = inp.qdot_rad_s
        if not (type(qd_in) is np.ndarray and qd_in.shape == (6,) and qd_in.dtype is _F64):
            qd_in = np.asarray(qd_in, dtype=float).reshape(6)
        qd = qd_in.tolist()
        if not any(qd):
            qd_out = qd_in.copy()
            cmd = {"kind": CommandKind.VELJ, "v_m_s": np.zeros(3), "omega_rad_s": None, "qdot_rad_s": qd_out}
            return _frozen(Command, cmd), self._status((), v_in, np.zeros(3), None, qd_out=qd_out)
        robot = inp.robot
        limits = self._limits_at(np.asarray(robot.q_rad, dtype=float))
        pose = robot.tcp_pose if type(robot.tcp_pose) is np.ndarray else np.asarray(robot.tcp_pose, dtype=float)
        kc = self._limits_q[1]
        v_tcp = kc.jac_v @ qd_in
        acted, *out = limits.apply_joint(qd, v_tcp.tolist(), pose[:3, 3].tolist())
        qd_out = np.array(out)
        iv = self._interventions(acted, limits.report()) if acted else ()
        cmd = {"kind": CommandKind.VELJ, "v_m_s": np.zeros(3), "omega_rad_s": None, "qdot_rad_s": qd_out}
        return _frozen(Command, cmd), self._status(iv, v_in, kc.jac_v @ qd_out, None, qd_out=qd_out)

    def _limits_at(self, q: np.ndarray) -> _core.Limits:
        """The C stage for the current config and model, holding the kinematic terms at q."""
        if self._limits_for is None or self._limits_for[0] is not self.config or self._limits_for[1] is not self.model:
            self._limits = _core.Limits(_limits_settings(self.config, self.model))
            self._limits_for, self._limits_q = (self.config, self.model), None
        key = q.tobytes()
        if self._limits_q is None or key != self._limits_q[0]:
            kc = self._kinematics_at(q)
            m = kc.measures
            self._limits.set_kinematics(
                q.tolist(),
                None if kc.jac_inv is None else kc.jac_inv.ravel().tolist(),
                [m.wrist, m.elbow, m.shoulder_m],
                kc.measure_grads.ravel().tolist(),
            )
            self._limits_q = (key, kc)
        return self._limits

    def _interventions(self, acted: int, r: dict) -> list[Intervention]:
        """The interventions of the limits that acted, in the stage's order: speed, angular speed, the walls x, y, z,
        then the singular hold, or the joint limits and the singularities."""
        cfg, iv = self.config, []
        if acted & _L_SPEED:
            iv.append(_clamp_intervention("speed", r["speed_m_s"], cfg.speed_limit_m_s, 1e3, "mm/s", r["speed_scale"]))
        if acted & _L_ANGULAR:
            iv.append(
                _clamp_intervention(
                    "angular speed",
                    r["angular_speed_rad_s"],
                    cfg.angular_speed_limit_rad_s,
                    180.0 / math.pi,
                    "°/s",
                    r["angular_scale"],
                )
            )
        for i, axis in enumerate("xyz"):
            if acted & (_L_WALL_X << i):
                iv.append(self._wall_intervention(i, axis, r))
        kc = self._limits_q[1]  # the terms the stage holds
        if acted & _L_SINGULAR:
            iv.append(Intervention(Code.SINGULARITY_HALT, f"at a singularity (cond J = {kc.cond:.1e}): held", 0.0))
        for k in range(12):
            if acted & (_L_JOINT_0 << k):
                iv.append(self._joint_intervention(k, r))
        for j in range(3):
            if acted & (_L_WRIST << j):
                s = r["measure_scale"][j]
                code = Code.SINGULARITY_HALT if s == 0.0 else Code.SINGULARITY_SLOWDOWN
                iv.append(Intervention(code, f"{self._describe_measure(j, kc.measures)}: speed × {s:.2f}", s))
        return iv

    def _wall_intervention(self, i: int, axis: str, r: dict) -> Intervention:
        c, d, vmax = r["wall_speed_in_m_s"][i], r["wall_distance_m"][i], r["wall_speed_max_m_s"][i]
        toward_max = c > 0.0
        bound = float((self.config.workspace_max_m if toward_max else self.config.workspace_min_m)[i])
        wall = f"{axis} {'max' if toward_max else 'min'} {bound * 1e3:.0f} mm"
        code = Code.WORKSPACE_HALT if vmax == 0.0 else Code.WORKSPACE_SLOWDOWN
        return Intervention(
            code,
            f"workspace wall {wall} {max(d, 0.0) * 1e3:.1f} mm away: v{axis} "
            f"{c * 1e3:+.0f} → {math.copysign(vmax, c) * 1e3:+.0f} mm/s",
            r["wall_scale"][i],
        )

    def _joint_intervention(self, k: int, r: dict) -> Intervention:
        """Limit k: q_max of joint k (k < 6), q_min of joint k − 6."""
        i, limit = k % 6, (self.model.q_max if k < 6 else self.model.q_min)[k % 6]
        s, margin, closing = r["joint_scale"][k], r["joint_margin_rad"][k], r["joint_closing_rad_s"][k]
        code = Code.JOINT_LIMIT_HALT if s == 0.0 else Code.JOINT_LIMIT_SLOWDOWN
        return Intervention(
            code,
            f"J{i + 1} {math.degrees(margin):.1f}° from its {math.degrees(limit):+.0f}° "
            f"limit (stop at {math.degrees(self.config.joint_margin_rad):.1f}°), closing at "
            f"{math.degrees(closing):.1f}°/s: speed × {s:.2f}",
            s,
        )

    def _describe_measure(self, j: int, now: kin.SingularityMeasures) -> str:
        """Singularity j (wrist, elbow, shoulder); the wrist and elbow show the angle from the singular pose."""
        cfg = self.config
        if j == 2:
            return (
                f"shoulder singularity: wrist centre {now.shoulder_m * 1e3:.0f} mm from the J1 axis "
                f"(stop at {cfg.shoulder_singularity_m * 1e3:.0f} mm)"
            )
        name, joint, m, limit_rad = (
            ("wrist", "J5 {:.1f}° from 0°", now.wrist, cfg.wrist_singularity_rad)
            if j == 0
            else ("elbow", "J3 {:.1f}° from 90°", now.elbow, cfg.elbow_singularity_rad)
        )
        # the measures are |sin J5| and |cos J3|
        return (
            f"{name} singularity: {joint.format(math.degrees(math.asin(min(m, 1.0))))} "
            f"(stop at {math.degrees(limit_rad):.1f}°)"
        )

    def prime(self, robot: RobotStatus) -> None:
        """Compute the kinematic terms of a new robot state now (when it arrives), not in the next per-sample step.
        A state that is not finite is left to the next step's health check (it faults there)."""
        q = np.asarray(robot.q_rad, float)
        if _all_finite(q):
            self._limits_at(q)

    def _kinematics_at(self, q: np.ndarray) -> "_Kinematics":
        """Jacobian inverse, singularity measures and their gradients at q, for the current model.

        The robot's state changes at the status rate (20–100 Hz) while the supervisor steps per sample, and these
        are the expensive part of a step: _limits_at computes them once per state (and per config and model); the
        C stage then does two small matrix products per step.
        """
        jac = kin.jacobian(q, self.model)
        cond = float(np.linalg.cond(jac))
        jac_inv = np.linalg.inv(jac) if cond < _COND_SINGULAR else None
        now = kin.singularity_measures(q, self.model, jac)
        h, base = 1e-7, (now.wrist, now.elbow, now.shoulder_m)
        grads = np.empty((3, 6))
        for j in range(6):  # forward differences of the three distances (not the manipulability: no Jacobians)
            ahead = kin.singularity_distances(q + h * np.eye(6)[j], self.model)
            grads[:, j] = [(ahead[i] - base[i]) / h for i in range(3)]
        return _Kinematics(jac_inv, jac[:3].copy(), cond, now, grads)


# ------------------------------------------------------------------------------------------------- host wiring


class Teleop:
    """The ControlLaw and the Supervisor wired as the host runs them: one ``step`` per tick (10–20 ms)."""

    def __init__(
        self, config: TeleopConfig | None = None, mode: str | None = None, model: kin.C3Model | None = None
    ) -> None:
        self.config = config if config is not None else TeleopConfig()
        self.law = make_law(self.config, mode)
        self.supervisor = Supervisor(self.config, model)
        self._joint = self.law.mode == "joint"
        self._last_sample_t_s: float | None = None
        self._v, self._w = np.zeros(3), np.zeros(3)
        self._qd = np.zeros(6)  # joint mode: the law's last joint rates
        self._at_rest = True  # _v and _w are the zeros set while the law is not engaged

    @property
    def state(self) -> State:
        return self.supervisor.state

    def engage(self) -> None:
        self.supervisor.engage()

    def disengage(self) -> None:
        self.supervisor.disengage()

    def estop(self) -> None:
        self.supervisor.estop()

    def reset(self) -> None:
        self.supervisor.reset()

    def select(self, target: str) -> None:
        """'translation' or 'orientation' (continuous mode with orientation_control)."""
        self.law.select(target)

    def step(
        self,
        t_s: float,
        q_wxyz: ArrayLike | None,
        sample_t_s: float | None,
        *,
        q_law_wxyz: ArrayLike | None = None,
        filter_ok: bool = True,
        attitude_std_rad: float | None = None,
        gyro_bias_std_rad_s: float | None = None,
        filter_age_s: float | None = None,
        acc_rejected: bool = False,
        link_ok: bool = True,
        robot: RobotStatus | None = None,
        robot_t_s: float | None = None,
    ) -> tuple[Command, SupervisorStatus]:
        """Run the law on a new sample (a sample_t_s not seen before), then the supervisor; send the Command.

        The law runs on q_law_wxyz when given (the attitude with the session's lead, docs/teleop.md §10.4), the
        supervisor's checks and the engage on q_wxyz, the attitude itself."""
        law = self.law
        if sample_t_s is not None and sample_t_s != self._last_sample_t_s:  # a new sample
            q_law = q_wxyz if q_law_wxyz is None else q_law_wxyz
            if law.engaged and q_law is not None and _all_finite(q_law):
                dt = 0.0 if self._last_sample_t_s is None else max(0.0, sample_t_s - self._last_sample_t_s)
                if self._joint:
                    self._qd = law.step(q_law, dt)
                else:
                    self._v, self._w = law.step_twist(q_law, dt)
                self._at_rest = False
            self._last_sample_t_s = sample_t_s
        orientation = law.mode == "continuous" and self.config.orientation_control
        inputs = _frozen(
            SupervisorInputs,
            {
                "v_m_s": self._v,
                "omega_rad_s": self._w if orientation else None,
                "qdot_rad_s": self._qd if self._joint else None,
                "q_wxyz": q_wxyz,
                "sample_t_s": sample_t_s,
                "filter_ok": filter_ok,
                "attitude_std_rad": attitude_std_rad,
                "gyro_bias_std_rad_s": gyro_bias_std_rad_s,
                "filter_age_s": filter_age_s,
                "acc_rejected": acc_rejected,
                "link_ok": link_ok,
                "robot": robot,
                "robot_t_s": robot_t_s,
            },
        )
        command, status = self.supervisor.step(inputs, t_s)
        if status.engaged_now:
            law.engage(q_wxyz)
        elif self.supervisor.state is not State.ENGAGED and law.engaged:
            law.disengage()
        if not law.engaged and not self._at_rest:
            self._v, self._w, self._qd, self._at_rest = np.zeros(3), np.zeros(3), np.zeros(6), True
        _set(status, "law", law.last)  # a fresh status of this step: no copy (replace) needed
        return command, status


def send(robot, command: Command) -> None:
    """Carry out a Command on a RobotClient: VEL, VELJ or STOP (NONE sends nothing). Raises what the client raises."""
    if command.kind is CommandKind.VEL:
        robot.vel(command.v_m_s, command.omega_rad_s)
    elif command.kind is CommandKind.VELJ:
        robot.velj(command.qdot_rad_s)
    elif command.kind is CommandKind.STOP:
        robot.stop()
