"""The virtual C3's motion planner: SPEL+-like PTP, straight-line and CP-blended moves, sweeps and stops on a time grid.

No I/O and no clock: time is passed in (``advance``), SI inside (m, rad, s). The controller twin
(``imuarm.sim.controller``) drives it; docs/simulator.md "Virtual arm and world" gives every behaviour with its source.

How it works. Every accepted motion gets, at acceptance, an absolute start time and a path parameter s(t) in [0, 1]
made of constant-acceleration pieces (trapezoid). A joint motion (GO, GOJ, SWEEP) is q(t) = q0 + s(t)·Δq. A straight
line (MOVE) is p(t) = p0 + s(t)·Δp with the orientation R0·exp(s(t)·φ); consecutive lines *superpose*
(p = p0 + Σ s_k Δp_k, R = R0 Π exp(s_k φ_k)), so a CP blend adds the next segment's acceleration to the current
one's deceleration and the path never stops. ``advance`` evaluates this plan at the grid times (IK along the lines,
batched), checks joint speeds and limits, and keeps the joint history (q, q̇, q̈) for ``flange_motion``.

The profiles, the motions and their superposition are in ``imuarm.sim.profiles``, the history in
``imuarm.sim.history``, the kinematics (Jacobian, point velocities and accelerations, flags) in ``imuarm.kinematics``;
this module decides what runs when.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from imuarm import kinematics as kin
from imuarm import quaternion as quat
from imuarm.kinematics import C3Model, KinematicsError
from imuarm.sim.history import MIN_KNOT_GAP_S, JointHistory
from imuarm.sim.motion import MotionState
from imuarm.sim.profiles import (
    JointMotion,
    LinearMotion,
    Profile,
    blendable,
    chain_end_pose,
    chain_joints,
    chain_motion,
    joint_blendable,
    line_poses,
    trapezoid,
)

__all__ = [
    "ArmFault",
    "ArmSim",
    "ArmState",
    "FlangeMotion",
    "MotionRejected",
    "protocol_text",
    "READY_Q_RAD",
    "WRIST_NEAR_SINGULAR_RAD",
    "WRIST_SINGULAR_RAD",
]

READY_Q_RAD = (0.0, 0.0, 0.0, 0.0, -math.pi / 2, 0.0)
"""Default start pose: flange pointing straight down at (0, 350, 505) mm, far from every singularity."""

WRIST_NEAR_SINGULAR_RAD = math.radians(5.0)
"""|J5| below this is "at a wrist singularity" for CP: a MOVE … CP ending there is not blended (SPEL+ ref. p250);
the controller twin refuses streaming segments ending there (docs/controller-protocol.md §3)."""

WRIST_SINGULAR_RAD = math.radians(1.0)
"""A straight line whose path comes closer than this to J5 = 0 is refused (code 34) before it starts."""

STATEMENT_START_S = 0.010
"""Time from a motion statement's issue to the motion's start: the controller computes the statement (a SPEL+
``Move`` checks and plans its path) before the arm moves. A ``Move … CP`` returns as its deceleration starts and
the next statement is issued then (SPEL+ ref. p250), so at every CP junction the next segment starts this much after
the deceleration began and the speed dips by about AccelS × this (the RC180 has no ``CP_Offset``, which on newer
controllers starts the next command early to hide 10–24 ms of such overhead, ref. p253). Estimate from the review
(docs/simulator.md "Controller timing") [to verify on the controller]."""

HISTORY_S = 2.0
"""How far back ``flange_motion`` can be asked."""


@dataclass(frozen=True)
class PowerLowCaps:
    """What Power Low allows. SPEL+ limits Speed, Accel, SpeedS and AccelS in Power Low to the manipulator's
    *default* values (ref. Power p639, Speed p778, SpeedS p787, AccelS p75) and keeps the TCP below 250 mm/s
    (p639). The C3's defaults are in its manipulator manual (EM134R2491F), not in any material here: the values are
    the review's recollection (SpeedS 50 mm/s [M]), the reference's Speed example ("Speed is limited to 5", p778)
    and Epson's usual AccelS/Accel defaults, all **to verify** (controller/spel/README.md: print ``SpeedS``,
    ``AccelS``, ``Speed`` and ``Accel`` after ``Motor On``). The controller program refuses settings above them
    (ERR 33) instead of letting the controller silently run at a different speed (docs/controller-protocol.md §6);
    the same numbers are LOW_SPEEDS_CAP_MM_S etc. in controller/spel/imuarm.inc."""

    speeds_m_s: float = 0.050  # SpeedS default [to verify]
    accels_m_s2: float = 0.200  # AccelS default (acceleration and deceleration) [to verify]
    speed_frac: float = 0.05  # Speed default: 5 % (ref. p778 example) [to verify]
    accel_frac: float = 0.10  # Accel default: 10 % [to verify]
    tcp_m_s: float = 0.25  # "below 250 mm/sec" (ref. p639): the cap of point-to-point motions' TCP speed

    def __post_init__(self) -> None:
        for name in ("speeds_m_s", "accels_m_s2", "speed_frac", "accel_frac", "tcp_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PowerLowCaps.{name} must be a finite number > 0, got {value!r}")
        if self.speed_frac > 1 or self.accel_frac > 1:
            raise ValueError("PowerLowCaps: speed_frac and accel_frac are fractions of the joint maxima (<= 1)")


POWER_LOW_CAPS = PowerLowCaps()
HIGH_TCP_SPEED_CAP_M_S = 2.0  # Power High: SpeedS cap (protocol §6) [U]
HIGH_CART_ACCEL_CAP_M_S2 = 5.0  # Power High: AccelS cap (protocol §6) [U]
ROT_SPEED_MAX_RAD_S = math.radians(720.0)  # SpeedR: the fastest joint's speed [U]
ROT_ACCEL_MAX_RAD_S2 = math.radians(7200.0)  # AccelR [U]
DEFAULT_WORKSPACE_M = ((-0.7, -0.7, -0.2), (0.7, 0.7, 0.8))

_PATH_STEP_M = 0.005  # path checks sample a line at least this finely ...
_PATH_STEP_RAD = math.radians(2.0)  # ... and this finely in orientation
_PATH_SAMPLES_MAX = 4000
_BATCH_STEPS = 1000  # grid steps evaluated in one batch
_AHEAD_S = 0.1  # a Cartesian batch is computed this far ahead at most (ArmSim._run_cartesian_ahead)
_ON_GRID_S = 1e-9  # a time this close to a grid row is that row's (a tick's time is a grid time, to rounding)
_JUMP_FACTOR = 1.5  # an IK step larger than this × max speed × Δt is a jump through a singularity
_TINY = 1e-12


@dataclass
class _PathAhead:
    """Rows of a chain of lines computed past now (ArmSim._run_cartesian_ahead): the plan they belong to, their
    times and (times, q, q̇, q̈, q̈ just before)."""

    key: tuple
    times: np.ndarray
    rows: tuple


_ASCII = {
    " °": " deg",
    "°": " deg",
    "²": "^2",
    "…": "..",
    "≥": ">=",
    "≤": "<=",
    "×": "x",
    "−": "-",
    "→": "->",
    "ṡ": "ds/dt",
    ",": ";",
}


def protocol_text(text: str) -> str:
    """text as a protocol text field: ASCII without commas (docs/controller-protocol.md §1)."""
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return text.encode("ascii", "replace").decode("ascii")


class MotionRejected(Exception):
    """A motion or setting the arm refuses before doing anything; ``code`` is the protocol's error code and the
    text is ready for an ERR line (ASCII, no commas)."""

    def __init__(self, code: int, text: str) -> None:
        text = protocol_text(text)
        super().__init__(text)
        self.code = code
        self.text = text


@dataclass(frozen=True)
class ArmFault:
    """Why the arm stopped on its own: protocol error code, stop reason (protocol §2 STATUS) and clear text."""

    code: int  # 30 joint limit, 32 reach, 34 singularity (joint overspeed)
    stop_reason: str  # "LIMIT", "SINGULARITY", "ERROR"
    text: str
    t_s: float


@dataclass(frozen=True, eq=False)
class ArmState:
    """The arm at one instant, in the robot base frame (m, rad, s)."""

    t_s: float
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    qdd_rad_s2: np.ndarray
    tcp_pose: np.ndarray  # 4×4
    tcp_vel_m_s: np.ndarray  # (3,)
    tcp_omega_rad_s: np.ndarray  # (3,)
    moving: bool  # a motion is running or queued
    stopping: bool  # decelerating after stop()
    target_pose: np.ndarray  # the commanded target (4×4)
    fault: ArmFault | None


# ------------------------------------------------------------------------------------------------ linear algebra


def _solve(jac: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with jac·x = b for stacks; inf where a matrix is exactly singular."""
    try:
        return np.linalg.solve(jac, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.inf)
        for i in range(len(b)):
            try:
                out[i] = np.linalg.solve(jac[i], b[i])
            except np.linalg.LinAlgError:
                pass
        return out


