"""The calibration file: the YAML text of a Calibration (dumps/loads, save/load) and its plain-data layout.

The layout, every field and its unit: docs/calibration.md, "The calibration file". The types, their checks and the
conversion of counts live in imuarm.calibration.model, which needs no YAML; this module is the file's I/O.
Errors name the field (CalibrationFileError, the types' own, so that a bad file and a bad argument read alike).
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from imuarm import yamlio
from imuarm.calibration.model import (
    FORMAT_VERSION,
    Calibration,
    CalibrationFileError,
    MagCal,
    NoiseModel,
    SensorCal,
    _describe,
    _known_keys,
)
from imuarm.quote import quote

FORMAT_NAME = "imuarm-calibration"

FRAME_CONVENTION = (
    "sensor frame = the accelerometer's calibrated frame (right-handed, x y z as printed on the board); "
    "measured = matrix @ true + bias (+ tempco*(T - t_ref_c)) (+ g_sensitivity @ specific_force for the gyro); "
    "mag: measured = matrix @ rotation_to_acc.T @ field_acc_frame + hard_iron_ut; "
    "mounting_rotation: v_mount = mounting_rotation @ v_sensor; quaternions (w,x,y,z) body->ENU"
)

UNITS = {
    "acc": "m/s^2",
    "gyr": "rad/s",
    "mag": "uT",
    "temperature": "degC",
    "time": "s",
    "angle": "rad",
    "acc.tempco": "m/s^2/degC",
    "gyr.tempco": "rad/s/degC",
    "gyr.g_sensitivity": "(rad/s)/(m/s^2)",
    "matrix": "1",
    "mag.dip_deg": "deg",
    "noise.acc_cov": "(m/s^2)^2",
    "noise.gyr_cov": "(rad/s)^2",
    "noise.mag_cov": "uT^2",
    "noise.acc_noise_density": "m/s^2/sqrt(Hz)",
    "noise.gyr_noise_density": "rad/s/sqrt(Hz)",
    "noise.acc_random_walk": "m/s^3/sqrt(Hz)",
    "noise.gyr_random_walk": "rad/s^2/sqrt(Hz)",
    "noise.acc_bias_instability": "m/s^2",
    "noise.gyr_bias_instability": "rad/s",
    "noise.ekf6_r": "rad^2 (roll, pitch, yaw), (rad/s)^2 (p, q, r)",
    "noise.rate_hz": "Hz",
    "counts_to_si.acc": "m/s^2/LSB",
    "counts_to_si.gyr": "rad/s/LSB",
    "counts_to_si.mag": "uT/LSB",
}


# ---------------------------------------------------------------------------------------------------------------------
# YAML file: to_dict / from_dict / save / load.

_SENSOR_KEYS = (
    "bias",
    "bias_std",
    "matrix",
    "matrix_std",
    "tempco",
    "tempco_std",
    "t_ref_c",
    "g_sensitivity",
    "g_sensitivity_std",
)
_MAG_KEYS = (
    "hard_iron_ut",
    "hard_iron_ut_std",
    "matrix",
    "matrix_std",
    "rotation_to_acc",
    "rotation_to_acc_std_rad",
    "field_ut",
    "field_ut_std",
    "dip_deg",
    "dip_deg_std",
)
_NOISE_KEYS = (
    "rate_hz",
    "duration_s",
    "acc_cov",
    "gyr_cov",
    "mag_cov",
    "acc_noise_density",
    "gyr_noise_density",
    "acc_random_walk",
    "gyr_random_walk",
    "acc_bias_instability",
    "gyr_bias_instability",
    "ekf6_r",
)
_TOP_KEYS = (
    "version",
    "format",
    "device_id",
    "created_utc",
    "method",
    "frame_convention",
    "units",
    "counts_to_si",
    "acc",
    "gyr",
    "mag",
    "noise",
    "base_tilt_rad",
    "base_tilt_std_rad",
    "mounting_rotation",
    "mounting_rotation_std_rad",
    "clock_offset_s",
    "clock_offset_std_s",
    "residuals",
    "validation",
    "warnings",
    "determined",
    "kept_nominal",
)
_TOP_REQUIRED = (
    "version",
    "format",
    "device_id",
    "created_utc",
    "method",
    "frame_convention",
    "units",
    "counts_to_si",
    "acc",
    "gyr",
    "mag",
    "noise",
)


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, np.floating):
        return float(v)
    return v


def _section_dict(obj, keys) -> dict | None:
    if obj is None:
        return None
    return {k: _plain(getattr(obj, k)) for k in keys}


def to_dict(cal: Calibration) -> dict:
    """The calibration as plain data (lists, floats, strings, None) in the file's layout."""
    out = {
        "version": cal.version,
        "format": FORMAT_NAME,
        "device_id": cal.device_id,
        "created_utc": cal.created_utc,
        "method": cal.method,
        "frame_convention": FRAME_CONVENTION,
        "units": dict(UNITS),
        "counts_to_si": dict(cal.counts_to_si),
        "acc": _section_dict(cal.acc, _SENSOR_KEYS),
        "gyr": _section_dict(cal.gyr, _SENSOR_KEYS),
        "mag": _section_dict(cal.mag, _MAG_KEYS),
        "noise": _section_dict(cal.noise, _NOISE_KEYS),
    }
    for k in (
        "base_tilt_rad",
        "base_tilt_std_rad",
        "mounting_rotation",
        "mounting_rotation_std_rad",
        "clock_offset_s",
        "clock_offset_std_s",
    ):
        out[k] = _plain(getattr(cal, k))
    out["residuals"], out["validation"] = _plain(cal.residuals), _plain(cal.validation)
    out["warnings"] = list(cal.warnings)
    out["determined"] = None if cal.determined is None else list(cal.determined)
    out["kept_nominal"] = list(cal.kept_nominal)
    return out


