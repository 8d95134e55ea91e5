"""`imuarm teleop` against the simulated cell in real time: does the arm stream without a spurious stop, and how
soon does it stop when the IMU stream goes silent?

The simulator is this process: the cell served on its real endpoints (`cell.serve()`, the loop `imuarm sim`
runs, in this process's main thread), with the virtual hand scripted through the sim's Python API (`imuarm sim`
has no option for that). The host is `imuarm teleop --engage` in a child process, exactly as an operator runs it.
What the controller received is read on the simulator's side (when each VEL and STOP line was read, every stop
and its reason), the loop's late ticks from its `Deadlines`, the host's samples from its recording.

The hand lies level on the table until the supervisor has engaged (the controller reads its first VEL: VEL 0,
the heartbeat), and starts its script LEVEL_S later.

- **stream** (`--seconds`, default 60): once engaged, the hand is rolled to
  ±ROLL_DEG and back, the sense reversed every REVERSE_S, so the arm streams along ±x and reverses direction
  (a CP blend cannot reverse: each reversal decelerates to rest). Reported: the gaps between the VEL lines the
  controller read (p50, p99, max; they come at the simulator's 5 ms ticks), the controller's stops by reason
  (every WATCHDOG stop is spurious: the host is alive), the loop's late ticks, the teleop's own late control
  steps (its last screen), and the supervisor's faults.
- **stale** (`--speeds`, default 100,250; one run each): the hand rolled to the angle that commands the target
  speed along +x; after CRUISE_S of cruise the device link goes silent. Times from the last sample the host
  received (its recording's arrival time, the host clock = this machine's monotonic clock): STOP (the host's
  STOP line read by the controller) and rest (the TCP speed below 1 mm/s for good, from the arm's state at every
  tick), and the TCP travel from the last sample to rest; bound 100 ms + v/decel.

    .venv/bin/python bench/teleop_realtime.py [--seconds 60] [--speeds 100,250] [--no-stale]

The machine's load average is printed with the figures: the simulator and the host share the machine with
whatever else runs.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from imuarm.record import read_samples
from imuarm.sim.cell import SimCell
from imuarm.sim.faults import Fault
from imuarm.sim.motion import Hold, Rotate, ScriptedMotion
from imuarm.teleop import TeleopConfig

ROLL_DEG = 20.0  # stream: the roll that drives x (55 mm/s with the seed law's 250 mm/s at 90°)
REVERSE_S = 1.0  # stream: how long each sense is held
LEVEL_S = 0.5  # held level after the engage (the first VEL the controller reads), before the hand moves
CRUISE_S = 1.0  # stale: cruising before the silence
AFTER_S = 0.6  # stale: the simulator keeps serving this long after the silence
REST_MM_S = 1.0


class Controller:
    """What the controller program read and did, seen from the simulator's side (wall clock, time.monotonic)."""

    def __init__(self, cell: SimCell) -> None:
        program = cell.program
        self.vel_wall, self.stop_wall, self.stops = [], [], []
        handle, stop = program.handle_line, program._stop

        def handle_line(line: str, t_s: float) -> None:
            command = line.split(",")[1].strip() if line.count(",") else ""
            if command == "VEL":
                self.vel_wall.append(time.monotonic())
            elif command == "STOP":
                self.stop_wall.append(time.monotonic())
            handle(line, t_s)

        def record_stop(reason: str, t_s: float) -> None:
            self.stops.append((t_s, reason))
            stop(reason, t_s)

        program.handle_line, program._stop = handle_line, record_stop

    def gaps_ms(self, after_wall: float) -> np.ndarray:
        t = np.array([x for x in self.vel_wall if x >= after_wall])
        return np.diff(t) * 1e3 if len(t) > 1 else np.zeros(0)


class Keyboard:
    """A pseudo-terminal as the teleop child's keyboard, as an operator's would be: `press("q")` quits it."""

    def __init__(self) -> None:
        self.fd, self.child_fd = os.openpty()

    def press(self, key: str) -> None:
        os.write(self.fd, key.encode())

    def close(self) -> None:
        for fd in (self.fd, self.child_fd):
            try:
                os.close(fd)
            except OSError:
                pass


