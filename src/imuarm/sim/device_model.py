"""The Sensor Stick's device model: the parameters of one simulated device, their checks, YAML and truth.

DeviceModel is what a YAML device model (e.g. device_model_default.yaml) is parsed into; every field carries its
unit, limits and doc, from which the checks, the file's comments and the table in docs/simulator.md ("Sensor error
model") come. The truth (acc_truth, ...) is what the parameters mean in the form a calibration estimates. The
simulator that turns motion into counts with this model is imuarm.sim.imu_model. The defaults follow the seed's
Table 1 (offsets and gains of the real stick) and the chips' data sheets (noise).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, NamedTuple

import numpy as np

from imuarm import chips, yamlio
from imuarm.quote import quote

FORMAT_VERSION = 1

_G0 = chips.STANDARD_GRAVITY_M_S2
_ACC_LSB_M_S2 = _G0 / chips.ADXL345_LSB_PER_G
_GYR_LSB_RAD_S = math.pi / 180.0 / chips.ITG3200_LSB_PER_DEG_S

# ---------------------------------------------------------------------------------------------------------------------
# Parameter declaration and validation: each field carries its kind, unit, limits and doc in its metadata, so
# validation, YAML comments and the docs table come from one place.


def _param(default, kind, unit, doc, lo=None, hi=None, choices=None, zero_diagonal=False, singular=None):
    meta = dict(
        kind=kind, unit=unit, doc=doc, lo=lo, hi=hi, choices=choices, zero_diagonal=zero_diagonal, singular=singular
    )
    return field(default=default, metadata=meta)


def _is_number(x):
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _is_integer(x):
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _describe(x):
    return f"{type(x).__name__} {quote(x)}"


def _check_number(x, meta, path):
    if not _is_number(x):
        raise ValueError(f"{path}: expected a number, got {_describe(x)}")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{path}: expected a finite number, got {quote(x)}")
    if meta["lo"] is not None and x < meta["lo"]:
        raise ValueError(f"{path}: must be >= {meta['lo']:g} {meta['unit']}, got {quote(x)}")
    if meta["hi"] is not None and x > meta["hi"]:
        raise ValueError(f"{path}: must be <= {meta['hi']:g} {meta['unit']}, got {quote(x)}")
    return x


def _as_list(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (list, tuple)):
        return list(x)
    return None


def _check_vec3(x, meta, path):
    items = _as_list(x)
    if items is None:
        raise ValueError(f"{path}: expected 3 numbers, got {_describe(x)}")
    if len(items) != 3:
        raise ValueError(f"{path}: expected 3 numbers, got {len(items)}")
    return tuple(_check_number(v, meta, f"{path}[{i}]") for i, v in enumerate(items))


def _check_mat3(x, meta, path):
    rows = _as_list(x)
    if rows is None or len(rows) != 3 or any(_as_list(r) is None or len(_as_list(r)) != 3 for r in rows):
        raise ValueError(f"{path}: expected 3×3 numbers (a list of 3 rows of 3), got {quote(x)}")
    m = tuple(
        tuple(_check_number(v, meta, f"{path}[{i}][{j}]") for j, v in enumerate(_as_list(r)))
        for i, r in enumerate(rows)
    )
    if meta["zero_diagonal"] and any(m[i][i] != 0.0 for i in range(3)):
        raise ValueError(
            f"{path}: the diagonal must be 0 (only the 6 off-diagonal angles are used; "
            f"per-axis gain goes in scale_error), got {[m[i][i] for i in range(3)]}"
        )
    if meta["singular"] is not None:
        lo, hi = meta["singular"]
        sv = np.linalg.svd(np.array(m), compute_uv=False)
        if sv.min() < lo or sv.max() > hi:
            raise ValueError(f"{path}: singular values must lie in [{lo:g}, {hi:g}], got {np.round(sv, 4).tolist()}")
    return m


def _check_int(x, meta, path):
    if not _is_integer(x):
        raise ValueError(f"{path}: expected an integer, got {_describe(x)}")
    x = int(x)
    if meta["choices"] is not None and x not in meta["choices"]:
        raise ValueError(f"{path}: must be one of {', '.join(map(str, meta['choices']))}, got {x}")
    if (meta["lo"] is not None and x < meta["lo"]) or (meta["hi"] is not None and x > meta["hi"]):
        raise ValueError(f"{path}: must be an integer {meta['lo']}..{meta['hi']}, got {x}")
    return x


def _check_str(x, meta, path):
    if not isinstance(x, str):
        raise ValueError(f"{path}: expected a string, got {_describe(x)}")
    if meta["choices"] is not None and x not in meta["choices"]:
        raise ValueError(f"{path}: must be one of {', '.join(map(repr, meta['choices']))}, got {quote(x)}")
    return x


def _check_bool(x, meta, path):
    if not isinstance(x, bool):
        raise ValueError(f"{path}: expected true or false, got {_describe(x)}")
    return x


_CHECKS = {
    "float": _check_number,
    "vec3": _check_vec3,
    "mat3": _check_mat3,
    "int": _check_int,
    "str": _check_str,
    "bool": _check_bool,
}


class _Section:
    """Base of the model's sections: validates and normalises every field (to floats and tuples) on construction."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = _CHECKS[f.metadata["kind"]](getattr(self, f.name), f.metadata, f"{self.SECTION}.{f.name}")
            object.__setattr__(self, f.name, value)


