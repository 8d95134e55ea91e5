"""Calibration without an arm (`--plan tumble`): hand-held static positions and turns between them.

Two methods (docs/calibration.md, "Without an arm (tumble)"):
  - automatic (imu_tk, Tedaldi et al. 2014): static parts found by a variance window; the accelerometer from the
    gravity norm over all positions; the gyro from integrating the turns between positions (the gravity direction
    the integrated gyro predicts against the one measured); the gyro bias from the static parts;
  - Ferraris (exactly determined) from a given section list: six axis-aligned holds and three known turns.
Model and frame: measured = K·true + b (model.SensorCal). In the automatic method K_a is upper-triangular, which
pins the calibrated frame to the accelerometer: z along its z axis, y in the plane of its y and z axes.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from imuarm import quaternion as quat
from imuarm.calibration import file as calfile
from imuarm.calibration import model as cm
from imuarm.calibration.model import Calibration, SensorCal
from imuarm.calibration.tables import ImuTable, read_table
from imuarm import chips

GRAVITY_DEFAULT_M_S2 = chips.STANDARD_GRAVITY_M_S2
STATIC_WINDOW_S = 1.0
STATIC_FACTOR = 5.0  # a window is static when its variance is below this × the recording's noise floor
MIN_STATIC_S = 1.0
EDGE_S = 1.0  # gravity directions at a transition are the means over this much of each neighbouring hold
TURN_MIN_DEG = 270.0  # a transition turning one axis by more than this is a full turn (held out for the check)
MAX_MISALIGNMENT_STD = 0.01  # the 9-parameter acc model is kept only if its cross terms are known to ±0.01 (0.6°)
FERRARIS_POSES = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
FERRARIS_TURNS = ("x_rot", "y_rot", "z_rot")


# ---------------------------------------------------------------------------------------------------------------------
# Static detection.


@dataclass(frozen=True)
class StaticDetection:
    """mask: static samples; segments: [(start, end)) sample ranges of static parts ≥ min_duration_s."""

    mask: np.ndarray
    segments: list
    acc_threshold: float  # (m/s²)², on the sum of the three axes' windowed variances
    gyr_threshold: float  # (rad/s)²


def _moving_variance(x: np.ndarray, w: int) -> np.ndarray:
    """Sum over axes of the variance in a centred window of w samples (shorter at the ends)."""
    n = len(x)
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x - x.mean(axis=0), axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum((x - x.mean(axis=0)) ** 2, axis=0)])
    lo = np.clip(np.arange(n) - w // 2, 0, n)
    hi = np.clip(np.arange(n) + w - w // 2, 0, n)
    cnt = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / cnt
    return np.sum((c2[hi] - c2[lo]) / cnt - mean**2, axis=1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def detect_static(
    acc,
    gyr,
    rate_hz: float,
    window_s: float = STATIC_WINDOW_S,
    factor: float = STATIC_FACTOR,
    min_duration_s: float = MIN_STATIC_S,
) -> StaticDetection:
    """Static parts: samples whose centred window has both the accelerometer's and the gyro's variance below
    `factor` × the noise floor (the 20th percentile of the windowed variance: a calibration session is at least a
    fifth static). Works on any units; thresholds are returned in the input's."""
    acc, gyr = np.asarray(acc, dtype=float), np.asarray(gyr, dtype=float)
    w = max(3, int(round(window_s * rate_hz)))
    va, vg = _moving_variance(acc, w), _moving_variance(gyr, w)
    # A floor of exactly 0 (noise-free data) would make nothing static: keep a tiny absolute one.
    ta = factor * max(float(np.percentile(va, 20)), 1e-12)
    tg = factor * max(float(np.percentile(vg, 20)), 1e-14)
    mask = (va <= ta) & (vg <= tg)
    segs = [(a, b) for a, b in _runs(mask) if b - a >= min_duration_s * rate_hz]
    return StaticDetection(mask=mask, segments=segs, acc_threshold=ta, gyr_threshold=tg)


