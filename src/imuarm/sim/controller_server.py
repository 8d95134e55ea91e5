"""The virtual controller's TCP endpoints: the command port and the monitor port, polled by a real-time loop."""

from __future__ import annotations

import selectors
import socket
import time

from imuarm.protocol import controller as cp
from imuarm.sim.controller import LOG_PERIOD_S, ControllerProgram
from imuarm.sim.realtime import RealtimeLoop

MONITOR_BACKLOG_BYTES = 64 * 1024  # an observer this far behind is dropped rather than allowed to delay others


class ControllerServer:
    """Serves a ControllerProgram on TCP: one command client at a time, any number of monitor observers.

    Binds 127.0.0.1 unless told otherwise; port 0 picks a free port (see `.port`, `.monitor_port`).
    Nothing here moves the arm: `poll(t_s)` moves bytes and lines between the sockets and the program.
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
        self._cmd_listener = self._listen(host, port, "command")
        self._mon_listener = self._listen(host, monitor_port, "monitor")
        self.port = self._cmd_listener.getsockname()[1]
        self.monitor_port = self._mon_listener.getsockname()[1]
        self.host = host
        self._client: socket.socket | None = None
        self._rx = b""
        self._observers: dict[socket.socket, bytearray] = {}
        self._next_mon_s = 0.0
        self.faults: list = []  # imuarm.sim.faults.Fault with kind 'drop' (hang up at start_s) or 'silence'
        self.drops = 0

    def _listen(self, host: str, port: int, role: str) -> socket.socket:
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
        sock.listen(4)
        sock.setblocking(False)
        self._sel.register(sock, selectors.EVENT_READ, role)
        return sock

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
        if self._silenced(t_s):
            time.sleep(timeout_s)
            self._send_monitor(t_s)
            return
        for key, _ in self._sel.select(timeout_s):
            if key.data == "command":
                self._accept_command(t_s)
            elif key.data == "monitor":
                self._accept_monitor()
            elif key.data == "client":
                self._read_client(t_s)
        self._flush_replies(t_s)
        self._send_monitor(t_s)

    def _accept_command(self, t_s: float) -> None:
        conn, _ = self._cmd_listener.accept()
        if self._client is not None:  # one client at a time: tell the second why, then hang up
            conn.sendall(cp.format_err(0, cp.ErrCode.BUSY, "another client holds the command port").encode())
            conn.close()
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        self._client, self._rx = conn, b""
        self._sel.register(conn, selectors.EVENT_READ, "client")

    def _read_client(self, t_s: float) -> None:
        try:
            data = self._client.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client(t_s)
            return
        self._rx += data
        while b"\n" in self._rx:
            raw, self._rx = self._rx.split(b"\n", 1)
            self.program.handle_line(raw.decode("latin-1"), t_s)
        if len(self._rx) > cp.MAX_LINE:  # no line end in sight: refuse the garbage, keep listening
            self._rx = b""
            self.program.outbox.append(cp.format_err(0, cp.ErrCode.MALFORMED, "line too long"))

    def _drop_client(self, t_s: float) -> None:
        self._sel.unregister(self._client)
        self._client.close()
        self._client = None
        self.program.outbox.clear()
        self.program.disconnect(t_s)

    def _flush_replies(self, t_s: float) -> None:
        if self._client is None or not self.program.outbox:
            return
        data = "".join(self.program.outbox).encode("ascii")
        self.program.outbox.clear()
        try:
            self._client.sendall(data)
        except OSError:
            self._drop_client(t_s)

    def _accept_monitor(self) -> None:
        conn, _ = self._mon_listener.accept()
        conn.setblocking(False)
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
            except OSError:
                pending.clear()
                pending += b"x" * MONITOR_BACKLOG_BYTES  # gone: drop below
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