_ZERO3 = (0.0, 0.0, 0.0)
_ZERO33 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
_EYE33 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
_MG = 1e-3 * _G0  # one milli-g in m/s²
_DEG = math.pi / 180.0

# ---------------------------------------------------------------------------------------------------------------------
# The model's sections.


@dataclass(frozen=True)
class AccelModel(_Section):
    """ADXL345 errors and settings (sensor board frame)."""

    SECTION: ClassVar[str] = "accel"
    bias_m_s2: tuple = _param(
        (-0.078, 0.109, 1.661),
        "vec3",
        "m/s²",
        "offset at the reference temperature (seed Table 1: −2, 3, 43 LSB)",
        -20.0,
        20.0,
    )
    scale_error: tuple = _param(
        (0.0099, 0.0293, -0.0183), "vec3", "fraction", "sensitivity error against 256 LSB/g (seed Table 1)", -0.5, 0.5
    )
    misalignment_deg: tuple = _param(
        ((0.0, 0.6, -0.4), (-0.5, 0.0, 0.8), (0.7, -0.3, 0.0)),
        "mat3",
        "deg",
        "[i][j]: tilt of sensitive axis i toward board axis j; diagonal 0",
        -10.0,
        10.0,
        zero_diagonal=True,
    )
    noise_density_m_s2_sqrt_hz: tuple = _param(
        (0.00284, 0.00284, 0.00422), "vec3", "m/s²/√Hz", "white noise density (data sheet 290/290/430 µg/√Hz)", 0.0, 1.0
    )
    bias_random_walk_m_s2_per_sqrt_s: tuple = _param(
        (1e-4, 1e-4, 1e-4), "vec3", "m/s²/√s", "bias random walk: bias std grows as this × √t", 0.0, 0.1
    )
    bias_tempco_m_s2_per_c: tuple = _param(
        (0.0039, -0.0029, 0.0098),
        "vec3",
        "m/s²/°C",
        "bias change per °C from temperature.reference_c (0.4, −0.3, 1 mg/°C)",
        -0.1,
        0.1,
    )
    range_g: int = _param(
        16, "int", "g", "DATA_FORMAT range (full resolution): 2, 4, 8 or 16", choices=chips.ADXL345_RANGES_G
    )


