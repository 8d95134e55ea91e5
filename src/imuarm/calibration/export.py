"""Exports of a Calibration: Kalibr imu.yaml, a C header for the firmware, the device's binary blob, and JSON.

The blob is what WRITE_CALIB stores in the device's 512-byte calibration area (docs/calibration.md, "Exports"):

    offset size  field
     0     4     magic "IMCL"
     4     1     blob format version (1)
     5     1     flags: bit 0 magnetometer block present, bit 1 noise block present
     6     2     payload length in bytes (u16 LE)
     8     4     device_id (u32 LE; 0xFFFFFFFF = unknown)
    12     1     method (0 seed, 1 full, 2 tumble, 3 ferraris, 4 robot-log)
    13     1     magnetometer part (0 none, 1 HMC5843, 2 HMC5883L: IDENTIFY's codes)
    14     1     magnetometer CRB gain code (0xFF = none)
    15     1     reserved (0)
    16     4n    payload: float32 LE, the blocks of BLOB_LAYOUT in order
    16+4n  2     CRC-16/CCITT-FALSE (u16 LE) of bytes 0 .. 16+4n−1
"""

from __future__ import annotations

import json
import math
import struct

import numpy as np

from imuarm.calibration.file import from_dict, to_dict
from imuarm.calibration.model import FORMAT_VERSION, Calibration, CalibrationFileError, MagCal, NoiseModel, SensorCal
from imuarm.protocol.frame import crc16
from imuarm.yamlio import float_text

BLOB_MAGIC = b"IMCL"
BLOB_VERSION = 1
BLOB_STORE_SIZE = 512
BLOB_HEADER = struct.Struct("<4sBBHIBBBB")
BLOB_FLAG_MAG = 0x01
BLOB_FLAG_NOISE = 0x02
_METHOD_CODES = {"seed": 0, "full": 1, "tumble": 2, "ferraris": 3, "robot-log": 4}
_MAG_PART_CODES = {None: 0, "HMC5843": 1, "HMC5883L": 2}
_NO_DEVICE = 0xFFFFFFFF
_NO_GAIN = 0xFF

# (block, field, number of float32): the payload, in order. Matrices are row-major.
_TRIAD = (("scale_si_per_lsb", 1), ("bias", 3), ("matrix", 9), ("tempco", 3), ("t_ref_c", 1))
BLOB_LAYOUT = (
    tuple(("acc", f, n) for f, n in _TRIAD)
    + tuple(("gyr", f, n) for f, n in _TRIAD)
    + (("gyr", "g_sensitivity", 9),)
    + (
        ("mag", "scale_si_per_lsb", 1),
        ("mag", "hard_iron_ut", 3),
        ("mag", "matrix", 9),
        ("mag", "rotation_to_acc", 9),
        ("mag", "field_ut", 1),
        ("mag", "dip_deg", 1),
    )
    + (
        ("noise", "rate_hz", 1),
        ("noise", "ekf6_r", 6),
        ("noise", "acc_cov_upper", 6),
        ("noise", "gyr_cov_upper", 6),
        ("noise", "acc_noise_density", 3),
        ("noise", "gyr_noise_density", 3),
        ("noise", "acc_random_walk", 3),
        ("noise", "gyr_random_walk", 3),
    )
)
_UPPER = np.triu_indices(3)  # xx xy xz yy yz zz


class BlobError(ValueError):
    """A calibration blob that is not one: wrong magic, version, length or CRC."""


def blob_offsets(blocks=("acc", "gyr", "mag", "noise")) -> list[tuple[str, int, int]]:
    """(name, byte offset, float count) of each payload field when `blocks` are present."""
    out, offset = [], BLOB_HEADER.size
    for block, name, n in BLOB_LAYOUT:
        if block in blocks:
            out.append((f"{block}.{name}", offset, n))
            offset += 4 * n
    return out


def _triad_values(sc: SensorCal, scale: float, gyro: bool) -> list[float]:
    vals = [scale, *sc.bias, *sc.matrix.ravel(), *sc.tempco, sc.t_ref_c]
    return vals + (list(sc.g_sensitivity.ravel()) if gyro else [])


def _noise_values(nm: NoiseModel) -> list[float]:
    return [
        nm.rate_hz,
        *nm.ekf6_r,
        *nm.acc_cov[_UPPER],
        *nm.gyr_cov[_UPPER],
        *nm.acc_noise_density,
        *nm.gyr_noise_density,
        *nm.acc_random_walk,
        *nm.gyr_random_walk,
    ]


