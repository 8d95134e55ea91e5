"""Stale-stream stop: the IMU stream goes silent while the arm streams at a steady speed; how soon is it at rest?

A TeleopSession (seed law, default TeleopConfig, the controller set up as TeleopSession.setup_robot does: Power
High, SPEED 250,5000,5000, WATCHDOG 0.1) drives the virtual C3 of a SimCell. The handheld is held level until the
supervisor engages, then rolled by the angle that commands the target speed along +x (v = roll/90°·250 mm/s) and
held. Once the arm cruises, the device link goes silent (`Fault("silence", t)` on `cell.device.faults`: nothing
gets through, as with a radio out of range). Measured from the last sample the host received:

- STOP: when the supervisor sent STOP (STALE_INPUT, stale_timeout_s = 60 ms, checked on every 5 ms tick);
- rest: when the TCP speed fell below 1 mm/s for good;
- bound: 100 ms + v/decel, with v the streaming speed (the larger of the commanded speed and the TCP speed when
  STOP went out) and decel the controller's SPEED deceleration (5000 mm/s²).

Lock-step (deterministic): rest is read from the arm's own history on a 1 ms grid; the silence starts at several
phases of one period of the controller's velocity segments (T_seg 50 ms + the 10 ms statement start), because what the arm
does at a STOP depends on where in a
segment (or in a CP blend of two) it lands. Real time (`cell.serve()`: the handheld on a pseudo-terminal, the
controller on TCP): the same session over DeviceLink.open and RobotClient.connect, rest read from the monitor port
(`imuarm.robot.Monitor`, 100 Hz MON lines, measured TCP velocity), one run per speed, the simulator and the host
in two processes; its times depend on the machine's load (printed). The column `ctrl after` is the controller's
state and stop reason once the arm stopped: IDLE/CMD is a controlled stop on the host's STOP, IDLE/WATCHDOG one on
the controller's own watchdog (the host was late), ERROR 40/ERROR an arm fault (servo off, an instantaneous halt)
instead of a deceleration.

    .venv/bin/python bench/teleop_stale.py [--speeds 50,100,200,250] [--phases 5] [--no-realtime]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from imuarm.sim.arm import STATEMENT_START_S
from imuarm.sim.cell import SimCell
from imuarm.sim.controller import T_SEG_S
from imuarm.sim.faults import Fault
from imuarm.sim.motion import Hold, Rotate, ScriptedMotion
from imuarm.teleop import Code, State, TeleopConfig
from imuarm.demo.cell import truth_calibration
from imuarm.demo.teleop import START_Q_RAD
from imuarm.teleop.session import TeleopSession

TICK_POLL_S = 0.005  # the host loop's poll per tick (as the demo runs it)
REST_MM_S = 1.0  # "at rest": TCP speed below this
# one period of the controller's velocity segments: T_seg and the statement start (docs/controller-protocol.md §3)
SEGMENT_S = T_SEG_S + STATEMENT_START_S
LEVEL_HOLD_S = 2.0  # held level first: the supervisor engages after the filter has run 1 s and a 0.5 s hold
CRUISE_S = 0.5  # cruising before the silence (plus the phase)
AFTER_S = 0.3  # kept running after the silence (rest comes ≤ 0.2 s after the last sample)
LATE_TICK_S = 0.02  # real time: a host tick gap above this breaks the loop's contract (docs/teleop.md §6)
REALTIME_BUDGET_S = 40.0  # real time: no more repeats once this much wall time has gone


@dataclass
class Run:
    target_mm_s: float
    phase_s: float | None  # lock-step: silence start after the cruise began (mod the segment), None: real time
    v_cmd_mm_s: float  # |v| the supervisor sent at the last sample
    v_stop_mm_s: float  # TCP speed when STOP went out
    t_stop_s: float  # last sample → STOP sent
    t_rest_s: float  # last sample → TCP speed < 1 mm/s for good
    dist_mm: float  # TCP travel from the last sample to rest
    decel_mm_s2: float
    ctrl_after: str  # controller state / stop reason after the stop, e.g. IDLE/CMD or ERROR 40/ERROR
    other: str  # interventions other than WAITING/ENGAGE/STALE_INPUT
    fault: str = ""  # the arm's fault, if it faulted instead of decelerating
    tick_gap_s: float | None = None  # real time: longest host tick gap from 0.2 s before the silence to STOP

    @property
    def bound_s(self) -> float:
        """100 ms + v/decel, v the streaming speed: the larger of the commanded one and the TCP's at STOP."""
        return 0.1 + max(self.v_cmd_mm_s, self.v_stop_mm_s) / self.decel_mm_s2


