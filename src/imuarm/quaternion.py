"""Quaternions and Z-Y-X Euler angles, for the filters, the calibration and the simulator: (w, x, y, z), Hamilton,
unit, rotating body→earth (docs/architecture.md §3).

`multiply`, `conjugate`, `rotate`, `from_rotvec`, `to_matrix`, `euler_to_quaternion` and `quaternion_to_euler` take
a single quaternion (4,) (rotation vector (3,)) or a stack (..., 4) and return the same leading shape; `to_rotvec`
and `from_matrix` take one. The simulator calls these per sample, so a single quaternion takes a plain-float path
(numpy's stacking costs ~10× the arithmetic there); `multiply`, `conjugate` and `to_matrix` compute the same
expressions on both paths, bit for bit, and `from_rotvec`'s two paths agree to rounding.

Euler angles are the report's Z-Y-X (yaw ψ about z, then pitch θ about the new y, then roll φ about the newest x),
stored in the order (roll, pitch, yaw) like the filter's state; R = Rz(ψ) Ry(θ) Rx(φ).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "multiply",
    "conjugate",
    "rotate",
    "from_rotvec",
    "to_rotvec",
    "to_matrix",
    "from_matrix",
    "euler_to_quaternion",
    "quaternion_to_euler",
]


def multiply(p: ArrayLike, q: ArrayLike) -> np.ndarray:
    """Hamilton product p ⊗ q (rows broadcast against each other)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.ndim == 1 and q.ndim == 1:
        return np.array(_product(*p.tolist(), *q.tolist()))
    return np.stack(_product(*np.moveaxis(p, -1, 0), *np.moveaxis(q, -1, 0)), axis=-1)


def _product(pw, px, py, pz, qw, qx, qy, qz):
    """The components of p ⊗ q, from floats or from arrays alike."""
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def conjugate(q: ArrayLike) -> np.ndarray:
    """q* (the inverse of a unit quaternion), a new array."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        return np.array([w, -x, -y, -z])
    q = q.copy()
    q[..., 1:] *= -1.0
    return q


def rotate(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    """q ⊗ v ⊗ q*: a body vector v expressed in the earth frame."""
    v = np.asarray(v, dtype=float)
    vq = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    return multiply(multiply(q, vq), conjugate(q))[..., 1:]


def from_rotvec(r: ArrayLike) -> np.ndarray:
    """exp(r/2): the rotation by |r| rad about r/|r| (r of shape (3,) or (..., 3))."""
    r = np.asarray(r, dtype=float)
    if r.ndim == 1:
        angle = float(np.linalg.norm(r))
        if angle < 1e-12:
            # sin(a/2)/a → 1/2: the first-order term keeps tiny rotations exact to rounding.
            return np.array([1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]) / math.sqrt(1.0 + 0.25 * angle * angle)
        return np.concatenate(([math.cos(0.5 * angle)], math.sin(0.5 * angle) / angle * r))
    angle = np.linalg.norm(r, axis=-1)
    # sin(a/2)/a, with its limit 1/2 at a = 0
    half_sinc = 0.5 * np.sinc(angle / (2.0 * np.pi))
    return np.concatenate([np.cos(0.5 * angle)[..., None], half_sinc[..., None] * r], axis=-1)


def to_rotvec(q: ArrayLike) -> np.ndarray:
    """2·log(q): the rotation vector (rad) of one unit quaternion, taking the shorter way (angle ≤ π)."""
    q = np.asarray(q, dtype=float)
    if q[0] < 0.0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) / s * q[1:]


def to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrices (3, 3) or (..., 3, 3) with v_earth = R v_body."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        return np.array(_matrix_rows(*q.tolist()))
    return np.stack([np.stack(row, axis=-1) for row in _matrix_rows(*np.moveaxis(q, -1, 0))], axis=-2)


def _matrix_rows(w, x, y, z):
    """The rows of the rotation matrix of (w, x, y, z), from floats or from arrays alike."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def from_matrix(rot: ArrayLike) -> np.ndarray:
    """The unit quaternion of one rotation matrix: Shepperd's method, built on the largest of trace and diagonal (the
    branch scipy's Rotation.from_matrix takes, so the same sign), in plain floats — scipy costs ~50× more for one."""
    m = np.asarray(rot, dtype=float).tolist()
    trace = m[0][0] + m[1][1] + m[2][2]
    decision = (m[0][0], m[1][1], m[2][2], trace)
    choice = max(range(4), key=decision.__getitem__)
    if choice == 3:
        q = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1], 1.0 + trace]
    else:
        i, j, k = choice, (choice + 1) % 3, (choice + 2) % 3
        q = [0.0, 0.0, 0.0, m[k][j] - m[j][k]]
        q[i], q[j], q[k] = 1.0 - trace + 2.0 * m[i][i], m[j][i] + m[i][j], m[k][i] + m[i][k]
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.array([q[3] / n, q[0] / n, q[1] / n, q[2] / n])


def euler_to_quaternion(euler: ArrayLike) -> np.ndarray:
    """Quaternion of Z-Y-X Euler angles (roll, pitch, yaw) [rad]: q = qz(ψ) ⊗ qy(θ) ⊗ qx(φ)."""
    e = np.asarray(euler, dtype=float)
    cr, sr = np.cos(0.5 * e[..., 0]), np.sin(0.5 * e[..., 0])
    cp, sp = np.cos(0.5 * e[..., 1]), np.sin(0.5 * e[..., 1])
    cy, sy = np.cos(0.5 * e[..., 2]), np.sin(0.5 * e[..., 2])
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def quaternion_to_euler(q: ArrayLike) -> np.ndarray:
    """Z-Y-X Euler angles (roll, pitch, yaw) [rad] of a unit quaternion; pitch in [-π/2, π/2]."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    if q.ndim == 1:  # one quaternion (the per-sample path): the same values, without np.stack's overhead
        return np.array([roll, pitch, yaw])
    return np.stack([roll, pitch, yaw], axis=-1)