# ---------------------------------------------------------------------------------------------------------------------
# Accelerometer: gravity-norm fit.


def _upper(p: np.ndarray, diagonal: bool) -> np.ndarray:
    if diagonal:
        return np.diag(p[:3])
    return np.array([[p[0], p[1], p[2]], [0.0, p[3], p[4]], [0.0, 0.0, p[5]]])


def _acc_unpack(p, diagonal):
    k = 3 if diagonal else 6
    return _upper(p[:k], diagonal), p[k : k + 3]


def _acc_residual(p, means, g, diagonal):
    # r_k = ‖U (m_k − b)‖ − g,  U = K⁻¹ upper-triangular (or diagonal)
    u, b = _acc_unpack(p, diagonal)
    return np.linalg.norm((means - b) @ u.T, axis=1) - g


def _propagate(fun, p, cov):
    """Delta method: covariance of fun(p) (flattened) from cov(p), by central differences."""
    f0 = np.ravel(fun(p))
    jac = np.empty((f0.size, p.size))
    for i in range(p.size):
        h = 1e-6 * max(1.0, abs(p[i]))
        dp = np.zeros_like(p)
        dp[i] = h
        jac[:, i] = (np.ravel(fun(p + dp)) - np.ravel(fun(p - dp))) / (2 * h)
    return jac @ cov @ jac.T


def _ls_covariance(res, n_eff: int) -> np.ndarray:
    """cov(p) = s² (JᵀJ)⁻¹ with s² = Σr²/(n_eff − n_params) (n_eff: independent residuals)."""
    j = res.jac
    dof = max(n_eff - j.shape[1], 1)
    s2 = 2.0 * res.cost / dof
    return s2 * np.linalg.pinv(j.T @ j)


def fit_accelerometer(means, gravity_m_s2: float = GRAVITY_DEFAULT_M_S2, model: str = "auto"):
    """Gravity-norm fit over static means (M×3, M ≥ 9): (SensorCal, warnings).

    model 'upper' (9 parameters: K⁻¹ upper-triangular, bias), 'diagonal' (6: scale, bias) or 'auto' (upper, unless
    its cross terms come out with σ > 0.01, i.e. the positions do not constrain them: then diagonal + a warning).
    """
    means = np.asarray(means, dtype=float)
    warnings = []
    if model == "auto":
        cal, w = fit_accelerometer(means, gravity_m_s2, "upper") if len(means) >= 10 else (None, [])
        off = None if cal is None else cal.matrix_std[np.triu_indices(3, 1)]
        if cal is not None and np.max(off) <= MAX_MISALIGNMENT_STD:
            return cal, w
        warnings.append(
            f"accelerometer: {len(means)} positions do not determine the cross-axis terms (σ up to "
            f"{np.max(off) if off is not None else math.inf:.2g}); fitted scale and bias only: hold the "
            "device in more, and tilted, positions for misalignment"
        )
        model = "diagonal"
    diagonal = model == "diagonal"
    n_par = 6 if diagonal else 9
    if len(means) < n_par:
        raise ValueError(
            f"static positions: {len(means)} found, the {model} accelerometer model needs at least "
            f"{n_par} (imu_tk asks for 12 or more)"
        )
    p0 = np.concatenate([[1.0, 1.0, 1.0] if diagonal else [1.0, 0, 0, 1.0, 0, 1.0], np.zeros(3)])
    res = least_squares(_acc_residual, p0, args=(means, gravity_m_s2, diagonal), method="lm", x_scale="jac")
    cov = _ls_covariance(res, len(means))
    k_of = lambda p: np.linalg.inv(_acc_unpack(p, diagonal)[0])  # noqa: E731  (K = U⁻¹)
    k = k_of(res.x)
    k_std = np.sqrt(np.maximum(np.diag(_propagate(k_of, res.x, cov)), 0)).reshape(3, 3)
    b_std = np.sqrt(np.maximum(np.diag(cov)[-3:], 0))
    return SensorCal(bias=res.x[-3:], matrix=k, bias_std=b_std, matrix_std=k_std), warnings


