"""A real serial port (USB-serial adapter, XBee, or a pseudo-terminal) through pyserial."""

from __future__ import annotations

import errno
import os
import time

import serial

from imuarm.transport.base import TransportError


class SerialTransport:
    """pyserial underneath; opening errors are turned into messages that say what to check."""

    def __init__(self, port: str, baud: int = 115200) -> None:
        self.port = port
        if not os.path.exists(port) and not port.startswith(("socket://", "loop://", "rfc2217://")):
            raise TransportError(
                f"serial port {port} does not exist: check the cable or adapter, and list the "
                "ports with `python -m serial.tools.list_ports`"
            )
        try:
            self._ser = serial.serial_for_url(port, baudrate=baud, timeout=0, exclusive=True)
        except serial.SerialException as exc:
            raise TransportError(self._explain(exc)) from None

    def _explain(self, exc: serial.SerialException) -> str:
        code = getattr(exc, "errno", None)
        text = str(exc)
        if code == errno.EBUSY or "busy" in text.lower() or "lock" in text.lower():
            return (
                f"serial port {self.port} is busy: another program has it open (close it, or check `fuser {self.port}`)"
            )
        if code == errno.EACCES:
            return f"no permission to open {self.port}: add your user to the 'dialout' group, then log in again"
        return f"cannot open serial port {self.port}: {text}"

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"serial port {self.port} failed while writing: {exc}") from None

    def read(self, timeout_s: float) -> bytes:
        self._ser.timeout = timeout_s
        try:
            first = self._ser.read(1)
            if not first:
                return b""
            return first + self._ser.read(self._ser.in_waiting) if self._ser.in_waiting else first
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"serial port {self.port} failed while reading (unplugged?): {exc}") from None
        finally:
            self._ser.timeout = 0

    def now(self) -> float:
        return time.monotonic()

    def close(self) -> None:
        self._ser.close()
