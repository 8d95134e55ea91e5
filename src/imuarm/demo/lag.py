"""The lag the operator feels, measured through the whole host loop against the virtual C3 (docs/teleop.md §10).

- `step_response`: the handheld rests level, is rolled quickly by 30° and held; the time from the tilt to the TCP
  speed reaching 50 % and 90 % of its settled value, and the settled speed against the law's.
- `broad_lag`: a BROAD trial replayed; the cross-correlation lag and the RMS error between the arm's TCP velocity
  and the velocity the same law computes from the optical truth, over the engaged time.

Both run `imuarm.demo.replay.replay_teleop` (the `imuarm teleop --replay --sim` path); bench/teleop_lag.py prints
them, `imuarm demo` prints the step response.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imuarm import quaternion as quat
from imuarm.demo.replay import ReplayResult, replay_teleop
from imuarm.sim.controller import ProgramTiming
from imuarm.sim.playback import TEMP_C, HandTrack
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.laws import velocity_commands

G_M_S2 = 9.80665
FIELD_ENU_UT = np.array([0.0, 20.0, -45.0])  # an earth field: 20 µT north, 45 µT down (mid-latitude)
STEP_REST_S = 4.0  # level rest first: the filter measures the gyro offset, the supervisor engages (≈ 1–2 s)
STEP_TILT_S = 0.05  # the quick roll: 30° in 50 ms (600 °/s), constant rate
STEP_HOLD_S = 2.0
STEP_SETTLED_S = 1.5  # the settled speed: the mean TCP speed over the hold's last 1.5 s (0.5 s after the tilt on)


def track_from_attitude(t_s: np.ndarray, q_wxyz: np.ndarray, omega_body_rad_s: np.ndarray, name: str) -> HandTrack:
    """Noise-free readings of a handheld turning about its origin (no linear acceleration): gyro ω, accelerometer
    Rᵀ·(0, 0, g), magnetometer Rᵀ·FIELD_ENU_UT, R = body→ENU."""
    r = quat.to_matrix(q_wxyz)  # (N, 3, 3)
    acc = np.einsum("nji,j->ni", r, np.array([0.0, 0.0, G_M_S2]))
    mag = np.einsum("nji,j->ni", r, FIELD_ENU_UT)
    return HandTrack(
        np.asarray(t_s, float), np.asarray(omega_body_rad_s, float), acc, mag, np.full(len(t_s), TEMP_C), name
    )


def roll_step_track(
    angle_deg: float = 30.0,
    rest_s: float = STEP_REST_S,
    tilt_s: float = STEP_TILT_S,
    hold_s: float = STEP_HOLD_S,
    rate_hz: float = 100.0,
) -> tuple[HandTrack, float]:
    """Level rest, a roll by angle_deg at a constant rate over tilt_s, then held; (track, file time the tilt ends).

    The tilt starts at rest_s and ends at rest_s + tilt_s, both on the sample grid."""
    n = round((rest_s + tilt_s + hold_s) * rate_hz) + 1
    t = np.arange(n) / rate_hz
    rate = math.radians(angle_deg) / tilt_s
    roll = np.clip(t - rest_s, 0.0, tilt_s) * rate
    # the rate a sample reads: the mean rate over the step that ends at it (its integral is the roll, at any rate)
    w = np.concatenate([[0.0], np.diff(roll) * rate_hz])
    q = np.column_stack([np.cos(roll / 2), np.sin(roll / 2), np.zeros(n), np.zeros(n)])
    omega = np.column_stack([w, np.zeros(n), np.zeros(n)])
    return track_from_attitude(t, q, omega, f"roll step {angle_deg:g}°"), rest_s + tilt_s


@dataclass(frozen=True)
class StepResponse:
    t50_s: float  # from the end of the tilt to the TCP speed at 50 % of its settled value
    t90_s: float
    t50_from_start_s: float  # the same from the start of the tilt
    settled_mm_s: float  # mean TCP speed over the hold's last STEP_SETTLED_S (min and max beside it)
    settled_min_mm_s: float
    settled_max_mm_s: float
    law_mm_s: float  # what the law computes from the true attitude after the tilt
    engaged_at_s: float | None
    tilt_s: float

    @property
    def settled_error(self) -> float:
        return self.settled_mm_s / self.law_mm_s - 1.0


def step_response(
    mode: str = "seed", config: TeleopConfig | None = None, angle_deg: float = 30.0, timing: ProgramTiming | None = None
) -> StepResponse:
    """The step response through `replay_teleop` (nominal calibration, default config, the controller program's
    `timing`, its defaults if None)."""
    config = config if config is not None else TeleopConfig()
    track, t_tilt_end = roll_step_track(angle_deg)
    result = replay_teleop(track, mode, config, timing=timing)
    q_end = np.array([math.cos(math.radians(angle_deg) / 2), math.sin(math.radians(angle_deg) / 2), 0.0, 0.0])
    # the law's settled output: engaged level, then held at the tilt long enough for any rate limiter (continuous)
    held = np.vstack([[1.0, 0.0, 0.0, 0.0], np.tile(q_end, (1000, 1))])
    law = float(np.linalg.norm(velocity_commands(held, 100.0, mode, config)[-1]))
    speed = np.linalg.norm(result.tcp_v_mm_s, axis=1)
    t = result.t_s
    hold = speed[t >= t[-1] - STEP_SETTLED_S]
    settled = float(np.mean(hold))
    t_start = t_tilt_end - STEP_TILT_S

    def first_reach(frac: float) -> float:
        after = np.nonzero((t >= t_start) & (speed >= frac * settled))[0]
        return float(t[after[0]]) if len(after) else math.nan

    t50, t90 = first_reach(0.5), first_reach(0.9)
    return StepResponse(
        t50 - t_tilt_end,
        t90 - t_tilt_end,
        t50 - t_start,
        settled,
        float(hold.min()),
        float(hold.max()),
        law,
        result.engaged_at_s,
        STEP_TILT_S,
    )


# ---------------------------------------------------------------------------------------------------------- BROAD

MAX_LAG_S = 1.0  # the cross-correlation looks for the lag in [MIN_LAG_S, MAX_LAG_S]
MIN_LAG_S = -0.2  # below 0: ahead of the truth (the law's lead, docs/teleop.md §10.4, can overshoot it)


@dataclass(frozen=True)
class BroadLag:
    name: str
    lag_s: float  # the shift of the arm's velocity that best matches the truth's law velocity
    rms_mm_s: float  # RMS of |v_arm − v_truth| over the scored samples, no shift
    rms_shifted_mm_s: float  # the same with the arm's velocity shifted back by lag_s
    scored: int  # samples scored (engaged, movement phase, truth tracked, no supervisor limit acting)
    engaged_s: float  # how long the session was engaged
    cmd_lag_s: float  # the same lag of the host's last command (the arm's lag less the controller's part)
    cmd_rms_mm_s: float  # RMS of |v_cmd − v_truth|, no shift


def truth_velocity(result: ReplayResult, mode: str, config: TeleopConfig) -> tuple[np.ndarray, np.ndarray]:
    """The law on the optical truth, engaged at the session's engage (yaw reference: the truth's yaw there), at each
    row's time (the truth's last sample at or before it; NaN truth forward-filled): (v mm/s, scored), scored where
    the truth is tracked and in BROAD's movement phase (its metric's samples)."""
    track = result.track
    q = track.truth_q
    tracked = np.all(np.isfinite(q), axis=1)
    idx = np.maximum.accumulate(np.where(tracked, np.arange(len(q)), 0))
    # the law engages on the session's engage sample, or on the first tracked one after it (the handheld rests
    # level then, so the yaw reference is the same)
    k0 = max(int(np.searchsorted(track.t_s, result.engaged_at_s + 1e-9, side="right")) - 1, int(np.argmax(tracked)))
    q_ff = q[idx]
    v = velocity_commands(q_ff[k0:], track.rate_hz, mode, config)
    k = np.searchsorted(track.t_s, result.t_s + 1e-9, side="right") - 1  # the truth's sample at or before each row
    out = np.zeros((len(result.t_s), 3))
    ok = k >= k0
    out[ok] = v[k[ok] - k0]
    kk = np.clip(k, 0, len(q) - 1)
    moving = np.ones(len(q), bool) if track.movement is None else track.movement
    return out, ok & tracked[kk] & moving[kk]


def lag_and_rms(v: np.ndarray, v_ref: np.ndarray, use: np.ndarray, dt_s: float) -> tuple[float, float, float]:
    """(lag s, RMS, RMS at the lag) of v (N, 3) against v_ref on the rows `use`: the lag is the shift k·dt in
    [MIN_LAG_S, MAX_LAG_S] that maximises Σ v[j + k]·v_ref[j] / √(Σ|v[j + k]|² Σ|v_ref[j]|²) over rows j and j + k
    both used (a negative lag: v is ahead of v_ref)."""
    idx = np.nonzero(use)[0]
    if len(idx) == 0:
        return math.nan, math.nan, math.nan
    best, best_k = -math.inf, 0
    for k in range(round(MIN_LAG_S / dt_s), round(MAX_LAG_S / dt_s) + 1):
        j = idx[(idx + k >= 0) & (idx + k < len(v))]
        j = j[use[j + k]]
        if len(j) < 10:
            continue
        a, b = v[j + k], v_ref[j]
        c = float(np.sum(a * b)) / math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)) + 1e-300)
        if c > best:
            best, best_k = c, k
    err = np.linalg.norm(v[idx] - v_ref[idx], axis=1)
    j = idx[(idx + best_k >= 0) & (idx + best_k < len(v))]
    err_s = np.linalg.norm(v[j + best_k] - v_ref[j], axis=1)
    return best_k * dt_s, float(np.sqrt(np.mean(err**2))), float(np.sqrt(np.mean(err_s**2)))


def broad_lag(result: ReplayResult, mode: str = "seed", config: TeleopConfig | None = None) -> BroadLag:
    """Cross-correlation lag and RMS error of the arm's TCP velocity against the truth's law velocity (see module);
    the same of the host's last command, which splits the lag into the host's part and the controller's.
    config: the one the replay ran with (its deadbands and speeds; the workspace plays no part in the law)."""
    config = config if config is not None else TeleopConfig()
    if result.engaged_at_s is None or result.track.truth_q is None:
        return BroadLag(result.track.name, math.nan, math.nan, math.nan, 0, 0.0, math.nan, math.nan)
    v_true, tracked = truth_velocity(result, mode, config)
    use = result.engaged & tracked & ~result.limited
    dt = float(np.median(np.diff(result.t_s)))
    lag, rms, rms_lag = lag_and_rms(result.tcp_v_mm_s, v_true, use, dt)
    cmd_lag, cmd_rms, _ = lag_and_rms(result.cmd_mm_s, v_true, use, dt)
    return BroadLag(
        result.track.name, lag, rms, rms_lag, int(use.sum()), float(np.sum(result.engaged) * dt), cmd_lag, cmd_rms
    )