def _section(data, keys, required, name):
    if not isinstance(data, dict):
        raise CalibrationFileError(f"{name}: expected a mapping, got {_describe(data)}")
    _known_keys(data, keys, name, required)
    return data


def _record_from_dict(cls, keys, data, name, value=lambda k, v: v):
    """A SensorCal / MagCal / NoiseModel from its mapping: every key required, each value checked by cls._check."""
    d = _section(data, keys, keys, name)
    obj = cls.__new__(cls)
    for k in keys:
        object.__setattr__(obj, k, value(k, d[k]))
    obj._check(name)
    return obj


def _sensor_from_dict(data, name) -> SensorCal:
    return _record_from_dict(SensorCal, _SENSOR_KEYS, data, name)


def _mag_from_dict(data, name) -> MagCal:
    return _record_from_dict(MagCal, _MAG_KEYS, data, name)


def _null_as_nan(k, v):
    """YAML/JSON write NaN (an unknown random walk or instability) as null."""
    if k in ("acc_random_walk", "gyr_random_walk", "acc_bias_instability", "gyr_bias_instability") and isinstance(
        v, list
    ):
        return [np.nan if x is None else x for x in v]
    return v


def _noise_from_dict(data, name) -> NoiseModel:
    return _record_from_dict(NoiseModel, _NOISE_KEYS, data, name, _null_as_nan)


def _check_units(units):
    if not isinstance(units, dict):
        raise CalibrationFileError(f"units: expected a mapping of quantity to unit, got {_describe(units)}")
    for k, unit in UNITS.items():
        if k not in units:
            raise CalibrationFileError(f"units.{k}: missing key")
        if units[k] != unit:
            raise CalibrationFileError(
                f"units.{k}: this imuarm reads {unit!r}, the file says {quote(units[k])}; convert the file"
            )
    unknown = sorted(set(units) - set(UNITS))
    if unknown:
        raise CalibrationFileError(f"units.{unknown[0]}: unknown key")


def from_dict(data) -> Calibration:
    """Validate a dict in the file's layout and build the Calibration; errors name the field."""
    if not isinstance(data, dict):
        raise CalibrationFileError(f"calibration: expected a mapping, got {_describe(data)}")
    if "version" in data and data["version"] != FORMAT_VERSION:
        raise CalibrationFileError(
            f"version: {quote(data['version'])} not supported (this imuarm reads version {FORMAT_VERSION})"
        )
    _known_keys(data, _TOP_KEYS, "calibration", _TOP_REQUIRED)
    if data["format"] != FORMAT_NAME:
        raise CalibrationFileError(f"format: expected {FORMAT_NAME!r}, got {quote(data['format'])}")
    _check_units(data["units"])
    mag = None if data["mag"] is None else _mag_from_dict(data["mag"], "mag")
    noise = None if data["noise"] is None else _noise_from_dict(data["noise"], "noise")
    created = data["created_utc"]
    if isinstance(created, (datetime.datetime, datetime.date)):  # YAML may parse an unquoted time itself
        created = created.strftime("%Y-%m-%dT%H:%M:%SZ")
    return Calibration(
        version=data["version"],
        device_id=data["device_id"],
        created_utc=created,
        method=data["method"],
        counts_to_si=data["counts_to_si"],
        acc=_sensor_from_dict(data["acc"], "acc"),
        gyr=_sensor_from_dict(data["gyr"], "gyr"),
        mag=mag,
        noise=noise,
        base_tilt_rad=data.get("base_tilt_rad"),
        base_tilt_std_rad=data.get("base_tilt_std_rad"),
        mounting_rotation=data.get("mounting_rotation"),
        mounting_rotation_std_rad=data.get("mounting_rotation_std_rad"),
        clock_offset_s=data.get("clock_offset_s"),
        clock_offset_std_s=data.get("clock_offset_std_s"),
        residuals=data.get("residuals") or {},
        validation=data.get("validation") or {},
        warnings=data.get("warnings") or [],
        determined=data.get("determined"),
        kept_nominal=data.get("kept_nominal") or [],
    )


