"""The calibration model: per-sensor error models, the noise model, the whole calibration, and counts → SI.

Conventions (docs/calibration.md, "The calibration file"):
  - SI inside: m/s², rad/s, µT, °C, s, rad. Raw counts are first converted with the nominal data-sheet scales
    (`counts_to_si`), then corrected: the calibration estimates what the nominal conversion gets wrong.
  - One triad:   measured = K · true + b + c·(T − T_ref) [+ G · f for the gyro]      (simulator.md, "Truth")
                 true     = K⁻¹ (measured − b − c·(T − T_ref) − G · f)                 (SensorCal.apply)
  - Magnetometer: measured = K · Rᵀ · m_acc + h, R = `rotation_to_acc` (v_acc = R · v_mag), so
                 m_acc    = R · K⁻¹ (measured − h)                                      (MagCal.apply)
  - The calibrated "sensor frame" is the accelerometer's frame as fixed by the method (docs: tumble pins it to
    the accelerometer's z axis and y-z plane; the arm plans to the flange through `mounting_rotation`).
  - Every parameter carries a standard uncertainty (1σ) in a field named `<name>_std`.
The types check every value on construction, with the messages the file reader gives (CalibrationFileError naming
the field); reading and writing the file is imuarm.calibration.file, so that using a calibration needs no YAML.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from imuarm import chips
from imuarm.quote import quote

FORMAT_VERSION = 1
METHODS = ("seed", "full", "tumble", "ferraris", "robot-log")
# Matrices whose condition number is above this are refused: a calibration cannot be that degenerate.
MAX_CONDITION = 1e6
# K is the sensitivity against the data sheets' nominal scale (counts_to_si), so its singular values sit near 1: the
# data sheets allow 0.90..1.10 (ADXL345: 230..282 LSB/g against 256) and 0.94..1.06 (ITG-3200: 14.375 ±6 %). The
# factor ranges below are five to ten times wider, so that no real device is refused but a unit mix-up (°/s for rad/s
# is 57×, g for m/s² 9.8×) or a broken file is. The magnetometer's K also holds soft iron and the field's scaling.
SCALE_RANGE = (0.5, 2.0)
MAG_SCALE_RANGE = (0.2, 5.0)


class CalibrationFileError(ValueError):
    """A calibration file (or dict) that does not describe a valid calibration; the message names the field."""


# ---------------------------------------------------------------------------------------------------------------------
# Validation helpers (used by the dataclasses and by the loader, so both give the same messages).


def _describe(x) -> str:
    if isinstance(x, (list, tuple)):
        return f"a list of {len(x)}"
    if isinstance(x, dict):
        return "a mapping"
    return quote(x)


def _array(value, shape, name, finite=True) -> np.ndarray:
    """value as a float array of `shape`, or CalibrationFileError naming `name`."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise CalibrationFileError(f"{name}: expected {_shape_text(shape)} numbers, got {_describe(value)}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationFileError(f"{name}: expected {_shape_text(shape)} numbers, got {_describe(value)}") from None
    if arr.shape != shape:
        if len(shape) == 2 and arr.ndim >= 1 and arr.shape[0] != shape[0]:
            got = f"{arr.shape[0]} rows"
        elif arr.ndim == 0:
            got = "a single number"
        else:
            got = "shape " + "×".join(str(n) for n in arr.shape)
        raise CalibrationFileError(f"{name}: expected {_shape_text(shape)} numbers, got {got}")
    if finite and not np.all(np.isfinite(arr)):
        raise CalibrationFileError(f"{name}: expected finite numbers, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _shape_text(shape) -> str:
    return "×".join(str(n) for n in shape) if len(shape) > 1 else str(shape[0])


def _nonneg(arr, name):
    if np.any(arr < 0):
        raise CalibrationFileError(f"{name}: uncertainties and variances must be >= 0, got {arr.tolist()}")
    return arr


def _invertible(arr, name):
    cond = np.linalg.cond(arr)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise CalibrationFileError(
            f"{name}: singular matrix (condition number {cond:.3g}); the calibration is "
            "degenerate: re-run it with more distinct poses"
        )
    return arr


def _plausible_scale(arr, name, scale_range):
    """A calibration's K must scale like the sensor: its singular values within scale_range (SCALE_RANGE's note).

    Checked for a whole Calibration (what is saved, loaded and applied), not for each SensorCal: a solver may build
    an implausible one on its way (tumble's 'auto' model tries the full fit first)."""
    sv = np.linalg.svd(arr, compute_uv=False)
    lo, hi = scale_range
    if sv[-1] < lo or sv[0] > hi:
        raise CalibrationFileError(
            f"{name}: singular or implausible scale: its singular values {sv[-1]:.3g}..{sv[0]:.3g} are the "
            f"sensor's sensitivity against the data sheet's nominal scale and must lie within {lo:g}..{hi:g} "
            "(a unit mix-up in the data the calibration was made from, or a damaged file)"
        )


def _float(value, name, positive=False, optional=False):
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise CalibrationFileError(f"{name}: expected a finite number, got {_describe(value)}")
    if positive and not value > 0:
        raise CalibrationFileError(f"{name}: must be > 0, got {quote(value)}")
    return float(value)


def _arrays_equal(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True)


def _fields_equal(x, y) -> bool:
    if type(x) is not type(y):
        return False
    for f in dataclasses.fields(x):
        a, b = getattr(x, f.name), getattr(y, f.name)
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            if not _arrays_equal(a, b):
                return False
        elif a != b:
            return False
    return True


# ---------------------------------------------------------------------------------------------------------------------
# One inertial triad.

_ZERO3 = np.zeros(3)
_ZERO33 = np.zeros((3, 3))


@dataclass(frozen=True, eq=False)
class SensorCal:
    """One triad (accelerometer or gyro): measured = K·true + b + c·(T − T_ref) [+ G·f], in nominal SI units.

    bias            b, m/s² or rad/s (at t_ref_c)
    matrix          K (3×3): scale on the diagonal, misalignment / cross-axis off it; row i = what axis i senses
    bias_std        1σ of b;  matrix_std: 1σ of each element of K
    tempco          c, bias change per °C (m/s²/°C or rad/s/°C), t_ref_c: the temperature where b holds
    g_sensitivity   G (gyro only), (rad/s)/(m/s²): rate error per specific force f (sensor frame)
    """

    bias: np.ndarray
    matrix: np.ndarray
    bias_std: np.ndarray
    matrix_std: np.ndarray
    tempco: np.ndarray = field(default_factory=lambda: _ZERO3.copy())
    t_ref_c: float = 25.0
    g_sensitivity: np.ndarray = field(default_factory=lambda: _ZERO33.copy())
    tempco_std: np.ndarray = field(default_factory=lambda: _ZERO3.copy())
    g_sensitivity_std: np.ndarray = field(default_factory=lambda: _ZERO33.copy())

    def __post_init__(self):
        self._check("sensor")

    def _check(self, name):
        s = object.__setattr__
        s(self, "bias", _array(self.bias, (3,), f"{name}.bias"))
        s(self, "matrix", _invertible(_array(self.matrix, (3, 3), f"{name}.matrix"), f"{name}.matrix"))
        s(self, "bias_std", _nonneg(_array(self.bias_std, (3,), f"{name}.bias_std"), f"{name}.bias_std"))
        s(self, "matrix_std", _nonneg(_array(self.matrix_std, (3, 3), f"{name}.matrix_std"), f"{name}.matrix_std"))
        s(self, "tempco", _array(self.tempco, (3,), f"{name}.tempco"))
        s(self, "t_ref_c", _float(self.t_ref_c, f"{name}.t_ref_c"))
        s(self, "g_sensitivity", _array(self.g_sensitivity, (3, 3), f"{name}.g_sensitivity"))
        s(self, "tempco_std", _nonneg(_array(self.tempco_std, (3,), f"{name}.tempco_std"), f"{name}.tempco_std"))
        s(
            self,
            "g_sensitivity_std",
            _nonneg(_array(self.g_sensitivity_std, (3, 3), f"{name}.g_sensitivity_std"), f"{name}.g_sensitivity_std"),
        )
        inv = np.linalg.inv(self.matrix)
        inv.setflags(write=False)
        s(self, "_inverse", inv)

    @classmethod
    def identity(cls) -> SensorCal:
        """No correction: K = I, b = 0, all uncertainties 0."""
        return cls(bias=_ZERO3, matrix=np.eye(3), bias_std=_ZERO3, matrix_std=_ZERO33)

    @property
    def correction(self) -> np.ndarray:
        """K⁻¹, the matrix apply() multiplies by (what the firmware stores)."""
        return self._inverse

    def forward(self, true, temp_c=None, specific_force=None) -> np.ndarray:
        """The model itself: measured = K·true + b + c·(T − T_ref) + G·f (N×3 or 3)."""
        x = np.asarray(true, dtype=float)
        out = x @ self.matrix.T + self._offset(x.shape, temp_c, specific_force)
        return out

    def apply(self, measured, temp_c=None, specific_force=None) -> np.ndarray:
        """true = K⁻¹ (measured − b − c·(T − T_ref) − G·f); measured N×3 or 3, temp_c scalar or N, f like measured."""
        m = np.asarray(measured, dtype=float)
        if m.shape[-1:] != (3,) or m.ndim > 2:
            raise ValueError(f"measured: expected shape (3,) or (N, 3), got {m.shape}")
        return (m - self._offset(m.shape, temp_c, specific_force)) @ self._inverse.T

    def _offset(self, shape, temp_c, specific_force):
        # b + c·(T − T_ref) + G·f, broadcast to `shape`
        off = np.broadcast_to(self.bias, shape).copy()
        if temp_c is not None:
            dt = np.asarray(temp_c, dtype=float) - self.t_ref_c
            off = off + (dt[..., None] if dt.ndim else dt) * self.tempco
        if specific_force is not None:
            f = np.asarray(specific_force, dtype=float)
            off = off + f @ self.g_sensitivity.T
        return off

    def __eq__(self, other):
        return _fields_equal(self, other)

    __hash__ = None


# ---------------------------------------------------------------------------------------------------------------------
# Magnetometer.


@dataclass(frozen=True, eq=False)
class MagCal:
    """measured = K · Rᵀ · m_acc + h (µT); apply() gives m_acc = R · K⁻¹ (measured − h), in the accelerometer frame.

    hard_iron_ut     h (µT)
    matrix           K (3×3): soft iron × scale × misalignment, acting in the magnetometer's own frame
    rotation_to_acc  R (3×3, orthonormal, det +1): v_acc = R · v_mag; the magnetometer's frame against the acc's
    field_ut         |m| of the local field the fit was scaled to (µT); dip_deg: its inclination, + = downward
    *_std            1σ; rotation_to_acc_std_rad: of the small rotation angles about acc x, y, z
    """

    hard_iron_ut: np.ndarray
    matrix: np.ndarray
    rotation_to_acc: np.ndarray
    field_ut: float
    dip_deg: float
    hard_iron_ut_std: np.ndarray = field(default_factory=lambda: _ZERO3.copy())
    matrix_std: np.ndarray = field(default_factory=lambda: _ZERO33.copy())
    rotation_to_acc_std_rad: np.ndarray = field(default_factory=lambda: _ZERO3.copy())
    field_ut_std: float = 0.0
    dip_deg_std: float = 0.0

    def __post_init__(self):
        self._check("mag")

    def _check(self, name):
        s = object.__setattr__
        s(self, "hard_iron_ut", _array(self.hard_iron_ut, (3,), f"{name}.hard_iron_ut"))
        s(self, "matrix", _invertible(_array(self.matrix, (3, 3), f"{name}.matrix"), f"{name}.matrix"))
        r = _array(self.rotation_to_acc, (3, 3), f"{name}.rotation_to_acc")
        if np.max(np.abs(r @ r.T - np.eye(3))) > 1e-6 or np.linalg.det(r) < 0:
            raise CalibrationFileError(f"{name}.rotation_to_acc: expected a rotation matrix (orthonormal, det +1)")
        s(self, "rotation_to_acc", r)
        s(self, "field_ut", _float(self.field_ut, f"{name}.field_ut", positive=True))
        s(self, "dip_deg", _float(self.dip_deg, f"{name}.dip_deg"))
        if not -90.0 <= self.dip_deg <= 90.0:
            raise CalibrationFileError(f"{name}.dip_deg: must be within -90..90 deg, got {self.dip_deg}")
        for f in ("hard_iron_ut_std", "rotation_to_acc_std_rad"):
            s(self, f, _nonneg(_array(getattr(self, f), (3,), f"{name}.{f}"), f"{name}.{f}"))
        s(self, "matrix_std", _nonneg(_array(self.matrix_std, (3, 3), f"{name}.matrix_std"), f"{name}.matrix_std"))
        for f in ("field_ut_std", "dip_deg_std"):
            v = _float(getattr(self, f), f"{name}.{f}")
            if v < 0:
                raise CalibrationFileError(f"{name}.{f}: uncertainties must be >= 0, got {v}")
            s(self, f, v)
        s(self, "_correction", r @ np.linalg.inv(self.matrix))

    @classmethod
    def identity(cls, field_ut: float = 50.0, dip_deg: float = 0.0) -> MagCal:
        return cls(hard_iron_ut=_ZERO3, matrix=np.eye(3), rotation_to_acc=np.eye(3), field_ut=field_ut, dip_deg=dip_deg)

    @property
    def correction(self) -> np.ndarray:
        """R · K⁻¹, the one matrix apply() multiplies by."""
        return self._correction

    def forward(self, m_acc) -> np.ndarray:
        """measured = K · Rᵀ · m_acc + h."""
        return np.asarray(m_acc, dtype=float) @ (self.matrix @ self.rotation_to_acc.T).T + self.hard_iron_ut

    def apply(self, measured) -> np.ndarray:
        """The field in the accelerometer frame: R · K⁻¹ (measured − h), µT (N×3 or 3)."""
        return (np.asarray(measured, dtype=float) - self.hard_iron_ut) @ self._correction.T

    def __eq__(self, other):
        return _fields_equal(self, other)

    __hash__ = None


# ---------------------------------------------------------------------------------------------------------------------
# Noise.


@dataclass(frozen=True, eq=False)
class NoiseModel:
    """Measurement noise of the calibrated signals at `rate_hz` (docs/calibration.md, "Noise and Allan deviation").

    acc_cov, gyr_cov, mag_cov   full 3×3 covariance of one sample (discrete), (m/s²)², (rad/s)², µT² (mag: None
                                when there was no magnetometer data)
    *_noise_density             white noise N per axis, continuous: m/s²/√Hz, rad/s/√Hz (Allan at τ = 1 s);
                                σ_discrete = N·√rate_hz
    *_random_walk               bias (rate) random walk K per axis: m/s³/√Hz, rad/s²/√Hz (Allan +½ line at 3 s);
                                NaN when the recording was too short to show it
    *_bias_instability          B per axis: min of the Allan deviation / 0.664 (m/s², rad/s); NaN if unknown
    ekf6_r                      R of the report's EKF (Eq. 8): var(roll_acc), var(pitch_acc), var(yaw) [rad²],
                                var(p), var(q), var(r) [(rad/s)²]; the yaw variance is a setting
    """

    acc_cov: np.ndarray
    gyr_cov: np.ndarray
    mag_cov: np.ndarray | None
    acc_noise_density: np.ndarray
    gyr_noise_density: np.ndarray
    acc_random_walk: np.ndarray
    gyr_random_walk: np.ndarray
    gyr_bias_instability: np.ndarray
    ekf6_r: np.ndarray
    rate_hz: float
    acc_bias_instability: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    duration_s: float | None = None

    def __post_init__(self):
        self._check("noise")

    def _check(self, name):
        s = object.__setattr__
        for f in ("acc_cov", "gyr_cov", "mag_cov"):
            v = getattr(self, f)
            if v is None and f == "mag_cov":
                continue
            arr = _array(v, (3, 3), f"{name}.{f}")
            scale = max(float(np.max(np.abs(arr))), 1e-300)
            if np.max(np.abs(arr - arr.T)) > 1e-9 * scale or np.min(np.linalg.eigvalsh(arr)) < -1e-9 * scale:
                raise CalibrationFileError(f"{name}.{f}: a covariance must be symmetric positive semi-definite")
            s(self, f, arr)
        for f in ("acc_noise_density", "gyr_noise_density"):
            s(self, f, _nonneg(_array(getattr(self, f), (3,), f"{name}.{f}"), f"{name}.{f}"))
        for f in ("acc_random_walk", "gyr_random_walk", "gyr_bias_instability", "acc_bias_instability"):
            arr = _array(getattr(self, f), (3,), f"{name}.{f}", finite=False)
            if np.any(np.isinf(arr)) or np.any(arr < 0):
                raise CalibrationFileError(f"{name}.{f}: expected numbers >= 0 or NaN (unknown), got {arr.tolist()}")
            s(self, f, arr)
        r = _array(self.ekf6_r, (6,), f"{name}.ekf6_r")
        if np.any(r <= 0):
            raise CalibrationFileError(f"{name}.ekf6_r: variances must be > 0, got {r.tolist()}")
        s(self, "ekf6_r", r)
        s(self, "rate_hz", _float(self.rate_hz, f"{name}.rate_hz", positive=True))
        s(self, "duration_s", _float(self.duration_s, f"{name}.duration_s", positive=True, optional=True))

    def __eq__(self, other):
        return _fields_equal(self, other)

    __hash__ = None


# ---------------------------------------------------------------------------------------------------------------------
# The whole calibration.


def nominal_counts_to_si(mag_part: str | None = "HMC5883L", mag_gain_code: int | None = 1) -> dict:
    """The data sheets' count→SI scales (imuarm.chips) in the calibration file's layout."""
    out = {
        "acc_m_s2_per_lsb": float(chips.acc_counts_to_m_s2(1.0)),
        "gyr_rad_s_per_lsb": float(chips.gyr_counts_to_rad_s(1.0)),
        "mag_ut_per_lsb": None,
        "mag_part": mag_part,
        "mag_gain_code": mag_gain_code,
    }
    if mag_part is not None:
        out["mag_ut_per_lsb"] = float(chips.mag_counts_to_ut(1.0, mag_part, mag_gain_code))
    return out


def _check_counts_to_si(d, name="counts_to_si") -> dict:
    if not isinstance(d, dict):
        raise CalibrationFileError(f"{name}: expected a mapping, got {_describe(d)}")
    keys = ("acc_m_s2_per_lsb", "gyr_rad_s_per_lsb", "mag_ut_per_lsb", "mag_part", "mag_gain_code")
    _known_keys(d, keys, name, required=keys)
    out = {
        "acc_m_s2_per_lsb": _float(d["acc_m_s2_per_lsb"], f"{name}.acc_m_s2_per_lsb", positive=True),
        "gyr_rad_s_per_lsb": _float(d["gyr_rad_s_per_lsb"], f"{name}.gyr_rad_s_per_lsb", positive=True),
        "mag_ut_per_lsb": _float(d["mag_ut_per_lsb"], f"{name}.mag_ut_per_lsb", positive=True, optional=True),
    }
    part, gain = d["mag_part"], d["mag_gain_code"]
    if part is not None and part not in chips.HMC_PARTS:
        raise CalibrationFileError(
            f"{name}.mag_part: must be one of {', '.join(chips.HMC_PARTS)} or null, got {quote(part)}"
        )
    if gain is not None and (isinstance(gain, bool) or not isinstance(gain, numbers.Integral) or not 0 <= gain <= 7):
        raise CalibrationFileError(f"{name}.mag_gain_code: must be an integer 0..7 or null, got {quote(gain)}")
    out["mag_part"], out["mag_gain_code"] = part, None if gain is None else int(gain)
    return out


def _known_keys(d, keys, name, required=()):
    unknown = sorted(set(d) - set(keys))
    if unknown:
        raise CalibrationFileError(f"{name}.{unknown[0]}: unknown key (known: {', '.join(keys)})")
    for k in required:
        if k not in d:
            raise CalibrationFileError(f"{name}.{k}: missing key")


def _check_metrics(d, name) -> dict:
    if not isinstance(d, dict):
        raise CalibrationFileError(f"{name}: expected a mapping of name to number, got {_describe(d)}")
    out = {}
    for k, v in d.items():
        if not isinstance(k, str):
            raise CalibrationFileError(f"{name}: keys must be strings, got {quote(k)}")
        if isinstance(v, (list, tuple, np.ndarray)):
            arr = np.asarray(v, dtype=float)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise CalibrationFileError(f"{name}.{k}: expected a finite number or a list of them")
            out[k] = [float(x) for x in arr]
        else:
            out[k] = _float(v if not isinstance(v, np.floating) else float(v), f"{name}.{k}")
    return out


def utc_now_text() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


@dataclass(frozen=True, eq=False)
class Calibration:
    """Everything one calibration run found; imuarm.calibration.file writes and reads it (docs/calibration.md)."""

    version: int
    device_id: int | None
    created_utc: str
    method: str
    counts_to_si: dict
    acc: SensorCal
    gyr: SensorCal
    mag: MagCal | None = None
    noise: NoiseModel | None = None
    base_tilt_rad: tuple | None = None  # (roll, pitch) of the arm's base against level
    mounting_rotation: np.ndarray | None = None  # v_mount = mounting_rotation @ v_sensor
    clock_offset_s: float | None = None  # t_controller = t_device + clock_offset_s
    residuals: dict = field(default_factory=dict)
    validation: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    base_tilt_std_rad: tuple | None = None
    mounting_rotation_std_rad: np.ndarray | None = None  # 1σ of the small rotation angles about x, y, z
    clock_offset_std_s: float | None = None
    # Which parameters the data determined (file names: "acc.matrix[0][1]", "gyr.bias[2]"; None: not recorded, as in
    # files written before this field) and which were kept at their nominal values (σ = the data sheet's tolerance).
    determined: list | None = None
    kept_nominal: list = field(default_factory=list)

    def __post_init__(self):
        s = object.__setattr__
        if self.version != FORMAT_VERSION:
            raise CalibrationFileError(
                f"version: {quote(self.version)} not supported (this imuarm reads version {FORMAT_VERSION})"
            )
        if self.device_id is not None and (
            isinstance(self.device_id, bool)
            or not isinstance(self.device_id, numbers.Integral)
            or not 0 <= self.device_id < 2**32
        ):
            raise CalibrationFileError(f"device_id: expected an integer 0..2^32-1 or null, got {quote(self.device_id)}")
        if not isinstance(self.created_utc, str) or not self.created_utc:
            raise CalibrationFileError(
                f"created_utc: expected an ISO 8601 UTC time text, got {quote(self.created_utc)}"
            )
        if self.method not in METHODS:
            raise CalibrationFileError(f"method: must be one of {', '.join(METHODS)}, got {quote(self.method)}")
        s(self, "counts_to_si", _check_counts_to_si(self.counts_to_si))
        for name, cls in (("acc", SensorCal), ("gyr", SensorCal), ("mag", MagCal), ("noise", NoiseModel)):
            v = getattr(self, name)
            if v is None and name in ("mag", "noise"):
                continue
            if not isinstance(v, cls):
                raise CalibrationFileError(f"{name}: expected a {cls.__name__}, got {_describe(v)}")
            if name != "noise":
                _plausible_scale(v.matrix, f"{name}.matrix", MAG_SCALE_RANGE if name == "mag" else SCALE_RANGE)
        self._check_extrinsics()
        s(self, "residuals", _check_metrics(self.residuals, "residuals"))
        s(self, "validation", _check_metrics(self.validation, "validation"))
        if not isinstance(self.warnings, (list, tuple)) or not all(isinstance(w, str) for w in self.warnings):
            raise CalibrationFileError("warnings: expected a list of texts")
        s(self, "warnings", list(self.warnings))
        for name in ("determined", "kept_nominal"):
            v = getattr(self, name)
            if v is None and name == "determined":
                continue
            if not isinstance(v, (list, tuple)) or not all(isinstance(w, str) for w in v):
                raise CalibrationFileError(f"{name}: expected a list of parameter names")
            s(self, name, list(v))

    def _check_extrinsics(self):
        s = object.__setattr__
        if self.base_tilt_rad is not None:
            s(self, "base_tilt_rad", tuple(float(x) for x in _array(self.base_tilt_rad, (2,), "base_tilt_rad")))
        if self.base_tilt_std_rad is not None:
            arr = _nonneg(_array(self.base_tilt_std_rad, (2,), "base_tilt_std_rad"), "base_tilt_std_rad")
            s(self, "base_tilt_std_rad", tuple(float(x) for x in arr))
        if self.mounting_rotation is not None:
            r = _array(self.mounting_rotation, (3, 3), "mounting_rotation")
            if np.max(np.abs(r @ r.T - np.eye(3))) > 1e-6 or np.linalg.det(r) < 0:
                raise CalibrationFileError("mounting_rotation: expected a rotation matrix (orthonormal, det +1)")
            s(self, "mounting_rotation", r)
        if self.mounting_rotation_std_rad is not None:
            s(
                self,
                "mounting_rotation_std_rad",
                _nonneg(
                    _array(self.mounting_rotation_std_rad, (3,), "mounting_rotation_std_rad"),
                    "mounting_rotation_std_rad",
                ),
            )
        s(self, "clock_offset_s", _float(self.clock_offset_s, "clock_offset_s", optional=True))
        std = _float(self.clock_offset_std_s, "clock_offset_std_s", optional=True)
        if std is not None and std < 0:
            raise CalibrationFileError(f"clock_offset_std_s: uncertainties must be >= 0, got {std}")
        s(self, "clock_offset_std_s", std)

    @classmethod
    def nominal(cls, device_id=None, mag_part="HMC5883L", mag_gain_code=1, method="seed") -> Calibration:
        """The data sheets' scales and no correction (what an uncalibrated host uses)."""
        mag = None if mag_part is None else MagCal.identity()
        return cls(
            version=FORMAT_VERSION,
            device_id=device_id,
            created_utc=utc_now_text(),
            method=method,
            counts_to_si=nominal_counts_to_si(mag_part, mag_gain_code),
            acc=SensorCal.identity(),
            gyr=SensorCal.identity(),
            mag=mag,
            warnings=["nominal data-sheet scales: not calibrated"],
        )

    def apply_counts(self, acc_counts, gyr_counts, mag_counts=None, temp_counts=None):
        """Raw counts (N×3 or 3) → (acc m/s², gyr rad/s, mag µT or None), in the sensor (accelerometer) frame.

        temp_counts: ITG-3200 TEMP_OUT (N or scalar) for the temperature terms; None: at t_ref (no correction).
        The gyro's g-sensitivity uses the calibrated specific force of the same sample.
        """
        c = self.counts_to_si
        if (
            type(acc_counts) is np.ndarray
            and acc_counts.shape == (3,)
            and acc_counts.dtype == np.float64
            and type(gyr_counts) is np.ndarray
            and gyr_counts.shape == (3,)
            and gyr_counts.dtype == np.float64
            and (temp_counts is None or isinstance(temp_counts, (int, float)))
        ):
            return self._apply_counts_one(acc_counts, gyr_counts, mag_counts, temp_counts)
        temp_c = None if temp_counts is None else chips.temp_counts_to_c(np.asarray(temp_counts, dtype=float))
        acc = self.acc.apply(np.asarray(acc_counts, dtype=float) * c["acc_m_s2_per_lsb"], temp_c)
        gyr = self.gyr.apply(np.asarray(gyr_counts, dtype=float) * c["gyr_rad_s_per_lsb"], temp_c, acc)
        mag = None
        if mag_counts is not None:
            if self.mag is None or c["mag_ut_per_lsb"] is None:
                raise ValueError("mag_counts: this calibration has no magnetometer part (mag: null)")
            mag = self.mag.apply(np.asarray(mag_counts, dtype=float) * c["mag_ut_per_lsb"])
        return acc, gyr, mag

    def _apply_counts_one(self, acc_counts, gyr_counts, mag_counts, temp_counts):
        """apply_counts for one sample (float (3,) arrays, a scalar temperature): the C conversion (sample_converter).

        The same operations in the same order as the general path (SensorCal.apply / _offset / MagCal.apply); the
        results differ from it only by how numpy's BLAS rounds the 3×3 products (it may fuse and reorder them), a
        few ulp (tests/test_calibration_apply_c.py).
        """
        return self.sample_converter().apply_sensor(acc_counts, gyr_counts, mag_counts, temp_counts)

    def sample_converter(self):
        """The per-sample conversion in C (imuarm._core.Cal, core/calib.c), built on first use and kept.

        conv.apply(acc, gyr, mag, temp) → (acc m/s², gyr rad/s, mag µT or None) in the mount (device body) frame,
        conv.apply_sensor(…) in the sensor frame (= apply_counts); counts as 3 numbers each (DeviceSample's tuples
        of ints, lists or float arrays), mag None: no magnetometer sample, temp: TEMP_OUT counts or None; results
        are fresh numpy (3,) float arrays. ValueError for magnetometer counts when there is no magnetometer part.
        """
        conv = self.__dict__.get("_sample_converter")
        if conv is None:
            conv = _sample_converter(self)
            object.__setattr__(self, "_sample_converter", conv)
        return conv

    def apply_si(self, acc_m_s2, gyr_rad_s, mag_ut=None, temp_c=None):
        """Like apply_counts for signals already converted with the nominal scales."""
        acc = self.acc.apply(acc_m_s2, temp_c)
        gyr = self.gyr.apply(gyr_rad_s, temp_c, acc)
        mag = None if mag_ut is None or self.mag is None else self.mag.apply(mag_ut)
        return acc, gyr, mag

    def to_mount(self, v) -> np.ndarray:
        """Sensor-frame vectors (N×3 or 3) in the mount (flange / handheld body) frame; identity without a mount."""
        v = np.asarray(v, dtype=float)
        return v if self.mounting_rotation is None else v @ self.mounting_rotation.T

    def replace(self, **changes) -> Calibration:
        return dataclasses.replace(self, **changes)

    def __getstate__(self):
        # the C converter is derived (and cannot be pickled): copies and unpickled calibrations build their own
        state = dict(self.__dict__)
        state.pop("_sample_converter", None)
        return state

    def __eq__(self, other):
        return _fields_equal(self, other)

    __hash__ = None


def _sample_converter(cal: Calibration):
    """imuarm._core.Cal of `cal`: nominal scales, b, K⁻¹, c, T_ref of each triad, G, h, R K_m⁻¹ and the mount."""
    from imuarm import _core  # here, not at the top: the model and its file need no compiled extension

    c, acc, gyr = cal.counts_to_si, cal.acc, cal.gyr
    mag = cal.mag if c["mag_ut_per_lsb"] is not None else None  # no scale: magnetometer counts are refused
    return _core.Cal(
        acc_scale=c["acc_m_s2_per_lsb"],
        acc_bias=acc.bias,
        acc_correction=acc.correction,
        acc_tempco=acc.tempco,
        acc_t_ref_c=acc.t_ref_c,
        gyr_scale=c["gyr_rad_s_per_lsb"],
        gyr_bias=gyr.bias,
        gyr_correction=gyr.correction,
        gyr_tempco=gyr.tempco,
        gyr_t_ref_c=gyr.t_ref_c,
        gyr_g_sensitivity=gyr.g_sensitivity,
        mag_scale=None if mag is None else c["mag_ut_per_lsb"],
        mag_hard_iron_ut=None if mag is None else mag.hard_iron_ut,
        mag_correction=None if mag is None else mag.correction,
        mount=cal.mounting_rotation,
    )
