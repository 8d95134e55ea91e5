"""The arm's joint history: knots (t, q, q̇, q̈) of the recent past and the quintic between them.

What the virtual C3 did, kept so that a motion source on the flange (``imuarm.sim.arm.FlangeMotion``) and the
controller's motion log can ask for the joints at any recent time; the planner (``imuarm.sim.arm.ArmSim``) appends a
knot at every grid step and profile corner.
"""

from __future__ import annotations

import numpy as np

__all__ = ["JointHistory", "MIN_KNOT_GAP_S", "quintic"]

MIN_KNOT_GAP_S = 1e-6
"""History knots closer than this replace each other (s)."""


class JointHistory:
    """Knots (t, q, q̇, q̈, q̈ just before t) of the recent past; between knots q is the quintic that matches q, q̇
    and q̈ at both ends (q̈ from the right at the first, from the left at the second: exact for piecewise-constant
    accelerations whose jumps fall on knots)."""

    def __init__(self, keep_s: float, t_s: float, q: np.ndarray) -> None:
        self.keep_s = keep_s
        self._t = np.zeros(4096)
        self._x = np.zeros((4096, 4, 6))
        self._n = 0
        self.append(np.array([t_s]), q[None], np.zeros((1, 6)), np.zeros((1, 6)))

    @property
    def span_s(self) -> tuple[float, float]:
        return float(self._t[0]), float(self._t[self._n - 1])

    def append(
        self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, qdd_left: np.ndarray | None = None
    ) -> None:
        qdd_left = qdd if qdd_left is None else qdd_left
        for k in range(len(t)):
            if self._n and t[k] - self._t[self._n - 1] < MIN_KNOT_GAP_S:
                self._n -= 1  # a knot this close to the last one replaces it
            if self._n == len(self._t):
                self._compact()
            self._t[self._n], self._x[self._n] = t[k], (q[k], qd[k], qdd[k], qdd_left[k])
            self._n += 1

    def set_last_acceleration(self, t_s: float, qdd: np.ndarray) -> None:
        """q̈ just after the newest knot, if it is at t_s (a change of plan at that instant)."""
        if self._n and abs(self._t[self._n - 1] - t_s) < MIN_KNOT_GAP_S:
            self._x[self._n - 1, 2] = qdd

    def _compact(self) -> None:
        """Drop knots older than keep_s (keeping one before), growing the buffer if the window needs it."""
        first = max(int(np.searchsorted(self._t[: self._n], self._t[self._n - 1] - self.keep_s)) - 1, 0)
        keep = self._n - first
        if keep > len(self._t) // 2:
            self._t = np.concatenate([self._t, np.zeros(len(self._t))])
            self._x = np.concatenate([self._x, np.zeros_like(self._x)])
        self._t[:keep], self._x[:keep] = self._t[first : self._n], self._x[first : self._n]
        self._n = keep

    def knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x = self._x[: self._n]
        return self._t[: self._n].copy(), x[:, 0].copy(), x[:, 1].copy(), x[:, 2].copy()

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at t_s, which must lie within the kept history."""
        t_first, t_last = float(self._t[0]), float(self._t[self._n - 1])
        if not t_first - 1e-9 <= t_s <= t_last + 1e-9:
            raise ValueError(
                f"t_s = {t_s:.6f} s is outside the arm's history [{t_first:.6f}, {t_last:.6f}] s: "
                "advance the arm first, or ask for a more recent time"
            )
        i = int(np.searchsorted(self._t[: self._n], t_s, side="right")) - 1
        if i >= self._n - 1 or i < 0:
            k = self._n - 1 if i >= 0 else 0
            return self._x[k, 0].copy(), self._x[k, 1].copy(), self._x[k, 2].copy()
        return quintic(self._t[i], self._x[i, :3], self._t[i + 1], self._x[i + 1, (0, 1, 3)], t_s)


def quintic(t0: float, x0: np.ndarray, t1: float, x1: np.ndarray, t: float):
    """Quintic Hermite through (q, q̇, q̈) at t0 and at t1, evaluated at t: returns (q, q̇, q̈)."""
    (q0, v0, a0), (q1, v1, a1) = x0, x1
    h, tau = t1 - t0, t - t0
    # q = q0 + v0 τ + ½a0 τ² + c3 τ³ + c4 τ⁴ + c5 τ⁵; with Δ = q1 − q0 − v0 h − ½a0 h², Δv = v1 − v0 − a0 h,
    # Δa = a1 − a0:  c3 h³ = 10Δ − 4Δv h + ½Δa h²,  c4 h⁴ = −15Δ + 7Δv h − Δa h²,  c5 h⁵ = 6Δ − 3Δv h + ½Δa h²
    d, dv, da = q1 - q0 - v0 * h - 0.5 * a0 * h * h, v1 - v0 - a0 * h, a1 - a0
    c3 = (10 * d - 4 * dv * h + 0.5 * da * h * h) / h**3
    c4 = (-15 * d + 7 * dv * h - da * h * h) / h**4
    c5 = (6 * d - 3 * dv * h + 0.5 * da * h * h) / h**5
    q = q0 + tau * (v0 + tau * (0.5 * a0 + tau * (c3 + tau * (c4 + tau * c5))))
    qd = v0 + tau * (a0 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    qdd = a0 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    return q, qd, qdd
