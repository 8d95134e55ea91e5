"""BROAD trials (Laidig et al. 2021, CC BY 4.0): loading a trial and the benchmark's error metric.

The metric, as ../shared/data/broad/README.md defines it: with q̂ the estimate and q the truth (both IMU→ENU),
e = q̂ ⊗ q⁻¹ (normalised), over the samples where `movement` is 1: total 2·arccos|e_w|, heading 2·arctan|e_z/e_w|,
inclination 2·arccos√(e_w² + e_z²), each as an RMSE in degrees; trials are then averaged with one parameter set.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from imuarm import quaternion as quat

__all__ = ["Trial", "TrialErrors", "load_trial", "errors_deg", "default_data_dir", "trial_paths", "benchmark"]


@dataclass(frozen=True, eq=False)
class Trial:
    """One BROAD recording: IMU samples (SI), optical truth (NaN where not tracked) and the movement mask."""

    gyr: np.ndarray  # (N, 3) rad/s
    acc: np.ndarray  # (N, 3) m/s²
    mag: np.ndarray  # (N, 3) µT
    quat: np.ndarray  # (N, 4) (w, x, y, z) IMU→ENU, NaN rows where the markers were not tracked
    movement: np.ndarray  # (N,) bool, the samples the errors are computed on
    rate_hz: float
    name: str


@dataclass(frozen=True)
class TrialErrors:
    """RMSE [deg] of one trial."""

    name: str
    total_deg: float
    heading_deg: float
    inclination_deg: float


def load_trial(path: str | os.PathLike) -> Trial:
    """Read a BROAD .mat file (MATLAB v5)."""
    from scipy.io import loadmat

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no BROAD trial at {path}")
    d = loadmat(path)
    missing = [k for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate") if k not in d]
    if missing:
        raise ValueError(f"{path}: not a BROAD trial, missing {', '.join(missing)}")
    arrays = {k: np.ascontiguousarray(d[k], dtype=float) for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat")}
    return Trial(
        gyr=arrays["imu_gyr"],
        acc=arrays["imu_acc"],
        mag=arrays["imu_mag"],
        quat=arrays["opt_quat"],
        movement=np.asarray(d["movement"]).ravel().astype(bool),
        rate_hz=float(d["sampling_rate"].item()),
        name=path.stem,
    )


def _normalised(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def errors_deg(q_est: ArrayLike, q_true: ArrayLike, movement: ArrayLike) -> tuple[float, float, float]:
    """(total, heading, inclination) RMSE [deg] over the samples where movement is true.

    Samples whose truth is NaN (not tracked) are left out, as in the benchmark's own code; a NaN estimate on a
    movement sample makes the result NaN, so that a filter that failed cannot look good.
    """
    q_est = np.asarray(q_est, dtype=float)
    q_true = np.asarray(q_true, dtype=float)
    move = np.asarray(movement).ravel().astype(bool)
    if q_est.shape != q_true.shape or q_est.ndim != 2 or q_est.shape[1] != 4 or move.shape != (q_est.shape[0],):
        raise ValueError(
            f"errors_deg: expected q_est and q_true (N, 4) and movement (N,), got "
            f"{q_est.shape}, {q_true.shape}, {move.shape}"
        )
    use = move & np.all(np.isfinite(q_true), axis=1)
    if not np.any(use):
        raise ValueError("errors_deg: no movement sample with a tracked truth")
    # e = q_est ⊗ q_true⁻¹: the error expressed in the earth frame
    e = _normalised(quat.multiply(_normalised(q_est[use]), quat.conjugate(_normalised(q_true[use]))))
    w, z = e[:, 0], e[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        total = 2.0 * np.arccos(np.clip(np.abs(w), 0.0, 1.0))
        heading = 2.0 * np.arctan(np.abs(z / w))
        inclination = 2.0 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0.0, 1.0))

    def rmse_deg(err):
        return float(np.degrees(np.sqrt(np.mean(err * err))))

    return rmse_deg(total), rmse_deg(heading), rmse_deg(inclination)


def default_data_dir() -> Path:
    """The BROAD subset beside the project (../shared/data/broad), or $IMUARM_BROAD_DIR."""
    env = os.environ.get("IMUARM_BROAD_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "data" / "broad"


def trial_paths(data_dir: str | os.PathLike | None = None) -> list[Path]:
    """The .mat files of a BROAD directory, sorted by name."""
    d = Path(data_dir) if data_dir is not None else default_data_dir()
    paths = sorted(d.glob("*.mat"))
    if not paths:
        raise FileNotFoundError(f"no BROAD trials (*.mat) in {d}; set IMUARM_BROAD_DIR")
    return paths


def benchmark(
    method: str, settings=None, data_dir: str | os.PathLike | None = None, use_mag: bool = True
) -> list[TrialErrors]:
    """Run `method` of imuarm.attitude.estimate with one parameter set on every trial; errors per trial.

    Average `total_deg` for a 9D filter, `inclination_deg` for a 6D one (use_mag=False).
    """
    from imuarm.attitude.batch import estimate

    results = []
    for path in trial_paths(data_dir):
        trial = load_trial(path)
        q = estimate(trial.gyr, trial.acc, trial.mag if use_mag else None, trial.rate_hz, method, settings)
        results.append(TrialErrors(trial.name, *errors_deg(q, trial.quat, trial.movement)))
    return results
