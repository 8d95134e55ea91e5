"""The simulator's real-time loops: simulated time from the wall clock × speed, and one serving thread's life cycle.

`PtyDevice`, `RealtimeController` and `RealtimeCell` are each a `RealtimeLoop`: a `step()` that moves bytes and
simulated time once, repeated by `run()` in the caller's thread or by `start()` in a background thread, until
`stop()` (or the end of `run`'s duration), after which `close()` releases the endpoints. Used as a context
manager, the loop runs in the background inside the block and is stopped and closed on leaving it.
"""

from __future__ import annotations

import math
import threading
import time
from abc import ABC, abstractmethod
from typing import Callable

JOIN_TIMEOUT_S = 2.0  # how long stop() waits for a step in progress before it closes the endpoints anyway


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