def calibration_file(cell: SimCell, tmp: Path, name: str) -> Path:
    """The cell's own device model as a calibration file for the teleop child (engaging needs an attitude the filter
    trusts: docs/safety.md §3). Written before the cell is served: the loop's first deadline starts then."""
    from imuarm.calibration import file as calfile
    from imuarm.demo.cell import truth_calibration

    path = tmp / f"{name}-calibration.yaml"
    calfile.save(truth_calibration(cell), path)
    return path


def teleop_child(
    rt, tmp: Path, seconds: float, name: str, keyboard=None, cal: Path | None = None
) -> tuple[subprocess.Popen, Path, Path]:
    """`imuarm teleop --engage --calibration cal` as a child on the served cell."""
    rec, screens = tmp / f"{name}.mcap", tmp / f"{name}.screens"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "imuarm.cli",
            "teleop",
            "--port",
            rt.port_path,
            "--robot",
            f"127.0.0.1:{rt.server.port}",
            "--calibration",
            str(cal),
            "--engage",
            "--seconds",
            f"{seconds}",
            "--record",
            str(rec),
        ],
        stdin=subprocess.DEVNULL if keyboard is None else keyboard.child_fd,
        stdout=open(screens, "w"),  # noqa: SIM115  (the child holds it; closed with the process)
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, rec, screens


def serve_until(rt, proc: subprocess.Popen, on_step=None, limit_s: float = 600.0) -> None:
    """Run the simulator's loop in this thread until the teleop child exits (or limit_s)."""
    t_end = time.monotonic() + limit_s
    while proc.poll() is None and time.monotonic() < t_end:
        rt.step()
        if on_step is not None:
            on_step()
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def last_screen(path: Path) -> str:
    screens = path.read_text().split("\x1b[H\x1b[J")
    return screens[-1] if screens else ""


def screen_line(screen: str, head: str) -> str:
    return next((line for line in screen.splitlines() if line.startswith(head)), f"{head} -")


def when_engaged(cell: SimCell, ctrl: Controller, make_motion):
    """An on_step for serve_until: once the controller read the first VEL, give the hand make_motion(start, t0)."""
    given = []

    def on_step() -> None:
        if not given and ctrl.vel_wall:
            motion = make_motion(cell.world.device_state(), cell.world.now())
            cell.world.take_in_hand(motion, anchor=False)
            given.append((motion, time.monotonic()))

    return on_step, given


def reversing_roll(start, t0_s: float, seconds: float) -> ScriptedMotion:
    roll, rate, ramp = math.radians(ROLL_DEG), math.radians(120.0), 0.15
    segs = [Hold(LEVEL_S), Rotate((1, 0, 0), roll, rate, ramp_s=ramp), Hold(REVERSE_S)]
    for k in range(int(seconds / REVERSE_S) + 2):
        segs += [Rotate((1, 0, 0), -2 * roll if k % 2 == 0 else 2 * roll, rate, ramp_s=ramp), Hold(REVERSE_S)]
    return ScriptedMotion(segs, q0_wxyz=start.q_wxyz, pos0_m=start.pos_earth_m, t0_s=t0_s)


