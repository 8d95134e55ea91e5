"""Epson C3 (C3-A601S) arm model: DH table, limits, forward/inverse kinematics, Jacobian, singularities, SPEL+ XYZUVW.

Frames (docs/kinematics.md has the figures' worth of detail):
- the *robot frame* is Epson's robot coordinate system: z up along the J1 axis, the arm pointing along +y at
  all-zero joints, origin on the J1 axis at ``origin_height_m`` above the base mounting face;
- the *flange frame* is Epson's Tool 0: origin at the flange face centre, z out of the flange, and at all-zero
  joints x = robot z, y = robot x (SPEL+ reference, TLSet);
- the *TCP* is the flange frame times ``C3Model.tcp_in_flange`` (identity by default, so TCP = flange).

Joint angles are Epson's (sign and zero of the controller's JA/Where), in rad. Inside: m, rad. Only
``pose_to_xyzuvw``/``xyzuvw_to_pose`` speak SPEL+'s mm and degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "KinematicsError",
    "C3Model",
    "ConfigFlags",
    "IkSolution",
    "SingularityMeasures",
    "singularity_distances",
    "fk",
    "fk_all",
    "jacobian",
    "jacobian_from_frames",
    "point_motion",
    "cross",
    "check_rigid",
    "ik_branches",
    "ik_all",
    "ik_nearest",
    "configuration_flags",
    "parse_flags",
    "flags_match",
    "wrist_centre",
    "singularity_measures",
    "within_limits",
    "limit_margin",
    "pose_to_xyzuvw",
    "xyzuvw_to_pose",
]


class KinematicsError(ValueError):
    """A target the arm cannot take: out of reach, or reachable only outside the joint limits."""


# Standard DH (reference §1.2): A_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i), θ_i = s_i·q_i + θ0_i, q = Epson's joint
# angles. The signs s_i make +q_i turn about the URDF/Epson joint axes (tests check this against the EXP URDF).
JOINT_SIGNS = np.array([1.0, -1.0, -1.0, -1.0, -1.0, -1.0])
THETA_OFFSETS_RAD = np.array([0.0, -math.pi / 2, math.pi, 0.0, 0.0, 0.0])
ALPHAS_RAD = np.array([-math.pi / 2, 0.0, math.pi / 2, -math.pi / 2, math.pi / 2, 0.0])
_COS_ALPHA = np.round(np.cos(ALPHAS_RAD))  # exactly 0/±1, so the chain carries no 6e-17 residues
_SIN_ALPHA = np.round(np.sin(ALPHAS_RAD))

# The flange frame (Epson Tool 0) is DH frame 6 turned by π about its z (DH6 → URDF tool0 is Rz(-π/2),
# URDF tool0 → Epson Tool 0 another Rz(-π/2)).
_FLANGE_FROM_DH6 = np.diag([-1.0, -1.0, 1.0, 1.0])

ACCEL_RAMP_S = 0.2
"""Assumed time from standstill to full joint speed; no public source gives C3 acceleration limits [U]."""

_WRIST_SINGULAR_SIN = 1e-10  # below this |sin q5| the q4/q6 split is chosen, not solved (residual ≤ π·1e-10)
_SHOULDER_SINGULAR_M = 1e-12  # wrist centre this close to the J1 axis: q1 is chosen, not solved
_REACH_TOL = 1e-12
_LIMIT_TOL_RAD = 1e-12


def _radians(*deg: float) -> tuple[float, ...]:
    return tuple(math.radians(d) for d in deg)


_SPEED_MAX = _radians(450, 450, 514, 553, 553, 720)
_IDENTITY4 = tuple(tuple(float(i == j) for j in range(4)) for i in range(4))


@dataclass(frozen=True)
class C3Model:
    """Geometry, joint limits and speeds of a C3-A601S; every field is SI with its unit in its name.

    Defaults: link lengths from the EXP URDF (reference §1.1), limits and speeds from the Epson C3 manual as quoted
    by that URDF, accelerations an assumption (``ACCEL_RAMP_S``). Build variants with ``dataclasses.replace`` or
    ``with_tool``.
    """

    d1_m: float = 0.320  # J2 axis above the base mounting face (0.1965 + 0.1235)
    a1_m: float = 0.100  # J1 axis to J2 axis, horizontal
    a2_m: float = 0.250  # J2 axis to J3 axis (upper arm)
    d4_m: float = 0.250  # J3 axis to the wrist centre (forearm)
    d6_m: float = 0.065  # wrist centre to the flange face (0.060 + 0.005); BUAA says 0.0595 [U]
    origin_height_m: float = 0.0  # robot-frame origin above the mounting face [U: Epson's choice unconfirmed]
    joint_min_rad: tuple[float, ...] = _radians(-170, -160, -51, -200, -135, -360)
    joint_max_rad: tuple[float, ...] = _radians(170, 65, 225, 200, 135, 360)
    joint_speed_max_rad_s: tuple[float, ...] = _SPEED_MAX
    joint_accel_max_rad_s2: tuple[float, ...] = tuple(v / ACCEL_RAMP_S for v in _SPEED_MAX)
    tcp_in_flange: tuple[tuple[float, ...], ...] = _IDENTITY4  # 4×4 TCP pose in the flange frame, metres

    def __post_init__(self) -> None:
        for name in ("joint_min_rad", "joint_max_rad", "joint_speed_max_rad_s", "joint_accel_max_rad_s2"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"C3Model.{name} needs 6 values (one per joint), got {len(getattr(self, name))}")
        if any(lo >= hi for lo, hi in zip(self.joint_min_rad, self.joint_max_rad)):
            raise ValueError("C3Model: every joint_min_rad must be below its joint_max_rad")
        if min(self.a1_m, self.a2_m, self.d4_m, self.d6_m, self.d1_m) < 0.0:
            raise ValueError("C3Model: link lengths must not be negative")
        check_rigid(self.tcp_in_flange, "C3Model.tcp_in_flange")

    @classmethod
    def default(cls) -> C3Model:
        """The C3-A601S as the reference describes it, TCP at the flange."""
        return cls()

    def with_tool(self, tcp_in_flange: ArrayLike) -> C3Model:
        """This model with another TCP: a 4×4 pose in the flange frame (metres), e.g. ``xyzuvw_to_pose(...)``."""
        tool = check_rigid(tcp_in_flange, "tcp_in_flange")
        return replace(self, tcp_in_flange=tuple(tuple(float(v) for v in row) for row in tool))

    def dh_table(self) -> np.ndarray:
        """Rows i = 1..6: (d_m, a_m, alpha_rad, theta_offset_rad); θ_i = JOINT_SIGNS[i]·q_i + theta_offset."""
        return np.column_stack([self._d, self._a, ALPHAS_RAD, THETA_OFFSETS_RAD])

    @cached_property
    def _d(self) -> np.ndarray:
        return np.array([self.d1_m, 0.0, 0.0, self.d4_m, 0.0, self.d6_m])

    @cached_property
    def _a(self) -> np.ndarray:
        return np.array([self.a1_m, self.a2_m, 0.0, 0.0, 0.0, 0.0])

    @cached_property
    def q_min(self) -> np.ndarray:
        """joint_min_rad as an array."""
        return np.array(self.joint_min_rad)

    @cached_property
    def q_max(self) -> np.ndarray:
        """joint_max_rad as an array."""
        return np.array(self.joint_max_rad)

    @cached_property
    def tool(self) -> np.ndarray:
        """tcp_in_flange as a 4×4 array."""
        return np.array(self.tcp_in_flange, dtype=float)

    @cached_property
    def tool_inv(self) -> np.ndarray:
        """Inverse of ``tool``."""
        return _inv_rigid(self.tool)

    @cached_property
    def dh0_in_robot(self) -> np.ndarray:
        """Pose of DH frame 0 (= URDF base_link: x along the arm at q1 = 0) in the robot frame: Rz(+90°), lowered."""
        m = np.array([[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        m[2, 3] = -self.origin_height_m
        return m


# --------------------------------------------------------------------------------------------------- small helpers


def check_rigid(t: ArrayLike, what: str) -> np.ndarray:
    """t as a float array, or a ValueError naming `what` unless it is a 4×4 homogeneous transform with an
    orthonormal, right-handed rotation."""
    t = np.asarray(t, dtype=float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"{what} must be a finite 4×4 homogeneous transform, got shape {t.shape}")
    r = t[:3, :3]
    if not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(r.T @ r, np.eye(3), atol=1e-6):
        raise ValueError(f"{what} is not a rigid transform (rotation not orthonormal or bottom row not 0 0 0 1)")
    if np.linalg.det(r) < 0.0:
        raise ValueError(f"{what} has a reflection (det R < 0), not a rotation")
    return t


def _inv_rigid(t: np.ndarray) -> np.ndarray:
    """Inverse of (a stack of) rigid transforms: [Rᵀ, -Rᵀp]."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped into (-π, π]."""
    return math.pi - np.mod(math.pi - np.asarray(angle, dtype=float), 2.0 * math.pi)


