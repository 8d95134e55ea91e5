"""Measurement noise from static data: full 3×3 covariances, the report's EKF R, and Allan deviation figures.

docs/calibration.md, "Noise and Allan deviation", has the definitions; in short, for a rate signal y sampled at fs:
  θ_k = (1/fs) Σ_{i<k} y_i                                             (integrated signal)
  σ²(τ) = Σ_k (θ_{k+2m} − 2θ_{k+m} + θ_k)² / (2 τ² (N + 1 − 2m)),  τ = m/fs     (overlapping Allan variance)
  σ²(τ) ≈ N²/τ + (2 ln2/π) B² + K² τ/3                                 (white noise N, bias instability B, RW K)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from imuarm import chips, yamlio
from imuarm.calibration import file as calfile
from imuarm.calibration import model as cm
from imuarm.calibration.model import Calibration, NoiseModel
from imuarm.quote import quote

# Bias instability from the flat part of the Allan deviation: σ_min = sqrt(2 ln2 / π) · B = 0.664 B (IEEE 952).
BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
YAW_VARIANCE_DEFAULT_RAD2 = 1.0  # the report's "somewhat arbitrary" yaw variance (docs/attitude.md)
COVARIANCE_WINDOW_S = 10.0  # the mean is removed per window, so a slow bias drift does not enter R
MAX_PITCH_FOR_ROLL_RAD = math.radians(60.0)  # roll from the accelerometer is ill-defined near pitch ±90°


@dataclass(frozen=True)
class AllanCurve:
    """Overlapping Allan deviation of one triad: adev[i, axis] at taus_s[i], with the clusters behind each."""

    sensor: str
    unit: str  # unit of adev, e.g. "rad/s"
    taus_s: np.ndarray
    adev: np.ndarray  # (n_tau, 3)
    clusters: np.ndarray  # N + 1 − 2m: the terms averaged at each τ
    noise_density: np.ndarray  # N per axis, unit·√s (= unit/√Hz)
    random_walk: np.ndarray  # K per axis, unit/√s (NaN: not resolved)
    bias_instability: np.ndarray  # min(adev)/0.664 per axis, unit
    fit: np.ndarray  # (3, 3): per axis the coefficients (N², (2 ln2/π)B², K²/3) of the fitted σ²(τ)

    def model_adev(self, taus_s) -> np.ndarray:
        """The fitted σ(τ) (n_tau, 3), for plots."""
        t = np.asarray(taus_s, dtype=float)[:, None]
        return np.sqrt(self.fit[:, 0] / t + self.fit[:, 1] + self.fit[:, 2] * t)


@dataclass(frozen=True)
class AllanCurves:
    """What noise_from_recording measured besides the NoiseModel."""

    acc: AllanCurve
    gyr: AllanCurve
    mag: AllanCurve | None = None
    warnings: list = field(default_factory=list)


# ---------------------------------------------------------------------------------------------------------------------
# Allan deviation.


def cluster_sizes(n_samples: int, per_decade: int = 10) -> np.ndarray:
    """Log-spaced cluster sizes m = 1 … ⌊(N − 1)/2⌋ (unique integers)."""
    m_max = (n_samples - 1) // 2
    if m_max < 1:
        raise ValueError(f"signal: {n_samples} samples are too few for an Allan deviation (need at least 3)")
    m = np.unique(np.round(np.logspace(0, math.log10(m_max), max(2, int(per_decade * math.log10(m_max)) + 1))))
    return m.astype(np.int64)


def allan_deviation(y, rate_hz: float, m=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of rate samples y (N or N×k) at rate_hz: (taus_s, adev, clusters)."""
    y = np.asarray(y, dtype=float)
    one_d = y.ndim == 1
    y2 = y[:, None] if one_d else y
    n = y2.shape[0]
    m = cluster_sizes(n) if m is None else np.asarray(m, dtype=np.int64)
    # θ_k = (1/fs) Σ_{i<k} y_i; the mean is removed first (it cancels in the second difference) to keep precision.
    theta = np.vstack([np.zeros((1, y2.shape[1])), np.cumsum(y2 - y2.mean(axis=0), axis=0)]) / rate_hz
    taus = m / rate_hz
    adev = np.empty((len(m), y2.shape[1]))
    clusters = n + 1 - 2 * m
    for i, mi in enumerate(m):
        # σ²(τ) = Σ (θ_{k+2m} − 2θ_{k+m} + θ_k)² / (2 τ² (N + 1 − 2m))
        d = theta[2 * mi :] - 2.0 * theta[mi:-mi] + theta[: -2 * mi]
        adev[i] = np.sqrt(np.sum(d * d, axis=0) / (2.0 * taus[i] ** 2 * clusters[i]))
    return taus, (adev[:, 0] if one_d else adev), clusters


