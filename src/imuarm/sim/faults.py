"""Link faults between the virtual handheld and the host: frames dropped, corrupted, delayed, or a silent radio."""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from imuarm.protocol import frame as fr
from imuarm.quote import quote

FAULT_KINDS = ("drop", "corrupt", "delay", "silence")


@dataclass(frozen=True)
class Fault:
    """One fault, active for frames sent in [start_s, end_s).

    kind: 'drop' (the frame is lost), 'corrupt' (one bit of the frame flips, so its CRC fails), 'delay' (the
    frame arrives delay_s late and the frames behind it queue up: a radio retrying keeps the order),
    'silence' (nothing gets through: a radio out of range). probability: the chance that each frame in the
    window is hit (1 = every frame: exact, repeatable counts).
    """

    kind: str
    start_s: float = 0.0
    end_s: float = float("inf")
    probability: float = 1.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {quote(self.kind)}: expected one of {', '.join(FAULT_KINDS)}")
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"fault probability {self.probability}: expected 0..1")
        if self.end_s < self.start_s or self.delay_s < 0:
            raise ValueError(f"fault window [{self.start_s}, {self.end_s}) or delay {self.delay_s} s is negative")


@dataclass
class FaultCounts:
    """How many frames each kind of fault hit (the truth a test compares the host's statistics with)."""

    sent: int = 0
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    silenced: int = 0


@dataclass
class LinkFaults:
    """The device→host link: applies the scheduled faults to each frame and delivers bytes in arrival order."""

    schedule: list[Fault] = field(default_factory=list)
    seed: int = 0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._queue: list[tuple[float, int, bytes]] = []
        self._n = 0
        self._last_arrival = 0.0
        self.counts = FaultCounts()

    def add(self, fault: Fault) -> None:
        """Schedule another fault (also while the simulation runs)."""
        self.schedule.append(fault)

    def submit(self, wire: bytes, t_s: float) -> None:
        """A frame leaves the device at t_s."""
        self.counts.sent += 1
        arrival = t_s + self.latency_s
        for f in self.schedule:
            if not (f.start_s <= t_s < f.end_s) or self._rng.random() >= f.probability:
                continue
            if f.kind in ("drop", "silence"):
                self.counts.dropped += f.kind == "drop"
                self.counts.silenced += f.kind == "silence"
                return
            if f.kind == "corrupt":
                wire = _flip_one_bit(wire, int(self._rng.integers(0, 8 * (len(wire) - 4))))
                self.counts.corrupted += 1
            else:
                arrival += f.delay_s
                self.counts.delayed += 1
        arrival = max(arrival, self._last_arrival)
        self._last_arrival = arrival
        heapq.heappush(self._queue, (arrival, self._n, wire))
        self._n += 1

    def deliver(self, t_s: float) -> bytes:
        """All bytes that have arrived by t_s, in order of arrival."""
        out = bytearray()
        while self._queue and self._queue[0][0] <= t_s:
            out += heapq.heappop(self._queue)[2]
        return bytes(out)

    def next_arrival_s(self) -> float | None:
        """When the next queued frame arrives (None: nothing in flight)."""
        return self._queue[0][0] if self._queue else None


def _flip_one_bit(wire: bytes, bit: int) -> bytes:
    """Flip one bit of the frame's raw content (header, payload or CRC) and re-encode it.

    Flipping in the raw bytes, not the COBS bytes, models a bit error the UART passed on while keeping the frame
    delimited; CRC-16 detects every such single-bit error, so each corrupted frame is exactly one corrupt frame.
    """
    raw = bytearray(fr.cobs_decode(wire[:-1]))
    bit %= 8 * len(raw)
    raw[bit // 8] ^= 1 << (bit % 8)
    return fr.cobs_encode(bytes(raw)) + b"\x00"


def load_faults(path: str | Path, seed: int = 0) -> LinkFaults:
    """The device-link faults of a YAML schedule (see load_fault_schedule)."""
    return LinkFaults(schedule=load_fault_schedule(path)["device"], seed=seed)


def load_fault_schedule(path: str | Path) -> dict[str, list[Fault]]:
    """A fault schedule from YAML: a list of mappings with the fields of Fault and `link: device` (default) or
    `link: controller` (docs/simulator.md, "Link faults"); returns the faults by link."""
    from imuarm import yamlio

    data = yamlio.parse(Path(path).read_text(), path)
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a list of faults, got {type(data).__name__}")
    names = {f.name for f in fields(Fault)} | {"link"}
    schedule: dict[str, list[Fault]] = {"device": [], "controller": []}
    for i, item in enumerate(data):
        if not isinstance(item, dict):
            raise ValueError(f"{path}: fault {i}: expected a mapping like {{kind: drop, start_s: 1.0}}")
        unknown = set(item) - names
        if unknown:
            raise ValueError(
                f"{path}: fault {i}: unknown field {quote(sorted(unknown)[0])}; fields are {sorted(names)}"
            )
        item = dict(item)
        link = item.pop("link", "device")
        if link not in schedule:
            raise ValueError(f"{path}: fault {i}: link {quote(link)}: expected device or controller")
        if link == "controller" and item.get("kind") not in ("drop", "silence"):
            raise ValueError(f"{path}: fault {i}: the controller link takes kind drop (hang up) or silence")
        try:
            schedule[link].append(Fault(**{k: (v if k == "kind" else float(v)) for k, v in item.items()}))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: fault {i}: {exc}") from None
    return schedule
