"""The simulator's real-time loops: simulated time from the wall clock × speed, and one serving thread's life cycle.

`PtyDevice`, `RealtimeController` and `RealtimeCell` are each a `RealtimeLoop`: a `step()` that moves bytes and
simulated time once, repeated by `run()` in the caller's thread or by `start()` in a background thread, until
`stop()` (or the end of `run`'s duration), after which `close()` releases the endpoints. Used as a context
manager, the loop runs in the background inside the block and is stopped and closed on leaving it.

`Deadlines` is the schedule of a loop that works in ticks of simulated time (`RealtimeCell`): it says how long to
wait for the next tick, and it reports a tick that starts late instead of letting the loop fall behind in silence.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from abc import ABC, abstractmethod
from typing import Callable

JOIN_TIMEOUT_S = 2.0  # how long stop() waits for a step in progress before it closes the endpoints anyway
LATE_TICK_S = 0.010  # a tick that starts this much wall time after its deadline is late: counted and reported
REPORT_EVERY_S = 1.0  # late ticks are reported on stderr at most this often (errors always); the count is exact


class WallClock:
    """Simulated time running `speed` times as fast as the wall clock, at t0_s when the clock is made.

    wall: the wall clock [s] (time.monotonic; a test passes its own).
    """

    def __init__(self, speed: float = 1.0, t0_s: float = 0.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(float(speed)) and speed > 0):
            raise ValueError(f"speed {speed}: expected a positive factor")
        self.speed = float(speed)
        self.wall = wall
        self._t0_s = float(t0_s)
        self._t0_wall = wall()

    def now(self) -> float:
        """The simulated time now [s]."""
        return self._t0_s + (self.wall() - self._t0_wall) * self.speed

    def wall_s(self, sim_interval_s: float) -> float:
        """How long a simulated interval lasts on the wall clock [s]."""
        return sim_interval_s / self.speed


class RealtimeLoop(ABC):
    """A simulator endpoint served in real time: `step()` again and again, in this thread or a background one."""

    thread_name = "imuarm-sim"

    def __init__(self, speed: float = 1.0, t0_s: float = 0.0, wall: Callable[[], float] = time.monotonic) -> None:
        self.clock = WallClock(speed, t0_s, wall)
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def speed(self) -> float:
        return self.clock.speed

    def sim_time(self) -> float:
        """The simulated time now [s]."""
        return self.clock.now()

    @abstractmethod
    def step(self) -> None:
        """One pass: read what arrived, advance the simulation to sim_time(), send what is due. Waits at most a
        few milliseconds, so that stop() is seen promptly."""

    def close(self) -> None:
        """Release the endpoints (sockets, pseudo-terminal); called by stop() once the loop has ended."""

    def run(self, duration_s: float | None = None) -> None:
        """Serve until stop() (or for duration_s of wall time)."""
        wall = self.clock.wall
        t_end = None if duration_s is None else wall() + duration_s
        while not self._stopping.is_set() and (t_end is None or wall() < t_end):
            self.step()

    def start(self):
        """Serve in a background thread (daemon: it never keeps the process alive); returns self."""
        if self._thread is not None:
            raise RuntimeError(f"{type(self).__name__} is already serving: start() it once")
        self._thread = threading.Thread(target=self.run, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """End the loop (waiting up to JOIN_TIMEOUT_S for the step in progress), then close the endpoints."""
        self._stopping.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=JOIN_TIMEOUT_S)
        self.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class Deadlines:
    """The ticks of a real-time loop: deadlines on a grid of simulated time, t0_s + k·period_s, and the late ones.

    `due(now_s)` says whether the next tick's deadline has come and, if not, how much wall time is left;
    `tick(now_s)` starts the tick: it returns the grid time to advance the simulation to (the last one not after
    now_s: a late loop catches up in one step, and the next deadline stays on the grid) and records how late the
    tick started. A tick `late_s` or more after its deadline is late: `late_ticks` counts it, `worst_late_s`
    keeps the largest lateness, and a line goes to `report` (stderr), at most every REPORT_EVERY_S of wall time
    with the count since the last line (errors on their own such schedule). One `error_s` or more late is an error (`late_errors`; its line says so):
    the loop then cannot keep the deadlines its users rely on (the controller's watchdog, docs/simulator.md).
    """

    def __init__(
        self,
        period_s: float,
        clock: WallClock,
        error_s: float,
        late_s: float = LATE_TICK_S,
        report: Callable[[str], None] | None = None,
        name: str = "imuarm sim",
    ) -> None:
        if not (period_s > 0 and error_s > late_s > 0):
            raise ValueError(
                f"deadlines: need period_s > 0 and error_s > late_s > 0, got {period_s}, {error_s}, {late_s}"
            )
        self.period_s, self.error_s, self.late_s, self.name = float(period_s), float(error_s), float(late_s), name
        self.clock = clock
        self.report = report if report is not None else _stderr
        self._t0_s = clock.now()
        self._k = 1  # the next tick's grid index: its deadline is t0_s + k·period_s
        self.ticks = 0
        self.late_ticks = 0
        self.late_errors = 0
        self.worst_late_s = 0.0
        self.last_late_s = 0.0  # lateness of the latest tick [s of wall time]
        self._unreported = 0
        self._unreported_worst_s = 0.0
        self._last_report_wall = {False: -math.inf, True: -math.inf}  # late lines, error lines

    @property
    def next_deadline_s(self) -> float:
        """The next tick's deadline [s of simulated time]."""
        return self._t0_s + self._k * self.period_s

    def due(self, now_s: float) -> tuple[bool, float]:
        """(the next tick is due at simulated time now_s, wall seconds until its deadline if not)."""
        left = self.next_deadline_s - now_s
        return left <= 0.0, max(self.clock.wall_s(left), 0.0)

    def tick(self, now_s: float) -> float:
        """Start the due tick at simulated time now_s: record its lateness; return the grid time to advance to."""
        late = self.clock.wall_s(max(now_s - self.next_deadline_s, 0.0))
        k = max(self._k, math.floor((now_s - self._t0_s) / self.period_s + 1e-9))
        self._k = k + 1
        self.ticks += 1
        self.last_late_s = late
        if late >= self.late_s:
            self._late(late)
        return self._t0_s + k * self.period_s

    def _late(self, late_s: float) -> None:
        error = late_s >= self.error_s
        self.late_ticks += 1
        self.late_errors += error
        self.worst_late_s = max(self.worst_late_s, late_s)
        self._unreported += 1
        self._unreported_worst_s = max(self._unreported_worst_s, late_s)
        wall = self.clock.wall()
        if wall - self._last_report_wall[error] < REPORT_EVERY_S:
            return
        since = f"{self._unreported} late since the last report, worst {self._unreported_worst_s * 1e3:.0f} ms"
        if error:
            self.report(
                f"{self.name}: error: a tick started {late_s * 1e3:.0f} ms after its deadline, more than "
                f"{self.error_s * 1e3:.0f} ms ({since}): the simulation fell behind the wall clock and read the "
                "host's lines late, so a controller watchdog stop now may be the simulator's fault, not the host's"
            )
        else:
            self.report(f"{self.name}: late tick: {late_s * 1e3:.0f} ms after its deadline ({since})")
        self._last_report_wall[error] = wall
        self._unreported, self._unreported_worst_s = 0, 0.0

    def summary(self) -> str:
        """One line: ticks, late ticks, the worst lateness, errors."""
        return (
            f"{self.ticks} ticks of {self.period_s * 1e3:g} ms, {self.late_ticks} late (≥ {self.late_s * 1e3:.0f} ms), "
            f"worst {self.worst_late_s * 1e3:.1f} ms, {self.late_errors} errors (≥ {self.error_s * 1e3:.0f} ms)"
        )


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)
