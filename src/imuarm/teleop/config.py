"""TeleopConfig: every setting of the control laws and the safety supervisor, SI inside, user units in YAML.

Each field is SI with its unit in its name (``deadband_roll_rad``); its YAML key carries the user unit
(``deadband_roll_deg``, ``max_speed_mm_s``). The table in docs/teleop.md lists them all and is checked against
``parameter_table()`` by the tests. ``TeleopConfig.from_yaml`` reads a partial file: fields not given keep their
defaults; an unknown key, a wrong type or a value out of range raises ValueError naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from imuarm import yamlio
from imuarm.quote import quote

__all__ = ["MODES", "AXES", "TeleopConfig", "parameter_table"]

MODES = ("seed", "continuous", "joint")
"""Control law modes: the report's one-axis law, all axes at once with a smooth deadband, and the report's first
method, joint rates (yaw → J1, roll → J4, pitch → J2 with J3 = −J2; docs/teleop.md §8)."""

AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
"""A signed robot (base frame) axis an Euler angle drives."""

_DEG = math.pi / 180.0
_MM = 1e-3
_G = 9.80665  # standard gravity: tap thresholds are in g, as the accelerometer's


def _f(default, yaml_key: str, scale: float, unit: str, doc: str, *, lo=None, hi=None, lo_open=False):
    """A dataclass field with its YAML key, the factor YAML value → SI, the YAML unit, a doc line and its range."""
    meta = {"yaml": yaml_key, "scale": scale, "unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of ``ControlLaw`` and ``Supervisor``; defaults are the report's law and docs/safety.md's numbers."""

    # ---- control law -------------------------------------------------------------------------------------------
    mode: str = _f(
        "seed",
        "mode",
        1.0,
        "—",
        "control law: seed (the report's, one axis at a time), continuous, or joint (joint rates)",
    )
    axis_roll: str = _f("+x", "axis_roll", 1.0, "—", "robot axis driven by roll (sign: direction for +roll)")
    axis_pitch: str = _f("+y", "axis_pitch", 1.0, "—", "robot axis driven by pitch")
    axis_yaw: str = _f("+z", "axis_yaw", 1.0, "—", "robot axis driven by yaw relative to the yaw at engage")
    deadband_roll_rad: float = _f(
        5 * _DEG, "deadband_roll_deg", _DEG, "deg", "roll magnitude at or below this is no motion", lo=0.0
    )
    deadband_pitch_rad: float = _f(
        5 * _DEG, "deadband_pitch_deg", _DEG, "deg", "pitch magnitude at or below this is no motion", lo=0.0
    )
    deadband_yaw_rad: float = _f(
        20 * _DEG,
        "deadband_yaw_deg",
        _DEG,
        "deg",
        "magnitude of (yaw − yaw at engage) at or below this is no motion",
        lo=0.0,
    )
    full_speed_angle_rad: float = _f(
        90 * _DEG,
        "full_speed_angle_deg",
        _DEG,
        "deg",
        "angle that commands max_speed; larger angles saturate",
        lo=0.0,
        lo_open=True,
        hi=math.pi,
    )
    max_speed_m_s: float = _f(
        0.25,
        "max_speed_mm_s",
        _MM,
        "mm/s",
        "speed at full_speed_angle (continuous: also the cap on ‖v‖)",
        lo=0.0,
        lo_open=True,
    )
    tie_hysteresis_rad: float = _f(
        2 * _DEG,
        "tie_hysteresis_deg",
        _DEG,
        "deg",
        "seed: the other of roll/pitch takes over only when its excess over its deadband "
        "beats the active one's by more than this",
        lo=0.0,
    )
    curve_exponent: float = _f(
        1.0,
        "curve_exponent",
        1.0,
        "—",
        "continuous: speed ∝ u^p, u = (‖angle‖ − deadband)"
        "/(full_speed_angle − deadband); 1 linear, 2 finer near the deadband",
        lo=1.0,
        hi=5.0,
    )
    accel_limit_m_s2: float = _f(
        0.5,
        "accel_limit_mm_s2",
        _MM,
        "mm/s²",
        "continuous: largest change of the velocity vector per second",
        lo=0.0,
        lo_open=True,
    )
    orientation_control: bool = _f(
        False,
        "orientation_control",
        1.0,
        "—",
        "continuous: allow select('orientation'), in which the angles drive the tool's angular velocity instead",
    )
    max_angular_speed_rad_s: float = _f(
        30 * _DEG,
        "max_angular_speed_deg_s",
        _DEG,
        "deg/s",
        "orientation: angular speed at full_speed_angle (and the cap on ‖ω‖)",
        lo=0.0,
        lo_open=True,
    )
    angular_accel_limit_rad_s2: float = _f(
        90 * _DEG,
        "angular_accel_limit_deg_s2",
        _DEG,
        "deg/s²",
        "orientation: largest change of ω per second",
        lo=0.0,
        lo_open=True,
    )
    joint_speed_yaw_rad_s: float = _f(
        30 * _DEG,
        "joint_speed_yaw_deg_s",
        _DEG,
        "deg/s",
        "joint: J1 rate at full_speed_angle of yaw",
        lo=0.0,
        lo_open=True,
        hi=45 * _DEG,
    )
    joint_speed_roll_rad_s: float = _f(
        30 * _DEG,
        "joint_speed_roll_deg_s",
        _DEG,
        "deg/s",
        "joint: J4 rate at full_speed_angle of roll",
        lo=0.0,
        lo_open=True,
        hi=55.3 * _DEG,
    )
    joint_speed_pitch_rad_s: float = _f(
        20 * _DEG,
        "joint_speed_pitch_deg_s",
        _DEG,
        "deg/s",
        "joint: J2 rate (J3 the opposite) at full_speed_angle of pitch",
        lo=0.0,
        lo_open=True,
        hi=45 * _DEG,
    )
    lead_s: float = _f(
        0.03,
        "lead_ms",
        1e-3,
        "ms",
        "the law sees the attitude this far ahead, carried on along the gyro's rate (0: off): the controller's dead "
        "time, docs/teleop.md §10.4",
        lo=0.0,
        hi=0.1,
    )
    lead_max_rad: float = _f(
        10 * _DEG,
        "lead_max_deg",
        _DEG,
        "deg",
        "the lead's rotation is at most this (a flick is not carried on further)",
        lo=0.0,
        hi=math.pi / 4,
    )
    # ---- supervisor --------------------------------------------------------------------------------------------
    engage_hold_s: float = _f(
        0.5, "engage_hold_s", 1.0, "s", "device held within the deadbands this long before it engages", lo=0.0
    )
    engage_gyro_bias_std_rad_s: float = _f(
        0.2 * _DEG,
        "engage_gyro_bias_std_deg_s",
        _DEG,
        "deg/s",
        "engage only once the filter knows the gyro's offset this well (an uncalibrated gyro: measured at rest)",
        lo=0.0,
        lo_open=True,
    )
    engage_filter_age_s: float = _f(
        1.0, "engage_filter_age_s", 1.0, "s", "engage only once the attitude filter has run this long", lo=0.0
    )
    stale_timeout_s: float = _f(
        0.06,
        "stale_timeout_s",
        1.0,
        "s",
        "no IMU sample for longer than this: STOP, latched",
        lo=0.0,
        lo_open=True,
        hi=0.1,
    )
    robot_state_timeout_s: float = _f(
        0.25,
        "robot_state_timeout_s",
        1.0,
        "s",
        "no robot state for longer than this while engaged: STOP, latched",
        lo=0.0,
        lo_open=True,
    )
    max_attitude_std_rad: float = _f(
        10 * _DEG,
        "max_attitude_std_deg",
        _DEG,
        "deg",
        "filter's attitude standard deviation above this counts as divergence",
        lo=0.0,
        lo_open=True,
    )
    speed_limit_m_s: float = _f(
        0.25,
        "speed_limit_mm_s",
        _MM,
        "mm/s",
        "cap on ‖v‖ sent to the controller (ISO 10218 reduced speed)",
        lo=0.0,
        lo_open=True,
        hi=0.25,
    )
    angular_speed_limit_rad_s: float = _f(
        45 * _DEG, "angular_speed_limit_deg_s", _DEG, "deg/s", "cap on ‖ω‖", lo=0.0, lo_open=True
    )
    workspace_min_m: tuple = _f((-0.68, -0.68, -0.18), "workspace_min_mm", _MM, "mm", "TCP box, lower corner (x, y, z)")
    workspace_max_m: tuple = _f((0.68, 0.68, 0.78), "workspace_max_mm", _MM, "mm", "TCP box, upper corner (x, y, z)")
    brake_decel_m_s2: float = _f(
        1.0, "brake_decel_mm_s2", _MM, "mm/s²", "planned deceleration toward a wall", lo=0.0, lo_open=True
    )
    reaction_time_s: float = _f(
        0.1,
        "reaction_time_s",
        1.0,
        "s",
        "time a command takes to act (a VEL's worst latency on the controller, about 0.1 s: docs/teleop.md §7.6); "
        "added to the braking distance",
        lo=0.0,
    )
    horizon_s: float = _f(
        0.5,
        "horizon_s",
        1.0,
        "s",
        "joint/singularity look-ahead: a joint may not get closer than its margin within this time",
        lo=0.0,
        lo_open=True,
    )
    joint_margin_rad: float = _f(5 * _DEG, "joint_margin_deg", _DEG, "deg", "closest approach to a joint limit", lo=0.0)
    wrist_singularity_rad: float = _f(
        10 * _DEG,
        "wrist_singularity_deg",
        _DEG,
        "deg",
        "closest approach of J5 to 0° (controller faults at 5°)",
        lo=0.0,
        hi=math.pi / 2,
    )
    elbow_singularity_rad: float = _f(
        5 * _DEG,
        "elbow_singularity_deg",
        _DEG,
        "deg",
        "closest approach of J3 to 90° (arm stretched)",
        lo=0.0,
        hi=math.pi / 2,
    )
    shoulder_singularity_m: float = _f(
        0.05, "shoulder_singularity_mm", _MM, "mm", "closest approach of the wrist centre to the J1 axis", lo=0.0
    )
    # ---- the grabber (docs/teleop.md §9) -----------------------------------------------------------------------
    grip_max_speed_m_s: float = _f(
        0.02,
        "grip_max_speed_mm_s",
        _MM,
        "mm/s",
        "a double tap changes the gripper only while the TCP moves slower than this; faster: refused, with the reason",
        lo=0.0,
    )
    tap_hold_threshold_m_s2: float = _f(
        3 * _G,
        "tap_hold_threshold_g",
        _G,
        "g",
        "an accelerometer axis above this is a tap's spike: the law's input attitude is held (the ADXL345's THRESH_TAP)",
        lo=0.0,
        lo_open=True,
    )
    tap_hold_s: float = _f(
        0.15,
        "tap_hold_s",
        1.0,
        "s",
        "the law's input stays held this long after the last spiking sample",
        lo=0.0,
        hi=1.0,
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_field(f, getattr(self, f.name))
        axes = [self.axis_roll, self.axis_pitch, self.axis_yaw]
        if len({a[1] for a in axes}) != 3:
            raise ValueError(f"axis_roll/axis_pitch/axis_yaw: each robot axis once, got {axes}")
        for name in ("deadband_roll_rad", "deadband_pitch_rad", "deadband_yaw_rad"):
            if getattr(self, name) >= self.full_speed_angle_rad:
                raise ValueError(
                    f"{_yaml_key(name)}: must be below full_speed_angle_deg "
                    f"({math.degrees(self.full_speed_angle_rad):g})"
                )
        lo, hi = self.workspace_min_m, self.workspace_max_m
        if any(a >= b for a, b in zip(lo, hi)):
            raise ValueError("workspace_min_mm: every coordinate must be below workspace_max_mm's")

    # ---- YAML ---------------------------------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: dict | None, base: TeleopConfig | None = None) -> TeleopConfig:
        """Build from a mapping of YAML keys (user units); keys not given keep ``base``'s (default: the defaults)."""
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ValueError(f"teleop config: expected a mapping of settings, got {type(data).__name__}")
        by_key = {f.metadata["yaml"]: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(by_key))
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown setting (known: {', '.join(by_key)})")
        values = {}
        for key, value in data.items():
            f = by_key[key]
            values[f.name] = _from_user(f, value)
        return dataclasses.replace(base or cls(), **values)

    @classmethod
    def from_yaml(cls, path, base: TeleopConfig | None = None) -> TeleopConfig:
        """Load a YAML file of settings; errors name the file and the setting."""
        text = Path(path).read_text(encoding="utf-8")
        return yamlio.parse_as(text, path, lambda data: cls.from_dict(data, base))

    def to_dict(self) -> dict:
        """The settings as YAML keys in user units (from_dict(to_dict()) gives back an equal config)."""
        return {f.metadata["yaml"]: _to_user(f, getattr(self, f.name)) for f in dataclasses.fields(self)}

    def to_yaml_text(self) -> str:
        """The settings as commented YAML, e.g. a starting point for a config file."""
        lines = ["# imuarm teleop settings; units in the key names, table in docs/teleop.md"]
        for f in dataclasses.fields(self):
            value = _to_user(f, getattr(self, f.name))
            text = yamlio.value_text(value, quote_strings=False)
            lines.append(f"{f.metadata['yaml']}: {text}  # [{f.metadata['unit']}] {f.metadata['doc']}")
        return "\n".join(lines) + "\n"


def _yaml_key(name: str) -> str:
    return {f.name: f.metadata["yaml"] for f in dataclasses.fields(TeleopConfig)}[name]


def _from_user(f: dataclasses.Field, value):
    """A YAML value (user units) converted to the field's SI value; ValueError naming the key when it is wrong."""
    key, scale = f.metadata["yaml"], f.metadata["scale"]
    if isinstance(f.default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{key}: expected true or false, got {quote(value)}")
        return value
    if isinstance(f.default, str):
        if not isinstance(value, str):
            raise ValueError(f"{key}: expected a word, got {quote(value)}")
        return value
    if isinstance(f.default, tuple):
        n = len(f.default)
        if not isinstance(value, (list, tuple)) or len(value) != n or not all(_is_number(v) for v in value):
            raise ValueError(f"{key}: expected a list of {n} numbers [{f.metadata['unit']}], got {quote(value)}")
        return tuple(float(v) * scale for v in value)
    if not _is_number(value):
        raise ValueError(f"{key}: expected a number [{f.metadata['unit']}], got {quote(value)}")
    return float(value) * scale


def _to_user(f: dataclasses.Field, value):
    scale = f.metadata["scale"]
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, tuple):
        return [_round(v / scale) for v in value]
    return _round(value / scale)


def _round(x: float) -> float:
    """Undo the deg/mm conversion's last-bit noise so that the YAML reads 5.0, not 5.000000000000001."""
    r = round(x, 9)
    return r if math.isclose(r, x, rel_tol=1e-12, abs_tol=1e-12) else x


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_field(f: dataclasses.Field, value) -> None:
    """Type and range of one field (SI value), with the message in the YAML key's units."""
    m, key = f.metadata, f.metadata["yaml"]
    if f.name == "mode" and value not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {quote(value)}")
    if f.name.startswith("axis_") and value not in AXES:
        raise ValueError(f"{key}: expected one of {', '.join(AXES)}, got {quote(value)}")
    if isinstance(f.default, tuple):
        if len(value) != len(f.default) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise ValueError(f"{key}: expected {len(f.default)} finite numbers, got {quote(value)}")
        return
    if isinstance(f.default, (bool, str)):
        if type(value) is not type(f.default):
            raise ValueError(f"{key}: expected a {type(f.default).__name__}, got {quote(value)}")
        return
    if not _is_number(value) or not math.isfinite(value):
        raise ValueError(f"{key}: expected a finite number, got {quote(value)}")
    lo, hi = m["lo"], m["hi"]
    if lo is not None and (value < lo or (m["lo_open"] and value == lo)):
        raise ValueError(
            f"{key}: must be {'above' if m['lo_open'] else 'at least'} {lo / m['scale']:g} {m['unit']}, "
            f"got {value / m['scale']:g}"
        )
    if hi is not None and value > hi * (1 + 1e-12):
        raise ValueError(f"{key}: must be at most {hi / m['scale']:g} {m['unit']}, got {value / m['scale']:g}")


def parameter_table() -> list[tuple[str, str, str, str]]:
    """(YAML key, unit, default in user units, doc) of every setting, for docs/teleop.md and its test."""
    default = TeleopConfig()
    rows = []
    for f in dataclasses.fields(TeleopConfig):
        value = _to_user(f, getattr(default, f.name))
        text = (
            ", ".join(f"{v:g}" for v in value)
            if isinstance(value, list)
            else (
                str(value).lower() if isinstance(value, bool) else (f"{value:g}" if isinstance(value, float) else value)
            )
        )
        rows.append((f.metadata["yaml"], f.metadata["unit"], text, f.metadata["doc"]))
    return rows