def config_and_box(p0_m: np.ndarray) -> tuple[TeleopConfig, np.ndarray, np.ndarray]:
    """A roomy supervisor box around the start (the arm travels ≤ 0.4 m along +x), the controller's 20 mm outside."""
    lo, hi = p0_m + np.array([-0.3, -0.3, -0.2]), p0_m + np.array([0.5, 0.3, 0.3])
    cfg = TeleopConfig(workspace_min_m=tuple(lo), workspace_max_m=tuple(hi))
    return cfg, lo - 0.02, hi + 0.02


def tilt_motion(start, t0_s: float, target_mm_s: float, cfg: TeleopConfig) -> ScriptedMotion:
    """Held level, then rolled (body x) to the angle that commands target_mm_s, then held."""
    full = cfg.full_speed_angle_rad
    angle = min(target_mm_s / (cfg.max_speed_m_s * 1e3), 1.0) * full
    if target_mm_s >= cfg.max_speed_m_s * 1e3:
        angle = full + math.radians(5.0)  # saturated, with margin for the filter's error
    rate, ramp = math.radians(180.0), 0.1
    rate = min(rate, angle / ramp)
    segments = [Hold(LEVEL_HOLD_S), Rotate((1.0, 0.0, 0.0), angle, rate, ramp_s=ramp), Hold(60.0)]
    return ScriptedMotion(segments, q0_wxyz=start.q_wxyz, pos0_m=start.pos_earth_m, t0_s=t0_s)


def other_interventions(session: TeleopSession) -> str:
    skip = {"WAITING", "ENGAGE", "STALE_INPUT"}
    return ", ".join(f"{k}×{v}" for k, v in sorted(session.stats.interventions.items()) if k not in skip) or "-"


def controller_after(cell: SimCell) -> str:
    """The controller's state and stop reason, e.g. IDLE/CMD (the host's STOP), IDLE/WATCHDOG, ERROR 40/ERROR."""
    p = cell.program
    return (p.state if p.error == 0 else f"{p.state} {p.error}") + f"/{p.stop_reason}"


def rest_time(t: np.ndarray, speed_mm_s: np.ndarray) -> float:
    """The first time after which the speed stays below REST_MM_S (t sorted)."""
    moving = np.nonzero(speed_mm_s >= REST_MM_S)[0]
    if len(moving) == 0:
        return float(t[0])
    if moving[-1] + 1 >= len(t):
        return float("nan")  # still moving at the end
    return float(t[moving[-1] + 1])


# ------------------------------------------------------------------------------------------------------- lock-step


