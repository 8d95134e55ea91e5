"""Serves the virtual handheld on a pseudo-terminal, in real time, so that pyserial opens it like a real port."""

from __future__ import annotations

import errno
import os
import select
import tty
from pathlib import Path

from imuarm.sim.handheld import VirtualHandheld
from imuarm.sim.realtime import RealtimeLoop

MAX_WAIT_S = 0.05  # a step waits for the host's bytes at most this long (also when no sample is due)


class PtyDevice(RealtimeLoop):
    """The virtual handheld behind a pseudo-terminal; `path` is the port name to give to `--port`.

    speed > 1 runs the simulated device faster than real time (its clock, sample times and rates scale alike).
    `run()` serves in this thread, `start()` (or `with`) in a background one; `stop()` closes the terminal.
    """

    thread_name = "imuarm-pty-device"

    def __init__(self, device: VirtualHandheld, speed: float = 1.0, link: str | Path | None = None) -> None:
        super().__init__(speed)
        self.device = device
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: the link carries binary frames
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self.link = Path(link) if link else None
        if self.link:
            if self.link.is_symlink() or self.link.exists():
                self.link.unlink()
            self.link.symlink_to(self.path)
        self._pending = b""

    def step(self) -> None:
        """Commands in (waiting until the next sample is due), frames out at their sample times."""
        t_next = self.device.next_sample_s()
        wait = MAX_WAIT_S if t_next is None else max(0.0, self.clock.wall_s(t_next - self.sim_time()))
        self.poll(self.sim_time(), min(wait, MAX_WAIT_S))
        self.write(self.device.advance(self.sim_time()))

    def poll(self, t_s: float, timeout_s: float = 0.0) -> None:
        """Pass the host's bytes, if any arrive within timeout_s, to the device at simulated time t_s."""
        ready, _, _ = select.select([self._master], [], [], timeout_s)
        if not ready:
            return
        try:
            data = os.read(self._master, 4096)
        except OSError as exc:  # EIO: nobody has the port open right now
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            return
        if data:
            self.device.receive(data, t_s)

    def write(self, data: bytes) -> None:
        """Send the device's bytes to the host (kept while the host does not read, up to the UART's buffer)."""
        data = self._pending + data
        if not data:
            return
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        self._pending = data[n:]
        if len(self._pending) > 8192:  # the host stopped reading: the UART buffer overflows, frames are lost
            self.device.counters.tx_overruns += 1
            self._pending = b""

    def close(self) -> None:
        """Close the pseudo-terminal and remove the symlink."""
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.link and self.link.is_symlink():
            self.link.unlink()
