"""The calibration routine: drives the arm through a plan (RobotClient) while recording the device (DeviceLink).

The same code runs against the real RC180 and handheld, against `imuarm sim` in real time, and lock-step in process
(`SimCell`): it never sleeps, it reads the device's samples while it waits for the arm (so no frame is lost and, in
lock-step, reading is what moves simulated time), and it asks the controller for its state every `poll_s`.

Per segment: move or sweep, wait until the arm is at rest, hold still for the dwell, then fetch the new motion-log
entries (the controller keeps only the last 10 000, 100 s) and a TIME pair, record all of it, report progress.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from imuarm.calibration.plans import Plan, Static, Sweep, ptp_time_s, sweep_time_s
from imuarm.calibration.session import CalibrationError, Samples, SegmentRecord, Session, SessionRecorder
from imuarm.device import DeviceLink
from imuarm.protocol.messages import fields as message_fields
from imuarm.robot import RobotClient, RobotError

POLL_S = 0.1  # how often the arm's state is asked while it moves
LOGGET_CHUNK = 12  # entries per LOGGET (the protocol's maximum)
DRAIN_EVERY = 8  # LOGGET requests between two reads of the device link
SAME_JOINTS_RAD = 1e-6  # a static pose this close to where the arm is needs no move
WAIT_MARGIN_S = 10.0  # an arm motion may take this much longer than planned before the routine gives up


@dataclass(frozen=True)
class Progress:
    """Reported after each segment: which one (0-based index of `total`), and the time spent and left."""

    index: int
    total: int
    name: str
    kind: str
    elapsed_s: float
    remaining_s: float

    def text(self) -> str:
        return (
            f"[{self.index + 1:3d}/{self.total}] {self.kind:6s} {self.name:32s} "
            f"{self.elapsed_s:6.1f} s done, about {self.remaining_s:5.0f} s left"
        )


ProgressCallback = Callable[[Progress], None]


class _Run:
    """State of one routine run: the clients, what has been collected, and the recorder."""

    def __init__(self, robot: RobotClient, link: DeviceLink, plan: Plan, recorder, progress):
        self.robot, self.link, self.plan = robot, link, plan
        self.out = SessionRecorder(recorder)
        self.progress = progress
        self.samples: list = []
        self.log_t: list = []
        self.log_q: list = []
        self.log_next = 0
        self.pairs: list = []
        self.records: list = []
        self.q_cmd: np.ndarray | None = None
        self.device: dict = {}
        self.samples_written = 0

    def flush_samples(self) -> None:
        """Record the samples collected since the last flush (as one array chunk)."""
        self.out.samples(self.now(), self.samples_written, self.samples[self.samples_written :])
        self.samples_written = len(self.samples)

    def now(self) -> float:
        return self.link.transport.now()

    # ---- device ------------------------------------------------------------------------------------------------

    def collect(self, duration_s: float) -> None:
        """Read samples for duration_s of host time (in lock-step: advance the world by that much)."""
        self.samples.extend(self.link.samples(duration_s=duration_s))

    def drain(self) -> None:
        """Take in what has arrived without waiting (between controller requests)."""
        self.link.poll(0.0)
        self.samples.extend(self.link.pending())

    # ---- arm ---------------------------------------------------------------------------------------------------

    def wait_idle(self, expected_s: float, what: str) -> None:
        """Read the device while the arm moves; raise CalibrationError if it faults or takes far too long."""
        t_end = self.now() + expected_s + WAIT_MARGIN_S
        while True:
            self.collect(POLL_S)
            st = self.robot.status()
            if st.state == "IDLE":
                return
            if st.state in ("ERROR", "OFF"):
                raise CalibrationError(
                    f"the arm stopped during {what}: state {st.state}, error {st.error}, stop "
                    f"reason {st.stop_reason}; clear the cause, RESET, and run the calibration "
                    "again"
                )
            if self.now() > t_end:
                self.robot.stop()
                raise CalibrationError(
                    f"{what} took over {expected_s + WAIT_MARGIN_S:.0f} s (expected "
                    f"{expected_s:.1f} s): the arm was stopped; check the controller"
                )

    def fetch_log(self) -> None:
        """Fetch the motion-log entries logged since the last fetch."""
        first, t_rows, q_rows = self.log_next, [], []
        for k in range(10**6):
            try:
                v = self.robot.request("LOGGET", self.log_next, LOGGET_CHUNK)
            except RobotError as exc:
                if exc.code == 13:
                    raise CalibrationError(
                        "the controller's motion log overflowed (entries lost before they were "
                        "fetched): a segment lasted more than 100 s; shorten the plan's "
                        "segments"
                    ) from None
                raise
            total, count = int(v[0]), int(v[1])
            for i in range(count):
                row = [float(x) for x in v[2 + 7 * i : 9 + 7 * i]]
                t_rows.append(row[0])
                q_rows.append(np.radians(row[1:]))
            self.log_next += count
            if count == 0 or self.log_next >= total:
                break
            if k % DRAIN_EVERY == DRAIN_EVERY - 1:
                self.drain()
        q = np.array(q_rows, dtype=float).reshape(-1, 6)
        self.log_t += t_rows
        self.log_q += list(q)
        self.out.log_chunk(self.now(), first, np.array(t_rows), q)

    def time_pair(self) -> None:
        before = self.now()
        ctrl = self.robot.time()
        pair = (before, ctrl, self.now())
        self.pairs.append(pair)
        self.out.time_pair(pair[2], pair)


def _setup(run: _Run) -> None:
    """Device at the plan's rate and streaming; arm on, Power Low, tool 0, SPEEDJ, motion log started."""
    link, robot, plan = run.link, run.robot, run.plan
    info = link.identify()
    if info.streaming:
        link.stop_stream()
    link.set_rate(plan.rate_hz)
    info = link.identify()
    robot.motor(True)
    robot.power(False)
    robot.tool((0.0, 0.0, 0.0))
    robot.speed_joints(plan.speedj_pct, plan.speedj_pct, plan.speedj_pct)
    run.q_cmd = robot.status().q_rad
    t = run.now()
    run.out.plan(t, plan)
    run.out.device(
        t,
        {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in message_fields(info).items()},
        list(robot.info),
    )
    run.device = message_fields(info)
    robot.log_start()
    link.start_stream()
    run.time_pair()