def fit_allan(taus_s, adev, n_samples: int, rate_hz: float) -> tuple[float, float, float, np.ndarray]:
    """Fit σ²(τ) = N²/τ + c_B + K²τ/3 (non-negative) to one axis: (N, K or NaN, B from min/0.664, coefficients).

    Each point is weighted by its equivalent degrees of freedom, ≈ (N + 1 − 2m)/m for the overlapping estimator,
    i.e. the relative error of σ²(τ) is about 1/√edf; points with fewer than 3 dof are left out. K is reported only
    when the +½ slope is reached: the K term must exceed the white term at τ ≤ T/10 (≥ 10 independent clusters),
    i.e. the crossover √3·N/K lies inside the well-determined part of the curve.
    """
    taus = np.asarray(taus_s, dtype=float)
    avar = np.asarray(adev, dtype=float) ** 2
    m = np.round(taus * rate_hz)
    edf = (n_samples + 1 - 2 * m) / m
    use = (edf >= 3) & (avar > 0)
    basis = np.column_stack([1.0 / taus, np.ones_like(taus), taus])[use]
    target = avar[use]
    weight = np.sqrt(edf[use]) / target
    for _ in range(3):  # re-weight with the model's variance instead of the noisy measured one
        coef, _ = nnls(basis * weight[:, None], target * weight)
        model = basis @ coef
        weight = np.sqrt(edf[use]) / np.maximum(model, 1e-300)
    n_density = math.sqrt(coef[0])
    k = math.sqrt(3.0 * coef[2])
    duration_s = n_samples / rate_hz
    crossover = math.sqrt(3.0) * n_density / k if k > 0 else math.inf
    if not crossover <= duration_s / 10.0:
        k = math.nan
    # The minimum is read where σ(τ) is well determined (≥ 10 dof): at the last few τ a noisy estimate can dip far
    # below the true curve.
    b = float(np.min(np.asarray(adev)[edf >= 10])) / BIAS_INSTABILITY_FACTOR
    return n_density, k, b, coef


def allan_curve(y, rate_hz: float, sensor: str, unit: str) -> AllanCurve:
    """Allan deviation of a triad with its fitted N, K and B per axis."""
    y = np.asarray(y, dtype=float)
    taus, adev, clusters = allan_deviation(y, rate_hz)
    fits = [fit_allan(taus, adev[:, i], len(y), rate_hz) for i in range(y.shape[1])]
    return AllanCurve(
        sensor=sensor,
        unit=unit,
        taus_s=taus,
        adev=adev,
        clusters=clusters,
        noise_density=np.array([f[0] for f in fits]),
        random_walk=np.array([f[1] for f in fits]),
        bias_instability=np.array([f[2] for f in fits]),
        fit=np.array([f[3] for f in fits]),
    )


# ---------------------------------------------------------------------------------------------------------------------
# Covariances and the report's R.