# ---------------------------------------------------------------------------------------------------------------------
# Gyro: gravity direction predicted by the integrated turn between two positions.


@dataclass(frozen=True)
class Transition:
    """The motion between static segment i and i+1: samples [start, end], gravity directions at both ends."""

    index: int
    start: int
    end: int
    u_start: np.ndarray  # unit gravity direction (calibrated acc) at the end of hold i
    u_end: np.ndarray  # at the start of hold i+1
    bias_start: np.ndarray  # gyro mean (nominal SI) over hold i
    bias_end: np.ndarray
    turn_axis: int | None = None  # set when one axis turns by more than TURN_MIN_DEG (a full turn)
    turn_deg_before: float | None = None  # its integrated angle with the bias removed only


def _unit(v):
    return v / np.linalg.norm(v)


def transitions(acc_cal, gyr, t_s, segments, rate_hz, edge_s: float = EDGE_S) -> list[Transition]:
    """The motions between consecutive static segments, with their end gravity directions and gyro biases."""
    edge = max(1, int(round(edge_s * rate_hz)))
    out = []
    for i, ((a0, a1), (b0, b1)) in enumerate(zip(segments[:-1], segments[1:])):
        u0 = _unit(acc_cal[max(a0, a1 - edge) : a1].mean(axis=0))
        u1 = _unit(acc_cal[b0 : min(b1, b0 + edge)].mean(axis=0))
        tr = Transition(i, a1 - 1, b0, u0, u1, gyr[a0:a1].mean(axis=0), gyr[b0:b1].mean(axis=0))
        angles = np.degrees(_rate_integral(gyr, t_s, tr, np.eye(3)))
        axis = int(np.argmax(np.abs(angles)))
        if abs(angles[axis]) > TURN_MIN_DEG:
            tr = Transition(
                *[getattr(tr, f) for f in ("index", "start", "end", "u_start", "u_end", "bias_start", "bias_end")],
                turn_axis=axis,
                turn_deg_before=float(angles[axis]),
            )
        out.append(tr)
    return out


def _bias_line(tr: Transition, t_s):
    """Gyro bias during a transition: linear in time between the two holds' means."""
    t = t_s[tr.start : tr.end + 1]
    u = (t - t[0]) / max(t[-1] - t[0], 1e-12)
    return tr.bias_start + u[:, None] * (tr.bias_end - tr.bias_start)


def _rate_integral(gyr, t_s, tr, t_corr) -> np.ndarray:
    """∫ ω dt over the transition (trapezoid), ω = T (m − b): the turn angle per axis for a one-axis turn."""
    w = (gyr[tr.start : tr.end + 1] - _bias_line(tr, t_s)) @ t_corr.T
    return np.trapezoid(w, t_s[tr.start : tr.end + 1], axis=0)


def _ordered_product(q: np.ndarray) -> np.ndarray:
    """q_0 ⊗ q_1 ⊗ … ⊗ q_{n−1}, by pairwise (order-keeping) reduction: log2(n) vectorised steps."""
    while len(q) > 1:
        if len(q) % 2:
            q = np.vstack([q, [1.0, 0.0, 0.0, 0.0]])
        q = quat.multiply(q[0::2], q[1::2])
    return q[0]


def integrate_rotation(gyr_rad_s, t_s) -> np.ndarray:
    """R (3×3) from body at the last sample to body at the first: q ⊗= exp(ω̄ Δt / 2) with the midpoint rate."""
    w_mid = 0.5 * (gyr_rad_s[1:] + gyr_rad_s[:-1])
    dq = quat.from_rotvec(w_mid * np.diff(t_s)[:, None])
    return quat.to_matrix(_ordered_product(dq))