def stream_run(seconds: float, seed: int, tmp: Path) -> dict:
    cell = SimCell.create(seed=seed)
    ctrl = Controller(cell)
    cal = calibration_file(cell, tmp, "stream")
    rt = cell.serve(port=0, monitor_port=0, pty_link=str(tmp / "dev-stream"))
    try:
        on_step, given = when_engaged(cell, ctrl, lambda start, t0: reversing_roll(start, t0, seconds))
        keys = Keyboard()
        proc, rec, screens = teleop_child(rt, tmp, seconds + 30.0, "stream", keys, cal)  # quit by key after the script
        t_end = [None]

        def step() -> None:
            on_step()
            if given and t_end[0] is None:
                t_end[0] = given[0][1] + LEVEL_S + seconds
            if t_end[0] is not None and time.monotonic() > t_end[0]:
                keys.press("q")
                t_end[0] = math.inf

        serve_until(rt, proc, step)
        err = proc.stderr.read()
    finally:
        rt.stop()
        keys.close()
    gaps = ctrl.gaps_ms(given[0][1] if given else math.inf)
    screen = last_screen(screens)
    return {
        "rc": proc.returncode,
        "stderr": err.strip(),
        "gaps": gaps,
        "stops": ctrl.stops,
        "deadlines": rt.deadlines,
        "watchdog_late": rt.watchdog_stops_late,
        "state": screen_line(screen, "state"),
        "loop": screen_line(screen, "loop"),
        "samples": len(read_samples(rec)) if rec.exists() else 0,
        "reversals": int(seconds / REVERSE_S),
        "engaged": bool(given),
    }


def stale_run(target_mm_s: float, seed: int, tmp: Path) -> dict:
    cfg = TeleopConfig()
    cell = SimCell.create(seed=seed)
    ctrl = Controller(cell)
    cal = calibration_file(cell, tmp, f"stale-{target_mm_s:.0f}")
    rt = cell.serve(port=0, monitor_port=0, pty_link=str(tmp / f"dev-{target_mm_s:.0f}"))
    rows = []  # (wall, |v| mm/s, TCP position m, simulated time) at every tick around the silence
    angle = min(target_mm_s / (cfg.max_speed_m_s * 1e3), 1.0) * cfg.full_speed_angle_rad
    if target_mm_s >= cfg.max_speed_m_s * 1e3:
        angle = cfg.full_speed_angle_rad + math.radians(5.0)  # saturated, with margin for the filter's error
    rate, ramp = min(math.radians(180.0), angle / 0.1), 0.1

    def tilt(start, t0):
        segs = [Hold(LEVEL_S), Rotate((1.0, 0.0, 0.0), angle, rate, ramp_s=ramp), Hold(60.0)]
        return ScriptedMotion(segs, q0_wxyz=start.q_wxyz, pos0_m=start.pos_earth_m, t0_s=t0)

    keys = Keyboard()
    try:
        on_engaged, given = when_engaged(cell, ctrl, tilt)
        offset = rt.sim_time() - time.monotonic()  # simulated − wall (speed 1)
        proc, rec, screens = teleop_child(rt, tmp, 120.0, "stale", keys, cal)
        state = {"t_silence": math.inf, "silenced": False, "quit": False}

        def on_step() -> None:
            on_engaged()
            now = cell.world.now()
            if given and state["t_silence"] == math.inf:
                state["t_silence"] = given[0][0].segment_start_times_s()[2] + CRUISE_S
            t_silence = state["t_silence"]
            if not state["silenced"] and now >= t_silence:
                cell.device.faults.add(Fault("silence", now))
                state["silenced"] = True
            if t_silence - 0.3 <= now <= t_silence + AFTER_S and (not rows or rows[-1][3] != now):
                s = cell.arm.state
                rows.append((now - offset, float(np.linalg.norm(s.tcp_vel_m_s)) * 1e3, s.tcp_pose[:3, 3].copy(), now))
            if now > t_silence + AFTER_S and not state["quit"]:
                keys.press("q")
                state["quit"] = True

        serve_until(rt, proc, on_step)
    finally:
        rt.stop()
        keys.close()
    samples = read_samples(rec)
    t_last = max(s.t_host_s for s in samples)
    t = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    moving = np.nonzero(v >= REST_MM_S)[0]
    t_rest = float(t[moving[-1] + 1]) if len(moving) and moving[-1] + 1 < len(t) else float("nan")
    stops_after = [x for x in ctrl.stop_wall if x > t_last]
    t_stop = stops_after[0] if stops_after else float("nan")
    i_last, i_rest = int(np.argmin(np.abs(t - t_last))), int(np.argmin(np.abs(t - t_rest)))
    v_stop = float(np.interp(t_stop, t, v)) if stops_after else float("nan")
    v_before = float(np.max(v[(t > t_last - 0.2) & (t <= t_last)])) if len(t) else float("nan")
    decel = cell.program.settings.decel_mm_s2
    return {
        "target": target_mm_s,
        "v": max(v_before, v_stop),
        "stop_ms": (t_stop - t_last) * 1e3,
        "rest_ms": (t_rest - t_last) * 1e3,
        "travel_mm": float(np.linalg.norm(rows[i_rest][2] - rows[i_last][2])) * 1e3,
        "bound_ms": (0.1 + max(v_before, v_stop) / decel) * 1e3,
        "reasons": [r for _, r in ctrl.stops],
        "deadlines": rt.deadlines,
        "state": screen_line(last_screen(screens), "state"),
    }


