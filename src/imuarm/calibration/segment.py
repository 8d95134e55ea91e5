"""Segmentation of a calibration session from the arm's motion log, checked against the device's data.

1. Clock alignment: the device's clock against the controller's, t_ctrl = t_dev + offset + drift·(t_dev − t_ref),
   by fitting the gyro's rate vector to the flange's rate from the log (the ramps of every move and sweep are sharp
   timing marks); the start comes from the host's time stamps and a cross-correlation of the two rates' norms.
2. The log alone says when the arm stood still and when one joint turned at a constant rate; each plan segment is
   matched, in order, with the interval the log shows for it. A missing one, a static pose the arm did not hold, a
   sweep whose rate was not constant raise CalibrationError: the solvers never see such a session.
3. The device's data in each window must agree: at rest in a static window (gyro and accelerometer scatter no more
   than a few times the chips' noise), turning steadily at about the commanded rate in a sweep, no samples missing.

docs/calibration.md "With the arm: the routine" lists the thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from imuarm import kinematics as kin
from imuarm.calibration.plans import Static, Sweep
from imuarm.calibration.session import CalibrationError, Session
from imuarm.protocol.messages import SampleFlag
from imuarm import chips

__all__ = [
    "CalibrationError",
    "ClockFit",
    "Window",
    "Segmentation",
    "SegmentSettings",
    "segment_session",
    "align_clocks",
    "coarse_clock_offset",
    "nominal_si",
    "dlpf_delay_s",
    "flange_rates",
    "rotation_chain",
]

_GAUSS_S, _GAUSS_W = np.polynomial.legendre.leggauss(48)
_GAUSS_S, _GAUSS_W = 0.5 * (_GAUSS_S + 1.0), 0.5 * _GAUSS_W  # on [0, 1]
MIN_DRIFT_SPAN_S = 20.0  # a session shorter than this gets an offset only (its drift is not observable)


def dlpf_delay_s(dlpf_code: int, rate_hz: float) -> float:
    """Low-frequency delay of the gyro's low-pass as the simulator models it: one pole at the DLPF_CFG bandwidth f,
    stepped at the sample period dt (y += (1 − e^(−2πf·dt))(x − y)): dt·e^(−x)/(1 − e^(−x)), x = 2πf·dt (≈ 1/(2πf)
    − dt/2). A real ITG-3200's filter runs at its internal rate; measure its delay if sub-millisecond matters."""
    dt = 1.0 / rate_hz
    x = 2.0 * math.pi * chips.ITG3200_DLPF_BANDWIDTH_HZ[dlpf_code] * dt
    return dt * math.exp(-x) / (1.0 - math.exp(-x))


@dataclass(frozen=True)
class SegmentSettings:
    """Thresholds of segmentation (units in the names)."""

    static_rate_rad_s: float = 2e-4  # the log is "static" where every joint turns slower than this
    pose_tolerance_rad: float = 1e-3  # a static pose's joints within this of the plan's target
    settle_s: float = 0.3  # left out after the arm arrives (vibration, gyro low-pass)
    guard_s: float = 0.1  # left out before the next motion starts
    sweep_trim_s: float = 0.1  # left out at both ends of a sweep's constant-rate part
    sweep_rate_tolerance: float = 2e-3  # relative: a sweep's joint rate within this of the commanded rate
    sweep_rate_abs_tolerance_rad_s: float = 2e-4
    min_dwell_fraction: float = 0.8  # a static pose held at least this fraction of the planned dwell
    min_sweep_fraction: float = 0.8  # a sweep's constant part at least this fraction of the planned one
    noise_factor: float = 3.0  # static/sweep scatter up to this × the chips' data-sheet noise
    rate_mismatch: float = 0.15  # |gyro rate| within this (relative) of the arm's rate in a sweep
    min_sample_fraction: float = 0.95  # samples present in a window (lost frames)
    sweep_edge_tolerance_s: float = 0.05  # the log's constant-rate part against the SWEEP reply