# ------------------------------------------------------------------------------------------------ flange motion


class FlangeMotion:
    """MotionSource of a body mounted on the flange: its true state at any time within the arm's recent history.

    ``mount`` is the body's pose in the flange frame (Epson Tool 0), ``base_to_earth`` the robot base in ENU earth
    (identity: base z up, base x east). The state follows from the interpolated joints by exact kinematics, so ω is
    the derivative of the orientation and the acceleration the second derivative of the position.
    """

    def __init__(self, arm: ArmSim, mount: ArrayLike | None = None, base_to_earth: ArrayLike | None = None) -> None:
        self._arm = arm
        self.mount = kin.check_rigid(np.eye(4) if mount is None else mount, "mount")
        self.base_to_earth = kin.check_rigid(np.eye(4) if base_to_earth is None else base_to_earth, "base_to_earth")

    def state(self, t_s: float) -> MotionState:
        q, qd, qdd = self._arm._history.at(t_s)
        frames = kin.fk_all(q, self._arm.model)
        body = frames[6] @ self.mount
        v, acc, omega, alpha = kin.point_motion(frames, qd, qdd, body[:3, 3])
        r_e = self.base_to_earth[:3, :3]
        r_body = body[:3, :3]
        # body rates: ω_body = R_bodyᵀ ω_base (the constant base tilt drops out), likewise α
        return MotionState(
            q_wxyz=quat.from_matrix(r_e @ r_body),
            omega_body_rad_s=r_body.T @ omega,
            acc_earth_m_s2=r_e @ acc,
            pos_earth_m=r_e @ body[:3, 3] + self.base_to_earth[:3, 3],
            vel_earth_m_s=r_e @ v,
            alpha_body_rad_s2=r_body.T @ alpha,
        )


# ------------------------------------------------------------------------------------------------------------- arm