def load() -> str:
    return ", ".join(f"{x:.1f}" for x in os.getloadavg()) + f" on {os.cpu_count()} CPUs"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="stream: seconds of streaming (default 60)")
    ap.add_argument("--speeds", default="100,250", help="stale: target speeds, mm/s (default 100,250)")
    ap.add_argument("--no-stale", action="store_true", help="the stream run only")
    ap.add_argument("--seed", type=int, default=4, help="device model seed")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="imuarm-bench-rt-") as d:
        tmp = Path(d)
        load0 = load()
        r = stream_run(args.seconds, args.seed, tmp)
        print(
            f"stream: `imuarm teleop --engage` against the served cell for {args.seconds:.0f} s, the hand rolled "
            f"±{ROLL_DEG:.0f}° and reversed every {REVERSE_S:.0f} s ({r['reversals']} reversals); load average "
            f"{load0} at the start, {load()} at the end"
        )
        g = r["gaps"]
        if len(g):
            print(
                f"  VEL gaps at the controller: {len(g)} gaps, p50 {np.percentile(g, 50):.1f} ms, p99 "
                f"{np.percentile(g, 99):.1f} ms, max {g.max():.1f} ms (read at the simulator's 5 ms ticks)"
            )
        reasons = [reason for _, reason in r["stops"]]
        print(
            f"  controller stops: {len(reasons)} "
            + (f"({', '.join(f'{k} ×{reasons.count(k)}' for k in sorted(set(reasons)))})" if reasons else "")
            + f"; WATCHDOG stops: {reasons.count('WATCHDOG')} (in a late tick: {r['watchdog_late']})"
        )
        print(f"  simulator loop: {r['deadlines'].summary()}")
        print(f"  teleop: exit {r['rc']}, {r['samples']} samples recorded; {r['loop'].strip()}; {r['state'].strip()}")
        if r["stderr"]:
            print("  teleop stderr: " + r["stderr"].replace("\n", " | "))
        if not args.no_stale:
            print(f"\nstale: the IMU link goes silent while the arm streams along +x; load average {load()}")
            print(
                f"{'target':>7s} {'v':>7s} {'STOP':>7s} {'rest':>7s} {'bound':>7s} {'travel':>7s}  "
                "late ticks (worst)   stops   supervisor"
            )
            print(f"{'mm/s':>7s} {'mm/s':>7s} {'ms':>7s} {'ms':>7s} {'ms':>7s} {'mm':>7s}")
            for speed in [float(x) for x in args.speeds.split(",")]:
                s = stale_run(speed, args.seed, tmp)
                dl = s["deadlines"]
                print(
                    f"{s['target']:7.0f} {s['v']:7.1f} {s['stop_ms']:7.1f} {s['rest_ms']:7.1f} {s['bound_ms']:7.1f} "
                    f"{s['travel_mm']:7.1f}  {dl.late_ticks:4d} ({dl.worst_late_s * 1e3:5.1f} ms)   "
                    f"{','.join(s['reasons']) or '-'}   {s['state'].split('  ')[-1].strip()}"
                )
            print(f"  load average {load()} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