def lockstep_run(target_mm_s: float, phase_s: float, seed: int = 0) -> Run:
    cell = SimCell.create(seed=seed, q0_rad=START_Q_RAD)  # the demo's teleoperation start pose
    world = cell.world
    robot = cell.robot()
    robot.motor(True)
    p0 = cell.arm.state.tcp_pose[:3, 3].copy()
    cfg, lo, hi = config_and_box(p0)
    motion = tilt_motion(world.device_state(), world.now(), target_mm_s, cfg)
    world.take_in_hand(motion, anchor=False)
    link = cell.device_link()
    link.identify()
    link.start_stream()
    cal = truth_calibration(cell)  # the device's own model: engaging needs a trusted attitude (docs/safety.md §3)
    session = TeleopSession(link, robot, cal, cfg, "seed", model=cell.arm.model)
    session.setup_robot(lo, hi)
    session.teleop.engage()
    t_silence = motion.segment_start_times_s()[2] + CRUISE_S + phase_s
    silenced, t_stop, v_cmd = False, None, float("nan")
    while world.now() < t_silence + AFTER_S:
        if not silenced and world.now() >= t_silence:
            cell.device.faults.add(Fault("silence", world.now()))
            silenced = True
        st = session.tick(TICK_POLL_S)
        if not silenced and st.state is State.ENGAGED:
            v_cmd = float(np.linalg.norm(st.v_out_m_s)) * 1e3
        if silenced and t_stop is None and st.code is Code.STALE_INPUT:
            t_stop = world.now()
    if session.teleop.state is not State.FAULT or t_stop is None:
        raise RuntimeError(
            f"lock-step {target_mm_s} mm/s: the supervisor did not stop on the stale stream "
            f"(state {session.teleop.state})"
        )
    t_last = session.sample_t_s
    arm = cell.arm
    grid = np.arange(t_last, world.now() - 1e-3, 1e-3)
    states = [arm.state_at(t) for t in grid]
    speed = np.array([np.linalg.norm(s.tcp_vel_m_s) for s in states]) * 1e3
    t_rest = rest_time(grid, speed)
    pos = lambda t: arm.state_at(t).tcp_pose[:3, 3]  # noqa: E731
    v_stop = float(np.linalg.norm(arm.state_at(t_stop).tcp_vel_m_s)) * 1e3
    return Run(
        target_mm_s,
        phase_s,
        v_cmd,
        v_stop,
        t_stop - t_last,
        t_rest - t_last,
        float(np.linalg.norm(pos(t_rest) - pos(t_last))) * 1e3,
        cell.program.settings.decel_mm_s2,
        controller_after(cell),
        other_interventions(session),
        cell.arm.state.fault.text if cell.arm.state.fault else "",
    )


# ------------------------------------------------------------------------------------------------------- real time
#
# The simulator (cell.serve(): its loop thread, and this process's main thread, which starts the silence) and the
# host (TeleopSession over DeviceLink.open + RobotClient.connect, and a Monitor reader) run in two processes, as
# `imuarm sim` and `imuarm teleop` do: in one process they would share the GIL, and a stall of one (> 60 ms)
# would trip the very watchdogs under test. Both use the machine's monotonic clock; at speed 1 the controller's
# clock (MON time stamps) is that clock plus a constant the simulator side measures.


class MonitorLog:
    """Reads the monitor port in a thread: (controller time, |v| mm/s, TCP position m) of every MON line."""

    def __init__(self, monitor) -> None:
        self.monitor, self.rows, self._stop = monitor, [], threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-monitor", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                st = self.monitor.read(0.2)
            except Exception:  # noqa: BLE001  (connection closed at the end)
                return
            if st is not None:
                self.rows.append((st.t_s, float(np.linalg.norm(st.tcp_vel_m_s)) * 1e3, tuple(st.tcp_pose[:3, 3])))

    def close(self) -> None:
        self._stop.set()
        self.monitor.close()
        self._thread.join(timeout=1.0)


def host_process(conn) -> None:
    """The host side: one run per ("run", ...) request on the pipe, until ("quit",)."""
    from imuarm import kinematics as kin
    from imuarm.device import DeviceLink
    from imuarm.protocol import messages as msgs
    from imuarm.robot import Monitor, RobotClient

    while True:
        req = conn.recv()
        if req[0] == "quit":
            return
        _, pty_path, port, monitor_port, target_mm_s, cal = req
        try:
            conn.send(
                _host_run(
                    conn, kin, DeviceLink, msgs, Monitor, RobotClient, pty_path, port, monitor_port, target_mm_s, cal
                )
            )
        except Exception as exc:  # noqa: BLE001  (reported by the simulator side)
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