def _gyro_residual(p, gyr, t_s, trans, diagonal, turns=(), turn_rad=None):
    # r = R(T)ᵀ u_start − u_end  (the gravity direction the integrated gyro predicts, minus the measured one)
    t_corr = np.diag(p) if diagonal else p.reshape(3, 3)
    out = []
    for tr in trans:
        w = (gyr[tr.start : tr.end + 1] - _bias_line(tr, t_s)) @ t_corr.T
        r = integrate_rotation(w, t_s[tr.start : tr.end + 1])
        out.append(r.T @ tr.u_start - tr.u_end)
    # Known full turns (Ferraris-style, optional): r = ∫ω_axis dt − (±θ), in rad like the direction residuals.
    for tr in turns:
        angle = _rate_integral(gyr, t_s, tr, t_corr)[tr.turn_axis]
        out.append([angle - math.copysign(turn_rad, tr.turn_deg_before)])
    return np.concatenate(out)


def fit_gyro(gyr, t_s, trans: list[Transition], model: str = "auto", turns=(), turn_angle_deg: float | None = None):
    """Fit T = K_g⁻¹ (9 parameters 'full', or 3 'diagonal') to the transitions: (K_g, σ(K_g), least-squares result).

    The bias is not fitted: it comes from the static parts (each transition uses its own neighbours' means).
    With turn_angle_deg, the full turns in `turns` are constrained to that angle too (sign from the data).
    'auto' is full with at least 8 transitions, else diagonal.
    """
    if model == "auto":
        model = "full" if len(trans) >= 8 else "diagonal"
    diagonal = model == "diagonal"
    n_par = 3 if diagonal else 9
    turns = list(turns) if turn_angle_deg is not None else []
    n_eq = 2 * len(trans) + len(turns)  # 2 independent components per unit-vector residual, 1 per turn
    if n_eq < n_par + 1:
        raise ValueError(
            f"transitions: {len(trans)} turns between static positions are too few for the {model} "
            f"gyro model ({n_par} parameters, 2 equations per turn)"
        )
    p0 = np.ones(3) if diagonal else np.eye(3).ravel()
    turn_rad = None if turn_angle_deg is None else math.radians(abs(turn_angle_deg))
    res = least_squares(
        _gyro_residual, p0, args=(gyr, t_s, trans, diagonal, turns, turn_rad), method="lm", x_scale="jac"
    )
    cov = _ls_covariance(res, n_eq)
    k_of = lambda p: np.linalg.inv(np.diag(p) if diagonal else p.reshape(3, 3))  # noqa: E731
    k_std = np.sqrt(np.maximum(np.diag(_propagate(k_of, res.x, cov)), 0)).reshape(3, 3)
    return k_of(res.x), k_std, res


def _direction_errors_deg(gyr, t_s, trans, t_corr) -> np.ndarray:
    """Angle between predicted and measured gravity direction per transition (deg)."""
    out = []
    for tr in trans:
        w = (gyr[tr.start : tr.end + 1] - _bias_line(tr, t_s)) @ t_corr.T
        pred = integrate_rotation(w, t_s[tr.start : tr.end + 1]).T @ tr.u_start
        out.append(math.degrees(math.acos(np.clip(pred @ tr.u_end, -1.0, 1.0))))
    return np.array(out)


# ---------------------------------------------------------------------------------------------------------------------
# The automatic method, end to end.


@dataclass(frozen=True)
class TurnCheck:
    """One full turn found between two holds: its integrated angle about `axis` before and after calibration."""

    axis: str
    start: int
    end: int
    angle_before_deg: float  # nominal scale, static bias removed
    angle_after_deg: float  # calibrated


@dataclass(frozen=True)
class TumbleResult:
    """The calibration and what it was computed from, for reports and checks."""

    calibration: Calibration
    detection: StaticDetection
    static_means: np.ndarray  # (M, 3) nominal accelerometer means of the holds
    norm_before: np.ndarray  # ‖a‖ − g per hold, m/s²
    norm_after: np.ndarray
    transitions: list
    direction_before_deg: np.ndarray  # per fitted transition
    direction_after_deg: np.ndarray
    turns: list = field(default_factory=list)


