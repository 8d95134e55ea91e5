"""The lag the operator feels: the step response and real human motion (BROAD) through the whole host loop.

Both run `imuarm teleop --replay FILE --sim`'s path (imuarm.demo.replay.replay_teleop: the virtual handheld plays the
readings over the device protocol; decode, nominal calibration, filter, law, supervisor and RobotClient drive the
virtual C3 lock-step; default TeleopConfig, its lead 30 ms unless --lead-ms; the arm starts at the demo's pose). docs/teleop.md §10.3 defines the figures:

- step response (imuarm.demo.lag.step_response): 4 s level rest, a 30° roll in 50 ms, held 2 s; the time from the
  end of the tilt to the TCP speed first reaching 50 % and 90 % of its settled value (the mean over the hold's last
  1.5 s), and that settled speed against the law's (30/90 · 250 mm/s in seed mode);
- BROAD (imuarm.demo.lag.broad_lag): each trial of ../shared/data/broad replayed (the workspace: the demo's box
  around the start, so that walls, not joint limits, hold the arm in); over the engaged samples of the movement
  phase with a tracked truth and no supervisor limit acting, the lag that maximises the normalised cross-correlation of the arm's
  TCP velocity with the velocity the same law computes from the optical truth (engaged at the same sample), and the
  RMS of their difference (unshifted, and shifted by that lag); the same lag and RMS of the host's last command
  (cmd: what the host sent, before the controller), which splits the lag into the host's part and the controller's.

    .venv/bin/python bench/teleop_lag.py [--mode seed|continuous] [--no-broad] [--trials 02,07] [--seconds S] [--tseg-ms MS]
        [--lead-ms MS] [--data DIR]
    # about 1 s for the step, 20-75 s per BROAD trial
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from imuarm.attitude.broad import default_data_dir, trial_paths
from imuarm.demo.lag import broad_lag, step_response
from imuarm.demo.replay import replay_teleop
from imuarm.robot import RobotError
from imuarm.sim.controller import ProgramTiming
from imuarm.sim.playback import load_hand_file
from imuarm.teleop.config import TeleopConfig


def print_step(mode: str, timing: ProgramTiming | None = None, config: TeleopConfig | None = None) -> None:
    t0 = time.perf_counter()
    r = step_response(mode, config, timing=timing)
    print(
        f"step response ({mode} law, 30° roll in {r.tilt_s * 1e3:.0f} ms, 100 Hz, nominal calibration; "
        f"{time.perf_counter() - t0:.1f} s of wall time)"
    )
    print(
        f"  from the end of the tilt: 50 % at {r.t50_s * 1e3:.0f} ms, 90 % at {r.t90_s * 1e3:.0f} ms "
        f"(50 % {r.t50_from_start_s * 1e3:.0f} ms from its start)"
    )
    print(
        f"  settled TCP speed {r.settled_mm_s:.1f} mm/s (min {r.settled_min_mm_s:.1f}, max {r.settled_max_mm_s:.1f}) "
        f"against the law's {r.law_mm_s:.1f} mm/s: {100 * r.settled_error:+.1f} %"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("seed", "continuous"), default="seed")
    ap.add_argument("--no-broad", action="store_true", help="the step response only")
    ap.add_argument("--trials", help="comma-separated trial number prefixes (default: all)")
    ap.add_argument("--seconds", type=float, help="replay only the first SECONDS of each trial (a quick check)")
    ap.add_argument(
        "--tseg-ms",
        type=float,
        default=None,
        help="the controller's streaming segment T_seg in ms (default: the twin's)",
    )
    ap.add_argument(
        "--lead-ms", type=float, default=None, help="the law's lead in ms (TeleopConfig.lead_s; default: the config's)"
    )
    ap.add_argument("--data", default=None, help=f"folder of BROAD .mat trials (default {default_data_dir()})")
    args = ap.parse_args(argv)
    timing = ProgramTiming(t_seg_s=args.tseg_ms / 1e3) if args.tseg_ms else None
    cfg = TeleopConfig() if args.lead_ms is None else TeleopConfig(lead_s=args.lead_ms / 1e3)
    print_step(args.mode, timing, cfg)
    if args.no_broad:
        return 0
    paths = trial_paths(args.data)
    if args.trials:
        want = args.trials.split(",")
        paths = [p for p in paths if any(p.name.startswith(w) for w in want)]
    print(
        f"\nBROAD replayed ({len(paths)} trials, {args.mode} law, 200 Hz device, nominal calibration): arm TCP "
        "velocity against the law on the optical truth; the demo's box; engaged movement-phase samples, truth tracked, no "
        "limit acting"
    )
    print(
        f"{'trial':44s}{'engaged s':>10s}{'scored':>8s}{'lag ms':>8s}{'RMS mm/s':>10s}{'RMS@lag':>9s}"
        f"{'cmd lag':>9s}{'cmd RMS':>9s}{'wall s':>8s}"
    )
    rows = []
    for p in paths:
        t0 = time.perf_counter()
        track = load_hand_file(p)
        if args.seconds:
            track = track.head(args.seconds)
        try:
            result = replay_teleop(track, args.mode, cfg, demo_box=True, timing=timing)
        except RobotError as exc:  # the controller refused a command: the replay ends there (the CLI says so too)
            print(f"{track.name:44s} the controller refused a command, replay ended: {exc}", flush=True)
            continue
        r = broad_lag(result, args.mode, cfg)
        rows.append(r)
        print(
            f"{r.name:44s}{r.engaged_s:10.1f}{r.scored:8d}{r.lag_s * 1e3:8.0f}{r.rms_mm_s:10.1f}"
            f"{r.rms_shifted_mm_s:9.1f}{r.cmd_lag_s * 1e3:9.0f}{r.cmd_rms_mm_s:9.1f}{time.perf_counter() - t0:8.0f}",
            flush=True,
        )
    ok = [r for r in rows if r.scored and math.isfinite(r.lag_s)]
    if ok:
        n = sum(r.scored for r in ok)
        print(
            f"{'mean of ' + str(len(ok)) + ' trials':62s}{np.mean([r.lag_s for r in ok]) * 1e3:8.0f}"
            f"{np.mean([r.rms_mm_s for r in ok]):10.1f}{np.mean([r.rms_shifted_mm_s for r in ok]):9.1f}"
            f"{np.mean([r.cmd_lag_s for r in ok]) * 1e3:9.0f}{np.mean([r.cmd_rms_mm_s for r in ok]):9.1f}"
        )
        print(
            f"{'pooled over ' + str(n) + ' samples (RMS)':62s}{'':8s}"
            f"{math.sqrt(sum(r.rms_mm_s**2 * r.scored for r in ok) / n):10.1f}"
            f"{math.sqrt(sum(r.rms_shifted_mm_s**2 * r.scored for r in ok) / n):9.1f}"
        )
    missing = [r.name for r in rows if not r.scored]
    if missing:
        print(f"never engaged (not scored): {', '.join(missing)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