def to_blob(cal: Calibration) -> bytes:
    """The device's calibration blob (≤ 512 bytes; layout in this module's docstring and docs/calibration.md)."""
    c = cal.counts_to_si
    values = _triad_values(cal.acc, c["acc_m_s2_per_lsb"], False) + _triad_values(cal.gyr, c["gyr_rad_s_per_lsb"], True)
    flags = 0
    if cal.mag is not None and c["mag_ut_per_lsb"] is not None:
        flags |= BLOB_FLAG_MAG
        m = cal.mag
        values += [
            c["mag_ut_per_lsb"],
            *m.hard_iron_ut,
            *m.matrix.ravel(),
            *m.rotation_to_acc.ravel(),
            m.field_ut,
            m.dip_deg,
        ]
    if cal.noise is not None:
        flags |= BLOB_FLAG_NOISE
        values += _noise_values(cal.noise)
    payload = struct.pack(f"<{len(values)}f", *values)
    gain = c["mag_gain_code"]
    header = BLOB_HEADER.pack(
        BLOB_MAGIC,
        BLOB_VERSION,
        flags,
        len(payload),
        _NO_DEVICE if cal.device_id is None else cal.device_id,
        _METHOD_CODES[cal.method],
        _MAG_PART_CODES[c["mag_part"]],
        _NO_GAIN if gain is None else gain,
        0,
    )
    body = header + payload
    blob = body + struct.pack("<H", crc16(body))
    assert len(blob) <= BLOB_STORE_SIZE
    return blob


def _blob_header(blob: bytes):
    if len(blob) < BLOB_HEADER.size + 2:
        raise BlobError(f"blob: {len(blob)} bytes is shorter than the {BLOB_HEADER.size + 2}-byte header and CRC")
    magic, version, flags, length, device, method, part, gain, _ = BLOB_HEADER.unpack_from(blob)
    if magic != BLOB_MAGIC:
        raise BlobError(f"blob: magic {magic!r} is not {BLOB_MAGIC!r}: the device holds no imuarm calibration")
    if version != BLOB_VERSION:
        raise BlobError(f"blob: version {version} not supported (this imuarm reads version {BLOB_VERSION})")
    blocks = (
        ["acc", "gyr"] + (["mag"] if flags & BLOB_FLAG_MAG else []) + (["noise"] if flags & BLOB_FLAG_NOISE else [])
    )
    expected = 4 * sum(n for b, _, n in BLOB_LAYOUT if b in blocks)
    if length != expected or len(blob) < BLOB_HEADER.size + length + 2:
        raise BlobError(f"blob: payload length {length} does not match its flags ({expected} bytes) or the data")
    end = BLOB_HEADER.size + length
    (crc,) = struct.unpack_from("<H", blob, end)
    if crc != crc16(bytes(blob[:end])):
        raise BlobError("blob: CRC mismatch: the stored calibration is corrupt; write it again")
    return flags, device, method, part, gain, blocks, end


def from_blob(blob: bytes) -> Calibration:
    """Parse a blob (trailing bytes of the 512-byte store are ignored). Uncertainties are not stored: they are 0,
    and noise covariances are rebuilt from their upper triangles."""
    flags, device, method, part, gain, blocks, end = _blob_header(bytes(blob))
    vals = np.array(struct.unpack_from(f"<{(end - BLOB_HEADER.size) // 4}f", blob, BLOB_HEADER.size), dtype=float)
    fields, i = {}, 0
    for block, name, n in BLOB_LAYOUT:
        if block in blocks:
            fields[(block, name)] = vals[i : i + n] if n > 1 else float(vals[i])
            i += n
    method_name = {v: k for k, v in _METHOD_CODES.items()}[method]
    part_name = {v: k for k, v in _MAG_PART_CODES.items()}.get(part)
    counts = {
        "acc_m_s2_per_lsb": fields[("acc", "scale_si_per_lsb")],
        "gyr_rad_s_per_lsb": fields[("gyr", "scale_si_per_lsb")],
        "mag_ut_per_lsb": fields.get(("mag", "scale_si_per_lsb")),
        "mag_part": part_name,
        "mag_gain_code": None if gain == _NO_GAIN else gain,
    }
    return Calibration(
        version=FORMAT_VERSION,
        device_id=None if device == _NO_DEVICE else device,
        created_utc="unknown (read from the device blob)",
        method=method_name,
        counts_to_si=counts,
        acc=_triad_from(fields, "acc"),
        gyr=_triad_from(fields, "gyr"),
        mag=_mag_from(fields) if "mag" in blocks else None,
        noise=_noise_from(fields) if "noise" in blocks else None,
        warnings=["read from the device blob: uncertainties, residuals and warnings are not stored"],
    )


def _triad_from(f, b) -> SensorCal:
    g = f.get((b, "g_sensitivity"))
    return SensorCal(
        bias=f[(b, "bias")],
        matrix=f[(b, "matrix")].reshape(3, 3),
        bias_std=np.zeros(3),
        matrix_std=np.zeros((3, 3)),
        tempco=f[(b, "tempco")],
        t_ref_c=f[(b, "t_ref_c")],
        g_sensitivity=np.zeros((3, 3)) if g is None else g.reshape(3, 3),
    )