def _gyro_bias(gyr, segments):
    means = np.array([gyr[a:b].mean(axis=0) for a, b in segments])
    n = np.array([b - a for a, b in segments], dtype=float)
    bias = (means * n[:, None]).sum(axis=0) / n.sum()
    # The spread of the holds' means (drift, hand tremor) bounds how well one bias describes the session.
    std = means.std(axis=0, ddof=1) / math.sqrt(len(means)) if len(means) > 1 else np.zeros(3)
    return bias, std


def _turn_checks(gyr, t_s, fit_trans, turns, k_gyr, gyr_model, turn_angle_deg) -> list[TurnCheck]:
    """Each full turn's angle after calibration, from a fit that did not use it: all turns are held out without
    turn_angle_deg; with it, turn i is checked against a fit with the other turns (leave-one-out)."""
    out = []
    for i, tr in enumerate(turns):
        k = k_gyr
        if turn_angle_deg is not None:
            others = turns[:i] + turns[i + 1 :]
            k = fit_gyro(gyr, t_s, fit_trans, gyr_model, others, turn_angle_deg)[0]
        after = np.degrees(_rate_integral(gyr, t_s, tr, np.linalg.inv(k)))[tr.turn_axis]
        out.append(TurnCheck("xyz"[tr.turn_axis], tr.start, tr.end, tr.turn_deg_before, float(after)))
    return out


def calibrate_tumble(
    acc,
    gyr,
    t_s,
    rate_hz: float,
    gravity_m_s2: float = GRAVITY_DEFAULT_M_S2,
    acc_model: str = "auto",
    gyr_model: str = "auto",
    counts_to_si: dict | None = None,
    device_id: int | None = None,
    detection: StaticDetection | None = None,
    turn_angle_deg: float | None = None,
) -> TumbleResult:
    """imu_tk-style calibration of hand-held data (acc m/s², gyr rad/s at nominal scale; N×3, times t_s).

    Full turns (one axis > 270°) are held out of the gyro fit and reported as a check, unless turn_angle_deg
    says how far they went (e.g. 360): then they join the fit and each is checked leave-one-out.
    """
    acc, gyr, t_s = (np.asarray(x, dtype=float) for x in (acc, gyr, t_s))
    det = detection if detection is not None else detect_static(acc, gyr, rate_hz)
    segs = det.segments
    means = np.array([acc[a:b].mean(axis=0) for a, b in segs]) if segs else np.zeros((0, 3))
    acc_cal, warnings = fit_accelerometer(means, gravity_m_s2, acc_model)
    trans = transitions(acc_cal.apply(acc), gyr, t_s, segs, rate_hz)
    fit_trans = [tr for tr in trans if tr.turn_axis is None]
    turns = [tr for tr in trans if tr.turn_axis is not None]
    if gyr_model == "auto":
        gyr_model = "full" if len(fit_trans) >= 8 else "diagonal"
    k_gyr, k_gyr_std, _ = fit_gyro(gyr, t_s, fit_trans, gyr_model, turns, turn_angle_deg)
    bias, bias_std = _gyro_bias(gyr, segs)
    gyr_cal = SensorCal(bias=bias, matrix=k_gyr, bias_std=bias_std, matrix_std=k_gyr_std)
    norm_before = np.linalg.norm(means, axis=1) - gravity_m_s2
    norm_after = np.linalg.norm(acc_cal.apply(means), axis=1) - gravity_m_s2
    dir_before = _direction_errors_deg(gyr, t_s, fit_trans, np.eye(3))
    dir_after = _direction_errors_deg(gyr, t_s, fit_trans, np.linalg.inv(k_gyr))
    checks = _turn_checks(gyr, t_s, fit_trans, turns, k_gyr, gyr_model, turn_angle_deg)
    if len(segs) < 12:
        warnings.append(f"{len(segs)} static positions found; imu_tk recommends 12 or more, in varied orientations")
    residuals = {
        "acc_gravity_norm_rms_before_m_s2": _rms(norm_before),
        "acc_gravity_norm_rms_m_s2": _rms(norm_after),
        "gyr_gravity_direction_rms_before_deg": _rms(dir_before),
        "gyr_gravity_direction_rms_deg": _rms(dir_after),
    }
    validation = {}
    if checks:
        validation["gyr_turn_angle_before_deg"] = [c.angle_before_deg for c in checks]
        validation["gyr_turn_angle_deg"] = [c.angle_after_deg for c in checks]
    cal = Calibration(
        version=cm.FORMAT_VERSION,
        device_id=device_id,
        created_utc=cm.utc_now_text(),
        method="tumble",
        counts_to_si=counts_to_si or _si_counts(1.0, 1.0),
        acc=acc_cal,
        gyr=gyr_cal,
        residuals=residuals,
        validation=validation,
        warnings=warnings,
    )
    return TumbleResult(cal, det, means, norm_before, norm_after, trans, dir_before, dir_after, checks)


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def _si_counts(acc_factor: float, gyr_factor: float) -> dict:
    """counts_to_si for table input: the factors the table reader applied to the file's numbers."""
    return {
        "acc_m_s2_per_lsb": float(acc_factor),
        "gyr_rad_s_per_lsb": float(gyr_factor),
        "mag_ut_per_lsb": None,
        "mag_part": None,
        "mag_gain_code": None,
    }