def _dh_links(theta: np.ndarray, model: C3Model, joints: slice) -> np.ndarray:
    """DH link transforms A_i for the joints in ``joints``; theta has shape (..., n). Returns (..., n, 4, 4)."""
    d, a = model._d[joints], model._a[joints]
    ca, sa = _COS_ALPHA[joints], _SIN_ALPHA[joints]
    ct, st = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (4, 4))
    # A = Rz(θ) Tz(d) Tx(a) Rx(α)
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2], out[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa, ca, d
    out[..., 3, 3] = 1.0
    return out


_DEFAULT_MODEL = C3Model()


def _model(model: C3Model | None) -> C3Model:
    return _DEFAULT_MODEL if model is None else model


def _joint_array(q: ArrayLike) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ValueError(f"joint vector(s) must have 6 values in the last axis, got shape {q.shape}")
    return q


# ------------------------------------------------------------------------------------------------ forward kinematics


def fk_all(q: ArrayLike, model: C3Model | None = None) -> np.ndarray:
    """Frames along the arm in the robot frame, shape (..., 8, 4, 4) for q of shape (..., 6).

    Index i = 0..5 is DH frame i, whose z is the axis of joint i+1 (+q turns about JOINT_SIGNS[i]·z); origins:
    0 on the J1 axis at the mounting face, 1 on the J2 axis, 2 and 3 on the J3 axis, 4 and 5 at the wrist centre.
    Index 6 is the flange frame (Epson Tool 0), 7 the TCP.
    """
    m = _model(model)
    q = _joint_array(q)
    links = _dh_links(JOINT_SIGNS * q + THETA_OFFSETS_RAD, m, slice(0, 6))
    frames = [np.broadcast_to(m.dh0_in_robot, q.shape[:-1] + (4, 4))]
    for i in range(6):
        frames.append(frames[-1] @ links[..., i, :, :])
    flange = frames[6] @ _FLANGE_FROM_DH6
    return np.stack(frames[:6] + [flange, flange @ m.tool], axis=-3)


def fk(q: ArrayLike, model: C3Model | None = None) -> np.ndarray:
    """TCP pose in the robot frame, 4×4 (or (..., 4, 4) for q of shape (..., 6)); the flange with the default tool."""
    return fk_all(q, model)[..., 7, :, :]


def wrist_centre(q: ArrayLike, model: C3Model | None = None) -> np.ndarray:
    """Wrist centre (J4/J5/J6 axes' intersection) in the robot frame, m."""
    return fk_all(q, model)[..., 4, :3, 3]


def jacobian(q: ArrayLike, model: C3Model | None = None) -> np.ndarray:
    """Geometric Jacobian (6×6, or (..., 6, 6) for q of shape (..., 6)): rows 0-2 TCP linear velocity, rows 3-5
    angular velocity, both in the robot frame. Column i is the twist of joint i at unit rate (``jacobian_from_frames``).
    """
    return jacobian_from_frames(fk_all(q, model))


def jacobian_from_frames(frames: np.ndarray) -> np.ndarray:
    """The geometric Jacobian (..., 6, 6) at the TCP of ``fk_all`` frames (for a caller that has them already).

    Column i is [z_i × (p_tcp - o_i); z_i] with z_i the joint's +q axis and o_i its origin.
    """
    z = frames[..., :6, :3, 2] * JOINT_SIGNS[:, None]
    lever = frames[..., 7:8, :3, 3] - frames[..., :6, :3, 3]
    jac = np.zeros(frames.shape[:-3] + (6, 6))
    jac[..., :3, :] = np.swapaxes(cross(z, lever), -1, -2)
    jac[..., 3:, :] = np.swapaxes(z, -1, -2)
    return jac


def point_motion(frames: np.ndarray, qd: np.ndarray, qdd: np.ndarray, point: np.ndarray):
    """Velocity and acceleration of `point` (fixed to the last link) and the last link's ω, α; robot frame.

    frames are ``fk_all``'s at q, qd and qdd the joint rates and accelerations (stacks broadcast). With z_i, o_i the
    axis and origin of joint i:  ω = Σ z_i q̇_i,  v = Σ q̇_i z_i × (p − o_i),  ż_i = ω_{i−1} × z_i,
    ȯ_i = Σ_{j<i} q̇_j z_j × (o_i − o_j),  α = Σ (z_i q̈_i + ż_i q̇_i),
    a = Σ [q̈_i z_i × (p − o_i) + q̇_i (ż_i × (p − o_i) + z_i × (v − ȯ_i))].
    """
    z = frames[..., :6, :3, 2] * JOINT_SIGNS[:, None]
    o = frames[..., :6, :3, 3]
    qd_, qdd_ = qd[..., :, None], qdd[..., :, None]
    wz = z * qd_
    w_cum = np.cumsum(wz, axis=-2)
    w_prev = w_cum - wz
    z_dot = cross(w_prev, z)
    c = cross(wz, o)
    o_dot = cross(w_prev, o) - (np.cumsum(c, axis=-2) - c)
    r = point[..., None, :] - o
    v = np.sum(cross(wz, r), axis=-2)
    alpha = np.sum(z * qdd_ + z_dot * qd_, axis=-2)
    acc = np.sum(cross(z * qdd_, r) + qd_ * (cross(z_dot, r) + cross(z, v[..., None, :] - o_dot)), axis=-2)
    return v, acc, w_cum[..., -1, :], alpha


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (broadcasting): the same products as np.cross, which is slow on small stacks."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


# ------------------------------------------------------------------------------------------- flags and singularities


@dataclass(frozen=True)
class ConfigFlags:
    """SPEL+ point flags of a joint vector (definitions in docs/kinematics.md; hand/elbow/wrist partly [U])."""

    hand: str  # "R" righty: wrist centre on the J2 side of the J1 axis; "L" lefty: behind it
    elbow: str  # "A" above / "B" below the J2-to-wrist-centre line
    wrist: str  # "NF" no flip: q5 <= 0; "F" flip: q5 > 0
    j4flag: int  # 0: -180° < J4 <= 180°, else 1
    j6flag: int  # n: 180°·n < |J6| <= 180°·(n+1), boundaries as SPEL+ J6Flag

    def spel(self) -> str:
        """The flags as SPEL+ writes them after a point, e.g. ``/R /A /NF /J4F0 /J6F0``."""
        return f"/{self.hand} /{self.elbow} /{self.wrist} /J4F{self.j4flag} /J6F{self.j6flag}"


_FLAG_GROUPS = {"L": "hand", "R": "hand", "A": "elbow", "B": "elbow", "F": "wrist", "NF": "wrist"}


def parse_flags(text: str, turns: bool = True) -> dict[str, str | int]:
    """The ``ConfigFlags`` fields that SPEL+ point flags fix: "/R/A/NF/J4F0/J6F1" → {"hand": "R", "elbow": "A",
    "wrist": "NF", "j4flag": 0, "j6flag": 1}; ValueError for text that is not such flags.

    The SPEL+ program's rules (ParseFlags in controller/spel/MotionCmds.prg): a leading "/", empty parts skipped, at
    least one flag and at most one of each group, upper case. turns=False refuses /J4Fn and /J6Fn (the protocol's
    GO, like the program, takes only hand, elbow and wrist).
    """
    if not text.startswith("/"):
        raise ValueError(f"flags must look like '/R/A/NF', got {text!r}")
    want: dict[str, str | int] = {}
    for tok in (part for part in text.split("/") if part):
        if tok in _FLAG_GROUPS:
            key, value = _FLAG_GROUPS[tok], tok
        elif turns and tok[:3] in ("J4F", "J6F") and tok[3:].isdigit():
            key, value = tok[:3].lower() + "lag", int(tok[3:])
        else:
            known = "/L /R /A /B /F /NF" + (" /J4Fn /J6Fn" if turns else "")
            raise ValueError(f"unknown point flag /{tok} in {text!r} (known: {known})")
        if key in want:
            raise ValueError(f"conflicting point flags in {text!r}: at most one {key} flag")
        want[key] = value
    if not want:
        raise ValueError(f"flags must look like '/R/A/NF', got {text!r}")
    return want


def flags_match(have: ConfigFlags, want: dict[str, str | int], turns: bool = True) -> bool:
    """True when the flags of a solution agree with every flag ``parse_flags`` gave; turns=False ignores J4F/J6F
    (for solutions whose q4 and q6 are still in (-π, π], before their ±2π turns are added)."""
    for key, value in want.items():
        if key in ("j4flag", "j6flag") and not turns:
            continue
        if getattr(have, key) != value:
            return False
    return True


def _j6flag(q6: float) -> int:
    # SPEL+ J6Flag n: 180n < J6 <= 180(n+1) or -180(n+1) < J6 <= -180n (J6 in degrees)
    deg = math.degrees(q6)
    return math.ceil(deg / 180.0) - 1 if deg > 0.0 else math.floor(-deg / 180.0)


def _reach_along_arm(q: np.ndarray, model: C3Model) -> np.ndarray:
    """Signed horizontal distance of the wrist centre from the J1 axis along the J1→J2 direction (m)."""
    # in the arm plane: wrist centre = a1 + a2·(-sin q2) + d4·cos(q2 + q3)
    return model.a1_m - model.a2_m * np.sin(q[..., 1]) + model.d4_m * np.cos(q[..., 1] + q[..., 2])


def configuration_flags(q: ArrayLike, model: C3Model | None = None) -> ConfigFlags:
    """The SPEL+ hand/elbow/wrist and J4/J6 flags of one joint vector."""
    m = _model(model)
    q = _joint_array(q)
    hand = 1.0 if _reach_along_arm(q, m) >= 0.0 else -1.0
    return ConfigFlags(
        hand="R" if hand > 0 else "L",
        elbow="A" if hand * math.cos(q[2]) >= 0.0 else "B",
        wrist="NF" if q[4] <= 0.0 else "F",
        j4flag=0 if -math.pi < q[3] <= math.pi else 1,
        j6flag=_j6flag(float(q[5])),
    )


@dataclass(frozen=True)
class SingularityMeasures:
    """Distances from the C3's three singularities; each is 0 at its singularity."""

    wrist: float  # |sin q5|: J4 and J6 aligned at 0
    elbow: float  # |cos q3|: arm stretched (q3 = 90°) or folded (q3 = -90°, outside the limits)
    shoulder_m: float  # wrist centre's distance from the J1 axis
    manipulability: float  # sqrt(det(J Jᵀ)) of ``jacobian`` (units mix m and rad; compare like with like)


def singularity_distances(q: ArrayLike, model: C3Model | None = None) -> tuple[float, float, float]:
    """(wrist, elbow, shoulder_m) of ``singularity_measures`` without the manipulability (which needs the Jacobian):
    what the supervisor differentiates, at a fraction of the cost."""
    m = _model(model)
    q = _joint_array(q)
    return abs(math.sin(q[4])), abs(math.cos(q[2])), abs(float(_reach_along_arm(q, m)))


def singularity_measures(
    q: ArrayLike, model: C3Model | None = None, jac: np.ndarray | None = None
) -> SingularityMeasures:
    """Wrist, elbow and shoulder singularity measures and the manipulability at q (jac: ``jacobian(q, model)``
    when the caller has it already)."""
    m = _model(model)
    q = _joint_array(q)
    jac = jacobian(q, m) if jac is None else jac
    wrist, elbow, shoulder_m = singularity_distances(q, m)
    return SingularityMeasures(
        wrist=wrist,
        elbow=elbow,
        shoulder_m=shoulder_m,
        manipulability=math.sqrt(max(float(np.linalg.det(jac @ jac.T)), 0.0)),
    )


# ------------------------------------------------------------------------------------------------------ joint limits


def within_limits(q: ArrayLike, model: C3Model | None = None) -> bool | np.ndarray:
    """True where every joint of q lies within its limits (1e-12 rad slack for rounding)."""
    m = _model(model)
    q = _joint_array(q)
    return np.all((q >= m.q_min - _LIMIT_TOL_RAD) & (q <= m.q_max + _LIMIT_TOL_RAD), axis=-1)


def limit_margin(q: ArrayLike, model: C3Model | None = None) -> np.ndarray:
    """Per joint, the distance (rad) to the nearer limit: positive inside, negative by how far it is outside."""
    m = _model(model)
    q = _joint_array(q)
    return np.minimum(q - m.q_min, m.q_max - q)


# ------------------------------------------------------------------------------------------------ inverse kinematics


@dataclass(frozen=True, eq=False)
class IkSolution:
    """One inverse-kinematics solution: Epson joint angles and their SPEL+ flags."""

    q_rad: np.ndarray
    flags: ConfigFlags
    within_limits: bool
    wrist_singular: bool  # |sin q5| below 1e-10: q4/q6 were chosen, any split with the same q4 + q6 also fits


def _flange_in_dh0(t_tcp: np.ndarray, m: C3Model) -> np.ndarray:
    """DH frame 6 in DH frame 0 for TCP pose(s) in the robot frame."""
    return _inv_rigid(m.dh0_in_robot) @ t_tcp @ m.tool_inv @ _FLANGE_FROM_DH6


def _shoulder(w: np.ndarray, q1_hint: np.ndarray) -> np.ndarray:
    """q1 of the front (righty) and back (lefty) branches, shape (N, 2)."""
    radial = np.hypot(w[:, 0], w[:, 1])
    front = np.where(radial < _SHOULDER_SINGULAR_M, q1_hint, np.arctan2(w[:, 1], w[:, 0]))
    return np.stack([front, _wrap(front + math.pi)], axis=1)


def _arm_plane(w: np.ndarray, q1: np.ndarray, m: C3Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q2, q3 (N, 2, 2) for each shoulder branch and elbow branch, and where the wrist centre is reachable."""
    rho = w[:, None, 0] * np.cos(q1) + w[:, None, 1] * np.sin(q1)  # along the arm, from the J1 axis
    r, z = rho - m.a1_m, w[:, None, 2] - m.d1_m  # from the J2 axis
    # |(r, z)|² = a2² + d4² + 2·a2·d4·sin q3
    k = (r * r + z * z - m.a2_m**2 - m.d4_m**2) / (2.0 * m.a2_m * m.d4_m)
    reachable = np.abs(k) <= 1.0 + _REACH_TOL
    s3 = np.arcsin(np.clip(k, -1.0, 1.0))
    q3 = np.stack([s3, math.pi - s3], axis=-1)
    # (r, z) = [[k1, -k2], [k2, k1]]·(cos q2, sin q2) with k1 = d4 cos q3, k2 = a2 + d4 sin q3
    k1, k2 = m.d4_m * np.cos(q3), m.a2_m + m.d4_m * np.sin(q3)
    r, z = r[..., None], z[..., None]
    q2 = np.arctan2(k1 * z - k2 * r, k1 * r + k2 * z)
    return q2, q3, np.broadcast_to(reachable[..., None], q3.shape)


def _rot_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def _rot_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2], out[..., 1, 1] = c, s, -s, c, 1.0
    return out


def _wrist(r36: np.ndarray, q4_hint: np.ndarray) -> np.ndarray:
    """(q4, q5, q6) of the no-flip and flip wrist branches, shape r36.shape[:-2] + (2, 3)."""
    # R36 = Rz(θ4)·Ry(θ5)·Rz(θ6) (Z-Y-Z Euler), θ = -q for joints 4..6
    s5 = np.hypot(r36[..., 0, 2], r36[..., 1, 2])
    theta5 = np.stack([np.arctan2(s5, r36[..., 2, 2]), np.arctan2(-s5, r36[..., 2, 2])], axis=-1)
    sign = np.array([1.0, -1.0])
    singular = (s5 < _WRIST_SINGULAR_SIN)[..., None]
    theta4 = np.where(
        singular, -q4_hint[..., None], np.arctan2(sign * r36[..., 1, 2, None], sign * r36[..., 0, 2, None])
    )
    # θ6 from the exact remainder Ry(θ5)ᵀ·Rz(θ4)ᵀ·R36 = Rz(θ6), so a chosen θ4 still reproduces R36
    rest = np.swapaxes(_rot_z(theta4) @ _rot_y(theta5), -1, -2) @ r36[..., None, :, :]
    theta6 = np.arctan2(rest[..., 1, 0], rest[..., 0, 0])
    return np.stack([_wrap(-theta4), -theta5, _wrap(-theta6)], axis=-1)


def ik_branches(
    t: ArrayLike, model: C3Model | None = None, q_hint: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form IK of TCP pose(s) t (..., 4, 4): all 8 branches, ignoring joint limits.

    Returns (q, reachable) of shapes (..., 8, 6) and (..., 8). Branch b = 4·lefty + 2·(second elbow root) + flip;
    q4 and q6 lie in (-π, π]. Where a choice is free (wrist centre on the J1 axis, |sin q5| < 1e-10) q1 and q4 are
    taken from q_hint (default zeros). Rows with reachable False hold numbers that do not reach t.
    """
    m = _model(model)
    t = np.asarray(t, dtype=float)
    lead = t.shape[:-2]
    t = t.reshape(-1, 4, 4)
    hint = np.broadcast_to(np.zeros(6) if q_hint is None else _joint_array(q_hint), lead + (6,)).reshape(-1, 6)
    f = _flange_in_dh0(t, m)
    w = f[:, :3, 3] - m.d6_m * f[:, :3, 2]  # wrist centre
    q1 = _shoulder(w, hint[:, 0])
    q2, q3, reachable = _arm_plane(w, q1, m)
    q123 = np.stack(np.broadcast_arrays(q1[..., None], q2, q3), axis=-1)  # (N, 2, 2, 3)
    theta = JOINT_SIGNS[:3] * q123 + THETA_OFFSETS_RAD[:3]
    a = _dh_links(theta, m, slice(0, 3))
    r03 = (a[..., 0, :, :] @ a[..., 1, :, :] @ a[..., 2, :, :])[..., :3, :3]
    r36 = np.swapaxes(r03, -1, -2) @ f[:, None, None, :3, :3]
    q456 = _wrist(r36, np.broadcast_to(hint[:, None, None, 3], r36.shape[:-2]))
    q = np.concatenate(np.broadcast_arrays(q123[..., None, :], q456), axis=-1)
    reach = np.broadcast_to(reachable[..., None], q.shape[:-1])
    return q.reshape(lead + (8, 6)), reach.reshape(lead + (8,))


def _check_pose(t: ArrayLike) -> np.ndarray:
    return check_rigid(t, "target pose")


def _unreachable_message(t: np.ndarray, m: C3Model) -> str:
    f = _flange_in_dh0(t, m)
    w = f[:3, 3] - m.d6_m * f[:3, 2]
    dist = math.hypot(math.hypot(w[0], w[1]) - m.a1_m, w[2] - m.d1_m)
    return (
        f"target out of reach: its wrist centre is {dist:.3f} m from the J2 axis, the arm reaches at most "
        f"{m.a2_m + m.d4_m:.3f} m (upper arm {m.a2_m:.3f} + forearm {m.d4_m:.3f}); bring the target closer"
    )


def _limits_message(q: np.ndarray, m: C3Model) -> str:
    """Name the branch that misses its limits by least, and by how much."""
    worst = -limit_margin(q, m).min(axis=-1)
    best = q[int(np.argmin(worst))]
    bad = [i for i in range(6) if limit_margin(best, m)[i] < -_LIMIT_TOL_RAD]
    deg = np.degrees
    parts = (
        ", ".join(f"J{i + 1} = {deg(best[i]):.1f}° (limits {deg(m.q_min[i]):.0f}°…{deg(m.q_max[i]):.0f}°)" for i in bad)
        or "a J4/J6 split of its singular wrist that their limits do not allow"
    )
    return (
        f"target reachable but out of joint limits: every IK branch violates a limit; the closest "
        f"({configuration_flags(best, m).spel()}) needs {parts}"
    )


def _solutions(q: np.ndarray, reach: np.ndarray, m: C3Model) -> list[IkSolution]:
    """IkSolutions of the reachable branches, the flip duplicate of a singular wrist dropped."""
    out = []
    for b in range(8):
        singular = abs(math.sin(q[b, 4])) < _WRIST_SINGULAR_SIN
        if not reach[b] or (singular and b % 2 == 1):
            continue
        out.append(IkSolution(q[b].copy(), configuration_flags(q[b], m), bool(within_limits(q[b], m)), singular))
    return out


def _turns(angle: float, lo: float, hi: float) -> list[float]:
    """angle + 2πk for every k that lands within [lo, hi]."""
    first = math.ceil((lo - _LIMIT_TOL_RAD - angle) / (2.0 * math.pi))
    last = math.floor((hi + _LIMIT_TOL_RAD - angle) / (2.0 * math.pi))
    return [angle + 2.0 * math.pi * k for k in range(first, last + 1)]


def _turn_variants(q: np.ndarray, m: C3Model) -> list[np.ndarray]:
    """q and its J4/J6 equivalents (±2π, ±4π) that stay within those joints' limits."""
    out = []
    for q4 in _turns(float(q[3]), m.q_min[3], m.q_max[3]):
        for q6 in _turns(float(q[5]), m.q_min[5], m.q_max[5]):
            v = q.copy()
            v[3], v[5] = q4, q6
            out.append(v)
    return out


def ik_all(
    t: ArrayLike, model: C3Model | None = None, *, include_out_of_limits: bool = False, all_turns: bool = False
) -> list[IkSolution]:
    """Every closed-form solution for TCP pose t (4×4, robot frame), up to 8, each with its SPEL+ flags.

    By default only solutions within the joint limits are returned; with include_out_of_limits the others come
    too, marked ``within_limits=False``. q4 and q6 are given in (-π, π]; all_turns adds their ±2π equivalents
    that fit the J4/J6 limits (other J4Flag/J6Flag values). A singular wrist yields one solution per arm branch
    with q4 = 0. Raises KinematicsError when t is out of reach, or when no solution is within the limits (unless
    include_out_of_limits).
    """
    m = _model(model)
    t = _check_pose(t)
    q, reach = ik_branches(t, m)
    if not reach.any():
        raise KinematicsError(_unreachable_message(t, m))
    sols = _solutions(q, reach, m)
    if all_turns:
        sols = [
            IkSolution(v, configuration_flags(v, m), bool(within_limits(v, m)), s.wrist_singular)
            for s in sols
            for v in _turn_variants(s.q_rad, m)
        ]
    if include_out_of_limits:
        return sols
    inside = [s for s in sols if s.within_limits]
    if not inside:
        raise KinematicsError(_limits_message(q[reach], m))
    return inside


def _singular_splits(q: np.ndarray, q_ref: np.ndarray, m: C3Model) -> list[np.ndarray]:
    """Joint vectors of a singular wrist (only q4 + q6 matters) spreading the change evenly from q_ref."""
    total = q[3] + q[5]
    out = []
    for k in (-1, 0, 1):
        # minimise (q4 - r4)² + (q6 - r6)² subject to q4 + q6 = total + 2πk: both move by half the gap
        gap = float(_wrap(total - q_ref[3] - q_ref[5])) + 2.0 * math.pi * k
        v = q.copy()
        v[3] = float(np.clip(q_ref[3] + gap / 2.0, m.q_min[3], m.q_max[3]))
        v[5] = q_ref[3] + q_ref[5] + gap - v[3]
        out.append(v)
    return out


def ik_nearest(t: ArrayLike, q_ref: ArrayLike, model: C3Model | None = None) -> IkSolution:
    """The in-limit solution for TCP pose t nearest q_ref (Euclidean distance in rad over the six joints).

    J4/J6 equivalents ±2π within limits are considered; at a singular wrist the q4/q6 split nearest q_ref is
    chosen, at a singular shoulder q1 = q_ref[0]. Raises KinematicsError (out of reach / out of joint limits).
    """
    m = _model(model)
    t = _check_pose(t)
    q_ref = _joint_array(q_ref)
    if q_ref.shape != (6,) or not np.all(np.isfinite(q_ref)):
        raise ValueError(f"q_ref must be 6 finite joint angles (rad), got {q_ref!r}")
    q, reach = ik_branches(t, m, q_hint=q_ref)
    if not reach.any():
        raise KinematicsError(_unreachable_message(t, m))
    candidates = []
    for s in _solutions(q, reach, m):
        if s.wrist_singular:
            variants = [v for v in _singular_splits(s.q_rad, q_ref, m) if within_limits(v, m)]
        else:  # J4/J6 variants stay within their limits, the other joints are those of s
            variants = _turn_variants(s.q_rad, m) if s.within_limits else []
        candidates += [(float(np.linalg.norm(v - q_ref)), v, s.wrist_singular) for v in variants]
    if not candidates:
        raise KinematicsError(_limits_message(q[reach], m))
    _, best, singular = min(candidates, key=lambda c: c[0])
    return IkSolution(best, configuration_flags(best, m), True, singular)


# ----------------------------------------------------------------------------------------------- SPEL+ XYZ U V W


def xyzuvw_to_pose(x_mm: float, y_mm: float, z_mm: float, u_deg: float, v_deg: float, w_deg: float) -> np.ndarray:
    """4×4 pose (m) from a SPEL+ point: R = Rz(U)·Ry(V)·Rx(W), i.e. turn W about x, then V about y, then U about z,
    all about the fixed robot axes."""
    u, v, w = (math.radians(a) for a in (u_deg, v_deg, w_deg))
    cu, su, cv, sv, cw, sw = math.cos(u), math.sin(u), math.cos(v), math.sin(v), math.cos(w), math.sin(w)
    t = np.eye(4)
    t[:3, :3] = [
        [cu * cv, cu * sv * sw - su * cw, cu * sv * cw + su * sw],
        [su * cv, su * sv * sw + cu * cw, su * sv * cw - cu * sw],
        [-sv, cv * sw, cv * cw],
    ]
    t[:3, 3] = (x_mm / 1000.0, y_mm / 1000.0, z_mm / 1000.0)
    return t


def pose_to_xyzuvw(t: ArrayLike) -> tuple[float, float, float, float, float, float]:
    """SPEL+ (X, Y, Z mm, U, V, W deg) of a 4×4 pose (m): U, W in (-180°, 180°], V in [-90°, 90°].

    At V = ±90° only U ± W is defined; like the controller (SPEL+ reference, JA example) U is then 0.
    """
    t = _check_pose(t)
    r = t[:3, :3]
    cos_v = math.hypot(r[0, 0], r[1, 0])
    v = math.atan2(-r[2, 0], cos_v)
    u = math.atan2(r[1, 0], r[0, 0]) if cos_v > 1e-10 else 0.0
    # W from the exact remainder Ry(V)ᵀ·Rz(U)ᵀ·R = Rx(W), which also covers the V = ±90° case
    rest = _rot_y(np.float64(v)).T @ _rot_z(np.float64(u)).T @ r
    w = math.atan2(rest[2, 1], rest[1, 1])
    u_deg, v_deg, w_deg = (float(_wrap(a)) for a in (u, v, w))
    x, y, z = (float(c) * 1000.0 for c in t[:3, 3])
    return x, y, z, math.degrees(u_deg), math.degrees(v_deg), math.degrees(w_deg)
