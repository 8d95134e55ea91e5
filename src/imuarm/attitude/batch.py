"""Offline attitude estimation of whole recordings: estimate(gyr, acc, mag, rate_hz, method) → (N, 4) quaternions.

Each method is one entry of METHODS, "module:function", imported when first used. The function is called as
function(gyr, acc, mag, rate_hz, settings) with validated arrays (gyr, acc: (N, 3) float64 C-contiguous; mag the
same or None for 6D) and returns (N, 4) quaternions (w, x, y, z) body→ENU. A method that can step by each
sample's own interval (a recording's device times: a lost frame is a longer step) also has an entry in
INTERVAL_METHODS, called as function(gyr, acc, mag, dt_s, settings) with dt_s (N,) seconds.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
from numpy.typing import ArrayLike

from imuarm.attitude._arrays import rows3 as _rows3

__all__ = ["INTERVAL_METHODS", "METHODS", "check_method", "estimate"]

METHODS: dict[str, str] = {
    "ekf6": "imuarm.attitude.ekf6:estimate_batch",  # the report's 6-state Euler EKF (C core)
    "ahrs": "imuarm.attitude.ahrs:estimate_batch",  # the improved filter, causal (C core)
    "ahrs_offline": "imuarm.attitude.ahrs:estimate_batch_offline",  # the improved filter, forward-backward
}

# The methods that take per-sample intervals; the others step at one rate (the C batch of ahrs takes one dt).
INTERVAL_METHODS: dict[str, str] = {
    "ekf6": "imuarm.attitude.batch:_ekf6_intervals",
}


def check_method(name: str) -> None:
    """Raise ValueError naming the known methods if `name` is not one (before any data is read)."""
    if name not in METHODS:
        raise ValueError(f"unknown attitude method {name!r}; known: {', '.join(sorted(METHODS))}")


def _method(name: str, table: dict[str, str] = METHODS):
    check_method(name)
    module, _, function = table[name].partition(":")
    return getattr(importlib.import_module(module), function)


def _ekf6_intervals(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, dt_s: np.ndarray, settings) -> np.ndarray:
    """The method "ekf6" with per-sample intervals (Ekf6.run): (N, 4) quaternions body→ENU."""
    from imuarm.attitude.ekf6 import Ekf6, Ekf6Settings

    if settings is not None and not isinstance(settings, Ekf6Settings):
        raise TypeError(f"method 'ekf6' takes Ekf6Settings, got {type(settings).__name__}")
    quat, _ = Ekf6(settings).run(gyr, acc, mag, dt_s)
    return quat


def _intervals(t_s, n: int, rate_hz: float) -> np.ndarray:
    """dt of every sample from the sample times: the first one's is 1/rate_hz, as at a steady rate."""
    t = np.ascontiguousarray(t_s, dtype=float)
    if t.shape != (n,):
        raise ValueError(f"t_s: expected {n} sample times, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError(f"t_s: sample time {int(np.argmin(np.isfinite(t)))} is not a finite number")
    dt = np.diff(t, prepend=t[0] - 1.0 / rate_hz) if n else t
    if (dt < 0).any():
        i = int(np.argmax(dt < 0))
        raise ValueError(f"t_s: the sample times go backwards at sample {i} ({t[i - 1]:.9g} s, then {t[i]:.9g} s)")
    return dt


def estimate(
    gyr: ArrayLike,
    acc: ArrayLike,
    mag: ArrayLike | None,
    rate_hz: float,
    method: str,
    settings=None,
    *,
    t_s: ArrayLike | None = None,
) -> np.ndarray:
    """Orientation of every sample, (N, 4) (w, x, y, z) body→ENU.

    gyr [rad/s], acc [m/s², +g up at rest], mag (any unit, or None: 6D, yaw from the gyro only) as (N, 3) arrays
    sampled at rate_hz; settings are the method's own (e.g. Ekf6Settings for "ekf6"), None for its defaults.
    t_s: the samples' own times [s] (N,), e.g. a recording's device times, where frames may be lost: the methods
    of INTERVAL_METHODS step by each interval (the first sample's is 1/rate_hz); the others at rate_hz.
    """
    check_method(method)
    g = _rows3(gyr, "gyr", None)
    a = _rows3(acc, "acc", g.shape[0])
    m = None if mag is None else _rows3(mag, "mag", g.shape[0])
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"rate_hz: must be a finite rate > 0, got {rate_hz!r}")
    if t_s is not None:
        dt = _intervals(t_s, g.shape[0], rate)
        if method in INTERVAL_METHODS:
            return _method(method, INTERVAL_METHODS)(g, a, m, dt, settings)
    return _method(method)(g, a, m, rate, settings)