@dataclass(frozen=True)
class ClockFit:
    """t_ctrl = t_dev + offset_s + drift_ppm·1e-6·(t_dev − t_dev_ref_s); `lag_s` is the gyro low-pass delay that
    the data alignment contains (offset_s has it removed), std_s the offset's 1σ."""

    offset_s: float
    drift_ppm: float
    t_dev_ref_s: float
    std_s: float
    lag_s: float = 0.0
    drift_std_ppm: float = 0.0

    def to_ctrl(self, t_dev_s):
        """Controller time of device times (the instant the sample was taken)."""
        t = np.asarray(t_dev_s, dtype=float)
        return t + self.offset_s + self.drift_ppm * 1e-6 * (t - self.t_dev_ref_s)

    def data_to_ctrl(self, t_dev_s):
        """Controller time the gyro's output refers to (sample instant minus the low-pass delay)."""
        return self.to_ctrl(t_dev_s) - self.lag_s


@dataclass
class Window:
    """One usable piece of a plan segment: the samples (indices into session.samples) in [t0, t1] (controller time)."""

    index: int
    name: str
    kind: str  # "static", "sweep" or "move" (rest to rest between two static windows)
    t0_s: float
    t1_s: float
    rows: np.ndarray  # sample indices
    q_rad: np.ndarray  # joints: static pose (mean over the window) or the sweep's at the window's middle
    r_base_flange: np.ndarray  # flange orientation in the robot base frame (static; sweep: at the middle)
    omega_flange_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))  # arm's rate, flange frame
    joint: int = 0
    rate_rad_s: float = 0.0  # signed joint rate (sweeps)
    holdout: bool = False
    up: str | None = None
    axis: str | None = None  # a sweep's nominal sensor axis
    r_mean: np.ndarray | None = None  # mean of the flange orientation over the window (sweeps: it turns)
    axis_point_fl: np.ndarray = field(default_factory=lambda: np.zeros(3))  # a point on the sweep's axis, flange


@dataclass
class Segmentation:
    statics: list
    sweeps: list
    clock: ClockFit
    t_ctrl_s: np.ndarray  # controller time of every sample
    warnings: list = field(default_factory=list)
    moves: list = field(default_factory=list)  # rest-to-rest PTP moves between consecutive static windows


# ---------------------------------------------------------------------------------------------------------------------
# Nominal SI and the log's rates.


def nominal_si(session: Session) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """acc (m/s²), gyro (rad/s), mag (µT) with the data sheets' scales, and the die temperature (°C)."""
    s = session.samples
    part, gain = chips.mag_part_and_gain(session.device)
    return (
        chips.acc_counts_to_m_s2(s.acc),
        chips.gyr_counts_to_rad_s(s.gyr),
        chips.mag_counts_to_ut(s.mag, part, gain),
        chips.temp_counts_to_c(s.temp),
    )


def log_rates(session: Session) -> np.ndarray:
    """Joint rates (rad/s) at the log's times, by central differences."""
    t, q = session.log_t_s, session.log_q_rad
    if len(t) < 3:
        raise CalibrationError("the motion log has fewer than 3 entries: LOG was not started, or not fetched")
    return np.gradient(q, t, axis=0)


# ---------------------------------------------------------------------------------------------------------------------
# Clock alignment.


def _rough_gyro_bias(gyr: np.ndarray, rate_hz: float) -> np.ndarray:
    """Mean gyro over the quietest second (least scatter): rest, whatever the session did."""
    n = max(10, int(rate_hz))
    k = len(gyr) // n
    if k < 1:
        return np.median(gyr, axis=0)
    blocks = gyr[: k * n].reshape(k, n, 3)
    return blocks[int(np.argmin(blocks.var(axis=1).sum(axis=1)))].mean(axis=0)


