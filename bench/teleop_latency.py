"""Teleoperation host latency: per-sample processing (decode → calibrate → filter → law → supervisor → command).

Runs the teleoperation half of `imuarm demo` (part 3) lock-step — a SimCell, the scripted square-and-lift
operator, a TeleopSession through the real DeviceLink and RobotClient code (as imuarm.demo.teleop does) —
and prints p50/p99 of the per-sample latency (target p99 ≤ 100 µs) twice, as the demo does: for the host alone (the
same loop re-run on the session's taped inputs — bytes, clock values, robot states — sending the same commands:
imuarm.demo.tape.rerun_host) and for the lock-step run itself, where the simulator runs between two samples in the same
process and evicts the host's code and data from the caches. Then a per-stage breakdown of the host alone, in a
run of its own (the timers add their own overhead, so that run's latency is printed apart from the clean ones).

    .venv/bin/python bench/teleop_latency.py [--seed 1] [--repeat 1] [--calibration truth|nominal] [--no-stages]
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

import numpy as np

from imuarm.calibration.model import Calibration
from imuarm.demo.cell import make_cell, truth_calibration
from imuarm.demo.teleop import run_teleop
from imuarm.sim.cell import SimCell
from imuarm.teleop.session import TeleopSession

_STAGES = {}  # name → list of µs


def _timed(name, fn):
    acc = _STAGES.setdefault(name, [])

    def wrapper(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc.append((time.perf_counter() - t0) * 1e6)

    return wrapper


def _timed_minus_observers(name, fn, link):
    """As _timed, without the time the link's observers (the recorder) took: the session's clock excludes it too."""
    acc = _STAGES.setdefault(name, [])

    def wrapper(*a, **k):
        obs0, t0 = link.observer_time_s, time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc.append((time.perf_counter() - t0 - (link.observer_time_s - obs0)) * 1e6)

    return wrapper


class _StagedSession(TeleopSession):
    """TeleopSession with its stages wrapped in timers (only for the breakdown run)."""

    def __init__(self, link, robot, calibration, *a, **k):
        super().__init__(link, robot, calibration, *a, **k)
        self._convert = _timed("calibrate (Cal.apply, into the body frame)", self._convert)
        self.filter.update = _timed("filter (Ahrs.update)", self.filter.update)
        self.teleop.law.step_twist = _timed("law (step_twist)", self.teleop.law.step_twist)
        self.teleop.supervisor.step = _timed("supervisor (Supervisor.step)", self.teleop.supervisor.step)
        self.teleop.step = _timed("Teleop.step (law+supervisor+wiring)", self.teleop.step)
        self._process_sample = _timed("_process_sample (cal+mount+filter)", self._process_sample)
        self.link._handle = _timed_minus_observers(
            "decode (DeviceLink._handle, per frame)", self.link._handle, self.link
        )


def _calibration(cell: SimCell, which: str) -> Calibration:
    """nominal: data-sheet scales only (the gyro offsets of a few °/s left in: the attitude drifts);
    truth: the simulator's own error model as a calibration (every term the conversion has, and the board→body
    mount), which is what the demo's full calibration finds to a few ppm: the demo's cost and path."""
    if which == "nominal":
        return Calibration.nominal(mag_part=cell.device.mag_part.name)
    return truth_calibration(cell)


def run(seed: int, staged: bool, which: str) -> tuple[np.ndarray, dict]:
    _STAGES.clear()
    cell = make_cell(seed)  # as `imuarm demo`: base tilt, the handheld on the flange plate
    cal = _calibration(cell, which)
    gc.collect()
    with tempfile.TemporaryDirectory() as d:
        res = run_teleop(cell, cal, Path(d) / "teleop.mcap", rerun_now=False)
    # the breakdown is of the host alone: only the re-run's session is wrapped in timers
    res.rerun(_StagedSession if staged else TeleopSession)
    return res, {k: np.asarray(v) for k, v in _STAGES.items()}


def machine_reference_us(samples: int = 2617) -> float:
    """p50 of a fixed pure-Python loop (~37 µs when the development machine runs at its usual speed): the virtual
    machine's speed changes by up to 2× from minute to minute, and this tells which speed a run had."""

    def work() -> float:
        s = 0.0
        for i in range(700):
            s += i * 0.5
        return s

    times = []
    for _ in range(samples):
        t0 = time.perf_counter()
        work()
        times.append((time.perf_counter() - t0) * 1e6)
    return float(np.percentile(times, 50))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--repeat", type=int, default=1, help="clean runs (the p50/p99 of each is printed)")
    p.add_argument("--calibration", choices=("nominal", "truth"), default="truth")
    p.add_argument("--no-stages", action="store_true")
    args = p.parse_args()
    for r in range(args.repeat):
        ref_us = machine_reference_us()
        res, _ = run(args.seed, False, args.calibration)
        (p50, p99), (h50, h99) = res.latency_us, res.host_latency_us
        print(
            f"run {r + 1} (machine reference {ref_us:.0f} µs, usual 37): the host alone (re-run on the taped "
            f"inputs, same commands): p50 {h50:6.1f} µs   p99 {h99:6.1f} µs   (target p99 ≤ 100 µs)"
        )
        print(
            f"       in the lock-step run, beside the simulator:               p50 {p50:6.1f} µs   p99 {p99:6.1f} µs"
            f"   ({res.samples} samples, {res.commands} commands, path rms {res.path_rms_m * 1e3:.2f} mm, "
            f"interventions {res.interventions})"
        )
    if args.no_stages:
        return 0
    res, stages = run(args.seed, True, args.calibration)
    h50, h99 = res.host_latency_us
    print(
        f"\nper stage, the host alone (a timed re-run: its latency p50 {h50:.1f} µs, p99 {h99:.1f} µs, timers included)"
    )
    print(f"  {'stage':40s} {'calls':>7s} {'p50 µs':>8s} {'p99 µs':>8s} {'mean µs':>8s}")
    for name, a in stages.items():
        if len(a):
            print(f"  {name:40s} {len(a):7d} {np.percentile(a, 50):8.1f} {np.percentile(a, 99):8.1f} {a.mean():8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
