"""BROAD benchmark of the attitude filters: ours (ekf6, ahrs, ahrs_offline) against the anchors, side by side.

Every method runs with one parameter set (its defaults) on every trial of a BROAD folder and is scored with the
benchmark's metric (imuarm.attitude.broad.errors_deg): per-trial and mean total, heading and inclination RMSE.
Anchors: VQF causal 9D (vqf.VQF.updateBatch) and offline (vqf.offlineVQF), x-io Fusion (imufusion.Ahrs at its
defaults, NWU rotated to ENU), Madgwick and Mahony from the `ahrs` package. Throughput is measured in the same run.

    .venv/bin/python bench/broad.py [--data DIR] [--skip-slow]

The anchors are benchmark-only dependencies (`make bench` installs them: vqf imufusion ahrs).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from imuarm.attitude import METHODS, estimate
from imuarm import quaternion as quat
from imuarm.attitude.broad import Trial, default_data_dir, errors_deg, load_trial, trial_paths

# The anchors' earth frames, as rotations taking their earth frame to ENU (q_ENU = ROT ⊗ q): NWU has x north,
# y west, so ENU = NWU turned +90° about z. Checked at run time against the truth (check_convention).
NWU_TO_ENU = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass
class Method:
    name: str
    run: Callable[[Trial], np.ndarray]  # (N, 4) body→ENU
    how: str  # how it runs, for the throughput table
    slow: bool = False  # a Python loop per sample


def ours(method: str) -> Callable[[Trial], np.ndarray]:
    return lambda t: estimate(t.gyr, t.acc, t.mag, t.rate_hz, method)


def vqf_causal(t: Trial) -> np.ndarray:
    import vqf

    return vqf.VQF(1.0 / t.rate_hz).updateBatch(t.gyr, t.acc, t.mag)["quat9D"]


def vqf_offline(t: Trial) -> np.ndarray:
    import vqf

    return vqf.offlineVQF(t.gyr, t.acc, t.mag, 1.0 / t.rate_hz)["quat9D"]


def fusion(t: Trial) -> np.ndarray:
    """x-io Fusion at its defaults (gain 0.5, rejection off, NWU); only the sample rate is the trial's.
    Inputs: gyro in deg/s, accelerometer in g, magnetometer in any unit."""
    import imufusion

    f = imufusion.Ahrs()
    f.set_settings(imufusion.AhrsSettings(sample_rate=t.rate_hz))
    gyr_deg, acc_g = np.degrees(t.gyr), t.acc / 9.81
    out = np.empty((t.gyr.shape[0], 4))
    for k in range(out.shape[0]):
        f.update(gyr_deg[k], acc_g[k], t.mag[k])
        out[k] = f.get_quaternion()
    return quat.multiply(NWU_TO_ENU, out)


def madgwick(t: Trial) -> np.ndarray:
    """ahrs.filters.Madgwick at its defaults; its earth frame is NWU (x towards magnetic north, z up)."""
    import ahrs

    return quat.multiply(NWU_TO_ENU, ahrs.filters.Madgwick(gyr=t.gyr, acc=t.acc, mag=t.mag, frequency=t.rate_hz).Q)


def mahony(t: Trial) -> np.ndarray:
    """ahrs.filters.Mahony at its defaults; its output is already ENU (see check_convention)."""
    import ahrs

    return ahrs.filters.Mahony(gyr=t.gyr, acc=t.acc, mag=t.mag, frequency=t.rate_hz).Q


def methods() -> list[Method]:
    found = [Method(m, ours(m), "C batch (imuarm._core)") for m in ("ekf6", "ahrs", "ahrs_offline") if m in METHODS]
    return found + [
        Method("vqf", vqf_causal, "C++ batch (VQF.updateBatch)"),
        Method("vqf_offline", vqf_offline, "C++ batch (offlineVQF)"),
        Method("fusion", fusion, "C, Python loop per sample"),
        Method("madgwick", madgwick, "pure Python (ahrs)", slow=True),
        Method("mahony", mahony, "pure Python (ahrs)", slow=True),
    ]


def check_convention(name: str, q: np.ndarray, t: Trial) -> str:
    """Is the earth frame (and the direction of the rotation) right? The total error of q over the trial must be
    below that of the wrong guesses: the other frames about the vertical (+-90°, 180°) and the inverse."""

    def total(candidate):
        return errors_deg(candidate, t.quat, t.movement)[0]

    turns = {f"{deg:+d} deg": quat.from_rotvec([0.0, 0.0, np.radians(deg)]) for deg in (90, -90, 180)}
    wrong = {label: total(quat.multiply(r, q)) for label, r in turns.items()}
    wrong["inverse"] = total(quat.conjugate(q))
    ok = total(q) < min(wrong.values())
    return f"{name} {'ok' if ok else 'WRONG FRAME?'} ({total(q):.1f} vs >= {min(wrong.values()):.1f} deg)"


def run(data_dir: Path, skip_slow: bool):
    paths = trial_paths(data_dir)
    trials = [load_trial(p) for p in paths]
    ms = [m for m in methods() if not (skip_slow and m.slow)]
    errors = {m.name: [] for m in ms}
    seconds = {m.name: 0.0 for m in ms}
    checks = []
    for i, t in enumerate(trials):
        for m in ms:
            t0 = time.perf_counter()
            q = m.run(t)
            seconds[m.name] += time.perf_counter() - t0
            errors[m.name].append(errors_deg(q, t.quat, t.movement))
            if i == 0:
                checks.append(check_convention(m.name, q, t))
        print(f"  {t.name}: done", file=sys.stderr, flush=True)
    n_samples = sum(t.gyr.shape[0] for t in trials)
    return trials, ms, errors, seconds, n_samples, checks


def print_tables(trials, ms, errors) -> dict:
    names = [m.name for m in ms]
    means = {}
    for col, label in ((0, "total"), (1, "heading"), (2, "inclination")):
        print(f"\n{label} RMSE [deg]")
        print(f"{'trial':40s}" + "".join(f"{n:>13s}" for n in names))
        for i, t in enumerate(trials):
            print(f"{t.name:40s}" + "".join(f"{errors[n][i][col]:13.2f}" for n in names))
        row = {n: float(np.mean([e[col] for e in errors[n]])) for n in names}
        means[label] = row
        print(f"{'mean of ' + str(len(trials)) + ' trials':40s}" + "".join(f"{row[n]:13.2f}" for n in names))
    return means


def six_d(trials) -> dict:
    """Mean inclination RMSE [deg] of the 6D variants (no magnetometer): a 6D filter is judged on inclination."""
    import vqf

    runs = {
        "ahrs": lambda t: estimate(t.gyr, t.acc, None, t.rate_hz, "ahrs"),
        "ahrs_offline": lambda t: estimate(t.gyr, t.acc, None, t.rate_hz, "ahrs_offline"),
        "vqf": lambda t: vqf.VQF(1.0 / t.rate_hz).updateBatch(t.gyr, t.acc)["quat6D"],
        "vqf_offline": lambda t: vqf.offlineVQF(t.gyr, t.acc, None, 1.0 / t.rate_hz)["quat6D"],
    }
    return {
        name: float(np.mean([errors_deg(run(t), t.quat, t.movement)[2] for t in trials])) for name, run in runs.items()
    }


def throughput(trials, repeats: int = 5) -> tuple[float, float]:
    """Best-of-repeats µs per sample of ahrs (estimate → one imu_ahrs_batch call) and of vqf.VQF.updateBatch on
    the same samples (all trials one after the other), measured alternately."""
    import vqf

    best = {"ahrs": float("inf"), "vqf": float("inf")}
    for _ in range(repeats):
        t_ahrs = t_vqf = 0.0
        for t in trials:
            t0 = time.perf_counter()
            estimate(t.gyr, t.acc, t.mag, t.rate_hz, "ahrs")
            t1 = time.perf_counter()
            vqf.VQF(1.0 / t.rate_hz).updateBatch(t.gyr, t.acc, t.mag)
            t2 = time.perf_counter()
            t_ahrs += t1 - t0
            t_vqf += t2 - t1
        best["ahrs"] = min(best["ahrs"], t_ahrs)
        best["vqf"] = min(best["vqf"], t_vqf)
    n = sum(t.gyr.shape[0] for t in trials)
    return best["ahrs"] / n * 1e6, best["vqf"] / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--data", type=Path, default=None, help=f"folder of BROAD .mat trials (default {default_data_dir()})"
    )
    ap.add_argument("--skip-slow", action="store_true", help="leave out the pure-Python anchors (Madgwick, Mahony)")
    args = ap.parse_args(argv)
    try:
        import ahrs  # noqa: F401
        import imufusion  # noqa: F401
        import vqf  # noqa: F401
    except ImportError as e:
        print(f"bench/broad.py needs the anchors: .venv/bin/pip install vqf imufusion ahrs ({e})", file=sys.stderr)
        return 2
    data_dir = args.data if args.data is not None else default_data_dir()
    trials, ms, errors, seconds, n_samples, checks = run(data_dir, args.skip_slow)
    print(f"BROAD: {len(trials)} trials from {data_dir}, {n_samples} samples; every method at its defaults, 9D")
    print("earth-frame check (first trial, total error as used vs the best wrong guess): " + "; ".join(checks))
    means = print_tables(trials, ms, errors)
    print(f"\nthroughput over the whole run [us per sample] (includes Python-side conversion)")
    for m in ms:
        print(f"  {m.name:13s} {seconds[m.name] / n_samples * 1e6:9.3f}   {m.how}")
    incl_6d = six_d(trials)
    print(
        "\n6D (no magnetometer), mean inclination RMSE [deg]: "
        + ", ".join(f"{name} {value:.2f}" for name, value in incl_6d.items())
    )
    us_ahrs, us_vqf = throughput(trials)
    print(
        f"side by side, best of 5: ahrs {us_ahrs:.3f} us/sample, vqf.VQF.updateBatch {us_vqf:.3f} us/sample "
        f"-> ahrs is {us_vqf / us_ahrs:.2f}x faster"
    )
    total = means["total"]
    print("\ntargets (mean total RMSE over these trials, same run):")
    verdict = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    for anchor in ("vqf", "madgwick", "fusion", "mahony"):
        if anchor in total and "ahrs" in total:
            ok = total["ahrs"] < total[anchor]
            print(f"  ahrs {total['ahrs']:.2f} < {anchor} {total[anchor]:.2f}: {verdict(ok)}")
    if "ahrs_offline" in total:
        print(
            f"  ahrs_offline {total['ahrs_offline']:.2f} vs vqf_offline {total['vqf_offline']:.2f}: "
            f"{verdict(total['ahrs_offline'] < total['vqf_offline'])}"
        )
    print(f"  ahrs batch >= 2x faster than VQF.updateBatch: {us_vqf / us_ahrs:.2f}x, {verdict(us_vqf >= 2 * us_ahrs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
