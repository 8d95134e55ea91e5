"""Teleoperation on real human motion: the seed law fed by each filter against the same law fed by the truth (BROAD).

On every BROAD trial, the control law (`imuarm.teleop.velocity_commands`, seed mode by default, default
TeleopConfig) is applied to the ground-truth orientation and to each filter's estimate of the same motion; the
commands are compared sample by sample. docs/teleop.md ("Benchmarks") defines the metric:

- engage: at k0, the first sample of the trial whose truth is not NaN; every source is engaged at the same k0
  (its own yaw at k0 is its yaw reference), and the law runs from k0 to the end of the trial. The filters run from
  sample 0, so they have converged through the rest phase before k0.
- truth gaps: where the truth is NaN (markers not tracked) the law is fed the last tracked truth (forward fill), so
  the law's active-axis memory carries over the gap; those samples are not scored.
- scored samples: `movement` is 1 and the truth is not NaN (the BROAD metric's samples), from k0 on.
- agreement: the fraction of scored samples where the command from the estimate moves along the same robot axis in
  the same direction as the command from the truth, "no motion" counting as one more class (7 classes).
- RMS speed error: sqrt(mean |v_est − v_true|²) over the scored samples, as % of max_speed_mm_s (250 mm/s).

Sources: ours, ekf6, ahrs, ahrs_offline (imuarm.attitude.estimate, defaults, 9D), and VQF (vqf.VQF batch, default
settings, 9D, ENU), as bench/broad.py runs them. Per-trial figures, their mean over trials, and the pooled figures.

    .venv/bin/python bench/teleop_broad.py [--data DIR] [--mode seed|continuous]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import broad as bench_broad  # noqa: E402  (bench/broad.py: the anchors as it runs them)

from imuarm.attitude.broad import Trial, default_data_dir, load_trial, trial_paths  # noqa: E402
from imuarm.teleop import TeleopConfig, velocity_commands  # noqa: E402

SOURCES = ("ahrs", "ahrs_offline", "ekf6", "vqf")
REPORTED_VQF = (97.9, 7.2)  # the figures quoted for VQF-fed commands (agreement %, RMS speed error % of max)


def sources() -> dict:
    """name → run(trial) -> (N, 4) body→ENU, reusing bench/broad.py's runners."""
    ours = {m.name: m.run for m in bench_broad.methods() if m.name in SOURCES}
    missing = [s for s in SOURCES if s not in ours]
    if missing:
        raise RuntimeError(f"bench/broad.py has no method {', '.join(missing)}")
    return {s: ours[s] for s in SOURCES}


def forward_fill(q: np.ndarray) -> np.ndarray:
    """NaN rows replaced by the last finite row before them (the first row must be finite)."""
    ok = np.all(np.isfinite(q), axis=1)
    idx = np.maximum.accumulate(np.where(ok, np.arange(len(q)), 0))
    return q[idx]


def classes(v_mm_s: np.ndarray) -> np.ndarray:
    """Per sample: 0 for no motion, ±(i+1) for motion along ±robot axis i. The seed law moves one axis at a time
    and its speed outside a deadband is never 0, so this is exactly the law's (axis, direction) choice; the
    config's axis map is one-to-one, so robot axis ↔ Euler angle. For the continuous law: the dominant axis."""
    i = np.argmax(np.abs(v_mm_s), axis=1)
    s = np.sign(v_mm_s[np.arange(len(v_mm_s)), i])
    return (s * (i + 1)).astype(int)


def commands(q: np.ndarray, k0: int, rate_hz: float, mode: str, cfg: TeleopConfig) -> np.ndarray:
    """The law engaged at k0 and run to the end: (N − k0, 3) mm/s."""
    return velocity_commands(q[k0:], rate_hz, mode, cfg)


