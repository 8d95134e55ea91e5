"""Fuzz of the virtual controller's line reader and parser: arbitrary bytes, cut at arbitrary points into the
pieces a peer sends, over the real TCP command port into the program on a lock-step arm.

Asserted for every byte stream: nothing raises out of the endpoint (and no request raised inside the program),
every line ending in LF gets exactly one reply (an accepted WAIT's comes later: the closing MOTOR,OFF answers it),
and a line answered with ERR leaves the arm's commanded motion and the settings as they were.
"""

from __future__ import annotations

import socket

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imuarm.protocol import controller as cp
from imuarm.sim.arm import READY_Q_RAD, ArmSim
from imuarm.sim.controller import TICK_S, ControllerProgram
from imuarm.sim.controller_server import ControllerServer

NUMBERS = [
    "0",
    "1",
    "-1",
    "2.5",
    "50",
    "-45",
    "100",
    "250",
    "251",
    "720",
    "1000",
    "2500",
    ".5",
    "1e3",
    "",
    "-",
    "1.1234567",
]
WORDS = ["ON", "OFF", "LOW", "HIGH", "CP", "START", "STOP", "/R/A/NF", "/X", "²", "\xb3"]
COMMANDS = sorted(cp.ARITY) + ["FLY", "vel", ""]
SEQS = ["1", "2", "999999", "1000000", "0", "007", "", "\xb2", "1" * 40, "-3"]


@st.composite
def request_like(draw) -> bytes:
    """A line that is often nearly a request: a seq, a command word, 0..8 fields, one of the line ends."""
    fields = [draw(st.sampled_from(SEQS)), draw(st.sampled_from(COMMANDS))]
    fields += draw(st.lists(st.sampled_from(NUMBERS + WORDS), max_size=8))
    end = draw(st.sampled_from(["\r\n", "\n", "\r\n", ""]))
    return (",".join(fields) + end).encode("latin-1")


pieces = st.one_of(
    request_like(),
    st.binary(max_size=64),
    st.sampled_from([b"\n", b"\r\n", b"\r", b",", b"\x00", b"\xff\xfe"]),
    st.integers(min_value=900, max_value=70_000).map(lambda n: b"1" * n),  # around 1000 and past the 64 KiB recv
)


def _snapshot(program: ControllerProgram) -> tuple:
    s = program.stream
    return (
        program.state,
        None if s is None else (tuple(s.v_m_s), tuple(s.w_rad_s), s.last_vel_s),
        program.arm.commanded_target().tobytes(),
        program.arm.queue_free(),
        program.settings,
        program.arm.model.tool.tobytes(),
        program._workspace_mm,
        program.greeted,
        program.logging,
    )


class Recorder:
    """Wraps the program's handle_line: each line's ERR replies and the snapshot around it."""

    def __init__(self, program: ControllerProgram) -> None:
        self.program, self.inner, self.violations = program, program.handle_line, []
        program.handle_line = self

    def __call__(self, line: str, t_s: float) -> None:
        before, n = _snapshot(self.program), len(self.program.outbox)
        self.inner(line, t_s)
        seq = cp.request_seq(line)
        errs = [r for r in self.program.outbox[n:] if r.startswith(f"{seq},ERR,")]
        if errs and _snapshot(self.program) != before:
            self.violations.append((line[:80], errs))


def _drain(sock: socket.socket) -> bytes:
    sock.setblocking(False)
    data = b""
    try:
        while chunk := sock.recv(1 << 20):
            data += chunk
    except BlockingIOError:
        pass
    return data


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    greet=st.booleans(),
    parts=st.lists(pieces, max_size=14),
    cuts=st.lists(st.integers(min_value=0, max_value=1 << 20), max_size=12),
)
def test_no_byte_stream_raises_skips_a_reply_or_moves_the_arm_on_a_refused_line(greet, parts, cuts):
    data = (b"1,HELLO,1\r\n2,MOTOR,ON\r\n" if greet else b"") + b"".join(parts)
    bounds = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    arm = ArmSim(q0_rad=READY_Q_RAD)
    program = ControllerProgram(arm)
    recorder = Recorder(program)
    server = ControllerServer(program, port=0, monitor_port=0)
    t = 0.0

    def run(ticks: int) -> None:
        nonlocal t
        for _ in range(ticks):
            t += TICK_S
            arm.advance(t)
            program.step(t)
            server.poll(t)

    try:
        peer = socket.create_connection(("127.0.0.1", server.port), timeout=2.0)
        peer.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # each piece leaves now, lock-step needs it
        run(1)
        received = b""
        for a, b in zip(bounds, bounds[1:]):
            peer.sendall(data[a:b])  # one piece per poll: the reader sees the stream cut here
            run(1)
            received += _drain(peer)
            peer.setblocking(True)
        q_before_closing = arm.state.q_rad.copy()
        closing = b"\n9,HELLO,1\r\n9,MOTOR,OFF\r\n"  # ends a last partial line; MOTOR,OFF answers pending WAITs
        peer.sendall(closing)
        expected = (data + closing).count(b"\n")
        for _ in range(400):
            run(1)
            received += _drain(peer)
            peer.setblocking(True)
            if received.count(b"\n") >= expected:
                break
        run(5)
        received += _drain(peer)
        peer.close()
    finally:
        server.close()
    assert program.internal_errors == 0
    assert not recorder.violations, recorder.violations[:3]
    replies = received.split(b"\r\n")[:-1]
    assert len(replies) == expected, (len(replies), expected, replies[-4:])
    assert replies[-1] == b"9,OK" and all(r.split(b",")[1] in (b"OK", b"ERR") for r in replies)
    if b"HELLO" not in data:  # no connection said HELLO before the closing lines: nothing moved the arm
        np.testing.assert_array_equal(q_before_closing, READY_Q_RAD)