def _mag_from(f) -> MagCal:
    r = f[("mag", "rotation_to_acc")].reshape(3, 3)
    u, _, vt = np.linalg.svd(r)  # float32 storage: re-orthonormalise (changes it by < 1e-7)
    return MagCal(
        hard_iron_ut=f[("mag", "hard_iron_ut")],
        matrix=f[("mag", "matrix")].reshape(3, 3),
        rotation_to_acc=u @ vt,
        field_ut=f[("mag", "field_ut")],
        dip_deg=f[("mag", "dip_deg")],
    )


def _sym(upper) -> np.ndarray:
    m = np.zeros((3, 3))
    m[_UPPER] = upper
    return m + np.triu(m, 1).T


def _noise_from(f) -> NoiseModel:
    return NoiseModel(
        acc_cov=_sym(f[("noise", "acc_cov_upper")]),
        gyr_cov=_sym(f[("noise", "gyr_cov_upper")]),
        mag_cov=None,
        acc_noise_density=f[("noise", "acc_noise_density")],
        gyr_noise_density=f[("noise", "gyr_noise_density")],
        acc_random_walk=f[("noise", "acc_random_walk")],
        gyr_random_walk=f[("noise", "gyr_random_walk")],
        gyr_bias_instability=np.full(3, np.nan),
        ekf6_r=f[("noise", "ekf6_r")],
        rate_hz=f[("noise", "rate_hz")],
    )


# ---------------------------------------------------------------------------------------------------------------------
# Kalibr imu.yaml


def to_kalibr_yaml(cal_or_noise, rostopic: str = "/imu0") -> str:
    """Kalibr's IMU noise file: the worst (largest) axis of each figure, since Kalibr takes one scalar per sensor.

    Units as Kalibr's wiki: noise densities m/s²/√Hz and rad/s/√Hz, random walks m/s³/√Hz and rad/s²/√Hz.
    """
    nm = cal_or_noise.noise if isinstance(cal_or_noise, Calibration) else cal_or_noise
    if nm is None:
        raise ValueError("calibration has no noise model: run `imuarm noise` on a static recording first")
    figures = {
        "accelerometer_noise_density": nm.acc_noise_density,
        "accelerometer_random_walk": nm.acc_random_walk,
        "gyroscope_noise_density": nm.gyr_noise_density,
        "gyroscope_random_walk": nm.gyr_random_walk,
    }
    lines = ["# Kalibr IMU noise model written by imuarm (worst axis of each figure; continuous-time densities)"]
    units = {
        "accelerometer_noise_density": "m/s^2/sqrt(Hz)",
        "accelerometer_random_walk": "m/s^3/sqrt(Hz)",
        "gyroscope_noise_density": "rad/s/sqrt(Hz)",
        "gyroscope_random_walk": "rad/s^2/sqrt(Hz)",
    }
    for key, arr in figures.items():
        if np.any(np.isnan(arr)):
            raise ValueError(
                f"noise: {key} is unknown (the static recording was too short to show the random walk's "
                "+1/2 slope); record a longer static log (an hour or more)"
            )
        lines.append(f"{key}: {float_text(float(np.max(arr)))}  # {units[key]}, per axis {np.asarray(arr).tolist()}")
    lines.append(f"rostopic: {rostopic}")
    lines.append(f"update_rate: {float_text(nm.rate_hz)}  # Hz")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------------------------
# JSON


def _no_nan(v):
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, list):
        return [_no_nan(x) for x in v]
    if isinstance(v, dict):
        return {k: _no_nan(x) for k, x in v.items()}
    return v


def to_json(cal: Calibration, indent: int | None = 1) -> str:
    """The calibration file's content as JSON (same fields and units; unknown values are null)."""
    return json.dumps(_no_nan(to_dict(cal)), indent=indent, allow_nan=False)


def from_json(text: str) -> Calibration:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(f"calibration JSON: not valid JSON: {exc}") from None
    return from_dict(data)


# ---------------------------------------------------------------------------------------------------------------------
# C header


def _c_float(x: float) -> str:
    text = f"{float(x):.9g}"
    if not any(ch in text for ch in ".e"):
        text += ".0"
    return text + "f"


def _c_array(values) -> str:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1:
        return "{" + ", ".join(_c_float(v) for v in arr) + "}"
    return "{" + ", ".join(_c_array(row) for row in arr) + "}"


def _c_triad(sc: SensorCal, scale: float, gyro: bool) -> str:
    parts = [_c_float(scale), _c_array(sc.bias), _c_array(sc.correction), _c_array(sc.tempco), _c_float(sc.t_ref_c)]
    if gyro:
        parts.append(_c_array(sc.g_sensitivity))
    return "{" + ", ".join(parts) + "}"