def _windows(segments, n, rate_hz, window_s):
    """Split static segments (start, end) sample ranges into windows of about window_s."""
    segs = [(0, n)] if segments is None else segments
    w = max(2, int(round(window_s * rate_hz)))
    out = []
    for a, b in segs:
        a, b = int(a), int(b)
        k = max(1, (b - a) // w)
        edges = np.linspace(a, b, k + 1).astype(int)
        out += [(edges[i], edges[i + 1]) for i in range(k) if edges[i + 1] - edges[i] >= 2]
    return out


def static_covariance(x, rate_hz: float, segments=None, window_s: float = COVARIANCE_WINDOW_S) -> np.ndarray:
    """Pooled covariance of one sample (3×3, cross-axis terms included) from static data.

    The mean is removed per window of window_s within each static segment, so pose changes between segments and a
    slow bias drift do not enter: Σ = Σ_w Σ_k (x_k − x̄_w)(x_k − x̄_w)ᵀ / Σ_w (n_w − 1).
    """
    x = np.asarray(x, dtype=float)
    scatter, dof = np.zeros((x.shape[1], x.shape[1])), 0
    for a, b in _windows(segments, len(x), rate_hz, window_s):
        d = x[a:b] - x[a:b].mean(axis=0)
        scatter += d.T @ d
        dof += b - a - 1
    if dof < 2:
        raise ValueError("segments: not enough static samples for a covariance (need at least 3)")
    return scatter / dof


def roll_pitch_from_acc(acc) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's measurement (docs/attitude.md): φ = atan2(a_y, a_z), θ = atan2(−a_x, √(a_y² + a_z²))."""
    acc = np.asarray(acc, dtype=float)
    roll = np.arctan2(acc[:, 1], acc[:, 2])
    pitch = np.arctan2(-acc[:, 0], np.hypot(acc[:, 1], acc[:, 2]))
    return roll, pitch


def ekf6_r(
    acc,
    gyr,
    rate_hz: float,
    segments=None,
    yaw_var_rad2: float = YAW_VARIANCE_DEFAULT_RAD2,
    window_s: float = COVARIANCE_WINDOW_S,
) -> np.ndarray:
    """The report's R (Eq. 8): sample variances of roll and pitch from the calibrated accelerometer and of the three
    calibrated gyro rates in static data; the yaw variance is a setting. Roll is taken only from windows with
    |pitch| < 60° (it is ill-defined near ±90°); ValueError if there are none."""
    roll, pitch = roll_pitch_from_acc(acc)
    wins = [
        (a, b)
        for a, b in _windows(segments, len(roll), rate_hz, window_s)
        if abs(np.median(pitch[a:b])) < MAX_PITCH_FOR_ROLL_RAD
    ]
    if not wins:
        raise ValueError("segments: no static part with |pitch| < 60°: hold the device closer to level for R")
    # Roll wraps at ±π when upside down: unwrap around each window's median before the variance.
    r = np.concatenate([_centred_angle(roll[a:b]) for a, b in wins])
    p = np.concatenate([pitch[a:b] - pitch[a:b].mean() for a, b in wins])
    dof = len(r) - len(wins)
    gyr_var = np.diag(static_covariance(gyr, rate_hz, segments, window_s))
    return np.array([np.sum(r * r) / dof, np.sum(p * p) / dof, float(yaw_var_rad2), *gyr_var])


def _centred_angle(a):
    d = np.angle(np.exp(1j * (a - np.median(a))))
    return d - d.mean()


def noise_from_arrays(
    acc,
    gyr,
    rate_hz: float,
    mag=None,
    segments=None,
    yaw_var_rad2: float = YAW_VARIANCE_DEFAULT_RAD2,
    mag_rate_hz: float | None = None,
):
    """NoiseModel and Allan curves from calibrated static data (acc m/s², gyr rad/s, mag µT, N×3 each).

    segments: static (start, end) sample ranges for the covariances and R (None: all of it); the Allan deviation
    uses the longest segment. mag may hold only the fresh readings, at mag_rate_hz (default rate_hz).
    """
    acc, gyr = np.asarray(acc, dtype=float), np.asarray(gyr, dtype=float)
    segs = [(0, len(acc))] if segments is None else [(int(a), int(b)) for a, b in segments]
    a, b = max(segs, key=lambda s: s[1] - s[0])
    acc_curve = allan_curve(acc[a:b], rate_hz, "acc", "m/s^2")
    gyr_curve = allan_curve(gyr[a:b], rate_hz, "gyr", "rad/s")
    mag_cov, mag_curve = None, None
    if mag is not None and len(mag) >= 3:
        mag = np.asarray(mag, dtype=float)
        mrate = rate_hz if mag_rate_hz is None else mag_rate_hz
        mag_cov = static_covariance(mag, mrate, None)
        mag_curve = allan_curve(mag, mrate, "mag", "uT")
    nm = NoiseModel(
        acc_cov=static_covariance(acc, rate_hz, segs),
        gyr_cov=static_covariance(gyr, rate_hz, segs),
        mag_cov=mag_cov,
        acc_noise_density=acc_curve.noise_density,
        gyr_noise_density=gyr_curve.noise_density,
        acc_random_walk=acc_curve.random_walk,
        gyr_random_walk=gyr_curve.random_walk,
        gyr_bias_instability=gyr_curve.bias_instability,
        acc_bias_instability=acc_curve.bias_instability,
        ekf6_r=ekf6_r(acc, gyr, rate_hz, segs, yaw_var_rad2),
        rate_hz=rate_hz,
        duration_s=sum(e - s for s, e in segs) / rate_hz,
    )
    warnings = []
    if np.any(np.isnan(nm.gyr_random_walk)) or np.any(np.isnan(nm.acc_random_walk)):
        warnings.append(
            f"random walk not resolved: the longest static part is {(b - a) / rate_hz:.0f} s; the +1/2 "
            "slope needs about ten times the white/random-walk crossover (record an hour or more)"
        )
    return nm, AllanCurves(acc=acc_curve, gyr=gyr_curve, mag=mag_curve, warnings=warnings)


# ---------------------------------------------------------------------------------------------------------------------
# From a recording.


def _nominal_for_recording(path) -> Calibration:
    from imuarm.record import read_metadata

    dev = read_metadata(path).get("imuarm.device", {})
    part, gain = chips.mag_part_and_gain(dev)
    device_id = int(dev["device_id"]) if "device_id" in dev else None
    return Calibration.nominal(device_id=device_id, mag_part=part, mag_gain_code=gain)


def noise_from_recording(
    path, calibration: Calibration | None = None, yaw_var_rad2: float = YAW_VARIANCE_DEFAULT_RAD2
) -> tuple[NoiseModel, AllanCurves]:
    """`imuarm noise --input recording.mcap`: the noise of a static recording (the device lying still).

    Counts are converted with `calibration` (None: the nominal data-sheet scales, with a warning: the densities
    are then off by the scale errors, a few %). Moving parts are found with the static detector and left out.
    """
    from imuarm.calibration.tumble import detect_static
    from imuarm.record import read_samples

    samples = read_samples(path)
    if len(samples) < 100:
        raise ValueError(f"{path}: {len(samples)} samples; a noise recording needs minutes of static data")
    cal = calibration if calibration is not None else _nominal_for_recording(path)
    t = np.array([s.t_dev_s for s in samples])
    seq = np.array([s.seq for s in samples])
    rate_hz = 1.0 / float(np.median(np.diff(t)))
    acc, gyr, mag = cal.apply_counts(
        np.array([s.acc for s in samples]),
        np.array([s.gyr for s in samples]),
        np.array([s.mag for s in samples]) if cal.mag is not None else None,
        np.array([s.temp for s in samples]),
    )
    warnings = [] if calibration is not None else ["no calibration given: nominal data-sheet scales used"]
    lost = int(np.sum((np.diff(seq) % 65536) - 1))
    if lost > 0:
        warnings.append(
            f"{lost} samples lost in the recording ({100.0 * lost / len(samples):.2f} %); the Allan "
            "deviation assumes even sampling"
        )
    segs = detect_static(acc, gyr, rate_hz, min_duration_s=10.0).segments
    if not segs:
        raise ValueError(f"{path}: no static part of 10 s or more: the device must lie still for a noise recording")
    if sum(b - a for a, b in segs) < 0.9 * len(acc):
        warnings.append("the device moved during the recording: only its static parts are used")
    fresh = np.array([s.mag_fresh for s in samples]) if mag is not None else None
    mag_fresh = mag[fresh] if mag is not None and fresh.any() else None
    mag_rate = rate_hz * fresh.mean() if mag_fresh is not None else None
    nm, curves = noise_from_arrays(
        acc, gyr, rate_hz, mag=mag_fresh, segments=segs, yaw_var_rad2=yaw_var_rad2, mag_rate_hz=mag_rate
    )
    return nm, AllanCurves(curves.acc, curves.gyr, curves.mag, warnings + curves.warnings)


# ---------------------------------------------------------------------------------------------------------------------
# noise.yaml (the noise section of a calibration file, on its own).

NOISE_FORMAT_NAME = "imuarm-noise"


def noise_dumps(nm: NoiseModel, device_id: int | None = None) -> str:
    """A noise file: the calibration file's `noise` section with version, units and device id."""
    units = {k: v for k, v in calfile.UNITS.items() if k.startswith("noise.")}
    data = {
        "version": cm.FORMAT_VERSION,
        "format": NOISE_FORMAT_NAME,
        "device_id": device_id,
        "created_utc": cm.utc_now_text(),
        "units": units,
        "noise": {k: calfile._plain(getattr(nm, k)) for k in calfile._NOISE_KEYS},
    }
    lines = ['# imuarm noise file; fields and units: docs/calibration.md "Noise and Allan deviation"']
    calfile._emit(data, 0, lines)
    return "\n".join(lines) + "\n"


def save_noise(nm: NoiseModel, path, device_id: int | None = None) -> None:
    Path(path).write_text(noise_dumps(nm, device_id), encoding="utf-8")


def load_noise(path) -> NoiseModel:
    """Read a noise file (or the noise section of a calibration file)."""
    return yamlio.parse_as(Path(path).read_text(encoding="utf-8"), path, _noise_from_file_data, cm.CalibrationFileError)


def _noise_from_file_data(data) -> NoiseModel:
    if not isinstance(data, dict) or data.get("format") not in (NOISE_FORMAT_NAME, calfile.FORMAT_NAME):
        raise cm.CalibrationFileError(f"format: expected {NOISE_FORMAT_NAME!r} or {calfile.FORMAT_NAME!r}")
    if data.get("version") != cm.FORMAT_VERSION:
        raise cm.CalibrationFileError(f"version: {quote(data.get('version'))} not supported")
    if data.get("noise") is None:
        raise cm.CalibrationFileError("noise: missing (this file has no noise model)")
    return calfile._noise_from_dict(data["noise"], "noise")