@dataclass(frozen=True)
class GyroModel(_Section):
    """ITG-3200 errors and settings (sensor board frame)."""

    SECTION: ClassVar[str] = "gyro"
    bias_rad_s: tuple = _param(
        (-0.0189, -0.0585, -0.0442),
        "vec3",
        "rad/s",
        "zero-rate offset at the reference temperature (seed Table 1: −16, −48, −36 LSB)",
        -1.0,
        1.0,
    )
    scale_error: tuple = _param(
        (-0.0287, -0.0364, -0.0364),
        "vec3",
        "fraction",
        "sensitivity error against 14.375 LSB/(°/s) (seed Table 1)",
        -0.5,
        0.5,
    )
    misalignment_deg: tuple = _param(
        ((0.0, -0.7, 0.5), (0.9, 0.0, -0.4), (-0.6, 0.8, 0.0)),
        "mat3",
        "deg",
        "[i][j]: tilt of sensitive axis i toward board axis j; diagonal 0",
        -10.0,
        10.0,
        zero_diagonal=True,
    )
    g_sensitivity_rad_s_per_m_s2: tuple = _param(
        ((1.8e-4, 0.5e-4, 0.0), (-0.4e-4, 1.5e-4, 0.3e-4), (0.2e-4, 0.0, 1.2e-4)),
        "mat3",
        "rad/s per m/s²",
        "G: rate error per specific force (≈0.1 °/s/g)",
        -0.01,
        0.01,
    )
    noise_density_rad_s_sqrt_hz: tuple = _param(
        (6.63e-4, 6.63e-4, 6.63e-4), "vec3", "rad/s/√Hz", "white noise density (data sheet 0.038 °/s/√Hz)", 0.0, 0.1
    )
    bias_random_walk_rad_s_per_sqrt_s: tuple = _param(
        (2e-5, 2e-5, 2e-5), "vec3", "rad/s/√s", "bias random walk: bias std grows as this × √t", 0.0, 0.01
    )
    bias_tempco_rad_s_per_c: tuple = _param(
        (3.5e-4, -5.2e-4, 2.6e-4),
        "vec3",
        "rad/s/°C",
        "bias change per °C from temperature.reference_c (≈0.02–0.03 °/s/°C)",
        -0.01,
        0.01,
    )
    dlpf_code: int = _param(3, "int", "code", "DLPF_CFG 0..6 (256, 188, 98, 42, 20, 10, 5 Hz)", 0, 6)
    simulate_dlpf: bool = _param(True, "bool", "-", "apply a first-order low-pass at the DLPF bandwidth")


@dataclass(frozen=True)
class MagModel(_Section):
    """HMC58x3 errors and settings (sensor board frame)."""

    SECTION: ClassVar[str] = "mag"
    part: str = _param(
        "HMC5883L", "str", "-", "'HMC5883L' or 'HMC5843' (same ID registers, other tables)", choices=chips.HMC_PARTS
    )
    gain_code: int = _param(1, "int", "code", "CRB GN 0..7 (HMC5883L: 1090 LSB/Ga at 1)", 0, 7)
    rate_code: int = _param(6, "int", "code", "CRA DO 0..6 (HMC5883L: 75 Hz at 6)", 0, 6)
    hard_iron_ut: tuple = _param((8.0, -5.0, 12.0), "vec3", "µT", "h: offset of the reading", -1000.0, 1000.0)
    soft_iron: tuple = _param(
        ((1.02, 0.015, -0.01), (0.015, 0.98, 0.02), (-0.01, 0.02, 1.01)),
        "mat3",
        "-",
        "S: distortion of the field by the board, singular values in [0.5, 2]",
        -2.0,
        2.0,
        singular=(0.5, 2.0),
    )
    scale_error: tuple = _param(
        (0.015, -0.01, 0.02), "vec3", "fraction", "gain error against the data sheet's LSB/Ga", -0.5, 0.5
    )
    misalignment_deg: tuple = _param(
        ((0.0, 1.2, -0.8), (-0.9, 0.0, 1.0), (0.6, -1.1, 0.0)),
        "mat3",
        "deg",
        "[i][j]: tilt of sensitive axis i toward board axis j; diagonal 0",
        -10.0,
        10.0,
        zero_diagonal=True,
    )
    noise_ut: tuple = _param(
        (0.2, 0.2, 0.2), "vec3", "µT", "white noise std of one reading (2 mGa noise floor)", 0.0, 100.0
    )


@dataclass(frozen=True)
class EnvironmentModel(_Section):
    """Local gravity and geomagnetic field (default: Sydney, where the seed's arm stood; approximate)."""

    SECTION: ClassVar[str] = "environment"
    gravity_m_s2: float = _param(_G0, "float", "m/s²", "local gravity", 9.7, 9.9)
    field_ut: float = _param(57.4, "float", "µT", "geomagnetic field magnitude", 0.0, 200.0)
    dip_deg: float = _param(-64.3, "float", "deg", "inclination, positive = field points down (north)", -90.0, 90.0)
    declination_deg: float = _param(12.6, "float", "deg", "magnetic north east of true north (y)", -180.0, 180.0)