def score(trial: Trial, runs: dict, mode: str, cfg: TeleopConfig) -> dict:
    """Per source: (agreement, RMS speed error / max, counts of missed / spurious / other disagreements, n)."""
    tracked = np.all(np.isfinite(trial.quat), axis=1)
    k0 = int(np.argmax(tracked))
    use = (trial.movement & tracked)[k0:]
    v_true = commands(forward_fill(trial.quat[k0:]), 0, trial.rate_hz, mode, cfg)[use]
    c_true = classes(v_true)
    vmax = cfg.max_speed_m_s * 1e3
    out = {"k0": k0, "n": int(use.sum()), "truth_moving": float(np.mean(c_true != 0))}
    for name, run in runs.items():
        q = run(trial)
        if not np.all(np.isfinite(q[k0:])):
            raise RuntimeError(f"{trial.name}: {name} produced a non-finite attitude")
        v = commands(q, k0, trial.rate_hz, mode, cfg)[use]
        c = classes(v)
        err = np.linalg.norm(v - v_true, axis=1)
        out[name] = {
            "agree": float(np.mean(c == c_true)),
            "rms": float(np.sqrt(np.mean(err**2)) / vmax),
            "sq_sum": float(np.sum((err / vmax) ** 2)),
            "missed": int(np.sum((c == 0) & (c_true != 0))),  # truth moves, the estimate does not
            "spurious": int(np.sum((c != 0) & (c_true == 0))),  # the estimate moves, truth does not
            "crossed": int(np.sum((c != 0) & (c_true != 0) & (c != c_true))),  # both move, other axis/direction
            "n": int(use.sum()),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--data", type=Path, default=None, help=f"folder of BROAD .mat trials (default {default_data_dir()})"
    )
    ap.add_argument("--mode", choices=("seed", "continuous"), default="seed", help="control law (default seed)")
    args = ap.parse_args(argv)
    try:
        import vqf  # noqa: F401
    except ImportError as e:
        print(f"bench/teleop_broad.py needs vqf: .venv/bin/pip install vqf ({e})", file=sys.stderr)
        return 2
    cfg = TeleopConfig()
    runs = sources()
    paths = trial_paths(args.data)
    results = []
    names = []
    for p in paths:
        t = load_trial(p)
        results.append(score(t, runs, args.mode, cfg))
        names.append(t.name)
        print(f"  {t.name}: done", file=sys.stderr, flush=True)

    print(
        f"Teleoperation on BROAD ({len(paths)} trials, {args.mode} law, default TeleopConfig, max speed "
        f"{cfg.max_speed_m_s * 1e3:.0f} mm/s): commands from each estimate vs from the truth, engaged at the first "
        f"tracked sample, scored on movement samples with a tracked truth"
    )
    for key, label, fmt in (
        ("agree", "agreement: same axis and direction (incl. no motion) [% of samples]", "{:9.2f}"),
        ("rms", "RMS speed error [% of max speed]", "{:9.2f}"),
    ):
        print(f"\n{label}")
        print(f"{'trial':44s}{'samples':>8s}{'truth mv':>9s}" + "".join(f"{s:>13s}" for s in SOURCES))
        for name, r in zip(names, results):
            print(
                f"{name:44s}{r['n']:8d}{100 * r['truth_moving']:8.1f}%"
                + "".join(f"{100 * r[s][key]:13.2f}" for s in SOURCES)
            )
        mean = {s: 100 * float(np.mean([r[s][key] for r in results])) for s in SOURCES}
        n_all = sum(r["n"] for r in results)
        if key == "agree":
            pooled = {s: 100 * sum(r[s]["agree"] * r[s]["n"] for r in results) / n_all for s in SOURCES}
        else:
            pooled = {s: 100 * float(np.sqrt(sum(r[s]["sq_sum"] for r in results) / n_all)) for s in SOURCES}
        print(f"{'mean of ' + str(len(results)) + ' trials':61s}" + "".join(f"{mean[s]:13.2f}" for s in SOURCES))
        print(f"{'pooled over all ' + str(n_all) + ' samples':61s}" + "".join(f"{pooled[s]:13.2f}" for s in SOURCES))
        if key == "agree":
            agree_mean = mean
        else:
            rms_mean = mean

    print(
        "\ndisagreements, pooled [% of samples]: missed (truth moves, estimate does not) / spurious (estimate "
        "moves, truth does not) / crossed (both move, other axis or direction)"
    )
    n_all = sum(r["n"] for r in results)
    for s in SOURCES:
        parts = [100 * sum(r[s][k] for r in results) / n_all for k in ("missed", "spurious", "crossed")]
        print(f"  {s:13s} " + " / ".join(f"{x:.2f}" for x in parts))

    print("\nverdict (mean of trials, this run):")
    for s in ("ahrs", "ahrs_offline", "ekf6"):
        a, e = agree_mean[s], rms_mean[s]
        print(
            f"  {s:13s} agreement {a:6.2f} % {'>' if a > agree_mean['vqf'] else '<='} vqf {agree_mean['vqf']:.2f} %"
            f";  RMS speed error {e:5.2f} % {'<' if e < rms_mean['vqf'] else '>='} vqf {rms_mean['vqf']:.2f} %"
            f"  -> {'better' if a > agree_mean['vqf'] and e < rms_mean['vqf'] else 'NOT better on both'}"
        )
    if args.mode == "seed":
        print(
            f"  quoted for VQF elsewhere: {REPORTED_VQF[0]} % agreement, {REPORTED_VQF[1]} % RMS speed error "
            f"(measured here: {agree_mean['vqf']:.2f} %, {rms_mean['vqf']:.2f} %)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