def calibrate_table(table: ImuTable, **options) -> TumbleResult:
    """calibrate_tumble on a table read by imuarm.calibration.tables.read_table."""
    return calibrate_tumble(
        table.acc_m_s2,
        table.gyr_rad_s,
        table.t_s,
        table.rate_hz,
        counts_to_si=_si_counts(table.acc_si_per_unit, table.gyr_si_per_unit),
        **options,
    )


# ---------------------------------------------------------------------------------------------------------------------
# Ferraris (exactly determined) from a section list.


def read_sections(path) -> dict[str, tuple[int, int]]:
    """A section list: JSON {"x_p": {"start": i, "end": j}, …} (imucal's layout) or {"x_p": [i, j], …}."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    out = {}
    for name in FERRARIS_POSES + FERRARIS_TURNS:
        if name not in data:
            raise ValueError(f"{path}: section {name!r} missing (need {', '.join(FERRARIS_POSES + FERRARIS_TURNS)})")
        v = data[name]
        start, end = (v["start"], v["end"]) if isinstance(v, dict) else v
        if not (isinstance(start, int) and isinstance(end, int) and 0 <= start < end):
            raise ValueError(f"{path}: section {name!r}: expected 0 <= start < end sample numbers, got {v!r}")
        out[name] = (start, end)
    return out


def _mean_std(x, a, b):
    seg = x[a:b]
    return seg.mean(axis=0), seg.std(axis=0, ddof=1) / math.sqrt(len(seg))


def ferraris(
    acc,
    gyr,
    rate_hz: float,
    sections: dict,
    expected_angle_deg=-360.0,
    gravity_m_s2: float = GRAVITY_DEFAULT_M_S2,
    counts_to_si: dict | None = None,
    device_id: int | None = None,
) -> Calibration:
    """Ferraris et al. (1995), exactly determined, in our model (measured = K·true + b, + G·f for the gyro):

      K_a[:, i] = (ā(i_p) − ā(i_a)) / 2g,   b_a,i = (ā_i(i_p) + ā_i(i_a)) / 2
      b_g = mean gyro over the six holds,   G[:, i] = (ω̄(i_p) − ω̄(i_a)) / 2g
      K_g[:, i] = Σ_turn i (ω − b_g − G a) Δt / θ_i       (θ_i = expected_angle_deg, one or three values)
    b_a,i uses only axis i of its own pair: there a few degrees of posture error enter to second order (cos),
    while the other axes of the pair would take them to first order (g·sin: 0.17 m/s² per degree).
    The calibrated frame is the one the six holds define. Uncertainties come from the sample noise only: the
    method has no residual to measure model or posture errors with.
    """
    acc, gyr = np.asarray(acc, dtype=float), np.asarray(gyr, dtype=float)
    g = gravity_m_s2
    ms = {n: _mean_std(acc, *sections[n]) for n in FERRARIS_POSES}
    ws = {n: _mean_std(gyr, *sections[n]) for n in FERRARIS_POSES}
    k_a = np.column_stack([(ms[f"{a}_p"][0] - ms[f"{a}_a"][0]) / (2 * g) for a in "xyz"])
    k_a_std = np.column_stack([np.hypot(ms[f"{a}_p"][1], ms[f"{a}_a"][1]) / (2 * g) for a in "xyz"])
    b_a = np.array([(ms[f"{a}_p"][0][i] + ms[f"{a}_a"][0][i]) / 2 for i, a in enumerate("xyz")])
    b_a_std = np.array([np.hypot(ms[f"{a}_p"][1][i], ms[f"{a}_a"][1][i]) / 2 for i, a in enumerate("xyz")])
    acc_cal = SensorCal(bias=b_a, matrix=k_a, bias_std=b_a_std, matrix_std=k_a_std)
    n = np.array([sections[p][1] - sections[p][0] for p in FERRARIS_POSES], dtype=float)
    b_g = np.sum([ws[p][0] * k for p, k in zip(FERRARIS_POSES, n)], axis=0) / n.sum()
    b_g_std = np.sqrt(np.sum([(ws[p][1] * k) ** 2 for p, k in zip(FERRARIS_POSES, n)], axis=0)) / n.sum()
    gs = np.column_stack([(ws[f"{a}_p"][0] - ws[f"{a}_a"][0]) / (2 * g) for a in "xyz"])
    gs_std = np.column_stack([np.hypot(ws[f"{a}_p"][1], ws[f"{a}_a"][1]) / (2 * g) for a in "xyz"])
    theta = np.radians(np.broadcast_to(np.asarray(expected_angle_deg, dtype=float), (3,)))
    a_cal = acc_cal.apply(acc)
    cols = []
    for i, name in enumerate(FERRARIS_TURNS):
        s, e = sections[name]
        cols.append(np.sum(gyr[s:e] - b_g - a_cal[s:e] @ gs.T, axis=0) / rate_hz / theta[i])
    k_g = np.column_stack(cols)
    dur = np.array([(sections[t][1] - sections[t][0]) / rate_hz for t in FERRARIS_TURNS])
    # The bias enters each column as b_g·duration/θ: its uncertainty is the dominant noise term.
    k_g_std = np.abs(b_g_std[:, None] * dur[None, :] / theta[None, :])
    gyr_cal = SensorCal(
        bias=b_g, matrix=k_g, bias_std=b_g_std, matrix_std=k_g_std, g_sensitivity=gs, g_sensitivity_std=gs_std
    )
    norm_before = np.array([np.linalg.norm(ms[p][0]) - g for p in FERRARIS_POSES])
    norm_after = np.array([np.linalg.norm(acc_cal.apply(ms[p][0])) - g for p in FERRARIS_POSES])
    return Calibration(
        version=cm.FORMAT_VERSION,
        device_id=device_id,
        created_utc=cm.utc_now_text(),
        method="ferraris",
        counts_to_si=counts_to_si or _si_counts(1.0, 1.0),
        acc=acc_cal,
        gyr=gyr_cal,
        residuals={
            "acc_gravity_norm_rms_before_m_s2": _rms(norm_before),
            "acc_gravity_norm_rms_m_s2": _rms(norm_after),
        },
        warnings=[
            "Ferraris is exactly determined: its residuals are zero by construction and say nothing about "
            "the fit's quality; uncertainties are from sample noise only"
        ],
    )


# ---------------------------------------------------------------------------------------------------------------------
# Command line: `python -m imuarm.calibration.tumble TABLE …`; `imuarm calibrate --plan tumble --input TABLE …`
# (imuarm.calibration.cli) shows add_table_arguments' options in its one parser and calls run.


def add_table_arguments(p) -> list[argparse.Action]:
    """The options that say how to read the table and which method to solve it with (a parser or an argument
    group); returns their actions. `imuarm calibrate --plan tumble` shows them in its hand-held group."""
    return [
        p.add_argument("--gyr-file", default=None, help="gyro in a second table with a shared time column"),
        p.add_argument("--acc-columns", default=None, help="three names or 0-based numbers, comma-separated"),
        p.add_argument("--gyr-columns", default=None, help="three names or 0-based numbers, comma-separated"),
        p.add_argument("--time-column", default=None, help="name or number of the time column"),
        p.add_argument("--time-unit", default="s", choices=("s", "ms", "us", "ns")),
        p.add_argument("--rate-hz", type=float, default=None, help="sample rate (default: from the time column)"),
        p.add_argument("--acc-unit", default="m/s^2", choices=("m/s^2", "g", "counts")),
        p.add_argument("--gyr-unit", default="rad/s", choices=("rad/s", "deg/s", "counts")),
        p.add_argument("--acc-scale", type=float, default=None, help="m/s^2 per count (counts only)"),
        p.add_argument("--gyr-scale", type=float, default=None, help="rad/s per count (counts only)"),
        p.add_argument(
            "--turn-angle-deg",
            type=float,
            default=None,
            help="the full turns' angle (e.g. 360): fit them too (default: hold them out as a check)",
        ),
        p.add_argument("--sections", default=None, help="Ferraris section list (JSON): exact Ferraris solve instead"),
        p.add_argument("--expected-angle-deg", type=float, default=-360.0, help="Ferraris turn angle (with sign)"),
        p.add_argument(
            "--device-id",
            type=lambda s: int(s, 0),
            default=None,
            help="the device's id to write into the file (e.g. 0x1A2B0007)",
        ),
    ]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `python -m imuarm.calibration.tumble`: the table (positional), add_table_arguments, and
    gravity, output and report folder."""
    p.add_argument("input", help="text/CSV table with accelerometer and gyro columns")
    add_table_arguments(p)
    p.add_argument("--gravity", type=float, default=GRAVITY_DEFAULT_M_S2, help="local gravity, m/s^2")
    p.add_argument("--out", default=None, help="calibration file to write (YAML)")
    p.add_argument("--report-dir", default=None, help="folder for the report plots (PNG)")