@dataclass(frozen=True)
class MountingModel(_Section):
    """Pose of the sensor board in the device body frame."""

    SECTION: ClassVar[str] = "mounting"
    rotation_zyx_deg: tuple = _param(
        _ZERO3, "vec3", "deg", "yaw, pitch, roll of board→body: R_m = Rz(yaw) Ry(pitch) Rx(roll)", -180.0, 180.0
    )
    offset_m: tuple = _param(_ZERO3, "vec3", "m", "r: board origin in the body frame (lever arm)", -2.0, 2.0)


@dataclass(frozen=True)
class TemperatureModel(_Section):
    """Die temperature after power-on: T(t) = start + rise·(1 − exp(−t/τ))."""

    SECTION: ClassVar[str] = "temperature"
    start_c: float = _param(25.0, "float", "°C", "temperature at power-on", -40.0, 85.0)
    warmup_rise_c: float = _param(3.0, "float", "°C", "self-heating rise (final − start)", -50.0, 50.0)
    warmup_time_constant_s: float = _param(300.0, "float", "s", "τ of the warm-up", 1e-3, 1e6)
    reference_c: float = _param(25.0, "float", "°C", "temperature at which the biases are the given ones", -40.0, 85.0)


@dataclass(frozen=True)
class ClockModel(_Section):
    """The device's free-running µs counter against true time."""

    SECTION: ClassVar[str] = "clock"
    offset_s: float = _param(0.0, "float", "s", "counter value at power-on", 0.0, 1e6)
    drift_ppm: float = _param(
        25.0, "float", "ppm", "counter rate error (+ = device clock runs fast)", -10000.0, 10000.0
    )

    def device_us(self, elapsed_s: float) -> float:
        """Device time in µs (not wrapped) after elapsed_s of true time since power-on.

        Summing in µs keeps whole-ppm drifts exact: offset·10⁶ + t·10⁶ + t·drift.
        """
        return self.offset_s * 1e6 + elapsed_s * 1e6 + elapsed_s * self.drift_ppm

    def counter_us(self, elapsed_s: float) -> int:
        """The u32 µs counter the firmware reads; the 1e-6 µs guard absorbs the rounding of the product."""
        return int(math.floor(self.device_us(elapsed_s) + 1e-6)) % (1 << 32)

    def true_s(self, device_us: float) -> float:
        """The true elapsed time at which the (unwrapped) device time reaches device_us: the inverse of device_us."""
        return (device_us - self.offset_s * 1e6) / (1e6 + self.drift_ppm)


_SECTIONS = {
    cls.SECTION: cls
    for cls in (AccelModel, GyroModel, MagModel, EnvironmentModel, MountingModel, TemperatureModel, ClockModel)
}

# ---------------------------------------------------------------------------------------------------------------------
# Truth in the form a calibration solver estimates.


class AccTruth(NamedTuple):
    """measured_m_s2 = K · f + bias_m_s2 (f: specific force)."""

    bias_m_s2: np.ndarray
    K: np.ndarray


class GyroTruth(NamedTuple):
    """measured_rad_s = K · ω + g_sensitivity · f + bias_rad_s."""

    bias_rad_s: np.ndarray
    K: np.ndarray
    g_sensitivity: np.ndarray


class MagTruth(NamedTuple):
    """measured_ut = K · m + hard_iron_ut (m: the geomagnetic field)."""

    hard_iron_ut: np.ndarray
    K: np.ndarray


def misalignment_matrix(angles_deg):
    """M: row i is the unit sensitive axis of sensor axis i, tilted toward board axis j by angles_deg[i][j]."""
    a = np.tan(np.radians(np.array(angles_deg, dtype=float)))
    m = np.eye(3) + a * (1.0 - np.eye(3))
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def zyx_matrix(yaw_deg, pitch_deg, roll_deg):
    """R = Rz(yaw) · Ry(pitch) · Rx(roll)."""
    cz, sz = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    cy, sy = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    cx, sx = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ ry @ rx


# ---------------------------------------------------------------------------------------------------------------------
# The device model.


