"""Input checks shared by the attitude modules (the streaming filters and the batch entry point)."""

from __future__ import annotations

import numpy as np


def rows3(value, name: str, n: int | None = None) -> np.ndarray:
    """value as a C-contiguous float64 (N, 3) array (N = n when given), or ValueError naming `name`.

    C-contiguous because the C core's batch runners read the rows in place.
    """
    arr = np.ascontiguousarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(N, 3)"
        raise ValueError(f"{name}: expected an array of shape {want}, got {arr.shape}")
    return arr
