"""Session recordings in MCAP: the link's bytes exactly as received and sent, decoded samples, and replay."""

from __future__ import annotations

import json
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

import imuarm
from imuarm.device import DeviceLink, DeviceSample
from imuarm.protocol import frame as fr
from imuarm.protocol import messages as m
from imuarm.transport.base import EndOfStream

TOPIC_RX = "/device/rx"
TOPIC_TX = "/device/tx"
TOPIC_SAMPLE = "/device/sample"
BYTES_ENCODING = "imuarm.link-bytes"  # a message is a chunk of link bytes, exactly as read or written
SAMPLE_SCHEMA = {
    "title": "imuarm.DeviceSample",
    "description": "One device sample in raw counts (docs/recording.md)",
    "type": "object",
    "properties": {
        "seq": {"type": "integer"},
        "t_dev_s": {"type": "number"},
        "t_host_s": {"type": "number"},
        "acc": {"type": "array", "items": {"type": "integer"}},
        "gyr": {"type": "array", "items": {"type": "integer"}},
        "mag": {"type": "array", "items": {"type": "integer"}},
        "temp": {"type": "integer"},
        "flags": {"type": "integer"},
    },
}


class Recorder:
    """Writes one session to an MCAP file; attach it to a DeviceLink with `recorder.attach(link)`."""

    def __init__(self, path: str | Path, source: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"imuarm {imuarm.__version__}")
        self._t0_host: float | None = None
        self._t0_wall_ns = time.time_ns()
        self._ch_rx = self._writer.register_channel(TOPIC_RX, BYTES_ENCODING, 0)
        self._ch_tx = self._writer.register_channel(TOPIC_TX, BYTES_ENCODING, 0)
        schema = self._writer.register_schema("imuarm.DeviceSample", "jsonschema", json.dumps(SAMPLE_SCHEMA).encode())
        self._ch_sample = self._writer.register_channel(TOPIC_SAMPLE, "json", schema)
        self._count = {TOPIC_RX: 0, TOPIC_TX: 0, TOPIC_SAMPLE: 0}
        self._json_channels: dict[str, int] = {}
        self._link: DeviceLink | None = None
        self._session = {
            "imuarm_version": imuarm.__version__,
            "protocol_version": str(fr.PROTOCOL_VERSION),
            "schema_hash": f"{m.SCHEMA_HASH:08x}",
            "source": source,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "wall_start_ns": str(self._t0_wall_ns),
        }

    def attach(self, link: DeviceLink) -> "Recorder":
        """Record everything the link reads, writes and decodes from now on."""
        self._link = link
        link.observers.append(self.observe)
        return self

    def observe(self, kind: str, t_host_s: float, data) -> None:
        """DeviceLink observer: 'rx'/'tx' carry bytes, 'sample' a DeviceSample."""
        if self._t0_host is None:
            self._t0_host = t_host_s
        log_ns = self._t0_wall_ns + int(round((t_host_s - self._t0_host) * 1e9))
        if kind == "sample":
            self._add(TOPIC_SAMPLE, self._ch_sample, log_ns, json.dumps(data._asdict()).encode())
        else:
            topic, ch = (TOPIC_RX, self._ch_rx) if kind == "rx" else (TOPIC_TX, self._ch_tx)
            self._add(topic, ch, log_ns, bytes(data))

    def add_json(self, topic: str, t_host_s: float, obj) -> None:
        """Record any JSON-serialisable object on `topic` (a "json" channel, registered on first use) at host time
        t_host_s, e.g. the arm's motion log or a calibration's segment records."""
        if self._t0_host is None:
            self._t0_host = t_host_s
        if topic not in self._count:
            self._json_channels[topic] = self._writer.register_channel(topic, "json", 0)
            self._count[topic] = 0
        log_ns = self._t0_wall_ns + int(round((t_host_s - self._t0_host) * 1e9))
        self._add(topic, self._json_channels[topic], log_ns, json.dumps(obj).encode())

    def _add(self, topic: str, channel: int, log_ns: int, data: bytes) -> None:
        self._writer.add_message(channel, log_time=log_ns, data=data, publish_time=log_ns, sequence=self._count[topic])
        self._count[topic] += 1

    def close(self) -> None:
        """Write the session, identify record and link statistics as metadata and finish the file."""
        self._session["host_clock_start_s"] = repr(self._t0_host if self._t0_host is not None else 0.0)
        self._writer.add_metadata("imuarm.session", self._session)
        if self._link is not None:
            if self._link.info is not None:
                self._writer.add_metadata("imuarm.device", {k: str(v) for k, v in m.fields(self._link.info).items()})
            self._writer.add_metadata("imuarm.link_stats", {k: str(v) for k, v in self._link.stats.as_dict().items()})
            self._link.observers.remove(self.observe)
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """The metadata records of a recording, by name."""
    with open(path, "rb") as f:
        return {rec.name: dict(rec.metadata) for rec in make_reader(f).iter_metadata()}