def run(args) -> tuple[Calibration, TumbleResult | None]:
    """Do what add_arguments' options ask; print the summary; write --out and --report-dir."""
    from imuarm.calibration import report

    table = read_table(
        args.input,
        acc_columns=args.acc_columns,
        gyr_columns=args.gyr_columns,
        time_column=args.time_column,
        rate_hz=args.rate_hz,
        acc_unit=args.acc_unit,
        gyr_unit=args.gyr_unit,
        acc_scale=args.acc_scale,
        gyr_scale=args.gyr_scale,
        time_unit=args.time_unit,
        gyr_path=args.gyr_file,
    )
    counts = _si_counts(table.acc_si_per_unit, table.gyr_si_per_unit)
    result = None
    if args.sections:
        cal = ferraris(
            table.acc_m_s2,
            table.gyr_rad_s,
            table.rate_hz,
            read_sections(args.sections),
            args.expected_angle_deg,
            args.gravity,
            counts,
            args.device_id,
        )
    else:
        result = calibrate_tumble(
            table.acc_m_s2,
            table.gyr_rad_s,
            table.t_s,
            table.rate_hz,
            args.gravity,
            counts_to_si=counts,
            device_id=args.device_id,
            turn_angle_deg=args.turn_angle_deg,
        )
        cal = result.calibration
    print(report.summary_text(cal))
    if args.out:
        calfile.save(cal, args.out)
        print(f"wrote {args.out}")
    if args.report_dir and result is not None:
        for path in report.tumble_plots(result, args.report_dir):
            print(f"wrote {path}")
    return cal, result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m imuarm.calibration.tumble", description=__doc__.splitlines()[0])
    add_arguments(p)
    try:
        run(p.parse_args(argv))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
