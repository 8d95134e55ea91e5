"""The virtual controller's TCP endpoints: the command port and the monitor port, polled by a real-time loop."""

from __future__ import annotations

import errno
import selectors
import socket
import sys
import time
from collections import Counter

from imuarm.protocol import controller as cp
from imuarm.sim.controller import LOG_PERIOD_S, ControllerProgram
from imuarm.sim.realtime import RealtimeLoop

# What the reader hands the program in place of an over-long line: longer than any line, so refused as malformed.
_OVERLONG = b"\x00" * (cp.MAX_LINE + 1)
MONITOR_BACKLOG_BYTES = 64 * 1024  # an observer this far behind is dropped rather than allowed to delay others
REPLY_BACKLOG_BYTES = 64 * 1024  # a command client that reads no replies is dropped (a LINK stop) past this
MONITOR_OBSERVERS_MAX = 8  # observers served at once; a further one is accepted and closed at once
COMMAND_LISTEN_BACKLOG = 4  # connections the kernel queues before accept(): the client, and a few to turn away
MONITOR_LISTEN_BACKLOG = MONITOR_OBSERVERS_MAX
RECV_BYTES = 65536


class ControllerServer:
    """Serves a ControllerProgram on TCP: one command client at a time, up to 8 monitor observers.

    Binds 127.0.0.1 unless told otherwise; port 0 picks a free port (see `.port`, `.monitor_port`).
    Nothing here moves the arm: `poll(t_s)` moves bytes and lines between the sockets and the program.
    No peer can end it: every failure of one connection (accept, recv, send: EMFILE, ECONNRESET, ...) is
    counted in `.peer_errors`, logged once per kind on stderr, and costs that connection only.
    """

    def __init__(
        self,
        program: ControllerProgram,
        host: str = "127.0.0.1",
        port: int = cp.COMMAND_PORT,
        monitor_port: int = cp.MONITOR_PORT,
    ) -> None:
        self.program = program
        self._sel = selectors.DefaultSelector()
        self._cmd_listener = self._listen(host, port, "command", COMMAND_LISTEN_BACKLOG)
        self._mon_listener = self._listen(host, monitor_port, "monitor", MONITOR_LISTEN_BACKLOG)
        self.port = self._cmd_listener.getsockname()[1]
        self.monitor_port = self._mon_listener.getsockname()[1]
        self.host = host
        self._client: socket.socket | None = None
        self._rx = b""
        self._tx = bytearray()
        self._discarding = False  # inside an over-long line: drop bytes up to and including its newline
        self._accepting = True  # the command listener is registered (not while the arm settles after a lost link)
        self._observers: dict[socket.socket, bytearray] = {}
        self._next_mon_s = 0.0
        self.faults: list = []  # imuarm.sim.faults.Fault with kind 'drop' (hang up at start_s) or 'silence'
        self.drops = 0
        self.peer_errors: Counter = Counter()

    def _listen(self, host: str, port: int, role: str, backlog: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise OSError(
                f"cannot serve the {role} port on {host}:{port}: {exc.strerror}; "
                "is another controller running? choose another port"
            ) from None
        sock.listen(backlog)
        sock.setblocking(False)
        self._sel.register(sock, selectors.EVENT_READ, role)
        return sock

    def _peer_error(self, kind: str, exc: BaseException | str) -> None:
        """Count a connection's failure; the first of each kind is logged."""
        self.peer_errors[kind] += 1
        if self.peer_errors[kind] == 1:
            print(
                f"imuarm controller: {kind}: {exc} (the connection is dropped; later ones are counted)", file=sys.stderr
            )

    def _silenced(self, t_s: float) -> bool:
        """A scheduled network stall: nothing moves on the command connection (the watchdog sees no VEL)."""
        return any(f.kind == "silence" and f.start_s <= t_s < f.end_s for f in self.faults)

    def _apply_drops(self, t_s: float) -> None:
        for f in [f for f in self.faults if f.kind == "drop" and f.start_s <= t_s]:
            self.faults.remove(f)
            if self._client is not None:
                self.drops += 1
                self._drop_client(t_s)

    def poll(self, t_s: float, timeout_s: float = 0.0) -> None:
        """Accept, read and execute requests, send replies and monitor lines, all at controller time t_s."""
        self._apply_drops(t_s)
        self._sync_accepting()
        if self._silenced(t_s):
            time.sleep(timeout_s)
            self._send_monitor(t_s)
            return
        for key, _ in self._sel.select(timeout_s):
            if key.data == "command":
                self._accept_command(t_s)
            elif key.data == "monitor":
                self._accept_monitor()
            elif key.data == "client" and self._client is not None:
                self._read_client(t_s)
        self._flush_replies(t_s)
        self._send_monitor(t_s)

    def _sync_accepting(self) -> None:
        """After a lost link no new command client is accepted until the arm is at rest in Power Low (as SPEL+)."""
        want = not self.program.link_settling
        if want and not self._accepting:
            self._sel.register(self._cmd_listener, selectors.EVENT_READ, "command")
        elif self._accepting and not want:
            self._sel.unregister(self._cmd_listener)
        self._accepting = want

    def _accept(self, listener: socket.socket, role: str) -> socket.socket | None:
        try:
            conn, _ = listener.accept()
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:  # EMFILE, ENFILE, ENOBUFS, ECONNABORTED: the peer waits, or is gone
            self._peer_error(f"{role} accept failed ({errno.errorcode.get(exc.errno, exc.errno)})", exc)
            return None
        conn.setblocking(False)
        return conn

    def _accept_command(self, t_s: float) -> None:
        conn = self._accept(self._cmd_listener, "command")
        if conn is None:
            return
        if self._client is not None:  # one client at a time: tell the second why (if it listens), then hang up
            try:
                conn.send(cp.format_err(0, cp.ErrCode.BUSY, "another client holds the command port").encode())
            except OSError as exc:
                self._peer_error("second command client: busy reply not sent", exc)
            conn.close()
            return
        try:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:  # reset before we got to it
            self._peer_error("command client gone at accept", exc)
            conn.close()
            return
        self._client, self._rx, self._tx, self._discarding = conn, b"", bytearray(), False
        self._sel.register(conn, selectors.EVENT_READ, "client")
        self.program.connect(t_s)

    def _read_client(self, t_s: float) -> None:
        try:
            data = self._client.recv(RECV_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._peer_error("command recv failed", exc)
            data = b""
        if not data:
            self._drop_client(t_s)
            return
        for raw in self._lines(data):
            self.program.handle_line(raw.decode("latin-1"), t_s)

    def _lines(self, data: bytes) -> list[bytes]:
        """The complete lines in data (after what came before); an over-long line is answered ERR 10 once and
        dropped up to and including its newline, so no part of it ever executes (docs/controller-protocol.md §1)."""
        self._rx += data
        lines = []
        while True:
            if self._discarding:
                end = self._rx.find(b"\n")
                if end < 0:
                    self._rx = b""
                    return lines
                self._rx, self._discarding = self._rx[end + 1 :], False
            end = self._rx.find(b"\n")
            if end < 0:
                if len(self._rx) > cp.MAX_LINE + 1:  # no line end in sight (+1: the CR of CR LF)
                    self._rx, self._discarding = b"", True
                    # refused as a line of its own (0,ERR,10), in order with the others: during a WAIT it is then
                    # answered in its turn, as the SPEL+ program's HoldLine does
                    lines.append(_OVERLONG)
                return lines
            lines.append(self._rx[:end])
            self._rx = self._rx[end + 1 :]

    def _drop_client(self, t_s: float) -> None:
        self._sel.unregister(self._client)
        self._client.close()
        self._client = None
        self._tx.clear()
        self.program.outbox.clear()
        self.program.disconnect(t_s)

    def _flush_replies(self, t_s: float) -> None:
        """Send the replies without blocking; what the client does not take waits, up to REPLY_BACKLOG_BYTES."""
        if self._client is None:
            return
        if self.program.outbox:
            self._tx += "".join(self.program.outbox).encode("ascii", "replace")
            self.program.outbox.clear()
        if not self._tx:
            return
        try:
            del self._tx[: self._client.send(self._tx)]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError as exc:
            self._peer_error("command send failed", exc)
            self._drop_client(t_s)
            return
        if len(self._tx) > REPLY_BACKLOG_BYTES:
            self._peer_error("command client reads no replies", f"{len(self._tx)} bytes waiting")
            self._drop_client(t_s)

    def _accept_monitor(self) -> None:
        conn = self._accept(self._mon_listener, "monitor")
        if conn is None:
            return
        if len(self._observers) >= MONITOR_OBSERVERS_MAX:
            self._peer_error("monitor observer refused", f"already {MONITOR_OBSERVERS_MAX} observers")
            conn.close()
            return
        self._observers[conn] = bytearray()

    def _send_monitor(self, t_s: float) -> None:
        if t_s < self._next_mon_s:
            return
        self._next_mon_s = max(self._next_mon_s + LOG_PERIOD_S, t_s)
        line = self.program.monitor_line(t_s).encode("ascii") if self._observers else b""
        for conn, pending in list(self._observers.items()):
            pending += line
            try:
                sent = conn.send(pending)
                del pending[:sent]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as exc:
                self._peer_error("monitor send failed", exc)
                pending.clear()
                pending += b"x" * (MONITOR_BACKLOG_BYTES + 1)  # gone: drop below
            if len(pending) > MONITOR_BACKLOG_BYTES:
                conn.close()
                del self._observers[conn]

    def close(self) -> None:
        for sock in [self._cmd_listener, self._mon_listener, *self._observers] + (
            [self._client] if self._client else []
        ):
            try:
                sock.close()
            except OSError:
                pass
        self._observers.clear()
        self._client = None
        self._sel.close()


class RealtimeController(RealtimeLoop):
    """A virtual controller running at wall-clock speed (or `speed` times it), in a background thread with start().

    `advance(t_s)` moves whatever owns the arm (the arm itself, or a World) to t_s; each step calls it, then the
    program's tasks, then the server, which waits up to `tick_s` for the sockets. stop() closes the server.
    """

    thread_name = "imuarm-virtual-controller"

    def __init__(self, server: ControllerServer, advance, speed: float = 1.0, tick_s: float = 0.001) -> None:
        super().__init__(speed)
        self.server = server
        self.program = server.program
        self._advance = advance
        self.tick_s = tick_s

    def now(self) -> float:
        """The controller's time now [s] (sim_time())."""
        return self.sim_time()

    def step(self) -> None:
        t = self.sim_time()
        self._advance(t)
        self.program.step(t)
        self.server.poll(t, timeout_s=self.tick_s)

    def close(self) -> None:
        self.server.close()