def _host_run(conn, kin, DeviceLink, msgs, Monitor, RobotClient, pty_path, port, monitor_port, target_mm_s, cal):
    link = DeviceLink.open(pty_path, timeout_s=1.0)
    robot = RobotClient.connect(f"127.0.0.1:{port}", timeout_s=5.0)
    monitor = MonitorLog(Monitor.connect(f"127.0.0.1:{monitor_port}", timeout_s=2.0))
    try:
        robot.motor(True)
        cfg, lo, hi = config_and_box(robot.status().tcp_pose[:3, 3])
        info = link.identify()
        conn.send(("ready",))
        _, t_silence_host = conn.recv()  # the simulator tells when (host clock) the silence will start
        link.start_stream()
        session = TeleopSession(link, robot, cal, cfg, "seed", model=kin.C3Model.default())
        session.setup_robot(lo, hi)
        session.teleop.engage()
        t_stop, v_cmd, early, gap, t_prev = None, float("nan"), None, 0.0, time.monotonic()
        while time.monotonic() < t_silence_host + AFTER_S:
            st = session.tick(TICK_POLL_S)
            now = time.monotonic()
            if t_stop is None and now > t_silence_host - 0.2:
                gap = max(gap, now - t_prev)
            t_prev = now
            if now < t_silence_host and st.state is State.ENGAGED:
                v_cmd = float(np.linalg.norm(st.v_out_m_s)) * 1e3
            if t_stop is None and early is None and st.code.value >= Code.STALE_INPUT.value:
                if now < t_silence_host:  # stopped before the silence: by itself (a stall) or a fault
                    early = (
                        f"{target_mm_s:.0f} mm/s: {st.code.name} {t_silence_host - now:.2f} s before the "
                        f"silence ({'; '.join(st.reasons)})"
                    )
                elif st.code is Code.STALE_INPUT:
                    t_stop = now
                else:  # another watchdog acted first (e.g. the host was late for the controller's)
                    early = (
                        f"{target_mm_s:.0f} mm/s: {st.code.name} {now - t_silence_host:.3f} s after the "
                        f"silence, before STALE_INPUT ({'; '.join(st.reasons)})"
                    )
            if early is not None and now > t_silence_host + 0.1:
                break
        time.sleep(0.1)
        state = session.teleop.state.name
        others = other_interventions(session)
        t_last = session.sample_t_s
    finally:
        link.close()
        robot.close()
        monitor.close()
    if early is not None:
        return ("early", early)
    if t_stop is None:
        return ("error", f"{target_mm_s:.0f} mm/s: no STALE_INPUT stop after the silence (state {state})")
    return (
        "done",
        {"t_last": t_last, "t_stop": t_stop, "v_cmd": v_cmd, "others": others, "rows": monitor.rows, "gap": gap},
    )


def realtime_runs(speeds: list[float], seed: int = 0, attempts: int = 3) -> tuple[list[Run], list[str]]:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    conn, child = ctx.Pipe()
    proc = ctx.Process(target=host_process, args=(child,), daemon=True)
    proc.start()
    runs, notes, t0 = [], [], time.monotonic()
    try:
        for target in speeds:
            for attempt in range(attempts):
                last = attempt == attempts - 1 or time.monotonic() - t0 > REALTIME_BUDGET_S
                kind, result, offset, decel, after = _realtime_once(conn, target, seed)
                if kind == "done":
                    if result["gap"] > LATE_TICK_S and not last:
                        notes.append(
                            f"{target:.0f} mm/s: the host loop was late (a {result['gap'] * 1e3:.0f} ms "
                            f"gap between ticks)"
                        )
                        continue
                    runs.append(_realtime_result(target, result, offset, decel, after))
                    break
                notes.append(result)
                if kind != "early" or last:
                    notes.append(f"{target:.0f} mm/s: no run")
                    break
    finally:
        try:
            conn.send(("quit",))
        except OSError:
            pass  # the host process is gone already
        proc.join(timeout=5.0)
    return runs, notes