@dataclass(frozen=True)
class DeviceModel:
    """Every parameter of one simulated Sensor Stick (docs/simulator.md has the table). Immutable; use
    dataclasses.replace to derive variants."""

    accel: AccelModel = field(default_factory=AccelModel)
    gyro: GyroModel = field(default_factory=GyroModel)
    mag: MagModel = field(default_factory=MagModel)
    environment: EnvironmentModel = field(default_factory=EnvironmentModel)
    mounting: MountingModel = field(default_factory=MountingModel)
    temperature: TemperatureModel = field(default_factory=TemperatureModel)
    clock: ClockModel = field(default_factory=ClockModel)

    def __post_init__(self):
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a {cls.__name__}, got {_describe(getattr(self, name))}")

    # --- constructors ------------------------------------------------------------------------------------------------
    @classmethod
    def default(cls) -> DeviceModel:
        """A plausible cheap Sensor Stick (seed Table 1 offsets and gains, data-sheet noise)."""
        return cls()

    @classmethod
    def ideal(cls) -> DeviceModel:
        """A perfect device: no bias, scale error, misalignment, noise, drift, iron or clock error; default chip
        settings and environment. The starting point of hand-computed tests."""
        return cls(
            accel=AccelModel(
                bias_m_s2=_ZERO3,
                scale_error=_ZERO3,
                misalignment_deg=_ZERO33,
                noise_density_m_s2_sqrt_hz=_ZERO3,
                bias_random_walk_m_s2_per_sqrt_s=_ZERO3,
                bias_tempco_m_s2_per_c=_ZERO3,
            ),
            gyro=GyroModel(
                bias_rad_s=_ZERO3,
                scale_error=_ZERO3,
                misalignment_deg=_ZERO33,
                g_sensitivity_rad_s_per_m_s2=_ZERO33,
                noise_density_rad_s_sqrt_hz=_ZERO3,
                bias_random_walk_rad_s_per_sqrt_s=_ZERO3,
                bias_tempco_rad_s_per_c=_ZERO3,
            ),
            mag=MagModel(
                hard_iron_ut=_ZERO3, soft_iron=_EYE33, scale_error=_ZERO3, misalignment_deg=_ZERO33, noise_ut=_ZERO3
            ),
            temperature=TemperatureModel(warmup_rise_c=0.0),
            clock=ClockModel(offset_s=0.0, drift_ppm=0.0),
        )

    @classmethod
    def random(cls, seed) -> DeviceModel:
        """A random but plausible device around the default's orders of magnitude (seeded)."""
        rng = np.random.default_rng(seed)
        return cls(
            accel=_random_accel(rng),
            gyro=_random_gyro(rng),
            mag=_random_mag(rng),
            temperature=TemperatureModel(
                start_c=float(rng.uniform(18.0, 30.0)), warmup_rise_c=float(rng.uniform(1.0, 6.0))
            ),
            clock=ClockModel(offset_s=float(rng.uniform(0.0, 100.0)), drift_ppm=float(rng.uniform(-50.0, 50.0))),
        )

    # --- serialisation -----------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain nested dict (lists, floats, ints, strings) in the YAML layout."""
        out = {"version": FORMAT_VERSION}
        for name in _SECTIONS:
            section = getattr(self, name)
            out[name] = {f.name: _plain(getattr(section, f.name)) for f in dataclasses.fields(section)}
        return out

    @classmethod
    def from_dict(cls, data, base: DeviceModel | None = None) -> DeviceModel:
        """Build and validate from a dict in the YAML layout. Every field is required, unless `base` is given:
        then missing fields are taken from `base` (an explicit partial override)."""
        if not isinstance(data, dict):
            raise ValueError(f"device model: expected a mapping, got {_describe(data)}")
        unknown = sorted(set(data) - set(_SECTIONS) - {"version"})
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown key (known: version, {', '.join(_SECTIONS)})")
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"version: expected {FORMAT_VERSION}, got {quote(data.get('version'))}")
        sections = {}
        for name, section_cls in _SECTIONS.items():
            base_section = None if base is None else getattr(base, name)
            sections[name] = _section_from_dict(section_cls, data.get(name), base_section)
        return cls(**sections)

    @classmethod
    def from_yaml(cls, path, base: DeviceModel | None = None) -> DeviceModel:
        """Load and validate a YAML device model; errors name the file and the field."""
        text = Path(path).read_text(encoding="utf-8")
        return yamlio.parse_as(text, path, lambda data: cls.from_dict(data, base), ValueError, yamlio.Yaml12FloatLoader)

    def to_yaml(self, path) -> None:
        """Write the model as commented YAML (exact floats, so from_yaml gives back an equal model)."""
        Path(path).write_text(self.to_yaml_text(), encoding="utf-8")

    def to_yaml_text(self) -> str:
        lines = [
            "# imuarm simulated device model; fields, units and defaults: docs/simulator.md",
            f"version: {FORMAT_VERSION}",
        ]
        for name in _SECTIONS:
            section = getattr(self, name)
            lines.append(f"{name}:")
            for f in dataclasses.fields(section):
                unit = f.metadata["unit"]
                lines.append(f"  {f.name}: {_yaml_value(getattr(section, f.name))}  # [{unit}] {f.metadata['doc']}")
        return "\n".join(lines) + "\n"

    # --- derived quantities -------------------------------------------------------------------------------------------
    def mounting_matrix(self) -> np.ndarray:
        """R_m: board→body rotation, v_body = R_m · v_board."""
        return zyx_matrix(*self.mounting.rotation_zyx_deg)

    def field_earth_ut(self) -> np.ndarray:
        """Geomagnetic field in ENU: F·(cos I sin D, cos I cos D, −sin I)."""
        env = self.environment
        dip, dec = math.radians(env.dip_deg), math.radians(env.declination_deg)
        return env.field_ut * np.array([math.cos(dip) * math.sin(dec), math.cos(dip) * math.cos(dec), -math.sin(dip)])

    def temperature_c(self, elapsed_s: float) -> float:
        """Die temperature elapsed_s after power-on."""
        tm = self.temperature
        return tm.start_c + tm.warmup_rise_c * (1.0 - math.exp(-max(elapsed_s, 0.0) / tm.warmup_time_constant_s))

    def acc_truth(self, temp_c: float | None = None, frame: str = "sensor") -> AccTruth:
        """True accelerometer model at temp_c (default: the reference temperature), random walk excluded."""
        a = self.accel
        k = np.diag(1.0 + np.array(a.scale_error)) @ misalignment_matrix(a.misalignment_deg)
        return AccTruth(self._biased(a.bias_m_s2, a.bias_tempco_m_s2_per_c, temp_c), self._in_frame(k, frame))

    def gyr_truth(self, temp_c: float | None = None, frame: str = "sensor") -> GyroTruth:
        """True gyro model at temp_c (default: the reference temperature), random walk and DLPF excluded."""
        gm = self.gyro
        k = np.diag(1.0 + np.array(gm.scale_error)) @ misalignment_matrix(gm.misalignment_deg)
        g = np.array(gm.g_sensitivity_rad_s_per_m_s2)
        return GyroTruth(
            self._biased(gm.bias_rad_s, gm.bias_tempco_rad_s_per_c, temp_c),
            self._in_frame(k, frame),
            self._in_frame(g, frame),
        )

    def mag_truth(self, frame: str = "sensor") -> MagTruth:
        """True magnetometer model: K = diag(1 + s) · M · S, offset = hard iron."""
        mm = self.mag
        k = np.diag(1.0 + np.array(mm.scale_error)) @ misalignment_matrix(mm.misalignment_deg) @ np.array(mm.soft_iron)
        return MagTruth(np.array(mm.hard_iron_ut), self._in_frame(k, frame))

    def _biased(self, bias, tempco, temp_c):
        t = self.temperature.reference_c if temp_c is None else float(temp_c)
        return np.array(bias) + np.array(tempco) * (t - self.temperature.reference_c)

    def _in_frame(self, k, frame):
        # The truth acts on board-frame inputs; in the body frame the input is R_mᵀ·v_body.
        if frame == "sensor":
            return k
        if frame == "body":
            return k @ self.mounting_matrix().T
        raise ValueError(f"frame: must be 'sensor' or 'body', got {quote(frame)}")