def read_samples(path: str | Path) -> list[DeviceSample]:
    """The decoded samples stored in a recording, in order."""
    with open(path, "rb") as f:
        return [
            DeviceSample(**{k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(msg.data).items()})
            for _s, _c, msg in make_reader(f).iter_messages(topics=[TOPIC_SAMPLE])
        ]


class ReplayTransport:
    """A Transport that plays back the received bytes of a recording (or a raw capture file) in order.

    `now()` follows the recorded receive times, so a DeviceLink over it sees the same samples, timestamps and
    statistics as the live one did. Writes are discarded: a recording cannot answer new commands.
    """

    def __init__(self, chunks: list[tuple[float, bytes]]) -> None:
        self._chunks = chunks
        self._i = 0
        self._t = chunks[0][0] if chunks else 0.0

    @classmethod
    def from_mcap(cls, path: str | Path) -> "ReplayTransport":
        """Replay /device/rx with the host clock of the live session (to the nanosecond of log_time)."""
        session = read_metadata(path).get("imuarm.session", {})
        wall0_ns = int(session.get("wall_start_ns", 0))
        host0_s = float(session.get("host_clock_start_s", 0.0))
        with open(path, "rb") as f:
            chunks = [
                (host0_s + (msg.log_time - wall0_ns) * 1e-9, bytes(msg.data))
                for _s, _c, msg in make_reader(f).iter_messages(topics=[TOPIC_RX])
            ]
        return cls(chunks)

    @classmethod
    def from_capture(cls, path: str | Path, chunk_size: int = 4096) -> "ReplayTransport":
        """A raw byte capture of the link (e.g. `cat /dev/ttyUSB0 > capture.bin`): no timestamps, one chunk at a time."""
        data = Path(path).read_bytes()
        return cls([(0.0, data[i : i + chunk_size]) for i in range(0, len(data), chunk_size)])

    def write(self, data: bytes) -> None:
        pass

    def read(self, timeout_s: float) -> bytes:
        if self._i >= len(self._chunks):
            raise EndOfStream("end of recording")
        self._t, data = self._chunks[self._i]
        self._i += 1
        return data

    def now(self) -> float:
        return self._t

    def close(self) -> None:
        self._i = len(self._chunks)


def open_replay(path: str | Path) -> DeviceLink:
    """A DeviceLink over a recording (.mcap) or a raw byte capture (any other file)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such recording: {path}")
    with open(path, "rb") as f:
        is_mcap = f.read(8) == b"\x89MCAP0\r\n"
    transport = ReplayTransport.from_mcap(path) if is_mcap else ReplayTransport.from_capture(path)
    return DeviceLink(transport)


def same_samples(a: list[DeviceSample], b: list[DeviceSample], host_tol_s: float = 1e-6) -> bool:
    """Equal samples, host times allowed to differ by the rounding of a recording's nanosecond log times."""
    return len(a) == len(b) and all(
        x == y._replace(t_host_s=x.t_host_s) and abs(x.t_host_s - y.t_host_s) <= host_tol_s for x, y in zip(a, b)
    )