# --- text emitter: exact floats, flow lists, unit comments ---------------------------------------------------------

_COMMENTS = {
    "version": "format version",
    "format": "file type",
    "device_id": "IDENTIFY device_id (null: unknown)",
    "created_utc": "when the calibration ran (UTC)",
    "method": "seed | full | tumble | ferraris | robot-log",
    "counts_to_si": "nominal data-sheet scales applied to raw counts before the correction",
    "acc": "accelerometer, m/s^2",
    "gyr": "gyroscope, rad/s",
    "mag": "magnetometer, uT (null: not calibrated)",
    "noise": "measurement noise (null: not measured)",
    "bias": "b",
    "bias_std": "1 sigma of b",
    "matrix": "K: measured = K true + b",
    "matrix_std": "1 sigma of each element of K",
    "tempco": "c, per degC",
    "t_ref_c": "degC where b holds",
    "g_sensitivity": "G, (rad/s)/(m/s^2)",
    "hard_iron_ut": "h, uT",
    "rotation_to_acc": "R: v_acc = R v_mag",
    "field_ut": "|m| of the local field, uT",
    "dip_deg": "inclination, + down, deg",
    "acc_cov": "(m/s^2)^2 per sample",
    "gyr_cov": "(rad/s)^2 per sample",
    "mag_cov": "uT^2 per sample",
    "acc_noise_density": "m/s^2/sqrt(Hz)",
    "gyr_noise_density": "rad/s/sqrt(Hz)",
    "acc_random_walk": "m/s^3/sqrt(Hz) (null: unknown)",
    "gyr_random_walk": "rad/s^2/sqrt(Hz) (null: unknown)",
    "acc_bias_instability": "m/s^2",
    "gyr_bias_instability": "rad/s",
    "ekf6_r": "var roll, pitch, yaw [rad^2], p, q, r [(rad/s)^2]",
    "rate_hz": "Hz",
    "base_tilt_rad": "(roll, pitch) of the arm base, rad",
    "mounting_rotation": "v_mount = R v_sensor",
    "clock_offset_s": "t_controller = t_device + offset",
    "residuals": "fit residuals (rms; unit in the name)",
    "validation": "held-out residuals (rms; unit in the name)",
    "determined": "parameters the data determined (null: not recorded)",
    "kept_nominal": "parameters the data did not determine: nominal value, sigma = data-sheet tolerance",
}


def _emit(d: dict, indent: int, lines: list, comments: bool = True):
    pad = "  " * indent
    for k, v in d.items():
        comment = f"  # {_COMMENTS[k]}" if comments and k in _COMMENTS else ""
        # one line always: a key yaml would fold over two lines (past 80 characters) makes the file unreadable
        key = k if isinstance(k, str) and k.replace("_", "").replace(".", "").isalnum() else yamlio.value_text(k)
        if isinstance(v, dict) and v:
            lines.append(f"{pad}{key}:{comment}")
            _emit(v, indent + 1, lines, comments=k in ("acc", "gyr", "mag", "noise"))
        elif isinstance(v, dict):
            lines.append(f"{pad}{key}: {{}}{comment}")
        elif k == "warnings" and v:
            lines.append(f"{pad}{key}:")
            lines.extend(f"{pad}  - {yamlio.value_text(w)}" for w in v)
        else:
            lines.append(f"{pad}{key}: {yamlio.value_text(v)}{comment}")


def dumps(cal: Calibration) -> str:
    """The calibration file's text."""
    lines = ['# imuarm calibration file; every field and unit: docs/calibration.md "The calibration file"']
    _emit(to_dict(cal), 0, lines)
    return "\n".join(lines) + "\n"


def loads(text: str, source: str = "calibration") -> Calibration:
    return yamlio.parse_as(text, source, from_dict, CalibrationFileError)


def save(cal: Calibration, path) -> None:
    """Write `cal` as a YAML calibration file (exact floats: load(path) gives back an equal Calibration)."""
    Path(path).write_text(dumps(cal), encoding="utf-8")


def load(path) -> Calibration:
    """Read and validate a calibration file; a bad file raises CalibrationFileError naming the file and field."""
    return loads(Path(path).read_text(encoding="utf-8"), str(path))
