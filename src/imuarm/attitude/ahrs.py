"""The improved attitude filter for Python: a streaming object and batch runners over the C core (core/ahrs.c).

The filter lives only in C (one source of truth); this module converts, validates and names things, with the C
names one to one (imu_ahrs_update_gyr → Ahrs.update_gyr, ImuAhrsSettings → AhrsSettings). docs/attitude.md,
section "The improved filter (ahrs)", describes the filter, its settings and why the defaults are what they are.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from imuarm import _core
from imuarm.attitude._arrays import rows3 as _rows3

__all__ = ["Ahrs", "AhrsSettings", "AhrsStatus", "AhrsBatch", "estimate_batch", "estimate_batch_offline"]

# The defaults live in the C core (imu_ahrs_settings_default); read them from there.
_DEFAULTS = _core.ahrs_default_settings()


class AhrsStatus(enum.IntFlag):
    """Status bits (IMU_AHRS_* in core/include/imuarm/ahrs.h); 0 is a converged filter in motion."""

    OK = 0
    INITIALISING = _core.AHRS_INITIALISING  # still converging from the start (first tau_acc_s / tau_mag_s)
    AT_REST = _core.AHRS_AT_REST  # steady for rest_min_s: the gyro bias is being measured directly
    MAG_DISTURBED = _core.AHRS_MAG_DISTURBED  # field norm or dip off the learned reference: heading on the gyro
    ACC_REJECTED = _core.AHRS_ACC_REJECTED  # low-passed specific force ≠ g: inclination correction skipped


@dataclass(frozen=True)
class AhrsSettings:
    """Settings of the improved filter, mirroring ImuAhrsSettings (core/include/imuarm/ahrs.h); units in the names.

    The C core validates them (ValueError with the rule that was broken). A time constant of 0 switches that
    correction off (tau_acc_s = 0: no inclination correction; tau_mag_s = 0: heading from the gyro only).
    """

    tau_acc_s: float = _DEFAULTS["tau_acc_s"]
    tau_mag_s: float = _DEFAULTS["tau_mag_s"]
    gravity_m_s2: float = _DEFAULTS["gravity_m_s2"]
    acc_rejection_m_s2: float = _DEFAULTS["acc_rejection_m_s2"]
    rest_gyr_rad_s: float = _DEFAULTS["rest_gyr_rad_s"]
    rest_acc_m_s2: float = _DEFAULTS["rest_acc_m_s2"]
    rest_min_s: float = _DEFAULTS["rest_min_s"]
    rest_filter_tau_s: float = _DEFAULTS["rest_filter_tau_s"]
    bias_sigma_init_rad_s: float = _DEFAULTS["bias_sigma_init_rad_s"]
    bias_drift_rad_s_sqrt_s: float = _DEFAULTS["bias_drift_rad_s_sqrt_s"]
    bias_sigma_rest_rad_s_sqrt_s: float = _DEFAULTS["bias_sigma_rest_rad_s_sqrt_s"]
    bias_sigma_motion_rad_s_sqrt_s: float = _DEFAULTS["bias_sigma_motion_rad_s_sqrt_s"]
    bias_max_rad_s: float = _DEFAULTS["bias_max_rad_s"]
    mag_norm_rel: float = _DEFAULTS["mag_norm_rel"]
    mag_dip_rad: float = _DEFAULTS["mag_dip_rad"]
    mag_new_s: float = _DEFAULTS["mag_new_s"]
    mag_new_min_gyr_rad_s: float = _DEFAULTS["mag_new_min_gyr_rad_s"]
    mag_max_rejection_s: float = _DEFAULTS["mag_max_rejection_s"]
    mag_min_undisturbed_s: float = _DEFAULTS["mag_min_undisturbed_s"]
    mag_delay_s: float = _DEFAULTS["mag_delay_s"]
    mag_delay_auto: bool = _DEFAULTS["mag_delay_auto"]
    mag_delay_max_s: float = _DEFAULTS["mag_delay_max_s"]
    mag_delay_memory_s: float = _DEFAULTS["mag_delay_memory_s"]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "mag_delay_auto":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"AhrsSettings.mag_delay_auto: expected True or False, got {value!r}")
                object.__setattr__(self, f.name, bool(value))
            else:
                try:
                    object.__setattr__(self, f.name, float(value))
                except (TypeError, ValueError):
                    raise ValueError(f"AhrsSettings.{f.name}: expected a number, got {value!r}") from None
        _core.ahrs_check_settings(self._core_dict())

    def _core_dict(self) -> dict:
        return dataclasses.asdict(self)


def _vec3(value, name: str) -> list[float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected 3 numbers, got shape {arr.shape}")
    return arr.tolist()


def _rate(rate_hz) -> float:
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"rate_hz: must be a finite rate > 0, got {rate_hz!r}")
    return rate


class AhrsBatch(NamedTuple):
    """What Ahrs.batch returns, one row per sample."""

    quaternion: np.ndarray  # (N, 4) (w, x, y, z) body→ENU after each sample
    status: np.ndarray  # (N,) uint8 AhrsStatus bits
    bias: np.ndarray  # (N, 3) gyro bias estimate [rad/s]


class Ahrs:
    """The improved filter, one sample at a time (imu_ahrs_update*) or a recording at a time (imu_ahrs_batch).

    rate_hz is the gyro rate: `update` uses dt = 1/rate_hz unless given a measured dt. Call `update_gyr` first for
    each gyro sample, then `update_acc` / `update_mag` when those sensors have a new sample (they may run slower).
    Never calling `update_mag` (or passing mag=None) is the 6D mode: heading from the gyro only.
    """

    def __init__(self, rate_hz: float, settings: AhrsSettings | None = None):
        self._dt = 1.0 / _rate(rate_hz)
        self._settings = settings if settings is not None else AhrsSettings()
        if not isinstance(self._settings, AhrsSettings):
            raise TypeError(f"settings: expected AhrsSettings, got {type(self._settings).__name__}")
        self._f = _core.Ahrs(self._settings._core_dict())

    @property
    def rate_hz(self) -> float:
        return 1.0 / self._dt

    @property
    def settings(self) -> AhrsSettings:
        return self._settings

    def set_settings(self, settings: AhrsSettings) -> None:
        """Replace the settings, keeping the state (imu_ahrs_set_settings)."""
        self._f.set_settings(settings._core_dict())
        self._settings = settings

    def reset(self) -> None:
        """Back to the start state, keeping the settings (imu_ahrs_reset)."""
        self._f.reset()

    def update(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None, dt: float | None = None) -> None:
        """One sample: gyr [rad/s], acc [m/s², specific force, +g up at rest], mag (calibrated, any unit; None: no
        magnetometer sample), dt [s] since the previous sample (None: 1/rate_hz)."""
        m = None if mag is None else _vec3(mag, "mag")
        self._f.update(_vec3(gyr, "gyr"), _vec3(acc, "acc"), m, self._dt if dt is None else float(dt))

    def update_gyr(self, gyr: ArrayLike, dt: float | None = None) -> None:
        """Propagate with one gyro sample [rad/s] over dt [s] (None: 1/rate_hz)."""
        self._f.update_gyr(_vec3(gyr, "gyr"), self._dt if dt is None else float(dt))

    def update_acc(self, acc: ArrayLike) -> None:
        """Correct the inclination with one accelerometer sample [m/s²]."""
        self._f.update_acc(_vec3(acc, "acc"))

    def update_mag(self, mag: ArrayLike) -> None:
        """Correct the heading with one magnetometer sample (calibrated, any unit)."""
        self._f.update_mag(_vec3(mag, "mag"))

    def batch(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> AhrsBatch:
        """Many samples at 1/rate_hz in C, continuing from the current state. A row of acc or mag with a NaN means
        "no sample of that sensor here" (sensors at different rates); mag None: 6D."""
        g = _rows3(gyr, "gyr")
        a = _rows3(acc, "acc", g.shape[0])
        m = None if mag is None else _rows3(mag, "mag", g.shape[0])
        return AhrsBatch(*self._f.batch(g, a, m, self._dt))

    def set_bias(self, bias: ArrayLike, sigma_rad_s: float) -> None:
        """Set the gyro bias estimate [rad/s] and its standard deviation [rad/s] (e.g. from a calibration)."""
        sigma = float(sigma_rad_s)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise ValueError(f"sigma_rad_s: must be finite and >= 0, got {sigma_rad_s!r}")
        self._f.set_bias(_vec3(bias, "bias"), sigma)

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z), body→ENU."""
        return np.array(self._f.quaternion(False))

    @property
    def quaternion_6d(self) -> np.ndarray:
        """(w, x, y, z) without the magnetometer's heading correction (inclination right, heading from the gyro)."""
        return np.array(self._f.quaternion(True))

    @property
    def status(self) -> AhrsStatus:
        return AhrsStatus(self._f.status)

    @property
    def bias(self) -> np.ndarray:
        """Gyro bias estimate [rad/s], body frame."""
        return np.array(self._f.bias())

    @property
    def bias_sigma(self) -> float:
        """Standard deviation of the bias estimate [rad/s], the largest over the axes."""
        return self._f.bias_sigma

    @property
    def mag_delay_s(self) -> float:
        """Estimated (or set) magnetometer latency behind the gyro [s]."""
        return self._f.mag_delay_s


def _check_settings(settings, method: str) -> AhrsSettings:
    if settings is None:
        return AhrsSettings()
    if not isinstance(settings, AhrsSettings):
        raise TypeError(f"method {method!r} takes AhrsSettings, got {type(settings).__name__}")
    return settings


def estimate_batch(
    gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, rate_hz: float, settings: AhrsSettings | None
) -> np.ndarray:
    """The batch method "ahrs" of imuarm.attitude.estimate (causal): (N, 4) quaternions body→ENU."""
    return Ahrs(rate_hz, _check_settings(settings, "ahrs")).batch(gyr, acc, mag).quaternion


def estimate_batch_offline(
    gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, rate_hz: float, settings: AhrsSettings | None
) -> np.ndarray:
    """The batch method "ahrs_offline" (forward-backward, non-causal; imu_ahrs_batch_offline): (N, 4) body→ENU."""
    s = _check_settings(settings, "ahrs_offline")
    g = _rows3(gyr, "gyr")
    a = _rows3(acc, "acc", g.shape[0])
    m = None if mag is None else _rows3(mag, "mag", g.shape[0])
    return _core.ahrs_batch_offline(g, a, m, 1.0 / _rate(rate_hz), s._core_dict())