def coarse_clock_offset(session: Session) -> float | None:
    """t_ctrl − t_dev at the session's middle through the host clock; None without host times or TIME pairs.

    controller = a_c + b_c·host from the TIME pairs (their midpoints), host = a_d + b_d·device from the samples
    (b_d by least squares, a_d from the least-delayed sample); so the clocks may run at other rates than the host's
    (the simulator's time scaled by `--speed`, or a host clock that drifts)."""
    s, pairs = session.samples, session.time_pairs
    if len(pairs) == 0 or len(s) < 2:
        return None
    mid = 0.5 * (pairs[:, 0] + pairs[:, 2])
    b_c, a_c = (
        np.polyfit(mid, pairs[:, 1], 1) if len(pairs) > 1 and np.ptp(mid) > 0 else (1.0, float(pairs[0, 1] - mid[0]))
    )
    b_d = np.polyfit(s.t_dev_s, s.t_host_s, 1)[0] if np.ptp(s.t_dev_s) > 0 else 1.0
    a_d = float(np.min(s.t_host_s - b_d * s.t_dev_s))
    t_mid = float(np.median(s.t_dev_s))
    return float(a_c + b_c * (a_d + b_d * t_mid) - t_mid)


def _xcorr_offset(t_dev, g, t_log, a, guess: float | None, search_s: float) -> float:
    """Offset maximising the correlation of g(t_dev) with a(t_dev + offset), on a 100 Hz grid."""
    dt = 0.01
    grid = np.arange(t_dev[0], t_dev[-1], dt)
    gg = np.interp(grid, t_dev, g) - np.mean(g)
    if guess is None:  # full search by FFT over the log's span
        lo, hi = t_log[0] - t_dev[-1], t_log[-1] - t_dev[0]
    else:
        lo, hi = guess - search_s, guess + search_s
    # C(k) = Σ_n g(grid_n) a(base_{n+k}): the log is padded in front so that every offset is a k ≥ 0
    base = np.arange(t_log[0] - (t_dev[-1] - t_dev[0]) - dt, t_log[-1], dt)
    aa = np.interp(base, t_log, a, left=0.0, right=0.0) - np.mean(a)
    n = 1 << int(math.ceil(math.log2(len(base) + len(gg))))
    c = np.fft.irfft(np.fft.rfft(aa, n) * np.conj(np.fft.rfft(gg, n)), n)[: len(base)]
    offsets = base - grid[0]
    c[(offsets < lo) | (offsets > hi)] = -np.inf
    return float(offsets[int(np.argmax(c))])


def _rot_x(c: float, s: float) -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


_ALPHA_ROT = [_rot_x(round(math.cos(a)), round(math.sin(a))) for a in kin.ALPHAS_RAD]


