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


# ---- deadlines: a late tick is reported, not a silent stall ------------------------------------------------------


def _deadlines(clock, lines):
    from imuarm.sim.realtime import Deadlines

    return Deadlines(0.005, WallClock(wall=clock), error_s=0.05, report=lines.append)


def test_a_tick_on_time_waits_for_its_deadline_and_advances_to_the_grid():
    clock, lines = _FakeMonotonic(100.0), []
    d = _deadlines(clock, lines)
    clock.t = 100.003
    due, wait_s = d.due(0.003)
    assert not due and wait_s == pytest.approx(0.002)
    assert d.tick(0.0051) == pytest.approx(0.005)  # 0.1 ms after its deadline: on time
    assert d.next_deadline_s == pytest.approx(0.010)
    assert (d.ticks, d.late_ticks, lines) == (1, 0, [])


def test_a_tick_that_starts_late_is_counted_and_reported_with_its_lateness_and_the_loop_catches_up_on_the_grid():
    clock, lines = _FakeMonotonic(100.0), []
    d = _deadlines(clock, lines)
    clock.t = 100.030
    assert d.tick(0.030) == pytest.approx(0.030)  # deadline 5 ms: 25 ms late; one step to the grid point at now
    assert d.next_deadline_s == pytest.approx(0.035)  # not a burst of the missed ticks
    assert (d.late_ticks, d.late_errors) == (1, 0) and d.worst_late_s == pytest.approx(0.025)
    assert len(lines) == 1 and "late tick: 25 ms after its deadline" in lines[0]


def test_a_tick_later_than_the_error_limit_is_an_error_even_right_after_a_late_report():
    clock, lines = _FakeMonotonic(100.0), []
    d = _deadlines(clock, lines)
    clock.t = 100.030
    d.tick(0.030)
    clock.t = 100.100
    d.tick(0.100)  # deadline 35 ms: 65 ms late, more than the 50 ms limit
    assert (d.late_ticks, d.late_errors) == (2, 1)
    assert len(lines) == 2 and lines[1].startswith("imuarm sim: error: a tick started 65 ms after its deadline")
    clock.t = 100.112
    d.tick(0.112)  # 7 ms late: not late; and late lines wait REPORT_EVERY_S after the last one
    clock.t = 100.130
    d.tick(0.130)  # 15 ms late: counted, its line held back
    assert d.late_ticks == 3 and len(lines) == 2


# ---- the served cell keeps its ticks -----------------------------------------------------------------------------


@pytest.fixture
def stepped_cell():
    """A RealtimeCell on a fake wall clock whose waits are recorded instead of slept."""
    from imuarm.sim.cell import RealtimeCell, SimCell
    from imuarm.sim.controller_server import ControllerServer
    from imuarm.sim.pty_device import PtyDevice

    clock, waits, lines = _FakeMonotonic(50.0), [], []
    cell = SimCell.create(seed=1)
    server = ControllerServer(cell.program, port=0, monitor_port=0)
    rt = RealtimeCell(cell, 1.0, server, PtyDevice(cell.device), wall=clock, sleep=waits.append, report=lines.append)
    yield rt, clock, waits, lines
    rt.stop()


def test_the_served_cell_sleeps_until_a_tick_is_due_and_then_advances_the_world_by_one_tick(stepped_cell):
    rt, clock, waits, _ = stepped_cell
    t0 = rt.cell.world.now()
    clock.t += 0.002
    rt.step()
    assert rt.cell.world.now() == t0 and waits == [pytest.approx(0.003)]
    clock.t += 0.0035
    rt.step()
    assert rt.cell.world.now() == pytest.approx(t0 + 0.005) and rt.deadlines.late_ticks == 0


def test_a_stall_of_the_served_cell_is_reported_and_a_watchdog_stop_in_it_is_called_possibly_the_simulators(
    stepped_cell,
):
    rt, clock, _, lines = stepped_cell
    program, t0 = rt.cell.program, rt.cell.world.now()
    program.handle_line("1,HELLO,1", t0)  # a connection must say HELLO before it moves the arm
    program.handle_line("1,MOTOR,ON", t0)
    program.handle_line("2,WATCHDOG,0.1", t0)
    program.handle_line("3,VEL,50,0,0", t0)
    clock.t += 0.005
    rt.step()
    assert program.state == "STREAMING"
    clock.t += 0.2  # the loop stalls for 200 ms: the host's VEL lines of that time would wait in the socket
    rt.step()
    assert program.stop_reason == "WATCHDOG" and rt.watchdog_stops_late == 1
    assert rt.deadlines.late_errors == 1 and rt.deadlines.worst_late_s == pytest.approx(0.195)  # deadline 10 ms
    assert any("error: a tick started 195 ms after its deadline" in line for line in lines)
    assert any("watchdog stopped the arm" in line and "may be the simulator's" in line for line in lines)