def to_c_header(cal: Calibration, guard: str = "IMUARM_CALIBRATION_DATA_H") -> str:
    """A C99 header: the calibration as a const struct (with K⁻¹ precomputed) and the blob layout as #defines."""
    c = cal.counts_to_si
    dev = "0xFFFFFFFFu /* unknown */" if cal.device_id is None else f"0x{cal.device_id:08X}u"
    lines = [
        f"/* imuarm calibration ({cal.method}, {cal.created_utc}); generated by imuarm.calibration.export: do "
        "not edit. */",
        "/* Apply: true = correction * (scale*counts - bias - tempco*(T - t_ref_c) [- g_sensitivity*acc]);",
        "   mag: field_acc = correction * (scale*counts - hard_iron_ut). SI units: m/s^2, rad/s, uT, degC. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <stdint.h>",
        "",
        f"#define IMU_CAL_DEVICE_ID {dev}",
        f"#define IMU_CAL_HAS_MAG {int(cal.mag is not None)}",
        f"#define IMU_CAL_HAS_NOISE {int(cal.noise is not None)}",
        "",
        "typedef struct {",
        "    float scale_si_per_lsb;",
        "    float bias[3];",
        "    float correction[3][3];  /* K^-1 */",
        "    float tempco[3];",
        "    float t_ref_c;",
        "} ImuCalTriad;",
        "",
        "typedef struct {",
        "    float scale_si_per_lsb;",
        "    float bias[3];",
        "    float correction[3][3];",
        "    float tempco[3];",
        "    float t_ref_c;",
        "    float g_sensitivity[3][3];",
        "} ImuCalGyro;",
        "",
        "typedef struct {",
        "    float scale_si_per_lsb;",
        "    float hard_iron_ut[3];",
        "    float correction[3][3];  /* R K^-1: the field in the accelerometer frame */",
        "} ImuCalMag;",
        "",
        "typedef struct {",
        "    ImuCalTriad acc;",
        "    ImuCalGyro gyr;",
        "    ImuCalMag mag;",
        "    float ekf6_r[6];  /* roll, pitch, yaw [rad^2], p, q, r [(rad/s)^2] */",
        "} ImuCalData;",
        "",
    ]
    mag = cal.mag if cal.mag is not None and c["mag_ut_per_lsb"] is not None else MagCal.identity()
    mag_scale = c["mag_ut_per_lsb"] if c["mag_ut_per_lsb"] is not None else 0.0
    mag_init = "{" + ", ".join([_c_float(mag_scale), _c_array(mag.hard_iron_ut), _c_array(mag.correction)]) + "}"
    r = cal.noise.ekf6_r if cal.noise is not None else np.zeros(6)  # IMU_CAL_HAS_NOISE says whether it is real
    lines += [
        "static const ImuCalData IMU_CAL_DATA = {",
        f"    {_c_triad(cal.acc, c['acc_m_s2_per_lsb'], False)},",
        f"    {_c_triad(cal.gyr, c['gyr_rad_s_per_lsb'], True)},",
        f"    {mag_init},",
        f"    {_c_array(r)}",
        "};",
        "",
    ]
    lines += _c_blob_defines()
    lines += ["", f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def _c_blob_defines() -> list[str]:
    magic = int.from_bytes(BLOB_MAGIC, "little")
    out = [
        "/* Calibration blob (READ_CALIB/WRITE_CALIB store): header, float32 LE payload, CRC-16/CCITT-FALSE. */",
        f'#define IMU_CAL_BLOB_MAGIC 0x{magic:08X}u  /* "IMCL" read as u32 LE */',
        f"#define IMU_CAL_BLOB_VERSION {BLOB_VERSION}u",
        f"#define IMU_CAL_BLOB_STORE_SIZE {BLOB_STORE_SIZE}u",
        f"#define IMU_CAL_BLOB_HEADER_SIZE {BLOB_HEADER.size}u",
        f"#define IMU_CAL_BLOB_FLAG_MAG 0x{BLOB_FLAG_MAG:02X}u",
        f"#define IMU_CAL_BLOB_FLAG_NOISE 0x{BLOB_FLAG_NOISE:02X}u",
        "/* payload offsets with every block present; without the mag block, the noise block moves up by "
        f"{4 * sum(n for b, _, n in BLOB_LAYOUT if b == 'mag')} bytes */",
    ]
    for name, offset, n in blob_offsets():
        macro = name.upper().replace(".", "_")
        out.append(f"#define IMU_CAL_BLOB_{macro}_OFFSET {offset}u  /* {n} float{'s' if n > 1 else ''} */")
    return out
