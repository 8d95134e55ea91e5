"""Pure-Python twin of core/src/ekf6.c, a test oracle only (the filter used everywhere is the C one).

Same names and the same step comments as the C, so the two read side by side. Where the C exploits structure
(block-wise Eq. 6, row-by-row Eqs. 8–10 for H = I and a diagonal R), this twin writes the report's equations
with full matrices, so that a match is also a check of those shortcuts.

``Ekf6`` has the surface of ``imuarm.attitude.Ekf6`` (``update`` → Ekf6Status, ``run`` → (quaternions, status),
``initialise``, ``set_state``, ``set_settings``, ``quaternion``, ``euler``, ``state``, ``covariance``, ``status``,
``initialised``), so that tests/test_ekf6.py runs its behaviour tests on both. It does not validate shapes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imuarm.attitude.ekf6 import Ekf6Settings, Ekf6Status

PI = math.pi
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
N = 6
ROLL, PITCH, YAW, P, Q, R = range(6)


def wrap_pi(x: float) -> float:
    """x wrapped into (-π, π]."""
    if x > PI or x <= -PI:
        x -= TWO_PI * math.ceil((x - PI) / TWO_PI)
    return x


@dataclass
class Trig:
    """sin and cos of roll and pitch, with |cos θ| clamped (the trigonometry of W and V)."""

    sphi: float
    cphi: float
    tan_theta: float
    sec_theta: float
    clamped: bool


def euler_trig(euler, cos_min: float) -> Trig:
    """Trigonometry of roll and pitch for W and V; |cos θ| ≥ cos_min so that 1/cos stays finite."""
    ctheta = abs(math.cos(euler[1]))
    clamped = ctheta < cos_min
    if clamped:
        ctheta = cos_min
    sec = 1.0 / ctheta
    return Trig(math.sin(euler[0]), math.cos(euler[0]), math.sin(euler[1]) * sec, sec, clamped)


def w_matrix(t: Trig) -> np.ndarray:
    """Eq. 2: W(euler), the map from body rates to Euler rates."""
    return np.array(
        [
            [1.0, t.sphi * t.tan_theta, t.cphi * t.tan_theta],
            [0.0, t.cphi, -t.sphi],
            [0.0, t.sphi * t.sec_theta, t.cphi * t.sec_theta],
        ]
    )


def v_matrix(t: Trig, omega) -> np.ndarray:
    """Eq. 5: V = d(W ω)/d(euler); with a = q sφ + r cφ and b = q cφ − r sφ (docs/attitude.md)."""
    a = omega[1] * t.sphi + omega[2] * t.cphi
    b = omega[1] * t.cphi - omega[2] * t.sphi
    return np.array(
        [
            [b * t.tan_theta, a * t.sec_theta * t.sec_theta, 0.0],
            [-a, 0.0, 0.0],
            [b * t.sec_theta, a * t.tan_theta * t.sec_theta, 0.0],
        ]
    )


def euler_rate(euler, omega, cos_min: float):
    """Eq. 2: (W(euler) ω, clamped)."""
    t = euler_trig(euler, cos_min)
    return w_matrix(t) @ np.asarray(omega, dtype=float), t.clamped


def euler_rate_jacobian(euler, omega, cos_min: float) -> np.ndarray:
    """Eq. 5: V."""
    return v_matrix(euler_trig(euler, cos_min), omega)


def measure_tilt(acc):
    """Roll and pitch of an accelerometer sensing gravity only (+g on the axis pointing up)."""
    # gravity only: acc = g [-s_theta, c_theta s_phi, c_theta c_phi]
    return math.atan2(acc[1], acc[2]), math.atan2(-acc[0], math.sqrt(acc[1] * acc[1] + acc[2] * acc[2]))


def measure_heading(mag, roll: float, pitch: float, declination_rad: float) -> float:
    """Yaw in (-π, π] from mag de-rotated by roll and pitch: atan2(mh_x, mh_y) − declination."""
    sphi, cphi, stheta, ctheta = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    # m_h = Ry(theta) Rx(phi) m = Rz(psi)^T m_earth: the field in the frame turned by yaw only
    mhx = ctheta * mag[0] + stheta * (sphi * mag[1] + cphi * mag[2])
    mhy = cphi * mag[1] - sphi * mag[2]
    # ENU: magnetic north is +y (turned by the declination); m_h = B_h [sin(psi + decl), cos(psi + decl)]
    return wrap_pi(math.atan2(mhx, mhy) - declination_rad)


def euler_to_quaternion(euler) -> np.ndarray:
    """(w, x, y, z) of Z-Y-X Euler angles: q = qz(ψ) qy(θ) qx(φ)."""
    cr, sr = math.cos(0.5 * euler[0]), math.sin(0.5 * euler[0])
    cp, sp = math.cos(0.5 * euler[1]), math.sin(0.5 * euler[1])
    cy, sy = math.cos(0.5 * euler[2]), math.sin(0.5 * euler[2])
    return np.array(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ]
    )


class Ekf6:
    """The twin of ImuEkf6 and its functions (imu_ekf6_init, _update, _run, _get_*)."""

    def __init__(self, settings: Ekf6Settings | None = None):
        self.init(settings)

    def init(self, settings: Ekf6Settings | None = None) -> None:
        self.set_settings(settings if settings is not None else Ekf6Settings())
        self.x = np.zeros(N)
        self.p = np.zeros((N, N))
        self.initialised = False
        self.status = Ekf6Status.OK  # of the last step, as imuarm.attitude.Ekf6 keeps it

    def set_settings(self, settings: Ekf6Settings) -> None:
        self.settings = settings
        self.r = np.array(settings.r_diag)
        self.q = np.array(settings.q_diag)
        self.cos_min = math.sin(settings.gimbal_margin_rad)

    def normalise_angles(self) -> None:
        """Keep the Euler angles in the Z-Y-X ranges: θ in [-π/2, π/2], φ and ψ in (-π, π]."""
        x = self.x
        x[PITCH] = wrap_pi(x[PITCH])
        if x[PITCH] > HALF_PI or x[PITCH] < -HALF_PI:
            # (phi, theta, psi) and (phi + pi, +-pi - theta, psi + pi) are one orientation; the map's Jacobian is
            # diag(1, -1, 1, 1, 1, 1), so P's pitch row and column change sign
            x[PITCH] = (PI if x[PITCH] > 0.0 else -PI) - x[PITCH]
            x[ROLL] += PI
            x[YAW] += PI
            j = np.diag([1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
            self.p = j @ self.p @ j
        x[ROLL] = wrap_pi(x[ROLL])
        x[YAW] = wrap_pi(x[YAW])

    def set_state(self, euler_rad, rates_rad_s, covariance=None) -> None:
        self.x = np.concatenate([np.asarray(euler_rad, dtype=float), np.asarray(rates_rad_s, dtype=float)])
        # the upper triangle of covariance, mirrored, so that P is exactly symmetric
        c = np.diag(self.r) if covariance is None else np.asarray(covariance, dtype=float)
        self.p = np.triu(c) + np.triu(c, 1).T
        self.initialised = True
        self.normalise_angles()

    def measure(self, gyr, acc, mag, roll: float, pitch: float) -> np.ndarray:
        """Eq. 7: z = [roll_acc, pitch_acc, yaw_mag, p, q, r]; yaw from mag de-rotated by roll and pitch."""
        yaw = measure_heading(mag, roll, pitch, self.settings.mag_declination_rad) if mag is not None else 0.0
        return np.array([*measure_tilt(acc), yaw, gyr[0], gyr[1], gyr[2]])

    def initialise(self, gyr, acc, mag=None) -> Ekf6Status:
        """Set the state from one sample (x = z, P = diag(r_diag))."""
        self.status = self._initialise(np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float), mag)
        return self.status

    def _initialise(self, gyr, acc, mag) -> Ekf6Status:
        if not (np.all(np.isfinite(gyr)) and np.all(np.isfinite(acc))):
            return Ekf6Status.BAD_INPUT
        if mag is not None and not np.all(np.isfinite(mag)):
            mag = None
        # no prior: the yaw measurement is de-rotated by the accelerometer's own roll and pitch
        roll, pitch = measure_tilt(acc)
        z = self.measure(gyr, acc, mag, roll, pitch)
        self.set_state(z[:3], z[3:], None)
        return Ekf6Status.INITIALISED

    def predict(self, dt: float) -> bool:
        """Time update, Eqs. 2-6: θ⁻ = θ + W ω dt, ω⁻ = ω, P⁻ = M P Mᵀ + Q dt."""
        t = euler_trig(self.x, self.cos_min)
        w = w_matrix(t)
        v = v_matrix(t, self.x[3:])
        # Eq. 5: A = I + V dt, B = W dt
        m = np.eye(N)
        m[:3, :3] += v * dt
        m[:3, 3:] = w * dt
        # Eq. 6
        self.p = m @ self.p @ m.T + np.diag(self.q * dt)
        # Eqs. 3-4: the angles integrate the Euler rates of Eq. 2; the rates are held
        self.x[:3] += (w @ self.x[3:]) * dt
        self.normalise_angles()
        return t.clamped

    def correct(self, gyr, acc, mag) -> None:
        """Measurement update, Eqs. 7-10; without mag the yaw row of H is dropped."""
        # Eq. 7 with the a-priori roll and pitch for the magnetometer's de-rotation
        z = self.measure(gyr, acc, mag, self.x[ROLL], self.x[PITCH])
        rows = [i for i in range(N) if not (i == YAW and mag is None)]
        h = np.eye(N)[rows]
        nu = z[rows] - h @ self.x
        for k, i in enumerate(rows):
            if i in (ROLL, YAW):
                # the report's "check statements" at +-pi: the shorter way round
                nu[k] = wrap_pi(nu[k])
        # Eq. 8: K = P- H^T (H P- H^T + R)^-1
        s = h @ self.p @ h.T + np.diag(self.r[rows])
        k_gain = self.p @ h.T @ np.linalg.inv(s)
        # Eq. 9: x+ = x- + K (z - H x-)
        self.x = self.x + k_gain @ nu
        # Eq. 10: P+ = P- - K H P-
        self.p = self.p - k_gain @ h @ self.p

    def update(self, gyr, acc, mag, dt_s: float) -> Ekf6Status:
        """One filter step; returns (and keeps in ``status``) the step's status bits."""
        self.status = self._update(np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float), mag, dt_s)
        return self.status

    def _update(self, gyr, acc, mag, dt_s: float) -> Ekf6Status:
        if not (np.all(np.isfinite(gyr)) and np.all(np.isfinite(acc))):
            return Ekf6Status.BAD_INPUT
        if not self.initialised:
            status = self._initialise(gyr, acc, mag)
            return status | (Ekf6Status.NO_MAG if mag is None or not np.all(np.isfinite(mag)) else Ekf6Status.OK)
        if not (dt_s > 0.0) or not math.isfinite(dt_s):
            return Ekf6Status.BAD_DT
        if mag is not None and not np.all(np.isfinite(mag)):
            mag = None
        status = Ekf6Status.NEAR_GIMBAL_LOCK if self.predict(dt_s) else Ekf6Status.OK
        self.correct(gyr, acc, mag)
        self.normalise_angles()
        if abs(self.x[PITCH]) > HALF_PI - self.settings.gimbal_margin_rad:
            status |= Ekf6Status.NEAR_GIMBAL_LOCK
        return status | (Ekf6Status.NO_MAG if mag is None else Ekf6Status.OK)

    def run(self, gyr, acc, mag, dt_s) -> tuple[np.ndarray, np.ndarray]:
        """n samples → ((n, 4) quaternions (NaN before initialisation), (n,) status bits)."""
        out = np.empty((len(gyr), 4))
        status = np.empty(len(gyr), dtype=np.int64)
        for k in range(len(gyr)):
            status[k] = self.update(gyr[k], acc[k], None if mag is None else mag[k], float(dt_s[k]))
            out[k] = self.quaternion
        return out, status

    @property
    def euler(self) -> np.ndarray:
        return self.x[:3].copy() if self.initialised else np.full(3, np.nan)

    @property
    def state(self) -> np.ndarray:
        return self.x.copy() if self.initialised else np.full(N, np.nan)

    @property
    def quaternion(self) -> np.ndarray:
        return euler_to_quaternion(self.x) if self.initialised else np.full(4, np.nan)

    @property
    def covariance(self) -> np.ndarray:
        return self.p.copy()
