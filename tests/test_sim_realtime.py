"""The simulator's real-time loop base (imuarm.sim.realtime): wall-clock × speed time and one thread's life cycle."""

from __future__ import annotations

import threading
import time

import pytest

from imuarm.sim.realtime import RealtimeLoop, WallClock


class _FakeMonotonic:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class _Counting(RealtimeLoop):
    """Counts its steps and closes; the first step sets `stepped` so a test can wait for it without sleeping."""

    def __init__(self, speed: float = 1.0, wall=time.monotonic) -> None:
        super().__init__(speed, wall=wall)
        self.steps, self.closed = 0, 0
        self.stepped = threading.Event()

    def step(self) -> None:
        self.steps += 1
        self.stepped.set()

    def close(self) -> None:
        self.closed += 1


def test_simulated_time_runs_speed_times_the_wall_clock_from_its_start():
    clock = _FakeMonotonic(100.0)
    wc = WallClock(speed=4.0, t0_s=10.0, wall=clock)
    assert wc.now() == 10.0
    clock.t = 102.5
    assert wc.now() == 20.0  # 2.5 wall seconds at 4x, from 10 s
    assert wc.wall_s(2.0) == 0.5


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf")])
def test_a_speed_that_is_not_a_positive_factor_is_refused(speed):
    with pytest.raises(ValueError, match="expected a positive factor"):
        _Counting(speed)


def test_leaving_the_block_stops_the_background_loop_and_closes_it_once():
    with _Counting() as loop:
        assert loop.stepped.wait(5.0)
    assert not loop._thread.is_alive() and loop.closed == 1


def test_a_loop_is_started_once():
    loop = _Counting().start()
    try:
        with pytest.raises(RuntimeError, match="already serving"):
            loop.start()
    finally:
        loop.stop()


def test_run_in_the_callers_thread_ends_after_its_duration_and_leaves_closing_to_stop():
    clock = _FakeMonotonic(0.0)

    class Ticking(_Counting):
        def step(self) -> None:
            super().step()
            clock.t += 0.25  # each step takes a quarter of a wall second

    loop = Ticking(wall=clock)
    loop.run(duration_s=1.0)
    assert loop.steps == 4 and loop.closed == 0
    loop.stop()
    assert loop.closed == 1
