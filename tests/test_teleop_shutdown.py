"""`imuarm teleop`'s way out when a link fails mid-session: every step is still taken and the recording is complete.

The simulated cell serves its real endpoints (pseudo-terminal, TCP) from this process; `imuarm teleop` runs in a
child process with a pseudo-terminal as its keyboard, as an operator's would be. The test reads its screens to
know where the session is, injects the fault through the simulator, and quits with `q`.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest

from imuarm.protocol import controller as cp
from imuarm.protocol import messages as m
from imuarm.protocol.frame import FrameDecoder
from imuarm.record import TOPIC_TX, read_metadata, read_samples
from imuarm.robot import ConnectionLost, RobotClient, RobotError
from imuarm.sim.cell import SimCell
from imuarm.sim.faults import Fault

SCREEN_TIMEOUT_S = 30.0  # the longest wait for a screen the test expects (a loaded 2-core machine)


class Teleop:
    """`imuarm teleop --record` against a served cell, its keyboard a pseudo-terminal and its screens readable."""

    def __init__(self, tmp_path, rt) -> None:
        self.recording = tmp_path / "teleop.mcap"
        cfg = tmp_path / "teleop.yaml"  # the loaded machine's stalls (see test_cli's teleop test)
        cfg.write_text("stale_timeout_s: 0.1\nrobot_state_timeout_s: 1.0\n")
        self._keys, keyboard = os.openpty()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "imuarm.cli",
                "teleop",
                "--port",
                rt.port_path,
                "--robot",
                f"127.0.0.1:{rt.server.port}",
                "--nominal",
                "--engage",
                "--seconds",
                "60",
                "--record",
                str(self.recording),
                "--config",
                str(cfg),
            ],
            stdin=keyboard,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        os.close(keyboard)
        self.line = ""

    def wait_for(self, predicate) -> str:
        """Read the screens until a line satisfies predicate; fail if the session ends or takes too long first."""
        deadline = time.monotonic() + SCREEN_TIMEOUT_S
        while time.monotonic() < deadline:
            self.line = self.proc.stdout.readline()
            if not self.line:
                pytest.fail(f"imuarm teleop ended early: {self.proc.wait()} {self.proc.stderr.read()}")
            if predicate(self.line):
                return self.line
        pytest.fail(f"no such screen within {SCREEN_TIMEOUT_S} s; last line {self.line!r}")

    def quit(self) -> tuple[int, str]:
        os.write(self._keys, b"q")
        _, err = self.proc.communicate(timeout=SCREEN_TIMEOUT_S)
        return self.proc.returncode, err

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        os.close(self._keys)


def _samples_on_screen(line: str) -> int:
    found = re.match(r"link\s+ok (\d+)", line)
    return int(found.group(1)) if found else -1


def _commands_sent(path) -> list[str]:
    """The names of the device commands in a recording's transmitted bytes, in order."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        tx = b"".join(msg.data for _s, _c, msg in make_reader(f).iter_messages(topics=[TOPIC_TX]))
    return [m.MsgType(frame.type).name for frame in FrameDecoder().push(tx)]


@pytest.fixture
def served_cell(tmp_path):
    cell = SimCell.create(seed=4)
    with cell.serve(port=0, monitor_port=0, pty_link=str(tmp_path / "dev")) as rt:
        yield rt


@pytest.fixture
def teleop(tmp_path, served_cell):
    t = Teleop(tmp_path, served_cell)
    yield t
    t.close()


def test_a_dropped_controller_link_still_stops_the_stream_and_finishes_the_recording(served_cell, teleop):
    teleop.wait_for(lambda line: _samples_on_screen(line) >= 100 and "robot ok" in line)
    t_drop = time.monotonic()  # the host clock of the recording's t_host_s (CLOCK_MONOTONIC, one per machine)
    served_cell.server.faults.append(Fault("drop", start_s=served_cell.sim_time()))  # hang up on teleop now
    seen = _samples_on_screen(teleop.wait_for(lambda line: "robot LOST" in line))
    teleop.wait_for(lambda line: _samples_on_screen(line) >= seen + 50)  # the session goes on without the arm
    code, err = teleop.quit()
    # the recording was finished (the recorder's closing metadata is there) and holds the whole session
    assert "imuarm.link_stats" in read_metadata(teleop.recording)
    samples = read_samples(teleop.recording)
    assert len(samples) >= 100 and sum(s.t_host_s > t_drop for s in samples) >= 50
    assert _commands_sent(teleop.recording)[-1] == "STOP_STREAM"  # the stream was stopped before it was closed
    assert code == 2
    assert "controller link" in err and "lost during the session" in err and "Traceback" not in err


def test_a_silent_handheld_still_closes_everything_and_finishes_the_recording(served_cell, teleop):
    # the screen's "ok" counts every intact frame, the ACKs of IDENTIFY and START_STREAM among them
    teleop.wait_for(lambda line: _samples_on_screen(line) >= 105)
    served_cell.cell.device.faults.add(Fault("silence", start_s=served_cell.sim_time()))  # nothing gets through
    code, err = teleop.quit()
    assert "imuarm.link_stats" in read_metadata(teleop.recording)  # the recorder was closed after the failure
    assert len(read_samples(teleop.recording)) >= 100
    assert code == 2
    assert "no reply to STOP_STREAM" in err and "Traceback" not in err  # the first failure, said once


# ---- RobotClient.velocity_stream, the first step of the way out --------------------------------------------------


class _ScriptedLines:
    """A LineTransport that answers each request with reply(seq, command) and records the commands."""

    def __init__(self, reply) -> None:
        self.reply, self.sent, self._out = reply, [], []

    def send(self, line: str) -> None:
        seq, command = line.rstrip("\r\n").split(",")[:2]
        self.sent.append(command)
        self._out.append(self.reply(int(seq), command))

    def recv_line(self, timeout_s: float) -> str | None:
        return self._out.pop(0) if self._out else None

    def now(self) -> float:
        return 0.0

    def close(self) -> None:
        pass


def _lost_on_stop(seq: int, command: str) -> str:
    if command == "STOP":
        raise ConnectionLost("controller closed the connection")
    return cp.format_ok(seq)


def test_leaving_a_velocity_stream_stops_the_arm_also_when_the_block_fails():
    lines = _ScriptedLines(lambda seq, command: cp.format_ok(seq))
    robot = RobotClient(lines)
    with pytest.raises(ZeroDivisionError):
        with robot.velocity_stream():
            robot.vel((0.01, 0.0, 0.0))
            1 / 0
    assert lines.sent == ["VEL", "STOP"]


def test_a_stop_that_cannot_be_sent_ends_the_stream_quietly():
    lines = _ScriptedLines(_lost_on_stop)  # the controller stops the arm itself when its link drops
    with RobotClient(lines).velocity_stream() as robot:
        robot.vel((0.01, 0.0, 0.0))
    assert lines.sent == ["VEL", "STOP"]


def test_a_stop_the_controller_refuses_is_raised():
    def refuse_stop(seq: int, command: str) -> str:
        return cp.format_err(seq, 99, "no") if command == "STOP" else cp.format_ok(seq)

    with pytest.raises(RobotError, match="controller error 99"):
        with RobotClient(_ScriptedLines(refuse_stop)).velocity_stream() as robot:
            robot.vel((0.01, 0.0, 0.0))
