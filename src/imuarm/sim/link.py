"""Lock-step transport to the virtual handheld: DeviceLink's reads move simulated time, so nothing waits."""

from __future__ import annotations

from collections.abc import Callable

from imuarm.sim.handheld import VirtualHandheld
from imuarm.transport.base import TransportError
from imuarm.transport.memory import ManualClock


class SimLink:
    """A Transport whose far end is a VirtualHandheld in the same process, on a simulated clock.

    ``advance(t_s) -> bytes`` moves simulated time and returns what reached the host; by default the device alone
    (``device.advance``), in a World its ``World.device_link()`` advances arm and device together.
    """

    def __init__(
        self, device: VirtualHandheld, clock: ManualClock | None = None, advance: Callable[[float], bytes] | None = None
    ) -> None:
        self.device = device
        self.clock = clock or ManualClock()
        self._advance = advance or device.advance
        self.closed = False

    def write(self, data: bytes) -> None:
        if self.closed:
            raise TransportError("simulated link is closed")
        self.device.receive(data, self.clock())

    def read(self, timeout_s: float) -> bytes:
        """Advance simulated time to the next event (sample or arrival) until bytes arrive or timeout_s passes."""
        if self.closed:
            raise TransportError("simulated link is closed")
        t_end = self.clock() + timeout_s
        while True:
            events = [t for t in (self.device.next_sample_s(), self.device.faults.next_arrival_s()) if t is not None]
            t = min([t_end] + [max(e, self.clock()) for e in events])
            data = self._advance(t)
            self.clock.t_s = t
            if data or t >= t_end:
                return data

    def now(self) -> float:
        return self.clock()

    def close(self) -> None:
        self.closed = True
