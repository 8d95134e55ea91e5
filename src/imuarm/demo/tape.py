"""The host alone, re-run: a tape of everything a live teleoperation session received from outside, and its replay.

Used by `imuarm demo` and bench/teleop_latency.py to time the host's per-sample processing without the lock-step
simulator sharing the process, and to check that the re-run sends exactly the same commands.
"""

from __future__ import annotations

import numpy as np

from imuarm.calibration.model import Calibration
from imuarm.device import DeviceLink
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.session import TeleopSession
from imuarm.transport.base import EndOfStream


class Tape:
    """Records what a live session's ticks receive from outside — every read and clock value of the device
    transport, every robot state and its arrival time (or what they raised) — and every command sent, in order.

    ``rerun_host`` feeds the same values, in the same order, to a fresh session: its ticks then take exactly the
    live path and must send exactly the same commands. What it measures is the host's processing alone, without
    the lock-step simulator running between two samples in the same process (whose memory traffic evicts the
    host's code and data from the CPU caches; in a deployment the host waits for the next sample in the kernel).
    """

    def __init__(self, link: DeviceLink) -> None:
        """Tape a fresh link's transport, before its first command (identify, start_stream)."""
        self.events: list = []  # (kind, value, raised)
        self._inside = False  # a taped call's own inner calls (RobotClient.vel → lines.now) are not the session's
        self._taped: list = []
        self.link_settings = {"timeout_s": link.timeout_s, "retries": link.retries, "late_after_s": link.late_after_s}
        self._tape(link.transport, "read", "read")
        self._tape(link.transport, "now", "now")

    def attach_robot(self, robot) -> None:
        """Tape the robot's answers from now on (what a re-run's session asks of the robot)."""
        for obj, name, kind in (
            (robot, "status", "status"),
            (robot.lines, "now", "robot_now"),
            (robot, "vel", "vel"),
            (robot, "stop", "stop"),
        ):
            self._tape(obj, name, kind)

    def _tape(self, obj, name: str, kind: str) -> None:
        setattr(obj, name, self._recording(kind, getattr(obj, name)))
        self._taped.append((obj, name))

    def _recording(self, kind: str, fn):
        def wrapper(*args):
            if self._inside:
                return fn(*args)
            self._inside = True
            try:
                value = fn(*args)
            except Exception as exc:  # ConnectionLost, EndOfStream, ...: the re-run raises it at the same call
                self.events.append((kind, args, exc))
                raise
            finally:
                self._inside = False
            self.events.append((kind, args if kind in ("vel", "stop") else value, None))
            return value

        return wrapper

    def stop(self) -> None:
        for obj, name in self._taped:
            delattr(obj, name)  # the instance attribute goes: the class's method is back


class TapePlayer:
    """The outside world of a re-run, both faces in one: the device transport (read, now, write) and the robot
    (status, vel, stop, lines.now). Hands back the taped values in order; checks each command against the tape."""

    def __init__(self, events: list) -> None:
        self._events, self._i = events, 0
        self.lines = _PlayerLines(self)

    def _next(self, kind: str, args=()):
        if self._i >= len(self._events):
            raise EndOfStream("end of the tape")
        got, value, raised = self._events[self._i]
        if got != kind:
            raise AssertionError(f"re-run diverged at event {self._i}: the live session called {got}, this one {kind}")
        self._i += 1
        if kind in ("vel", "stop") and not (
            len(value) == len(args) and all(np.array_equal(a, b) for a, b in zip(value, args))
        ):
            raise AssertionError(f"re-run sent {kind.upper()} {args} where the live session sent {value}")
        if raised is not None:
            raise raised
        return value

    def read(self, timeout_s: float) -> bytes:
        return self._next("read")

    def now(self) -> float:
        return self._next("now")

    def write(self, data: bytes) -> None:  # identify, start_stream: the device's answers are on the tape already
        pass

    def status(self):
        return self._next("status")

    def vel(self, *args) -> None:
        self._next("vel", args)

    def stop(self, *args) -> None:
        self._next("stop", args)


class _PlayerLines:
    def __init__(self, player: TapePlayer) -> None:
        self._player = player

    def now(self) -> float:
        return self._player._next("robot_now")


def rerun_host(
    tape: Tape,
    calibration: Calibration,
    config: TeleopConfig,
    mode: str,
    model,
    session_cls: type[TeleopSession] = TeleopSession,
) -> TeleopSession:
    """A fresh session (of `session_cls`) fed the tape of a live one until the tape ends; returns it (its stats hold
    the latency). Raises AssertionError if it calls out or sends a command differently at any point (the loop is
    deterministic)."""
    player = TapePlayer(tape.events)
    link = DeviceLink(player, **tape.link_settings)
    link.identify()  # as the live run did, on the same bytes (the device's answers are on the tape)
    link.start_stream()
    session = session_cls(link, player, calibration, config, mode, model=model)
    session.teleop.engage()
    try:
        while True:
            session.tick(0.005)
    except EndOfStream:
        pass
    return session