def _realtime_once(conn, target_mm_s: float, seed: int):
    cell = SimCell.create(seed=seed, q0_rad=START_Q_RAD)  # the demo's teleoperation start pose
    with cell.serve(speed=1.0, port=0, monitor_port=0) as rt:
        # the host calibrates with the device's own model, as in the lock-step run
        conn.send(("run", rt.port_path, rt.server.port, rt.server.monitor_port, target_mm_s, truth_calibration(cell)))
        reply = conn.recv()
        if reply[0] != "ready":
            return reply[0], reply[1], 0.0, 0.0, ""
        cfg = TeleopConfig()
        motion = tilt_motion(cell.world.device_state(), rt.sim_time() + 0.05, target_mm_s, cfg)
        cell.world.take_in_hand(motion, anchor=False)
        t_silence = motion.segment_start_times_s()[2] + CRUISE_S
        offset = rt.sim_time() - time.monotonic()  # controller (sim) clock − host clock
        conn.send(("go", t_silence - offset))
        while rt.sim_time() < t_silence:
            time.sleep(0.0005)
        cell.device.faults.add(Fault("silence", rt.sim_time()))
        # the SPEED deceleration the host set up (once the host's link closes, the controller goes back to its
        # defaults, Power Low's 200 mm/s²: read now, while the session streams)
        decel = cell.program.settings.decel_mm_s2
        kind, result = conn.recv()
        after = controller_after(cell)
        if kind == "done" and cell.arm.state.fault is not None:
            result["fault"] = cell.arm.state.fault.text
        return kind, result, offset, decel, after


def _realtime_result(target_mm_s: float, r: dict, offset: float, decel: float, after: str) -> Run:
    t_last, t_stop = r["t_last"] + offset, r["t_stop"] + offset
    rows = [row for row in r["rows"] if row[0] >= t_last - 0.05]
    t = np.array([row[0] for row in rows])
    speed = np.array([row[1] for row in rows])
    pos = np.array([row[2] for row in rows])
    t_rest = rest_time(t, speed)
    i_last, i_rest = int(np.argmin(np.abs(t - t_last))), int(np.argmin(np.abs(t - t_rest)))
    return Run(
        target_mm_s,
        None,
        r["v_cmd"],
        float(np.interp(t_stop, t, speed)),
        t_stop - t_last,
        t_rest - t_last,
        float(np.linalg.norm(pos[i_rest] - pos[i_last])) * 1e3,
        decel,
        after,
        r["others"],
        r.get("fault", ""),
        r["gap"],
    )


# ------------------------------------------------------------------------------------------------------- report


def print_runs(title: str, runs: list[Run]) -> None:
    print(f"\n{title}")
    print(
        f"{'target':>7s} {'phase':>6s} {'v cmd':>7s} {'v@STOP':>7s} {'STOP':>7s} {'rest':>7s} {'bound':>7s} "
        f"{'ok':>3s} {'travel':>7s} {'gap':>5s}  {'ctrl after':16s} other interventions"
    )
    print(
        f"{'mm/s':>7s} {'ms':>6s} {'mm/s':>7s} {'mm/s':>7s} {'ms':>7s} {'ms':>7s} {'ms':>7s} {'':>3s} {'mm':>7s} "
        f"{'ms':>5s}"
    )
    for r in runs:
        phase = "-" if r.phase_s is None else f"{r.phase_s * 1e3:.0f}"
        gap = "-" if r.tick_gap_s is None else f"{r.tick_gap_s * 1e3:.0f}"
        ok = ("yes" if r.t_rest_s <= r.bound_s + 1e-9 else "NO") if not r.fault else "flt"
        print(
            f"{r.target_mm_s:7.0f} {phase:>6s} {r.v_cmd_mm_s:7.1f} {r.v_stop_mm_s:7.1f} {r.t_stop_s * 1e3:7.1f} "
            f"{r.t_rest_s * 1e3:7.1f} {r.bound_s * 1e3:7.1f} {ok:>3s} {r.dist_mm:7.2f} {gap:>5s}  "
            f"{r.ctrl_after:16s} {r.other}"
        )
    for r in runs:
        if r.fault:
            phase = "" if r.phase_s is None else f", phase {r.phase_s * 1e3:.0f} ms"
            print(
                f"  {r.target_mm_s:.0f} mm/s{phase}: the arm FAULTED during the stop "
                f"(an instantaneous halt, not a deceleration): {r.fault}"
            )


