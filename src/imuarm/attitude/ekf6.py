"""The report's 6-state Euler EKF for Python: a streaming object and a batch runner over the C core (core/ekf6.c).

The filter itself lives only in C (one source of truth); this module converts, validates and names things.
docs/attitude.md describes the filter, its settings and their defaults.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from imuarm import _core
from imuarm.attitude._arrays import rows3 as _rows3

__all__ = ["Ekf6", "Ekf6Settings", "Ekf6Status", "estimate_batch"]

# The defaults live in the C core (IMU_EKF6_SETTINGS_DEFAULT); read them from there.
_DEFAULTS = _core.ekf6_default_settings()


class Ekf6Status(enum.IntFlag):
    """Status bits of one step (IMU_EKF6_* in core/include/imuarm/ekf6.h); OK (0) is a normal step."""

    OK = _core.EKF6_OK
    INITIALISED = _core.EKF6_INITIALISED  # this sample set the state from its own measurements
    NO_MAG = _core.EKF6_NO_MAG  # no magnetometer reading: yaw was not measured (gyro only)
    NEAR_GIMBAL_LOCK = _core.EKF6_NEAR_GIMBAL_LOCK  # |pitch| within gimbal_margin_rad of 90°
    BAD_DT = _core.EKF6_BAD_DT  # rejected: dt ≤ 0 or not finite; state unchanged
    BAD_INPUT = _core.EKF6_BAD_INPUT  # rejected: gyro or accelerometer not finite; state unchanged
    BAD_SETTINGS = _core.EKF6_BAD_SETTINGS

    @property
    def rejected(self) -> bool:
        """True when the sample was not used."""
        return bool(self & (Ekf6Status.BAD_DT | Ekf6Status.BAD_INPUT))


def _six(values, name: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Ekf6Settings.{name}: expected 6 numbers, got {values!r}") from None
    if arr.shape != (6,):
        raise ValueError(f"Ekf6Settings.{name}: expected 6 numbers (roll, pitch, yaw, p, q, r), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Ekf6Settings.{name}: expected finite numbers, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Ekf6Settings:
    """Settings of the report's EKF, mirroring ImuEkf6Settings (core/include/imuarm/ekf6.h).

    r_diag               R (Eq. 8): variances of the measurements roll_acc, pitch_acc, yaw_mag [rad²] and the
                         gyro rates p, q, r [(rad/s)²]; each > 0
    q_diag               Q (Eq. 6) per second, Q_k = q_diag·Δt: angles [rad²/s], rates [(rad/s)²/s]; each ≥ 0
    mag_declination_rad  magnetic declination, east of true north positive (ψ = magnetic heading − declination)
    gimbal_margin_rad    W(θ) uses max(|cos θ|, sin(margin)); |θ| > 90° − margin flags NEAR_GIMBAL_LOCK
    """

    r_diag: tuple[float, ...] = field(default_factory=lambda: tuple(_DEFAULTS["r_diag"]))
    q_diag: tuple[float, ...] = field(default_factory=lambda: tuple(_DEFAULTS["q_diag"]))
    mag_declination_rad: float = float(_DEFAULTS["mag_declination_rad"])
    gimbal_margin_rad: float = float(_DEFAULTS["gimbal_margin_rad"])

    def __post_init__(self):
        r = _six(self.r_diag, "r_diag")
        q = _six(self.q_diag, "q_diag")
        if min(r) <= 0.0:
            raise ValueError(f"Ekf6Settings.r_diag: measurement variances must be > 0, got {list(r)}")
        if min(q) < 0.0:
            raise ValueError(f"Ekf6Settings.q_diag: process noise densities must be >= 0, got {list(q)}")
        if not math.isfinite(self.mag_declination_rad):
            raise ValueError(f"Ekf6Settings.mag_declination_rad: must be finite, got {self.mag_declination_rad}")
        if not 0.0 < self.gimbal_margin_rad < math.pi / 2:
            raise ValueError(f"Ekf6Settings.gimbal_margin_rad: must be in (0, pi/2) rad, got {self.gimbal_margin_rad}")
        object.__setattr__(self, "r_diag", r)
        object.__setattr__(self, "q_diag", q)
        object.__setattr__(self, "mag_declination_rad", float(self.mag_declination_rad))
        object.__setattr__(self, "gimbal_margin_rad", float(self.gimbal_margin_rad))

    def _core_args(self):
        return self.r_diag, self.q_diag, self.mag_declination_rad, self.gimbal_margin_rad


def _vec3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected 3 numbers, got shape {arr.shape}")
    return arr


class Ekf6:
    """The report's EKF, one sample at a time (imu_ekf6_update) or a batch at a time (imu_ekf6_run).

    The first accepted sample initialises the state from its own measurements; until then `quaternion` and
    `euler` are NaN. Samples with dt ≤ 0, a non-finite dt, gyro or accelerometer are rejected (see `status`).
    """

    def __init__(self, settings: Ekf6Settings | None = None):
        self._settings = settings if settings is not None else Ekf6Settings()
        self._f = _core.Ekf6(*self._settings._core_args())
        self._status = Ekf6Status.OK

    @property
    def settings(self) -> Ekf6Settings:
        return self._settings

    def set_settings(self, settings: Ekf6Settings) -> None:
        """Replace the settings (e.g. R from a calibration file), keeping the state."""
        self._f.set_settings(*settings._core_args())
        self._settings = settings

    def update(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None, dt_s: float) -> Ekf6Status:
        """One step: gyr [rad/s], acc [m/s², +g up at rest], mag (any unit; None or NaN: no yaw measurement), dt_s
        since the previous sample [s]. Returns (and keeps in `status`) the step's status bits."""
        m = None if mag is None else _vec3(mag, "mag")
        self._status = Ekf6Status(self._f.update(_vec3(gyr, "gyr"), _vec3(acc, "acc"), m, float(dt_s)))
        return self._status

    def run(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None, dt_s: ArrayLike):
        """Many steps in C: rows of gyr, acc, mag (None: 6D), dt_s per sample → (quaternions (N, 4), status (N,))."""
        g = _rows3(gyr, "gyr")
        n = g.shape[0]
        a = _rows3(acc, "acc", n)
        m = None if mag is None else _rows3(mag, "mag", n)
        dt = np.ascontiguousarray(dt_s, dtype=float)
        if dt.shape != (n,):
            raise ValueError(f"dt_s: expected {n} intervals, got shape {dt.shape}")
        quat, status = self._f.run(g, a, m, dt)
        if n:
            self._status = Ekf6Status(int(status[-1]))
        return quat, status

    def initialise(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> Ekf6Status:
        """Set the state from one sample (x = z, P = diag(r_diag))."""
        m = None if mag is None else _vec3(mag, "mag")
        self._status = Ekf6Status(self._f.initialise(_vec3(gyr, "gyr"), _vec3(acc, "acc"), m))
        return self._status

    def set_state(self, euler_rad: ArrayLike, rates_rad_s: ArrayLike, covariance: ArrayLike | None = None) -> None:
        """Set (roll, pitch, yaw) [rad], (p, q, r) [rad/s] and P (6×6, upper triangle used; None: diag(r_diag))."""
        cov = None if covariance is None else np.ascontiguousarray(covariance, dtype=float)
        if cov is not None and cov.shape != (6, 6):
            raise ValueError(f"covariance: expected shape (6, 6), got {cov.shape}")
        self._f.set_state(_vec3(euler_rad, "euler_rad"), _vec3(rates_rad_s, "rates_rad_s"), cov)

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z), body→ENU."""
        return self._f.quaternion

    @property
    def euler(self) -> np.ndarray:
        """(roll, pitch, yaw) [rad], Z-Y-X; yaw 0 when body x points east."""
        return self._f.euler

    @property
    def state(self) -> np.ndarray:
        """(roll, pitch, yaw, p, q, r) [rad, rad/s]."""
        return self._f.state

    @property
    def covariance(self) -> np.ndarray:
        """P (6×6) in the order of `state`."""
        return self._f.covariance

    @property
    def status(self) -> Ekf6Status:
        """Status bits of the last step."""
        return self._status

    @property
    def initialised(self) -> bool:
        return self._f.initialised


def estimate_batch(
    gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, rate_hz: float, settings: Ekf6Settings | None
) -> np.ndarray:
    """The batch method "ekf6" of imuarm.attitude.estimate: (N, 4) quaternions body→ENU (NaN before the first
    accepted sample)."""
    if settings is not None and not isinstance(settings, Ekf6Settings):
        raise TypeError(f"method 'ekf6' takes Ekf6Settings, got {type(settings).__name__}")
    dt = np.full(gyr.shape[0], 1.0 / rate_hz)
    quat, _ = Ekf6(settings).run(gyr, acc, mag, dt)
    return quat
