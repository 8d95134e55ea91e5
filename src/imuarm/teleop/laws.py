"""Control laws: the handheld's attitude → a TCP velocity command (the report's one-axis law, and a continuous one).

Angles (docs/teleop.md §1): the Z-Y-X Euler angles of the body→ENU quaternion. Roll φ and pitch θ are absolute,
referenced to gravity (the device held level is zero, whatever its heading); yaw is used relative to the yaw at
``engage``, wrapped into [−180°, 180°).

- ``seed``: the report's law. Each angle gives a speed proportional to the angle itself, max_speed at
  full_speed_angle (90°), saturating beyond, zero inside its deadband (5°, 5°, 20°) — so the speed steps from 0 to
  deadband/90°·max at the deadband edge, as in the report. One axis at a time: roll or pitch when either is outside
  its deadband, otherwise yaw. Between roll and pitch, the larger excess over its deadband wins; the active one
  keeps the axis until the other's excess beats it by more than tie_hysteresis (exact tie, no active one: roll).
- ``continuous``: all three axes at once, speed ∝ u^p with u = (|angle| − deadband)/(full_speed_angle − deadband)
  clipped to [0, 1] (no step at the deadband edge), |v| capped at max_speed, then rate-limited: the velocity vector
  changes by at most accel_limit·dt per step.

- ``joint``: the report's first method as joint rates (``JointLaw``, docs/teleop.md §8): yaw → J1, roll → J4, pitch →
  J2 with J3 = −J2 (the forearm keeps its direction, the wrist centre moves on a circle about the J2 axis), all three
  at once; each rate is the seed law's shape: ∝ the angle, full at full_speed_angle, saturating, zero inside the
  deadband.

``velocity_commands`` applies a law to a whole recording; it equals ``ControlLaw`` sample by sample, to the bit.

The laws live in the C core (core/src/law.c, bound as ``imuarm._core.Law`` and ``law_batch``): one source of truth,
and ``velocity_commands`` runs the same C step in a loop, so batch and streaming agree by construction. This module
is the Python API: it validates, converts and names things. tests/oracles/law.py is the numpy oracle the
tests compare the C laws with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from imuarm import _core
from imuarm.teleop.config import MODES, TeleopConfig

__all__ = [
    "ROLL",
    "PITCH",
    "YAW",
    "NO_AXIS",
    "AXIS_NAMES",
    "LawOutput",
    "ControlLaw",
    "JointLaw",
    "joint_rates",
    "make_law",
    "velocity_commands",
    "wrap_angle",
    "law_angles",
    "within_deadbands",
    "lead_attitude",
]

ROLL, PITCH, YAW, NO_AXIS = 0, 1, 2, -1
"""Indices of the three input angles (and of the seed law's active axis; NO_AXIS: none)."""
AXIS_NAMES = {ROLL: "roll", PITCH: "pitch", YAW: "yaw", NO_AXIS: None}
TARGETS = ("translation", "orientation")


def wrap_angle(a: ArrayLike) -> np.ndarray:
    """Angle(s) wrapped into [−π, π)."""
    return np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi


def law_angles(q_wxyz: ArrayLike, yaw_ref_rad: float | ArrayLike) -> np.ndarray:
    """(roll, pitch, yaw − yaw_ref wrapped) in rad, shape (..., 3), of body→ENU quaternion(s) (w, x, y, z)."""
    if isinstance(yaw_ref_rad, (float, int)):  # one attitude, one reference (the supervisor, every step): C in one call
        try:
            return _core.law_angles(q_wxyz, yaw_ref_rad)
        except TypeError:  # not a numpy array of shape (4,)
            pass
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape == (4,) and np.ndim(yaw_ref_rad) == 0:
        return _core.law_angles(q, float(yaw_ref_rad))
    if q.shape[-1:] != (4,):
        raise ValueError(f"law_angles: expected quaternion(s) (w, x, y, z) of shape (..., 4), got {q.shape}")
    e = _core.law_euler(np.ascontiguousarray(q.reshape(-1, 4))).reshape(q.shape[:-1] + (3,))
    # the same wrap, bit for bit, as imu_law_wrap_angle: fmod is exact and the floor correction is the same
    return np.stack(np.broadcast_arrays(e[..., 0], e[..., 1], wrap_angle(e[..., 2] - yaw_ref_rad)), axis=-1)


def lead_attitude(q_wxyz: ArrayLike, rate_rad_s: ArrayLike, lead_s: float, max_rad: float) -> np.ndarray:
    """The body→ENU attitude `lead_s` ahead of q, if the body keeps turning at `rate_rad_s` (body frame, the gyro's
    rate less its offset): q ⊗ exp(ω·lead/2), the rotation ω·lead capped at `max_rad` (docs/teleop.md §10.4).

    A constant body rate turns the body by exactly ω·lead in that time, so the result is exact for it; a hand that
    speeds up or slows down is predicted to first order. Per sample: plain floats, no arrays made but the result.
    """
    w, x, y, z = q_wxyz.tolist() if hasattr(q_wxyz, "tolist") else q_wxyz
    rx, ry, rz = (float(r) * lead_s for r in (rate_rad_s.tolist() if hasattr(rate_rad_s, "tolist") else rate_rad_s))
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return np.array([w, x, y, z], dtype=float)
    if angle > max_rad:
        rx, ry, rz, angle = rx * max_rad / angle, ry * max_rad / angle, rz * max_rad / angle, max_rad
    c, k = math.cos(0.5 * angle), math.sin(0.5 * angle) / angle
    bx, by, bz = k * rx, k * ry, k * rz  # exp(r/2) = (c, k·r): the Hamilton product q ⊗ (c, b) follows
    return np.array(
        [
            w * c - x * bx - y * by - z * bz,
            w * bx + x * c + y * bz - z * by,
            w * by - x * bz + y * c + z * bx,
            w * bz + x * by - y * bx + z * c,
        ]
    )


def _deadbands(cfg: TeleopConfig) -> np.ndarray:
    return np.array([cfg.deadband_roll_rad, cfg.deadband_pitch_rad, cfg.deadband_yaw_rad])


def within_deadbands(angles_rad: ArrayLike, config: TeleopConfig) -> bool | np.ndarray:
    """True where every angle of (roll, pitch, yaw_rel) is at or inside its deadband (no motion)."""
    return np.all(np.abs(np.asarray(angles_rad, dtype=float)) <= _deadbands(config), axis=-1)


def _axis_map(cfg: TeleopConfig) -> tuple[tuple[int, int, int], tuple[float, float, float]]:
    """Robot axis index and sign of each input angle, from axis_roll/axis_pitch/axis_yaw ("+x", "-z", ...)."""
    specs = (cfg.axis_roll, cfg.axis_pitch, cfg.axis_yaw)
    return tuple("xyz".index(s[1]) for s in specs), tuple(1.0 if s[0] == "+" else -1.0 for s in specs)


def _core_settings(cfg: TeleopConfig, mode: str) -> dict:
    """The law's part of a TeleopConfig as the fields of ImuLawSettings (core/include/imuarm/law.h)."""
    axes, signs = _axis_map(cfg)
    return {
        "mode": mode,
        "axis": axes,
        "sign": signs,
        "deadband_rad": (cfg.deadband_roll_rad, cfg.deadband_pitch_rad, cfg.deadband_yaw_rad),
        "full_speed_angle_rad": cfg.full_speed_angle_rad,
        "max_speed_m_s": cfg.max_speed_m_s,
        "tie_hysteresis_rad": cfg.tie_hysteresis_rad,
        "curve_exponent": cfg.curve_exponent,
        "accel_limit_m_s2": cfg.accel_limit_m_s2,
        "orientation_control": cfg.orientation_control,
        "max_angular_speed_rad_s": cfg.max_angular_speed_rad_s,
        "angular_accel_limit_rad_s2": cfg.angular_accel_limit_rad_s2,
    }


def _check_mode(mode: str, joint_ok: bool = True) -> None:
    if not joint_ok and mode == "joint":
        raise ValueError("mode joint gives joint rates, not a TCP velocity: use JointLaw (or make_law)")
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")


@dataclass(frozen=True)
class LawOutput:
    """One step of a law, for displays and logs: the input angles, the seed law's axis, the commands."""

    angles_rad: np.ndarray  # (roll, pitch, yaw relative to engage)
    axis: str | None  # seed: "roll" / "pitch" / "yaw" / None (no motion); continuous: None
    v_m_s: np.ndarray  # TCP velocity, robot frame
    omega_rad_s: np.ndarray  # TCP angular velocity, robot frame (zero unless orientation is selected)
    qdot_rad_s: np.ndarray | None = None  # joint mode: the joint rates J1..J6 (v and ω are then zero)


class ControlLaw:
    """Streaming control law: ``engage(q_ref)``, then ``step(q, dt)`` per attitude sample. Pure and deterministic."""

    def __init__(self, config: TeleopConfig | None = None, mode: str | None = None) -> None:
        self._config = config if config is not None else TeleopConfig()
        self._mode = self._config.mode if mode is None else mode
        _check_mode(self._mode, joint_ok=False)
        self._law = _core.Law(_core_settings(self._config, self._mode))
        self.last: LawOutput | None = None

    @property
    def config(self) -> TeleopConfig:
        return self._config

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def target(self) -> str:
        """'translation' or 'orientation' (``select``)."""
        return self._law.target

    @property
    def engaged(self) -> bool:
        return self._law.engaged

    @property
    def yaw_ref_rad(self) -> float | None:
        """The yaw at engage, rad (the zero of the yaw axis); None when not engaged."""
        return self._law.yaw_ref_rad if self._law.engaged else None

    def engage(self, q_ref_wxyz: ArrayLike) -> None:
        """Start: the yaw of q_ref becomes the zero of the yaw axis; the velocity starts from rest."""
        self._law.engage(_one_quaternion(q_ref_wxyz))
        self.last = None

    def disengage(self) -> None:
        """Forget the reference and the state; ``step`` refuses until the next ``engage``."""
        self._law.disengage()
        self.last = None

    def select(self, target: str) -> None:
        """Continuous mode with orientation_control: drive the tool's 'translation' or its 'orientation'.

        The switch is smooth: the old target's command ramps down at its acceleration limit while the new one
        ramps up from zero.
        """
        if target not in TARGETS:
            raise ValueError(f"target: expected one of {', '.join(TARGETS)}, got {target!r}")
        if target == "orientation" and not (self.mode == "continuous" and self.config.orientation_control):
            raise ValueError("orientation control needs mode continuous and orientation_control: true in the config")
        self._law.select(target)

    def step(self, q_wxyz: ArrayLike, dt_s: float) -> np.ndarray:
        """TCP velocity command (3,) in m/s, robot frame, for the attitude q (w, x, y, z) dt_s after the last step."""
        return self.step_twist(q_wxyz, dt_s)[0]

    def step_twist(self, q_wxyz: ArrayLike, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(v m/s, ω rad/s), both (3,) in the robot frame; ω is zero unless orientation is selected."""
        law = self._law
        if not law.engaged:
            raise RuntimeError("ControlLaw.step before engage(): engage with the attitude at the start of control")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be a finite time ≥ 0 s, got {dt_s!r}")
        try:  # a numpy array of shape (4,), as the filters give it: straight to C (which refuses non-finite values)
            rows, axis = law.step(q_wxyz, dt_s)
        except TypeError:  # anything else: convert, or refuse with the reason
            rows, axis = law.step(_one_quaternion(q_wxyz), dt_s)
        # one new (5, 3) array: the LawOutput's angles, v and ω, then the caller's own copies of v and ω
        angles, v, w, v_out, w_out = rows
        self.last = LawOutput(angles, AXIS_NAMES[axis], v, w)
        return v_out, w_out


# ---------------------------------------------------------------------------------------------------- joint mode

_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False  # LawOutput's v and ω in joint mode: shared, so read-only


def _core_joint_law(cfg: TeleopConfig) -> _core.JointLaw:
    """The C joint law (core/src/law.c imu_law_joint_*) for the joint part of a TeleopConfig."""
    return _core.JointLaw(
        (cfg.deadband_roll_rad, cfg.deadband_pitch_rad, cfg.deadband_yaw_rad),
        cfg.full_speed_angle_rad,
        (cfg.joint_speed_roll_rad_s, cfg.joint_speed_pitch_rad_s, cfg.joint_speed_yaw_rad_s),
    )


def joint_rates(angles_rad, config: TeleopConfig) -> np.ndarray:
    """Joint rates (6,) rad/s of the joint law for (roll, pitch, yaw relative to engage) in rad.

    q̇1 from yaw, q̇4 from roll, q̇2 from pitch and q̇3 = −q̇2; q̇5 = q̇6 = 0; each the seed law's shape. The signs: the
    arm turns the way the hand does (+yaw, counter-clockwise seen from above, turns J1 counter-clockwise; +roll turns
    J4 positive), and +pitch (the handheld's nose down) tilts the upper arm forward (−J2), so that the TCP reaches
    out (docs/teleop.md §8). The C core's ``imu_law_joint_rates``.
    """
    a = np.asarray(angles_rad, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"angles_rad: expected (roll, pitch, yaw) of shape (3,), got shape {a.shape}")
    return _core_joint_law(config).rates(a.tolist())


class JointLaw:
    """The joint law, streaming: ``engage(q_ref)``, then ``step(q, dt)`` → joint rates (6,) rad/s per attitude sample.

    The surface of ``ControlLaw`` (``engaged``, ``last``, ``mode``, ...). One call into the C core per sample
    (``imu_law_joint_step``: the angles, then the rates); tests/oracles/law.py has the Python oracle.
    """

    mode = "joint"
    target = "translation"

    def __init__(self, config: TeleopConfig | None = None) -> None:
        self._config = config if config is not None else TeleopConfig()
        self._law = _core_joint_law(self._config)
        self._yaw_ref: float | None = None
        self.last: LawOutput | None = None

    @property
    def config(self) -> TeleopConfig:
        return self._config

    @property
    def engaged(self) -> bool:
        return self._yaw_ref is not None

    @property
    def yaw_ref_rad(self) -> float | None:
        return self._yaw_ref

    def engage(self, q_ref_wxyz: ArrayLike) -> None:
        """Start: the yaw of q_ref becomes the zero of the yaw axis."""
        self._yaw_ref = float(_core.law_angles(_one_quaternion(q_ref_wxyz), 0.0)[2])
        self.last = None

    def disengage(self) -> None:
        self._yaw_ref, self.last = None, None

    def select(self, target: str) -> None:
        raise ValueError("joint mode drives joints: there is no translation/orientation target to select")

    def step(self, q_wxyz: ArrayLike, dt_s: float) -> np.ndarray:
        """Joint rates (6,) rad/s for the attitude q (w, x, y, z), body → ENU (dt_s is not used: no state)."""
        if self._yaw_ref is None:
            raise RuntimeError("JointLaw.step before engage(): engage with the attitude at the start of control")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be a finite time ≥ 0 s, got {dt_s!r}")
        try:  # a numpy array of shape (4,), as the filters give it: straight to C (which refuses non-finite values)
            row = self._law.step(q_wxyz, self._yaw_ref)
        except TypeError:  # anything else: convert, or refuse with the reason
            row = self._law.step(_one_quaternion(q_wxyz), self._yaw_ref)
        qd = row[3:]
        self.last = LawOutput(row[:3], None, _ZERO3, _ZERO3, qd)
        return qd.copy()


def make_law(config: TeleopConfig | None = None, mode: str | None = None) -> ControlLaw | JointLaw:
    """The law of a mode: ``JointLaw`` for joint, ``ControlLaw`` for the TCP-velocity laws."""
    cfg = config if config is not None else TeleopConfig()
    mode = cfg.mode if mode is None else mode
    _check_mode(mode)
    return JointLaw(cfg) if mode == "joint" else ControlLaw(cfg, mode)


def _check_quaternion(q: ArrayLike) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(
            f"attitude must be finite quaternion(s) (w, x, y, z), got shape {q.shape}"
            + ("" if q.shape[-1:] != (4,) else " with non-finite values")
        )
    return q


def _one_quaternion(q: ArrayLike) -> np.ndarray:
    q = _check_quaternion(q)
    if q.shape != (4,):
        raise ValueError(f"attitude must be one quaternion (w, x, y, z) of shape (4,), got shape {q.shape}")
    return q


# --------------------------------------------------------------------------------------------------------- batch


def velocity_commands(
    quat_wxyz: ArrayLike, rate_hz: float, mode: str | None = None, config: TeleopConfig | None = None
) -> np.ndarray:
    """The law applied to a recording of attitudes (N, 4) at rate_hz, engaged at the first sample: (N, 3) mm/s.

    Equal, to the bit, to ``ControlLaw.engage(q[0])`` followed by ``step(q[k], 1/rate_hz)`` for every k (times
    1000): both run the C core's step (imu_law_batch loops over imu_law_step, without a Python loop).
    """
    cfg = config if config is not None else TeleopConfig()
    mode = cfg.mode if mode is None else mode
    _check_mode(mode, joint_ok=False)
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    q = _check_quaternion(quat_wxyz)
    if q.ndim != 2:
        raise ValueError(f"quat_wxyz must have shape (N, 4), got {q.shape}")
    if len(q) == 0:
        return np.zeros((0, 3))
    v = _core.law_batch(np.ascontiguousarray(q), 1.0 / rate_hz, _core_settings(cfg, mode))
    return v * 1000.0