def print_summary(runs: list[Run]) -> None:
    print("\nlock-step summary per speed (over the phases): STOP, rest [ms after the last sample], controlled stops")
    for target in sorted({r.target_mm_s for r in runs}):
        rs = [r for r in runs if r.target_mm_s == target]
        rest = [r.t_rest_s * 1e3 for r in rs]
        bound = max(r.bound_s for r in rs) * 1e3
        stop = [r.t_stop_s * 1e3 for r in rs]
        idle = sum(r.ctrl_after.startswith("IDLE/") for r in rs)
        within = sum(r.t_rest_s <= r.bound_s + 1e-9 for r in rs)
        print(
            f"  {target:5.0f} mm/s: STOP {min(stop):.0f}-{max(stop):.0f} ms, rest {min(rest):.0f}-{max(rest):.0f} ms "
            f"(bound ≤ {bound:.0f} ms), within bound {within}/{len(rs)}, controlled stop (IDLE after) "
            f"{idle}/{len(rs)}"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speeds", default="50,100,200,250", help="target speeds, mm/s (default 50,100,200,250)")
    ap.add_argument(
        "--phases", type=int, default=5, help="lock-step silence phases per speed over one segment period (60 ms)"
    )
    ap.add_argument("--no-realtime", action="store_true", help="lock-step only (no pty/TCP endpoints)")
    ap.add_argument("--seed", type=int, default=0, help="device model seed")
    args = ap.parse_args(argv)
    speeds = [float(s) for s in args.speeds.split(",")]
    phases = [SEGMENT_S * k / args.phases for k in range(args.phases)]
    t0 = time.perf_counter()
    lock = [lockstep_run(v, ph, args.seed) for v in speeds for ph in phases]
    t1 = time.perf_counter()
    print(
        "Stale-stream stop: the IMU link goes silent while the arm streams at a steady speed (seed law, "
        "default TeleopConfig, Power High, SPEED 250,5000,5000, WATCHDOG 0.1, host tick 5 ms); times from the last sample "
        "the host received"
    )
    print_runs(f"lock-step (deterministic; rest from the arm's history, 1 ms grid), {t1 - t0:.0f} s", lock)
    print_summary(lock)
    ok = all(r.t_rest_s <= r.bound_s + 1e-9 for r in lock)
    rt: list[Run] = []
    if not args.no_realtime:
        try:
            rt, notes = realtime_runs(speeds, args.seed)
        except (OSError, EOFError) as exc:
            print(f"\nreal time: skipped ({type(exc).__name__}: {exc})")
        else:
            load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
            print_runs(
                f"real time (cell.serve(): pty + TCP, simulator and host in two processes; rest from the "
                f"monitor port, 10 ms lines), {time.perf_counter() - t1:.0f} s; load average {load} on "
                f"{os.cpu_count()} CPUs",
                rt,
            )
            print(
                f"  gap: the longest host tick gap from 0.2 s before the silence to STOP (the loop should tick every "
                f"≤ {LATE_TICK_S * 1e3:.0f} ms); a run with a longer gap, or stopped by another watchdog, is "
                f"repeated (≤ 3 attempts, {REALTIME_BUDGET_S:.0f} s budget):" + ("" if notes else " none was")
            )
            for note in notes:
                print(f"  not counted: {note}")
            ok = ok and all(r.t_rest_s <= r.bound_s + 1e-9 for r in rt)
    every = lock + rt
    faulted = sum(bool(r.fault) or not r.ctrl_after.startswith("IDLE/") for r in every)
    print(
        f"\nevery run at rest within 100 ms + v/decel: {'yes' if ok else 'NO'}; controlled stops (controller IDLE "
        f"after): {len(every) - faulted}/{len(every)}"
        + (f"; {faulted} ended in an arm fault instead (flt)" if faulted else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