class ArmSim:
    """Motion planner of the virtual Epson C3 on its controller: settings, motion queue, stepping, faults.

    ``statement_start_s`` is the time from a motion statement's issue to the motion's start (STATEMENT_START_S: at
    a CP junction, the dip); ``power_low_caps`` what Power Low allows (PowerLowCaps); ``history_s`` how far back
    ``flange_motion`` reaches.
    """

    def __init__(
        self,
        model: C3Model | None = None,
        q0_rad: ArrayLike | None = None,
        t0_s: float = 0.0,
        dt_s: float = 0.001,
        *,
        statement_start_s: float = STATEMENT_START_S,
        power_low_caps: PowerLowCaps = POWER_LOW_CAPS,
        history_s: float = HISTORY_S,
    ) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        if not (statement_start_s >= 0 and math.isfinite(statement_start_s)):
            raise ValueError(f"statement_start_s must be >= 0, got {statement_start_s!r}")
        if not isinstance(power_low_caps, PowerLowCaps):
            raise TypeError(f"power_low_caps must be a PowerLowCaps, got {power_low_caps!r}")
        self.low_caps = power_low_caps
        self.model = model or C3Model.default()
        self.dt_s, self.statement_start_s = float(dt_s), float(statement_start_s)
        self._t0 = self._t = float(t0_s)
        self._q = self._joint_vector(READY_Q_RAD if q0_rad is None else q0_rad, "q0_rad")
        if not kin.within_limits(self._q, self.model):
            raise ValueError(f"q0_rad is outside the joint limits: {np.degrees(self._q).round(3).tolist()} deg")
        self._qd, self._qdd = np.zeros(6), np.zeros(6)
        self._history = JointHistory(history_s, self._t, self._q)
        self._motions: list[JointMotion | LinearMotion] = []
        self._stopping = False
        self._fault: ArmFault | None = None
        self._kin_cache: tuple | None = None  # (q, q̇ bytes), model, TCP pose, twist: see _state_of
        self._path_ahead: _PathAhead | None = None  # a Cartesian batch computed past now: see _run_cartesian_ahead
        self.last_stop_reason = "NONE"
        self._cmd_q = self._q.copy()
        self._cmd_pose = kin.fk(self._q, self.model)
        self.reset_settings()
        self._box = (np.array(DEFAULT_WORKSPACE_M[0]), np.array(DEFAULT_WORKSPACE_M[1]))

    # ---- settings ------------------------------------------------------------------------------------------

    def reset_settings(self) -> None:
        """What SPEL+ Motor On resets (ref. p549): Power Low and the default speeds, which are Power Low's caps
        (PowerLowCaps: SPEL+'s defaults are what Power Low limits to), and the rotation speeds.
        The tool and the workspace stay."""
        c = self.low_caps
        self._cart = (c.speeds_m_s, c.accels_m_s2, c.accels_m_s2)  # SPEED: m/s, m/s², m/s²
        self._rot = (math.radians(90.0), math.radians(900.0), math.radians(900.0))  # rad/s, rad/s², rad/s²
        self._joint = (c.speed_frac, c.accel_frac, c.accel_frac)  # SPEEDJ fractions
        self._power_high = False

    def set_cartesian_speed(self, speed_m_s: float, accel_m_s2: float, decel_m_s2: float) -> None:
        """SPEED (SpeedS, AccelS): above the power mode's caps → MotionRejected(33), never a silent clamp."""
        _positive(speed=speed_m_s, accel=accel_m_s2, decel=decel_m_s2)
        cap_v, cap_a = self.cartesian_caps()
        why = " (Power Low: the C3's default SpeedS/AccelS, SPEL+ ref. p639)" if not self._power_high else ""
        hint = "; lower it or send POWER HIGH" if not self._power_high else "; lower it"
        if speed_m_s > cap_v + _TINY:
            raise MotionRejected(
                33,
                f"speed {speed_m_s * 1e3:.1f} mm/s is above the {self._power_name()} cap of {cap_v * 1e3:.0f} mm/s{why}{hint}",
            )
        for name, value in (("acceleration", accel_m_s2), ("deceleration", decel_m_s2)):
            if value > cap_a + _TINY:
                raise MotionRejected(
                    33,
                    f"{name} {value * 1e3:.0f} mm/s² is above the {self._power_name()} cap of "
                    f"{cap_a * 1e3:.0f} mm/s²{why}{hint}",
                )
        self._cart = (float(speed_m_s), float(accel_m_s2), float(decel_m_s2))

    def set_joint_speed(self, speed_frac: float, accel_frac: float, decel_frac: float) -> None:
        """SPEEDJ (Speed, Accel) as fractions of the joint maxima, 0 < f ≤ 1; in LOW at most Power Low's caps
        (PowerLowCaps.speed_frac, accel_frac), else MotionRejected(33)."""
        _positive(speed_frac=speed_frac, accel_frac=accel_frac, decel_frac=decel_frac)
        cap_v, cap_a = self.joint_caps()
        why = " (Power Low: the C3's default Speed/Accel, SPEL+ ref. p639); lower it or send POWER HIGH"
        why = why if not self._power_high else "; lower it"
        if speed_frac > cap_v + _TINY:
            raise MotionRejected(
                33,
                f"joint speed {speed_frac * 100:.1f} % is above the {self._power_name()} cap of "
                f"{cap_v * 100:.0f} % of the joint maxima{why}",
            )
        for name, value in (("acceleration", accel_frac), ("deceleration", decel_frac)):
            if value > cap_a + _TINY:
                raise MotionRejected(
                    33,
                    f"joint {name} {value * 100:.1f} % is above the {self._power_name()} cap of "
                    f"{cap_a * 100:.0f} % of the joint maxima{why}",
                )
        self._joint = (float(speed_frac), float(accel_frac), float(decel_frac))

    def set_rotation_speed(self, speed_rad_s: float, accel_rad_s2: float, decel_rad_s2: float) -> None:
        """SpeedR/AccelR of straight lines: a line takes as long as the slower of translation and rotation needs."""
        _positive(speed=speed_rad_s, accel=accel_rad_s2, decel=decel_rad_s2)
        if speed_rad_s > ROT_SPEED_MAX_RAD_S + _TINY or max(accel_rad_s2, decel_rad_s2) > ROT_ACCEL_MAX_RAD_S2 + _TINY:
            raise MotionRejected(
                33,
                f"rotation speed/acceleration above {math.degrees(ROT_SPEED_MAX_RAD_S):.0f} °/s, "
                f"{math.degrees(ROT_ACCEL_MAX_RAD_S2):.0f} °/s²; lower them",
            )
        self._rot = (float(speed_rad_s), float(accel_rad_s2), float(decel_rad_s2))

    def set_power(self, high: bool) -> None:
        """Power High/Low. Settings above the new mode's caps run clamped to them, as the controller does (SPEL+ ref.
        p639); the controller program avoids that state (POWER,LOW restores the defaults, docs/controller-protocol.md
        §6)."""
        self._power_high = bool(high)

    def cartesian_caps(self) -> tuple[float, float]:
        """(SpeedS m/s, AccelS m/s²) the power mode allows."""
        if self._power_high:
            return HIGH_TCP_SPEED_CAP_M_S, HIGH_CART_ACCEL_CAP_M_S2
        return self.low_caps.speeds_m_s, self.low_caps.accels_m_s2

    def joint_caps(self) -> tuple[float, float]:
        """(Speed, Accel) fractions of the joint maxima the power mode allows."""
        return (1.0, 1.0) if self._power_high else (self.low_caps.speed_frac, self.low_caps.accel_frac)

    def tcp_cap_m_s(self) -> float:
        """The TCP speed cap of point-to-point motions: Power Low "below 250 mm/sec" (ref. p639)."""
        return HIGH_TCP_SPEED_CAP_M_S if self._power_high else self.low_caps.tcp_m_s

    def set_tool(self, offset_m: ArrayLike) -> None:
        """TCP offset from the flange (flange frame, no rotation); only at rest."""
        offset = _vector3(offset_m, "offset_m")
        if self._motions:
            raise MotionRejected(24, "the tool cannot change while the arm moves; wait until it is at rest")
        tool = np.eye(4)
        tool[:3, 3] = offset
        self.model = self.model.with_tool(tool)
        self._cmd_pose = kin.fk(self._cmd_q, self.model)

    def set_workspace(self, lo_m: ArrayLike, hi_m: ArrayLike) -> None:
        """The box (base frame) every target, and every straight path, of the TCP must stay in."""
        lo, hi = _vector3(lo_m, "lo_m"), _vector3(hi_m, "hi_m")
        if np.any(lo >= hi):
            raise ValueError(f"workspace: every lower bound must be below its upper bound, got {lo} and {hi}")
        self._box = (lo, hi)

    @property
    def power_high(self) -> bool:
        return self._power_high

    def _power_name(self) -> str:
        return "HIGH" if self._power_high else "LOW"

    def _cart_limits(self) -> tuple[float, float, float]:
        cap_v, cap_a = self.cartesian_caps()
        v, a, d = self._cart
        return min(v, cap_v), min(a, cap_a), min(d, cap_a)

    def _joint_fracs(self) -> tuple[float, float, float]:
        (cap_v, cap_a), (v, a, d) = self.joint_caps(), self._joint
        return min(v, cap_v), min(a, cap_a), min(d, cap_a)

    # ---- motions -------------------------------------------------------------------------------------------

    def go_joints(self, q_rad: ArrayLike, cp: bool = False) -> None:
        """GOJ: point-to-point to a joint vector (synchronised joints, trapezoid at the SPEEDJ settings).

        cp: SPEL+ ``Go … CP``: a following joint motion blends in when this one starts to decelerate ("no full stop
        between two PTP motions", ref. p250), unless the target is near the wrist singularity (not blended, as for
        lines) or the next one turns Δq by more than 90°. Joint streaming (VELJ) chains such segments."""
        self._check_can_accept()
        q = self._joint_vector(q_rad, "q_rad")
        self._check_joint_target(q)
        self._queue_ptp(q, kin.fk(q, self.model), blend_out=bool(cp) and abs(q[4]) >= WRIST_NEAR_SINGULAR_RAD)

    def go_pose(self, T_tcp: ArrayLike, flags: str | None = None) -> None:
        """GO: point-to-point to a TCP pose; flags such as "/R/A/NF" select the IK branch, None the nearest one."""
        self._check_can_accept()
        pose = kin.check_rigid(T_tcp, "T_tcp")
        q = self._solve_pose(pose, flags)
        self._check_joint_target(q)
        self._queue_ptp(q, pose)

    def move_linear(self, T_tcp: ArrayLike, cp: bool = False, rot: bool | None = None) -> None:
        """MOVE: straight line from the commanded target at the SPEED settings, orientation slerped; CP blends.

        ``rot`` is SPEL+ Move's ROT: True, the rotation's SpeedR/AccelR set the line's timing (rotation-led), False
        the translation's SpeedS/AccelS (the rotation follows); None, the slower of the two sets each rate.
        """
        self._check_can_accept()
        pose = kin.check_rigid(T_tcp, "T_tcp")
        p0, r0 = self._cmd_pose[:3, 3].copy(), self._cmd_pose[:3, :3].copy()
        dp, phi = pose[:3, 3] - p0, Rotation.from_matrix(r0.T @ pose[:3, :3]).as_rotvec()
        length, angle = float(np.linalg.norm(dp)), float(np.linalg.norm(phi))
        if length < 1e-9 and angle < 1e-9:
            self._cmd_pose = pose.copy()
            return
        self._check_box(p0, "the path's start (the commanded target)")
        self._check_box(pose[:3, 3], "the target")
        q_end = self._check_line(p0, dp, r0, phi)
        if rot is not None and (angle if rot else length) < 1e-9:
            raise MotionRejected(
                33, "a rotation-led line needs a change of orientation" if rot else "a line without ROT must translate"
            )  # SPEL+ Move: ROT without an orientation change, or an orientation-only change without ROT (p551)
        v, a, d = self._line_rates(length, angle, rot)
        profile = trapezoid(v, a, d)
        motion = LinearMotion(p0, dp, r0, phi, profile, d, 0.0, bool(cp) and abs(q_end[4]) >= WRIST_NEAR_SINGULAR_RAD)
        self._enqueue(motion, profile)
        self._cmd_q, self._cmd_pose = q_end, pose.copy()

    def sweep(self, joint: int, rate_rad_s: float, angle_rad: float) -> tuple[float, float]:
        """SWEEP: turn one joint (1..6) through angle_rad; returns [t_start, t_end] of the constant-rate part.

        The angle's sign gives the sense and |rate_rad_s| the rate; the ramps at the SPEEDJ accelerations lie
        outside [t_start, t_end], within the angle.
        """
        self._check_can_accept()
        j, w, angle = self._sweep_arguments(joint, rate_rad_s, angle_rad)
        _, fa, fd = self._joint_fracs()
        acc, dec = fa * self.model.joint_accel_max_rad_s2[j], fd * self.model.joint_accel_max_rad_s2[j]
        # the ramps need w²/(2a) + w²/(2d) of the angle
        need = w * w * (0.5 / acc + 0.5 / dec)
        if abs(angle) < need:
            raise MotionRejected(
                33,
                f"J{j + 1} sweep of {math.degrees(abs(angle)):.2f}° is too short for its ramps "
                f"at {math.degrees(w):.2f} °/s (needs ≥ {math.degrees(need):.2f}°); lower the "
                "rate, raise the SPEEDJ accelerations, or sweep further",
            )
        dq = np.zeros(6)
        dq[j] = angle
        q_end = self._cmd_q + dq
        self._check_joint_target(q_end)
        self._check_sweep_tcp_speed(dq, w / abs(angle), j)
        profile = trapezoid(w / abs(angle), acc / abs(angle), dec / abs(angle))
        motion = JointMotion(self._cmd_q.copy(), dq, profile, dec / abs(angle), 0.0)
        self._enqueue(motion, profile)
        self._cmd_q, self._cmd_pose = q_end, kin.fk(q_end, self.model)
        t0 = motion.profile.t0_s
        return t0 + float(profile.tau_s[1]), t0 + float(profile.tau_s[2])

    def queue_free(self) -> bool:
        """True when a motion may be queued: none is waiting behind the running one (one-segment look-ahead)."""
        return all(m.t_take_s <= self._t + _TINY for m in self._motions)

    def segment_due(self, t_s: float, lead_s: float = 0.0) -> bool:
        """True when a SPEL+ program would now issue its next motion statement: the queue is free and the last motion
        starts to decelerate (CP line) or ends (anything else) by t_s + lead_s. A caller that polls every P seconds
        passes lead_s = P, so that a segment it queues is waiting when the deceleration begins (no extra dip)."""
        if not self.queue_free():
            return False
        return not self._motions or self.next_issue_time() <= float(t_s) + lead_s + _TINY

    def next_issue_time(self) -> float:
        """When a motion statement queued now is issued: at once when the arm is at rest, else when the last motion's
        statement returns (a CP line as its deceleration starts, SPEL+ ref. p250; anything else at its end)."""
        t_next = self.tail_return_time()
        return self._t if t_next is None else max(self._t, t_next)

    def tail_return_time(self) -> float | None:
        """When the last queued motion's statement returns (a CP line as its deceleration starts, anything else at
        its end), which may be past; None when nothing is queued."""
        if not self._motions:
            return None
        tail = self._motions[-1]
        return tail.profile.t_decel_s if tail.blend_out else tail.profile.t_end_s

    def stop(self, reason: str = "CMD") -> None:
        """Decelerate to rest along the current path as one motion; drop the queued motion.

        In a CP blend the older line keeps braking at its deceleration while the newer one holds its path speed ṡ,
        then brakes in turn (``_brake_in_turn``): the superposed path decelerates at one line's deceleration, never
        at the sum, and every line that has started keeps its place in the sum, so the path cannot jump back.
        """
        self.last_stop_reason = reason
        self._path_ahead = None
        t = self._t
        started = [m for m in self._motions if m.profile.t0_s <= t + _TINY]
        running = [m for m in started if m.profile.t_end_s > t + _TINY]
        self._motions = started if running else []
        self._stopping = bool(running)
        if not running:
            self._cmd_q, self._cmd_pose = self._q.copy(), kin.fk(self._q, self.model)
            return
        self._brake_in_turn(running, t)
        if started[0].is_linear:
            self._cmd_pose = chain_end_pose(started)
        else:  # where the superposed joint motions come to rest (every s at its s_end)
            self._cmd_q = started[0].q0 + sum(m.profile.s_end * m.dq for m in started)
            self._cmd_pose = kin.fk(self._cmd_q, self.model)
        self._restart_knot(started)

    @staticmethod
    def _brake_in_turn(running: list, t_s: float) -> None:
        """Cut the running motions' profiles at t_s, oldest first: each holds ṡ until the older ones are at rest,
        then falls at its own deceleration; a hold is shortened so that no motion passes its planned end s_end.

        A newer line of a blend is still in its ramp when the older one ends (``_schedule``), so its held ṡ is below
        the plan's and the shortening is only a guard. With ṡ_k held, the TCP decelerates at d_k·|Δp_k| of the one
        braking line (rotation likewise), and, the lines of a blend turning by at most 90°, its speed falls.
        """
        t_rest = t_s
        for m in running:
            s, v, _ = (float(x[0]) for x in m.profile.at(np.array([t_s])))
            # s + ṡ·hold + ṡ²/(2d) ≤ s_end
            room = (m.profile.s_end - s - v * v / (2.0 * m.decel)) / v if v > 0.0 else 0.0
            m.profile = m.profile.stopped(t_s, m.decel, min(t_rest - t_s, max(room, 0.0)))
            m.t_take_s = t_s
            t_rest = max(t_rest, m.profile.t_end_s)

    def _restart_knot(self, motions: list) -> None:
        """The knot at now keeps q̈ from before a change of plan; from now on q̈ is the new plan's (the history's
        quintic to the next knot needs it, or the acceleration of the first millisecond of a stop is wrong)."""
        t = np.array([self._t])
        if motions[0].is_linear:
            frames = kin.fk_all(self._q[None], self.model)
            _, _, xi_dot = chain_motion(motions, t)
            _, bias_a, _, bias_alpha = kin.point_motion(frames, self._qd[None], np.zeros((1, 6)), frames[:, 7, :3, 3])
            # q̈ = J⁻¹(ξ̇ − J̇q̇)
            qdd = _solve(kin.jacobian_from_frames(frames), xi_dot[:, 0] - np.hstack([bias_a, bias_alpha]))[0]
        else:
            qdd = chain_joints(motions, t)[2][0]
        if np.all(np.isfinite(qdd)):
            self._qdd = qdd
            self._history.set_last_acceleration(self._t, qdd)

    def halt(self) -> None:
        """Immediate stop (motors off): the velocity goes to zero at once, the queue is dropped."""
        self._motions, self._stopping, self._path_ahead = [], False, None
        self._qd, self._qdd = np.zeros(6), np.zeros(6)
        self._history.append(np.array([self._t]), self._q[None], self._qd[None], self._qdd[None])
        self._cmd_q, self._cmd_pose = self._q.copy(), kin.fk(self._q, self.model)

    def clear_fault(self) -> None:
        """Forget the fault (RESET); the arm is at rest after one."""
        self._fault = None

    def commanded_target(self) -> np.ndarray:
        """The last accepted motion's end pose (4×4): what SPEL+ chains CP moves from — never the measured pose."""
        return self._cmd_pose.copy()

    def commanded_joints(self) -> np.ndarray:
        """The joints at the end of the last accepted motion."""
        return self._cmd_q.copy()

    def joints_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at a past time within the history (e.g. for a motion log at exact 10 ms ticks)."""
        return self._history.at(float(t_s))

    def state_at(self, t_s: float) -> ArmState:
        """The state at a past time within the history (joints interpolated; flags and targets are the current)."""
        q, qd, qdd = self._history.at(float(t_s))
        return self._state_of(float(t_s), q, qd, qdd)

    def history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kept knots: times (N,), q, q̇, q̈ (N,6 each), oldest first."""
        return self._history.knots()

    def flange_motion(self, mount: ArrayLike | None = None, base_to_earth: ArrayLike | None = None) -> FlangeMotion:
        """MotionSource of a body on the flange (mount: body pose in the flange frame) in ENU earth."""
        return FlangeMotion(self, mount, base_to_earth)

    @property
    def state(self) -> ArmState:
        """The arm now (after the last ``advance``)."""
        return self._state_of(self._t, self._q, self._qd, self._qdd)

    @property
    def moving(self) -> bool:
        """``state.moving`` without the kinematics: a motion is running or queued."""
        return bool(self._motions)

    @property
    def fault(self) -> ArmFault | None:
        """``state.fault`` without the kinematics."""
        return self._fault

    def _state_of(self, t_s: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> ArmState:
        # The TCP pose and twist depend on q, q̇ and the model only; the controller's tasks and the monitor ask for
        # the state several times between two steps of the arm, so the kinematics of the last (q, q̇) are kept.
        key = (q.tobytes(), qd.tobytes())
        cached = self._kin_cache
        if cached is None or cached[0] != key or cached[1] is not self.model:
            frames = kin.fk_all(q, self.model)
            cached = self._kin_cache = (key, self.model, frames[7].copy(), kin.jacobian_from_frames(frames) @ qd)
        tcp, twist = cached[2], cached[3]
        return ArmState(
            t_s,
            q.copy(),
            qd.copy(),
            qdd.copy(),
            tcp.copy(),
            twist[:3].copy(),
            twist[3:].copy(),
            bool(self._motions),
            self._stopping,
            self._cmd_pose.copy(),
            self._fault,
        )

    # ---- acceptance ----------------------------------------------------------------------------------------

    def _check_can_accept(self) -> None:
        if self._fault is not None:
            raise MotionRejected(21, f"the arm stopped on a fault ({self._fault.text}); clear it (RESET) first")
        if self._stopping:
            raise MotionRejected(24, "the arm is stopping: wait until it is at rest")
        if not self.queue_free():
            raise MotionRejected(22, "busy: a motion is already queued behind the running one")

    def _check_joint_target(self, q: np.ndarray) -> None:
        """Joint limits (30), then the TCP against the workspace box (31)."""
        m = self.model
        bad = [i for i in range(6) if not m.q_min[i] - 1e-12 <= q[i] <= m.q_max[i] + 1e-12]
        if bad:
            raise MotionRejected(
                30,
                "target outside the joint limits: "
                + "; ".join(
                    f"J{i + 1} = {math.degrees(q[i]):.2f}° (limits {math.degrees(m.q_min[i]):.0f}°…"
                    f"{math.degrees(m.q_max[i]):.0f}°)"
                    for i in bad
                ),
            )
        self._check_box(kin.fk(q, m)[:3, 3], "the target")

    def _check_box(self, p: np.ndarray, what: str) -> None:
        lo, hi = self._box
        if np.any(p < lo - 1e-9) or np.any(p > hi + 1e-9):
            raise MotionRejected(
                31,
                f"{what} ({_mm(p)} mm) is outside the workspace "
                f"box {(lo * 1e3).round(1).tolist()}…{(hi * 1e3).round(1).tolist()} mm",
            )

    def _solve_pose(self, pose: np.ndarray, flags: str | None) -> np.ndarray:
        """IK for GO: the nearest in-limit branch, or the one the flags name; 32 unreachable, 30 out of limits."""
        _, reach = kin.ik_branches(pose, self.model, q_hint=self._cmd_q)
        if not reach.any():
            raise MotionRejected(
                32,
                f"target ({_mm(pose[:3, 3])} mm) is out of reach: "
                "no inverse kinematics solution; bring it closer to the arm",
            )
        if flags is None:
            try:
                return kin.ik_nearest(pose, self._cmd_q, self.model).q_rad
            except KinematicsError as exc:
                raise MotionRejected(30, str(exc)) from None
        want = kin.parse_flags(flags.upper())
        every = kin.ik_all(pose, self.model, include_out_of_limits=True)
        if not any(kin.flags_match(s.flags, want, turns=False) for s in every):
            raise MotionRejected(32, f"target has no inverse kinematics solution with the flags {flags}")
        fits = [
            s
            for s in kin.ik_all(pose, self.model, include_out_of_limits=True, all_turns=True)
            if s.within_limits and kin.flags_match(s.flags, want, turns=True)
        ]
        if not fits:
            raise MotionRejected(30, f"target with the flags {flags} is reachable only outside the joint limits")
        return min(fits, key=lambda s: float(np.linalg.norm(s.q_rad - self._cmd_q))).q_rad

    def _track_ik(self, poses: np.ndarray, q_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint path through TCP poses (N,4,4) continuing from q_start: the branch nearest q_start, unwrapped."""
        qb, reach = kin.ik_branches(poses, self.model, q_hint=q_start)
        first = qb[0] + 2.0 * np.pi * np.round((q_start - qb[0]) / (2.0 * np.pi))
        dist = np.where(reach[0], np.linalg.norm(first - q_start, axis=1), np.inf)
        b = int(np.argmin(dist))
        q = np.unwrap(np.vstack([q_start, qb[:, b]]), axis=0)[1:]
        return q, reach[:, b]

    def _check_line(self, p0: np.ndarray, dp: np.ndarray, r0: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Reach (32), joint limits (30) and the wrist singularity (34) along a line; returns the end joints."""
        n = max(8, math.ceil(np.linalg.norm(dp) / _PATH_STEP_M), math.ceil(np.linalg.norm(phi) / _PATH_STEP_RAD))
        s = np.linspace(0.0, 1.0, min(n, _PATH_SAMPLES_MAX) + 1)
        q, reach = self._track_ik(line_poses(p0, dp, r0, phi, s), self._cmd_q)
        where = lambda i: f"at {s[i] * 100:.0f} % of the path ({_mm(p0 + s[i] * dp)} mm)"
        if not reach.all():
            raise MotionRejected(
                32,
                f"the straight path leaves the arm's reach {where(int(np.argmin(reach)))}; "
                "go there point to point (GO) or split the path",
            )
        inside = kin.within_limits(q, self.model)
        if not inside.all():
            i = int(np.argmin(inside))
            j = int(np.argmin(kin.limit_margin(q[i], self.model)))
            raise MotionRejected(
                30,
                f"the straight path takes J{j + 1} outside its limits {where(i)} "
                f"(J{j + 1} = {math.degrees(q[i, j]):.1f}°)",
            )
        closest = self._closest_to_wrist_singularity(p0, dp, r0, phi, s, q)
        if closest < WRIST_SINGULAR_RAD:
            raise MotionRejected(
                34,
                f"the straight path passes through the wrist singularity (|J5| down to "
                f"{math.degrees(closest):.2f}°, J4 and J6 aligned); approach it point to point "
                "(GO) or keep |J5| above 5°",
            )
        return q[-1]

    def _closest_to_wrist_singularity(self, p0, dp, r0, phi, s, q) -> float:
        """min |q5| along the line: the sampled minimum, refined twice on a finer grid around it."""
        best = float(np.min(np.abs(q[:, 4])))
        i = int(np.argmin(np.abs(q[:, 4])))
        if best > 3.0 * WRIST_NEAR_SINGULAR_RAD:
            return best
        for _ in range(2):
            lo, hi = max(i - 1, 0), min(i + 1, len(s) - 1)
            q_ref, s = q[lo], np.linspace(s[lo], s[hi], 41)
            q, _ = self._track_ik(line_poses(p0, dp, r0, phi, s), q_ref)
            i = int(np.argmin(np.abs(q[:, 4])))
            best = min(best, float(abs(q[i, 4])))
        return best

    def _line_rates(self, length: float, angle: float, rot: bool | None = None) -> tuple[float, float, float]:
        """(ds/dt, d²s/dt² accel, decel) of a line: the slower of translation (SPEED) and rotation sets each, or the
        one ``rot`` names (move_linear)."""
        rates = []
        if length > 1e-9 and rot is not True:
            rates.append(tuple(x / length for x in self._cart_limits()))
        if angle > 1e-9 and rot is not False:
            rates.append(tuple(x / angle for x in self._rot))
        return tuple(min(r[k] for r in rates) for k in range(3))

    def _queue_ptp(self, q: np.ndarray, pose: np.ndarray, blend_out: bool = False) -> None:
        """Synchronised joint motion from the commanded joints: every joint within its SPEEDJ speed and accels."""
        dq = q - self._cmd_q
        if float(np.max(np.abs(dq))) < 1e-12:
            self._cmd_pose = pose.copy()
            return
        m, (fv, fa, fd) = self.model, self._joint_fracs()
        moving = np.abs(dq) > 1e-15
        # ds/dt ≤ f·v_i/|Δq_i| for every joint i (likewise the accelerations): all joints start and end together
        rate = lambda f, lim: float(np.min(f * np.array(lim)[moving] / np.abs(dq[moving])))
        v, a = rate(fv, m.joint_speed_max_rad_s), rate(fa, m.joint_accel_max_rad_s2)
        d = rate(fd, m.joint_accel_max_rad_s2)
        # the TCP speed |J_v Δq|·ds/dt stays under the power mode's cap (2 % margin for the sampled peak)
        v = min(v, 0.98 * self.tcp_cap_m_s() / max(self._tcp_rate(self._cmd_q, dq), 1e-12))
        profile = trapezoid(v, a, d)
        self._enqueue(JointMotion(self._cmd_q.copy(), dq, profile, d, 0.0, blend_out), profile)
        self._cmd_q, self._cmd_pose = q.copy(), pose.copy()

    def _tcp_rate(self, q0: np.ndarray, dq: np.ndarray) -> float:
        """max over the path of |dp_tcp/ds| for q = q0 + s·Δq (33 samples)."""
        frames = kin.fk_all(q0 + np.linspace(0.0, 1.0, 33)[:, None] * dq, self.model)
        return float(np.max(np.linalg.norm(kin.jacobian_from_frames(frames)[:, :3, :] @ dq, axis=1)))

    def _check_sweep_tcp_speed(self, dq: np.ndarray, rate_s: float, j: int) -> None:
        cap = self.tcp_cap_m_s()
        peak = self._tcp_rate(self._cmd_q, dq) * rate_s
        if peak > cap:
            raise MotionRejected(
                33,
                f"J{j + 1} sweep would move the TCP at up to {peak * 1e3:.0f} mm/s, above the "
                f"{self._power_name()} cap of {cap * 1e3:.0f} mm/s; lower the rate"
                f"{' or use POWER HIGH' if not self._power_high else ''}",
            )

    def _sweep_arguments(self, joint: int, rate_rad_s: float, angle_rad: float) -> tuple[int, float, float]:
        if not isinstance(joint, (int, np.integer)) or not 1 <= joint <= 6:
            raise ValueError(f"joint must be 1..6, got {joint!r}")
        if not (math.isfinite(rate_rad_s) and math.isfinite(angle_rad)) or rate_rad_s == 0 or angle_rad == 0:
            raise ValueError(f"sweep needs a non-zero finite rate and angle, got {rate_rad_s!r}, {angle_rad!r}")
        if rate_rad_s < 0 < angle_rad:
            raise ValueError("a negative sweep rate with a positive angle: the angle's sign gives the sense")
        j, w = int(joint) - 1, abs(float(rate_rad_s))
        cap = self.joint_caps()[0] * self.model.joint_speed_max_rad_s[j]
        if w > cap + _TINY:
            raise MotionRejected(
                33,
                f"J{j + 1} sweep rate {math.degrees(w):.1f} °/s is above the {self._power_name()} "
                f"limit of {math.degrees(cap):.1f} °/s{'; send POWER HIGH for more' if not self._power_high else ''}",
            )
        return j, w, float(angle_rad)

    def _enqueue(self, motion: JointMotion | LinearMotion, profile: Profile) -> None:
        """Give the motion its start time (SPEL+ look-ahead rules) and queue it."""
        t_take, t_start = self._schedule(motion, profile)
        motion.profile, motion.t_take_s = profile.shifted(t_start), t_take
        self._motions.append(motion)
        self._path_ahead = None  # the plan changed (the key would say so too: this also frees the rows)

    def _schedule(self, motion, profile: Profile) -> tuple[float, float]:
        """(issued, start) times. The statement is issued when the previous one returns: a CP motion's "as
        deceleration starts" (SPEL+ ref. p250), any other at its end; the motion starts statement_start_s later.
        CP lines blend; a point-to-point motion after a CP one waits for the full stop (p250), as does anything
        after a point-to-point motion."""
        now, ss = self._t, self.statement_start_s
        t_free = max([now] + [m.profile.t_end_s for m in self._motions])  # a short blended line may end first
        if t_free <= now:
            return now, now + ss
        tail = self._motions[-1]
        returns = tail.profile.t_decel_s if tail.blend_out else t_free
        t_take = max(now, returns)
        if (motion.is_linear and tail.is_linear and blendable(tail, motion)) or (
            not motion.is_linear and not tail.is_linear and joint_blendable(tail, motion)
        ):
            # never before the ramps can end together, so the superposed speed stays ≤ the larger one
            return t_take, max(t_take + ss, tail.profile.t_end_s - profile.accel_rel_s)
        return t_take, max(t_free, t_take + ss)

    # ---- stepping ------------------------------------------------------------------------------------------

    def advance(self, t_s: float) -> None:
        """Run the plan to t_s on the grid t0 + k·dt_s (and t_s itself)."""
        t_s = float(t_s)
        if t_s < self._t - 1e-12:
            raise ValueError(f"advance: t_s = {t_s} is before the arm's time {self._t}")
        while self._t < t_s - 1e-12:
            self._prune()
            t_next, kind, chain = self._next_span(t_s)
            if kind == "idle":
                self._append(np.array([t_next]), self._q[None], np.zeros((1, 6)), np.zeros((1, 6)))
            elif kind == "joint":
                times = self._step_times(t_next, chain)
                self._append(times, *chain_joints(chain, times))
            else:
                self._run_cartesian_ahead(chain, t_next)
        self._prune()

    def _run_cartesian_ahead(self, chain: list[LinearMotion], t_next: float) -> None:
        """Run lines to t_next from a batch computed ahead, to the chain's end (at most _AHEAD_S).

        A Cartesian batch costs about the same for 1 step as for 100 (numpy's per-call overhead: 2.4 ms measured
        on the development machine), and the World advances the arm every 5 ms tick: computed a tick at a time,
        streaming took half a core and a late tick's catch-up cost as much wall time as it covered. The path of a
        chain of lines is a function of time alone until the plan changes (a motion queued, a stop, a halt), so the
        rows past t_next are kept and served to the next ticks while the chain is the same one, with the same
        profiles; any change makes a new batch from now. The rows are those of the 1 ms grid and the profiles'
        corners, as a tick's batch has them; a t_next off the grid gets its own row (computed as before). A batch
        with a fault is not kept: the ticks find the fault as before."""
        key = (
            id(self.model),
            tuple((id(m), id(m.profile), m.profile.t0_s, m.profile.t_end_s, m.profile.s_end) for m in chain),
        )
        ahead = self._path_ahead
        if ahead is None or ahead.key != key or ahead.times[-1] < t_next - MIN_KNOT_GAP_S:
            t_far = max(t_next, min(max(m.profile.t_end_s for m in chain), self._t + _AHEAD_S))
            ahead = self._path_ahead = self._cartesian_batch(chain, self._step_times(t_far, chain), key)
            if ahead is None:  # a fault on the way: a tick's batch at a time, as before
                self._run_cartesian(chain, self._step_times(t_next, chain))
                return
        first = int(np.searchsorted(ahead.times, self._t + MIN_KNOT_GAP_S, side="right"))
        if abs(t_next - float(ahead.times[-1])) <= _ON_GRID_S:
            last = len(ahead.times)
        else:
            last = int(np.searchsorted(ahead.times, t_next - MIN_KNOT_GAP_S, side="left"))
            if last < len(ahead.times) and abs(float(ahead.times[last]) - t_next) <= _ON_GRID_S:
                last += 1  # a grid row at t_next (a tick's time is one, to rounding)
        rows = [a[first:last] for a in ahead.rows]
        if last > first and abs(float(rows[0][-1]) - t_next) <= _ON_GRID_S:
            rows[0] = rows[0].copy()
            rows[0][-1] = t_next  # the arm's time is the World's, as with a tick's own batch
            self._append(*rows)
            return
        if last > first:  # the grid rows before an off-grid t_next, then that one computed on its own
            self._append(*rows)
        self._run_cartesian(chain, self._step_times(t_next, chain))

    def _cartesian_batch(self, chain: list[LinearMotion], times: np.ndarray, key) -> _PathAhead | None:
        """The rows of _run_cartesian for `times` (from now), or None if the batch has a fault."""
        rows = self._cartesian_rows(chain, times)
        if self._cartesian_fault(times, rows[1], rows[2], rows[5]) is not None:
            return None
        return _PathAhead(key, times, rows[:5])

    def _next_span(self, t_limit: float):
        """(end time, kind, motions) of the next stretch the arm runs in one way: idle, one joint motion, lines."""
        t = self._t
        started = [m for m in self._motions if m.profile.t0_s <= t + _TINY]
        if not started:
            t_next = min([t_limit] + [m.profile.t0_s for m in self._motions])
            return t_next, "idle", []
        t_cap = min(t_limit, t + _BATCH_STEPS * self.dt_s)
        linear = started[0].is_linear
        end = max(m.profile.t_end_s for m in started)
        chain = list(started)
        for m in self._motions[len(started) :]:  # the blended ones that start within this stretch
            if m.is_linear == linear and m.profile.t0_s < end:
                chain.append(m)
                end = max(end, m.profile.t_end_s)
        return min(t_cap, end), "cartesian" if linear else "joint", chain

    def _step_times(self, t_end: float, motions) -> np.ndarray:
        """Grid times after now and before t_end, the motions' profile corners among them, then t_end."""
        k0 = math.floor((self._t - self._t0) / self.dt_s + 1e-9) + 1
        k1 = math.ceil((t_end - self._t0) / self.dt_s - 1e-9) - 1
        grid = self._t0 + self.dt_s * np.arange(k0, max(k1, k0 - 1) + 1)
        corners = np.concatenate([np.append(m.profile.t0_s + m.profile.tau_s, m.profile.t_end_s) for m in motions])
        corners = corners[(corners > self._t + MIN_KNOT_GAP_S) & (corners < t_end - MIN_KNOT_GAP_S)]
        if corners.size:
            grid = grid[np.min(np.abs(grid[:, None] - corners[None, :]), axis=1) >= MIN_KNOT_GAP_S]
            grid = np.sort(np.concatenate([grid, np.unique(corners)]))
        grid = grid[(grid > self._t) & (grid < t_end - MIN_KNOT_GAP_S)]
        return np.append(grid, t_end)

    def _append(
        self, times: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, qdd_left: np.ndarray | None = None
    ) -> None:
        self._history.append(times, q, qd, qdd, qdd_left)
        self._t, self._q, self._qd, self._qdd = float(times[-1]), q[-1].copy(), qd[-1].copy(), qdd[-1].copy()

    def _cartesian_rows(self, chain: list[LinearMotion], times: np.ndarray) -> tuple:
        """(times, q, q̇, q̈, q̈ just before, reach) of lines at `times` after now: IK along the superposed path,
        q̇ = J⁻¹ξ, q̈ = J⁻¹(ξ̇ − J̇q̇)."""
        pose, xi, xi_dot = chain_motion(chain, times)  # xi_dot[:, 0] at, xi_dot[:, 1] just before each time
        q, reach = self._track_ik(pose, self._q)
        frames = kin.fk_all(q, self.model)
        jac = kin.jacobian_from_frames(frames)
        qd = _solve(jac, xi)
        qd_safe = np.where(np.isfinite(qd), qd, 0.0)
        _, bias_a, _, bias_alpha = kin.point_motion(frames, qd_safe, np.zeros_like(qd), frames[:, 7, :3, 3])
        bias = np.hstack([bias_a, bias_alpha])
        qdd, qdd_left = _solve(jac, xi_dot[:, 0] - bias), _solve(jac, xi_dot[:, 1] - bias)
        return times, q, qd, qdd, qdd_left, reach

    def _run_cartesian(self, chain: list[LinearMotion], times: np.ndarray) -> None:
        """Lines: IK along the superposed path, q̇ = J⁻¹ξ, q̈ = J⁻¹(ξ̇ − J̇q̇); a fault halts at the last good step."""
        times, q, qd, qdd, qdd_left, reach = self._cartesian_rows(chain, times)
        fault = self._cartesian_fault(times, q, qd, reach)
        if fault is None:
            self._append(times, q, qd, qdd, qdd_left)
            return
        i, self._fault = fault
        if i > 0:
            self._append(times[:i], q[:i], qd[:i], qdd[:i], qdd_left[:i])
        self._t = float(times[i])
        self.halt()

    def _cartesian_fault(self, times, q, qd, reach) -> tuple[int, ArmFault] | None:
        """The first step that leaves the reach (32), the joint limits (30) or a joint's maximum speed (34)."""
        vmax = np.array(self.model.joint_speed_max_rad_s)
        dt = np.diff(np.concatenate([[self._t], times]))
        jump = np.abs(np.diff(np.vstack([self._q, q]), axis=0)) > _JUMP_FACTOR * vmax * dt[:, None] + 1e-9
        fast = ~np.isfinite(qd) | (np.abs(np.where(np.isfinite(qd), qd, np.inf)) > vmax * (1.0 + 1e-9)) | jump
        checks = (
            (~reach, 32, "ERROR"),
            (~kin.within_limits(q, self.model), 30, "LIMIT"),
            (np.any(fast, axis=1), 34, "SINGULARITY"),
        )
        hits = [(int(np.argmax(bad)), code, reason) for bad, code, reason in checks if bad.any()]
        if not hits:
            return None
        i, code, reason = min(hits)
        t = float(times[i])
        if code == 34:
            j = int(np.argmax(np.where(fast[i], 1.0, 0.0) * np.nan_to_num(np.abs(qd[i]) / vmax, nan=1e9, posinf=1e9)))
            text = (
                f"J{j + 1} would exceed its maximum speed {math.degrees(vmax[j]):.0f} °/s at t = {t:.3f} s "
                f"(|J5| = {math.degrees(abs(q[i, 4])):.2f}°): the path runs too close to a singularity; servo off"
            )
        elif code == 30:
            text = f"a joint reached its limit at t = {t:.3f} s during a blended path; servo off"
        else:
            text = f"the blended path left the arm's reach at t = {t:.3f} s; servo off"
        return i, ArmFault(code, reason, protocol_text(text), t)

    def _prune(self) -> None:
        """Drop finished motions; after a stop, the rest pose becomes the commanded target.

        A blended chain is a sum from its first motion's start, so a motion may leave it only from the front and
        only if it ran to its end (s = 1: the next one starts where it ended). A motion cut short by a stop keeps
        its place, with its shortened displacement, until the whole chain is at rest; dropping it earlier would
        make the commanded path jump back by what it did not travel.
        """
        before = bool(self._motions)
        done = [m.profile.t_end_s <= self._t + _TINY for m in self._motions]
        if all(done):
            self._motions = []
        else:
            while len(self._motions) > 1 and done[0] and self._motions[0].profile.s_end >= 1.0 - 1e-12:
                self._motions.pop(0)
                done.pop(0)
        if before and not self._motions and self._stopping:
            self._stopping = False
            self._cmd_q = self._q.copy()
            self._cmd_pose = kin.fk(self._q, self.model)

    @staticmethod
    def _joint_vector(q: ArrayLike, name: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be 6 finite joint angles (rad), got {q!r}")
        return q.copy()


# --------------------------------------------------------------------------------------------------------- helpers


def _mm(p: np.ndarray) -> str:
    return " ".join(f"{v * 1e3:.1f}" for v in p)


def _positive(**values: float) -> None:
    for name, value in values.items():
        try:
            ok = math.isfinite(float(value)) and float(value) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _vector3(value: ArrayLike, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers (m), got {value!r}")
    return v
