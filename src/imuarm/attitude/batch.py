"""Offline attitude estimation of whole recordings: estimate(gyr, acc, mag, rate_hz, method) → (N, 4) quaternions.

Each method is one entry of METHODS, "module:function", imported when first used. The function is called as
function(gyr, acc, mag, rate_hz, settings) with validated arrays (gyr, acc: (N, 3) float64 C-contiguous; mag the
same or None for 6D) and returns (N, 4) quaternions (w, x, y, z) body→ENU.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
from numpy.typing import ArrayLike

from imuarm.attitude._arrays import rows3 as _rows3

__all__ = ["METHODS", "estimate"]

METHODS: dict[str, str] = {
    "ekf6": "imuarm.attitude.ekf6:estimate_batch",  # the report's 6-state Euler EKF (C core)
    "ahrs": "imuarm.attitude.ahrs:estimate_batch",  # the improved filter, causal (C core)
    "ahrs_offline": "imuarm.attitude.ahrs:estimate_batch_offline",  # the improved filter, forward-backward
}


def _method(name: str):
    try:
        target = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown attitude method {name!r}; known: {', '.join(sorted(METHODS))}") from None
    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)


def estimate(gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None, rate_hz: float, method: str,
             settings=None) -> np.ndarray:
    """Orientation of every sample, (N, 4) (w, x, y, z) body→ENU.

    gyr [rad/s], acc [m/s², +g up at rest], mag (any unit, or None: 6D, yaw from the gyro only) as (N, 3) arrays
    sampled at rate_hz; settings are the method's own (e.g. Ekf6Settings for "ekf6"), None for its defaults.
    """
    g = _rows3(gyr, "gyr", None)
    a = _rows3(acc, "acc", g.shape[0])
    m = None if mag is None else _rows3(mag, "mag", g.shape[0])
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"rate_hz: must be a finite rate > 0, got {rate_hz!r}")
    return _method(method)(g, a, m, rate, settings)