def rotation_chain(q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations only (cheap for long logs): the joint axes z_i (+q sense) in the base frame, (N, 6, 3), and the
    flange orientation R (N, 3, 3); the same numbers as kinematics.fk_all (DH: A_i = Rz(θ_i)·Rx(α_i) here)."""
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    theta = kin.JOINT_SIGNS * q + kin.THETA_OFFSETS_RAD
    c, s = np.cos(theta), np.sin(theta)
    r = np.broadcast_to(kin.C3Model().dh0_in_robot[:3, :3], (len(q), 3, 3))
    axes = np.empty((len(q), 6, 3))
    for i in range(6):
        axes[:, i] = r[:, :, 2] * kin.JOINT_SIGNS[i]
        rz = np.zeros((len(q), 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c[:, i], -s[:, i], s[:, i], c[:, i], 1.0
        r = r @ rz @ _ALPHA_ROT[i]
    return axes, r @ _FLANGE_FROM_DH6


_FLANGE_FROM_DH6 = np.diag([-1.0, -1.0, 1.0])  # the flange (Epson Tool 0) is DH frame 6 turned by π about z


def flange_rates(q_rad: np.ndarray, qd_rad_s: np.ndarray) -> np.ndarray:
    """ω of the flange in the flange frame: R_flᵀ Σ z_i q̇_i."""
    axes, r_fl = rotation_chain(q_rad)
    omega = np.einsum("nij,ni->nj", axes, qd_rad_s)
    return np.einsum("nji,nj->ni", r_fl, omega)


def _near_rate_changes(
    t: np.ndarray, t_log: np.ndarray, w_fl: np.ndarray, margin_s: float = 0.4, thin: int = 10
) -> np.ndarray:
    """Samples within margin_s of where the arm's rate changes (the timing information is there), and every
    `thin`-th sample elsewhere (for the rate-to-gyro matrix and the bias)."""
    accel = np.linalg.norm(np.gradient(w_fl, t_log, axis=0), axis=1)
    edges = t_log[accel > 0.2]
    near = np.zeros(len(t), dtype=bool)
    if len(edges):
        i = np.clip(np.searchsorted(edges, t), 1, len(edges) - 1)
        near = np.minimum(np.abs(t - edges[i - 1]), np.abs(t - edges[i])) < margin_s
    near[::thin] = True
    return near


def align_clocks(session: Session, gyr_rad_s: np.ndarray, search_s: float = 0.25) -> ClockFit:
    """Fit t_ctrl = t_dev + offset + drift·(t_dev − t_ref) (+ the gyro's low-pass lag).

    Coarse: the cross-correlation of |ω_gyro| with the arm's |ω| (within search_s of the host clocks' estimate, or
    anywhere). Fine: the gyro vector against the flange's rate from the log, gyr ≈ M·ω_fl(t_ctrl) + b, with M and b
    solved linearly for each trial (offset, drift) (variable projection), so scale errors and misalignment do not
    bias the timing.
    """
    t_dev = session.samples.t_dev_s
    rate_hz = float(session.plan.rate_hz)
    g = np.linalg.norm(gyr_rad_s - _rough_gyro_bias(gyr_rad_s, rate_hz), axis=1)
    t_log = session.log_t_s
    qd = log_rates(session)
    if np.max(np.abs(qd)) < 0.05:
        raise CalibrationError("the arm did not move during the session: the clocks cannot be aligned")
    w_fl = flange_rates(session.log_q_rad, qd)
    offset0 = _xcorr_offset(t_dev, g, t_log, np.linalg.norm(w_fl, axis=1), coarse_clock_offset(session), search_s)
    t_ref = float(t_dev[0])
    use = (
        (t_dev + offset0 > t_log[0] + 0.5)
        & (t_dev + offset0 < t_log[-1] - 0.5)
        & _near_rate_changes(t_dev + offset0, t_log, w_fl)
    )
    td, y = t_dev[use], gyr_rad_s[use]
    fit_drift = t_dev[-1] - t_ref >= MIN_DRIFT_SPAN_S

    def resid(p):
        # gyr(t_dev) ≈ M·ω_fl(t_dev + o + d·(t_dev − t_ref)) + b, M and b by linear least squares
        o, d = p[0], (p[1] if fit_drift else 0.0)
        tc = td + o + d * 1e-6 * (td - t_ref)
        a = np.column_stack([np.interp(tc, t_log, w_fl[:, c]) for c in range(3)] + [np.ones(len(tc))])
        x, *_ = np.linalg.lstsq(a, y, rcond=None)
        return (a @ x - y).ravel()

    p0 = [offset0, 0.0] if fit_drift else [offset0]
    fit = least_squares(resid, p0, x_scale=[1e-3, 10.0][: len(p0)], diff_step=[1e-9, 1e-6][: len(p0)])
    cov = _covariance(fit)
    o = float(fit.x[0])
    d, std_d = (float(fit.x[1]), math.sqrt(cov[1, 1])) if fit_drift else (0.0, 0.0)
    lag = dlpf_delay_s(int(session.device.get("gyr_dlpf", 3)), rate_hz)
    # the gyro's output lags the rate by `lag`: data at t_dev shows the rate of t_ctrl − lag
    return ClockFit(
        offset_s=o + lag, drift_ppm=d, t_dev_ref_s=t_ref, std_s=math.sqrt(cov[0, 0]), lag_s=lag, drift_std_ppm=std_d
    )


def _covariance(fit) -> np.ndarray:
    """(JᵀJ)⁻¹ · residual variance of a least_squares result."""
    j = fit.jac
    dof = max(1, len(fit.fun) - len(fit.x))
    s2 = float(fit.fun @ fit.fun) / dof
    return np.linalg.pinv(j.T @ j) * s2


# ---------------------------------------------------------------------------------------------------------------------
# Intervals of the log.


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where mask is True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


@dataclass
class _LogView:
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    static: np.ndarray
    static_runs: list

    @classmethod
    def of(cls, session: Session, st: SegmentSettings) -> "_LogView":
        qd = log_rates(session)
        static = np.all(np.abs(qd) < st.static_rate_rad_s, axis=1)
        return cls(session.log_t_s, session.log_q_rad, qd, static, _runs(static))


def _find_static(log: _LogView, i: int, seg: Static, cursor: float, st: SegmentSettings):
    """The first static run after `cursor` at the pose's joints: (t_arrive, t_leave)."""
    target = np.asarray(seg.q_rad, dtype=float)
    for a, b in log.static_runs:
        if log.t[b - 1] <= cursor + st.settle_s:
            continue
        if np.max(np.abs(log.q[a:b].mean(axis=0) - target)) < st.pose_tolerance_rad:
            return float(log.t[a]), float(log.t[b - 1])
    seen = log.q[np.searchsorted(log.t, cursor, side="left") if cursor < log.t[-1] else -1]
    raise CalibrationError(
        f"segment {i} ({seg.name}): the motion log shows no rest at the pose's joints "
        f"{np.round(np.degrees(target), 2).tolist()}° after t = {cursor:.2f} s (the arm was at "
        f"{np.round(np.degrees(seen), 2).tolist()}°): the segment is missing or the arm moved during it; "
        "run the calibration again"
    )


def _find_sweep(log: _LogView, i: int, seg: Sweep, cursor: float, st: SegmentSettings):
    """The constant-rate part of the sweep after `cursor`, from the log: (t_start, t_end)."""
    j = seg.joint - 1
    rate = seg.signed_rate_rad_s
    moving = np.flatnonzero(
        (log.t > cursor) & (np.abs(log.qd[:, j]) > 0.5 * abs(rate)) & (np.sign(log.qd[:, j]) == np.sign(rate))
    )
    if len(moving) == 0:
        raise CalibrationError(
            f"segment {i} ({seg.name}): the motion log shows no J{seg.joint} motion at "
            f"{math.degrees(rate):+.1f} °/s after t = {cursor:.2f} s: the sweep is missing; "
            "run the calibration again"
        )
    a = moving[0]
    b = a
    while b + 1 < len(log.t) and abs(log.qd[b + 1, j]) > 0.5 * abs(rate):
        b += 1
    tol = st.sweep_rate_tolerance * abs(rate) + st.sweep_rate_abs_tolerance_rad_s
    flat = np.flatnonzero(np.abs(log.qd[a : b + 1, j] - rate) < tol) + a
    if len(flat) == 0:
        raise CalibrationError(_rate_message(i, seg, log.qd[a : b + 1, j]))
    return float(log.t[flat[0]]), float(log.t[flat[-1]]), a, b


def _rate_message(i, seg, qd) -> str:
    return (
        f"segment {i} ({seg.name}): the arm's J{seg.joint} rate was not constant during the sweep: it ranged "
        f"{math.degrees(np.min(qd)):+.3f} … {math.degrees(np.max(qd)):+.3f} °/s, commanded "
        f"{math.degrees(seg.signed_rate_rad_s):+.3f} °/s; the sweep cannot calibrate the gyro's gain: check the "
        "arm (payload, servo tuning) and run the calibration again"
    )


def _check_sweep_log(log: _LogView, i: int, seg: Sweep, t0: float, t1: float, st: SegmentSettings) -> None:
    """Inside [t0, t1] only the sweep's joint turns, at the commanded rate."""
    k = (log.t >= t0) & (log.t <= t1)
    j = seg.joint - 1
    tol = st.sweep_rate_tolerance * seg.rate_rad_s + st.sweep_rate_abs_tolerance_rad_s
    if np.any(np.abs(log.qd[k, j] - seg.signed_rate_rad_s) > tol):
        raise CalibrationError(_rate_message(i, seg, log.qd[k, j]))
    others = np.delete(log.qd[k], j, axis=1)
    if others.size and np.max(np.abs(others)) > st.static_rate_rad_s:
        raise CalibrationError(
            f"segment {i} ({seg.name}): other joints moved during the sweep (up to "
            f"{math.degrees(np.max(np.abs(others))):.3f} °/s); run the calibration again"
        )


# ---------------------------------------------------------------------------------------------------------------------
# Matching the plan.


def _match(session: Session, log: _LogView, st: SegmentSettings) -> list[tuple]:
    """(plan index, segment, t0, t1, extra) for every plan segment, in order, or CalibrationError."""
    done = {r.index: r for r in session.segments}
    cursor = float(log.t[0]) - 1.0
    out = []
    for i, seg in enumerate(session.plan.segments):
        if session.segments and i not in done:
            raise CalibrationError(
                f"segment {i} ({seg.name}) is missing from the session: the routine stopped "
                f"after {len(done)} of {len(session.plan.segments)} segments; run it again"
            )
        if isinstance(seg, Static):
            t_arrive, t_leave = _find_static(log, i, seg, cursor, st)
            held = t_leave - t_arrive
            if held < st.min_dwell_fraction * seg.dwell_s:
                raise CalibrationError(
                    f"segment {i} ({seg.name}): the arm rested at the pose for {held:.2f} s, the "
                    f"plan asks for {seg.dwell_s:.2f} s: it moved during the static pose; run "
                    "the calibration again"
                )
            out.append((i, seg, t_arrive + st.settle_s, t_leave - st.guard_s))
            cursor = t_leave
        else:
            t_s, t_e, a, b = _find_sweep(log, i, seg, cursor, st)
            rec = done.get(i)
            if rec is not None and rec.sweep_ctrl_s is not None:
                if (
                    abs(rec.sweep_ctrl_s[0] - t_s) > st.sweep_edge_tolerance_s + 0.01
                    or abs(rec.sweep_ctrl_s[1] - t_e) > st.sweep_edge_tolerance_s + 0.01
                ):
                    raise CalibrationError(_rate_message(i, seg, log.qd[a : b + 1, seg.joint - 1]))
            planned = abs(seg.angle_rad / seg.rate_rad_s) - abs(seg.rate_rad_s) / _accel(seg, session)
            if t_e - t_s < st.min_sweep_fraction * planned:
                raise CalibrationError(_rate_message(i, seg, log.qd[a : b + 1, seg.joint - 1]))
            # the joint is at rest (its rate at a minimum) within a ramp's time before a and after b
            j, n = seg.joint - 1, 40
            k0 = max(0, a - n) + int(np.argmin(np.abs(log.qd[max(0, a - n) : a + 1, j])))
            k1 = b + int(np.argmin(np.abs(log.qd[b : b + n, j])))
            turned = log.q[k1, j] - log.q[k0, j]
            if abs(turned - seg.angle_rad) > 0.01 * abs(seg.angle_rad) + 0.005:
                raise CalibrationError(
                    f"segment {i} ({seg.name}): J{seg.joint} turned {math.degrees(turned):.1f}°, "
                    f"the plan says {math.degrees(seg.angle_rad):.1f}°: the sweep was cut short"
                )
            t0, t1 = t_s + st.sweep_trim_s, t_e - st.sweep_trim_s
            _check_sweep_log(log, i, seg, t0, t1, st)
            out.append((i, seg, t0, t1))
            cursor = float(log.t[b])
    return out


def _accel(seg: Sweep, session: Session) -> float:
    return kin.C3Model().joint_accel_max_rad_s2[seg.joint - 1] * session.plan.speedj_pct / 100.0


def _window(session: Session, log: _LogView, t_ctrl: np.ndarray, i: int, seg, t0: float, t1: float) -> Window:
    rows = np.flatnonzero((t_ctrl >= t0) & (t_ctrl <= t1))
    k = (log.t >= t0) & (log.t <= t1)
    if isinstance(seg, Static):
        q = log.q[k].mean(axis=0) if np.any(k) else np.asarray(seg.q_rad, dtype=float)
        return Window(i, seg.name, "static", t0, t1, rows, q, kin.fk(q)[:3, :3], holdout=seg.holdout, up=seg.up)
    q0, q1 = (np.array([np.interp(t, log.t, log.q[:, c]) for c in range(6)]) for t in (t0, t1))
    q = 0.5 * (q0 + q1)
    frames = kin.fk_all(q)
    j = seg.joint - 1
    z = frames[j, :3, 2] * kin.JOINT_SIGNS[j]
    rate = float(np.mean(log.qd[k, j])) if np.any(k) else seg.signed_rate_rad_s
    r_fl = frames[6, :3, :3]
    omega_fl = r_fl.T @ z * rate  # constant for a one-joint motion: the axis is fixed in the flange
    point = r_fl.T @ (frames[j, :3, 3] - frames[6, :3, 3])
    # at a constant rate the joint angle is uniform in time over the window: mean of R by Gauss-Legendre in it
    r_mean = _GAUSS_W @ kin.fk(q0 + _GAUSS_S[:, None] * (q1 - q0))[:, :3, :3].reshape(-1, 9)
    return Window(
        i,
        seg.name,
        "sweep",
        t0,
        t1,
        rows,
        q,
        r_fl,
        omega_fl,
        seg.joint,
        rate,
        axis=seg.axis,
        r_mean=r_mean.reshape(3, 3),
        axis_point_fl=point,
    )


# ---------------------------------------------------------------------------------------------------------------------
# Moves between static poses: the gyro's mean over a rest-to-rest window against the arm's mean rate.

STRAIGHT_PATH_RAD = 1e-3  # a move whose log leaves the joint-space line by more than this: integrate the log


def _rate_integral(log: _LogView, q_a: np.ndarray, q_b: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """∫ω_fl dt over [t0, t1] (rad). A PTP move q = q_a + s(t)·Δq gives ∫ω_fl dt = ∫₀¹ R(q(s))ᵀ Σ z_i Δq_i ds, whatever
    the timing profile: Gauss-Legendre in s, exact to rounding. Otherwise the trapezoid rule on the log."""
    k = (log.t >= t0) & (log.t <= t1)
    dq = q_b - q_a
    n2 = float(dq @ dq)
    if n2 > 0 and np.any(k):
        s = np.clip((log.q[k] - q_a) @ dq / n2, 0.0, 1.0)
        if np.max(np.abs(log.q[k] - (q_a + s[:, None] * dq))) < STRAIGHT_PATH_RAD:
            qs = q_a + _GAUSS_S[:, None] * dq
            return _GAUSS_W @ flange_rates(qs, np.broadcast_to(dq, qs.shape))
    w = flange_rates(log.q[k], log.qd[k])
    return np.trapezoid(w, log.t[k], axis=0) if np.sum(k) > 1 else np.zeros(3)


def _moves(session: Session, log: _LogView, t_ctrl: np.ndarray, windows: list) -> list:
    """A 'move' window between each two consecutive static windows (no sweep between them) where the arm moved:
    its omega_flange_rad_s is the mean rate over the samples, ∫ω_fl dt / (n·Δt), to compare with the gyro's mean."""
    out = []
    dt = 1.0 / float(session.plan.rate_hz)
    for a, b in zip(windows, windows[1:]):
        if a.kind != "static" or b.kind != "static":
            continue
        if np.max(np.abs(b.q_rad - a.q_rad)) < 1e-3:
            continue
        rows = np.flatnonzero((t_ctrl >= a.t1_s) & (t_ctrl < b.t0_s))
        if len(rows) < 10:
            continue
        omega = _rate_integral(log, a.q_rad, b.q_rad, a.t1_s, b.t0_s) / (len(rows) * dt)
        out.append(
            Window(
                b.index,
                f"move to {b.name}",
                "move",
                a.t1_s,
                b.t0_s,
                rows,
                0.5 * (a.q_rad + b.q_rad),
                b.r_base_flange,
                omega,
            )
        )
    return out


# ---------------------------------------------------------------------------------------------------------------------
# Checks against the data.


def _noise_limits(session: Session, st: SegmentSettings) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample scatter the chips may show at rest (data-sheet density × √rate, at least 1 LSB) × noise_factor."""
    fs = float(session.plan.rate_hz)
    density = np.array(chips.ADXL345_NOISE_DENSITY_UG_SQRT_HZ) * 1e-6 * chips.STANDARD_GRAVITY_M_S2
    acc = np.maximum(density * math.sqrt(fs), chips.acc_counts_to_m_s2(1.0))
    gyr = np.full(3, math.radians(chips.ITG3200_NOISE_DENSITY_DEG_S_SQRT_HZ) * math.sqrt(fs))
    return st.noise_factor * acc, st.noise_factor * gyr


def _check_samples(session: Session, w: Window, st: SegmentSettings) -> None:
    expected = (w.t1_s - w.t0_s) * session.plan.rate_hz
    if len(w.rows) < st.min_sample_fraction * expected:
        raise CalibrationError(
            f"segment {w.index} ({w.name}): {len(w.rows)} device samples in a window that should "
            f"hold {expected:.0f}: frames were lost (radio range? baud rate?); run it again"
        )


def _check_static(acc, gyr, w: Window, limits, st: SegmentSettings) -> None:
    sa, sg = acc[w.rows].std(axis=0), gyr[w.rows].std(axis=0)
    if np.any(sa > limits[0]) or np.any(sg > limits[1]):
        raise CalibrationError(
            f"segment {w.index} ({w.name}): the device moved during the static pose (gyro scatter "
            f"{np.round(np.degrees(sg), 3).tolist()} °/s, accelerometer {np.round(sa * 1e3 / 9.80665, 1).tolist()} mg "
            f"per sample; at rest at most {np.round(np.degrees(limits[1]), 3).tolist()} °/s and "
            f"{np.round(limits[0] * 1e3 / 9.80665, 1).tolist()} mg): is it fixed firmly on the plate? Run it again"
        )


def _check_sweep(gyr, bias, w: Window, limits, st: SegmentSettings) -> None:
    g = gyr[w.rows]
    sg = g.std(axis=0)
    seen = float(np.linalg.norm(g.mean(axis=0) - bias))
    if np.any(sg > limits[1]) or abs(seen - abs(w.rate_rad_s)) > st.rate_mismatch * abs(w.rate_rad_s):
        raise CalibrationError(
            f"segment {w.index} ({w.name}): the device did not turn steadily with the arm (gyro "
            f"{math.degrees(seen):.2f} °/s with scatter {np.round(np.degrees(sg), 3).tolist()} °/s; the arm turned at "
            f"{math.degrees(abs(w.rate_rad_s)):.2f} °/s): is it fixed firmly on the plate? Run it again"
        )


def segment_session(session: Session, settings: SegmentSettings | None = None) -> Segmentation:
    """Windows of every plan segment, checked; CalibrationError if the session cannot be trusted."""
    st = settings or SegmentSettings()
    if len(session.samples) < 10:
        raise CalibrationError("the session has no device samples: was the device streaming?")
    acc, gyr, _mag, _temp = nominal_si(session)
    log = _LogView.of(session, st)
    clock = align_clocks(session, gyr)
    t_ctrl = clock.to_ctrl(session.samples.t_dev_s)
    matched = _match(session, log, st)
    windows = [_window(session, log, t_ctrl, *m) for m in matched]
    limits = _noise_limits(session, st)
    statics = [w for w in windows if w.kind == "static"]
    for w in windows:
        _check_samples(session, w, st)
    for w in statics:
        _check_static(acc, gyr, w, limits, st)
    bias = np.median(np.array([gyr[w.rows].mean(axis=0) for w in statics]), axis=0) if statics else np.zeros(3)
    sweeps = [w for w in windows if w.kind == "sweep"]
    for w in sweeps:
        _check_sweep(gyr, bias, w, limits, st)
    moves = _moves(session, log, t_ctrl, windows)
    for w in moves:
        _check_samples(session, w, st)
    warnings = []
    lost = int(np.sum((np.diff(session.samples.seq) % 65536) - 1)) if len(session.samples) > 1 else 0
    if lost:
        warnings.append(f"{lost} device samples were lost during the session (outside the windows used)")
    if np.any(session.samples.flags & (int(SampleFlag.ACC_SATURATED) | int(SampleFlag.GYR_SATURATED))):
        warnings.append("some samples were saturated (outside the windows used)")
    return Segmentation(statics, sweeps, clock, t_ctrl, warnings, moves)