def _static(run: _Run, i: int, seg: Static) -> None:
    target = np.asarray(seg.q_rad, dtype=float)
    if np.max(np.abs(target - run.q_cmd)) > SAME_JOINTS_RAD:
        run.robot.go_joints(target)
        run.wait_idle(ptp_time_s(run.q_cmd, target, run.plan.speedj_pct), f"the move to pose {i} ({seg.name})")
        run.q_cmd = target
    run.collect(seg.dwell_s)


def _sweep(run: _Run, i: int, seg: Sweep) -> tuple:
    start = np.asarray(seg.q_start_rad, dtype=float)
    if np.max(np.abs(start - run.q_cmd)) > SAME_JOINTS_RAD:
        run.robot.go_joints(start)
        run.wait_idle(ptp_time_s(run.q_cmd, start, run.plan.speedj_pct), f"the move to the start of sweep {i}")
    window = run.robot.sweep(seg.joint, seg.rate_rad_s, seg.angle_rad)
    run.wait_idle(sweep_time_s(seg, run.plan.speedj_pct), f"sweep {i} ({seg.name})")
    run.q_cmd = np.asarray(seg.q_end_rad, dtype=float)
    return window


def run_plan(
    robot: RobotClient, link: DeviceLink, plan: Plan, recorder=None, progress: ProgressCallback | None = None
) -> Session:
    """Execute `plan` and return the Session; `recorder` (an imuarm.record.Recorder attached to `link`) also gets
    the plan, motion log, clock pairs and segment records. The arm is left at rest at the plan's last pose."""
    run = _Run(robot, link, plan, recorder, progress)
    _setup(run)
    t0 = run.now()
    remaining = plan.duration_estimate_s(run.q_cmd)
    total = len(plan.segments)
    for i, seg in enumerate(plan.segments):
        t_start = run.now()
        q_before = run.q_cmd
        window = _static(run, i, seg) if isinstance(seg, Static) else _sweep(run, i, seg)
        run.fetch_log()
        run.time_pair()
        rec = SegmentRecord(
            i, seg.name, seg.kind, t_start, run.now(), None if window is None else (float(window[0]), float(window[1]))
        )
        run.records.append(rec)
        run.out.segment(run.now(), rec)
        run.flush_samples()
        remaining = max(0.0, remaining - _planned_s(plan, seg, q_before))
        if progress is not None:
            progress(Progress(i, total, seg.name, seg.kind, run.now() - t0, remaining))
    link.stop_stream()
    robot.log_stop()
    run.fetch_log()
    run.drain()
    run.flush_samples()
    return Session(
        plan=plan,
        samples=Samples.from_list(run.samples),
        log_t_s=np.array(run.log_t, dtype=float),
        log_q_rad=np.array(run.log_q, dtype=float).reshape(-1, 6),
        segments=run.records,
        time_pairs=np.array(run.pairs, dtype=float).reshape(-1, 3),
        device={k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in run.device.items()},
        robot=list(robot.info),
    )


def _planned_s(plan: Plan, seg, q_before) -> float:
    if isinstance(seg, Static):
        return ptp_time_s(q_before, seg.q_rad, plan.speedj_pct) + seg.dwell_s
    return ptp_time_s(q_before, seg.q_start_rad, plan.speedj_pct) + sweep_time_s(seg, plan.speedj_pct)


def print_progress(p: Progress) -> None:
    """A ProgressCallback for terminals: one line per segment."""
    print(p.text(), flush=True)


__all__ = ["Progress", "ProgressCallback", "run_plan", "print_progress"]