def _section_from_dict(section_cls, data, base_section):
    name = section_cls.SECTION
    if data is None and base_section is not None:
        return base_section
    if not isinstance(data, dict):
        raise ValueError(f"{name}: expected a mapping, got {_describe(data)}")
    names = [f.name for f in dataclasses.fields(section_cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"{name}.{unknown[0]}: unknown key (known: {', '.join(names)})")
    values = {}
    for n in names:
        if n in data:
            values[n] = data[n]
        elif base_section is not None:
            values[n] = getattr(base_section, n)
        else:
            raise ValueError(f"{name}.{n}: missing key")
    return section_cls(**values)


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _yaml_value(value) -> str:
    # plain strings: the model's only ones are part names, which the file has always written unquoted
    return yamlio.value_text(value, quote_strings=False)


def _random_misalignment(rng, max_deg):
    a = rng.uniform(-max_deg, max_deg, (3, 3))
    np.fill_diagonal(a, 0.0)
    return tuple(tuple(float(v) for v in row) for row in a)


def _tup(arr):
    return tuple(float(v) for v in arr)


def _random_accel(rng):
    d = AccelModel()
    return AccelModel(
        bias_m_s2=_tup(rng.uniform(-45.0, 45.0, 3) * _ACC_LSB_M_S2),
        scale_error=_tup(rng.uniform(-0.03, 0.03, 3)),
        misalignment_deg=_random_misalignment(rng, 1.0),
        noise_density_m_s2_sqrt_hz=_tup(np.array(d.noise_density_m_s2_sqrt_hz) * rng.uniform(0.8, 1.25, 3)),
        bias_random_walk_m_s2_per_sqrt_s=_tup(np.array(d.bias_random_walk_m_s2_per_sqrt_s) * rng.uniform(0.5, 2.0, 3)),
        bias_tempco_m_s2_per_c=_tup(rng.uniform(-1.0, 1.0, 3) * _MG),
        range_g=d.range_g,
    )


def _random_gyro(rng):
    d = GyroModel()
    g_sens = rng.uniform(-2e-4, 2e-4, (3, 3))
    return GyroModel(
        bias_rad_s=_tup(rng.uniform(-50.0, 50.0, 3) * _GYR_LSB_RAD_S),
        scale_error=_tup(rng.uniform(-0.045, 0.045, 3)),
        misalignment_deg=_random_misalignment(rng, 1.0),
        g_sensitivity_rad_s_per_m_s2=tuple(_tup(row) for row in g_sens),
        noise_density_rad_s_sqrt_hz=_tup(np.array(d.noise_density_rad_s_sqrt_hz) * rng.uniform(0.8, 1.25, 3)),
        bias_random_walk_rad_s_per_sqrt_s=_tup(
            np.array(d.bias_random_walk_rad_s_per_sqrt_s) * rng.uniform(0.5, 2.0, 3)
        ),
        bias_tempco_rad_s_per_c=_tup(rng.uniform(-0.03, 0.03, 3) * _DEG),
        dlpf_code=d.dlpf_code,
        simulate_dlpf=d.simulate_dlpf,
    )


def _random_mag(rng):
    d = MagModel()
    off = rng.uniform(-0.03, 0.03, (3, 3))
    soft = np.eye(3) + 0.5 * (off + off.T)  # symmetric, as the soft iron of a fixed board is
    return MagModel(
        part=d.part,
        gain_code=d.gain_code,
        rate_code=d.rate_code,
        hard_iron_ut=_tup(rng.uniform(-15.0, 15.0, 3)),
        soft_iron=tuple(_tup(row) for row in soft),
        scale_error=_tup(rng.uniform(-0.03, 0.03, 3)),
        misalignment_deg=_random_misalignment(rng, 1.5),
        noise_ut=_tup(np.array(d.noise_ut) * rng.uniform(0.8, 1.25, 3)),
    )


def parameter_table():
    """(path, unit, default, doc) of every YAML field, for docs/simulator.md and its test."""
    default = DeviceModel.default()
    rows = []
    for name in _SECTIONS:
        for f in dataclasses.fields(getattr(default, name)):
            value = _yaml_value(getattr(getattr(default, name), f.name))
            rows.append((f"{name}.{f.name}", f.metadata["unit"], value, f.metadata["doc"]))
    return rows
