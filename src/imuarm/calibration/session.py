"""A calibration session as data (device samples, the arm's motion log, segment records, the plan) and its MCAP form.

The routine (routine.py) fills a Session live and, through `SessionRecorder`, writes the parts a device recording
does not already hold to the same MCAP file (docs/recording.md; these topics are JSON):

  /calibration/plan     the Plan (Plan.to_dict), once at the start
  /calibration/device   the IDENTIFY record and the robot's HELLO, once
  /robot/log            a chunk of the motion log per segment: {"first": index, "t_s": [...], "q_rad": [[6]...]}
  /robot/time           a clock pair per segment: {"host_before_s", "ctrl_s", "host_after_s"}
  /calibration/segment  one SegmentRecord per executed segment
  /calibration/samples  the samples the routine used, in chunks of arrays per segment (the same samples as
                        /device/sample, which a recording always has; this form reads ten times faster)

`read_session(path)` rebuilds the identical Session (floats are stored exactly), so that solving a recording
gives the same calibration as solving the live session.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


from imuarm.calibration.plans import Plan
from imuarm.record import TOPIC_SAMPLE, read_recording

TOPIC_PLAN = "/calibration/plan"
TOPIC_DEVICE = "/calibration/device"
TOPIC_ROBOT_LOG = "/robot/log"
TOPIC_ROBOT_TIME = "/robot/time"
TOPIC_SEGMENT = "/calibration/segment"
TOPIC_SAMPLES = "/calibration/samples"
TOPICS = (TOPIC_PLAN, TOPIC_DEVICE, TOPIC_ROBOT_LOG, TOPIC_ROBOT_TIME, TOPIC_SEGMENT, TOPIC_SAMPLES)


class CalibrationError(RuntimeError):
    """The calibration cannot go on or cannot be trusted: the message says what was wrong and what to do."""


@dataclass(frozen=True)
class SegmentRecord:
    """What the routine did for one plan segment, in the clocks it could read.

    t_host_*: host clock when the segment's first command was sent and when it was done;
    sweep_ctrl_s: for a sweep, the controller times of its constant-rate part (the SWEEP reply), else None.
    """

    index: int
    name: str
    kind: str
    t_host_start_s: float
    t_host_end_s: float
    sweep_ctrl_s: tuple | None = None


@dataclass
class Samples:
    """Device samples as arrays: raw counts, both timestamps, sequence numbers, flags."""

    seq: np.ndarray
    t_dev_s: np.ndarray
    t_host_s: np.ndarray
    acc: np.ndarray  # (N, 3) counts
    gyr: np.ndarray
    mag: np.ndarray
    temp: np.ndarray  # ITG-3200 TEMP_OUT counts
    flags: np.ndarray

    @classmethod
    def from_list(cls, samples) -> "Samples":
        n = len(samples)
        if n == 0:
            z3 = np.zeros((0, 3))
            return cls(
                np.zeros(0, int), np.zeros(0), np.zeros(0), z3, z3.copy(), z3.copy(), np.zeros(0), np.zeros(0, int)
            )
        return cls(
            seq=np.array([s.seq for s in samples], dtype=np.int64),
            t_dev_s=np.array([s.t_dev_s for s in samples], dtype=float),
            t_host_s=np.array([s.t_host_s for s in samples], dtype=float),
            acc=np.array([s.acc for s in samples], dtype=float),
            gyr=np.array([s.gyr for s in samples], dtype=float),
            mag=np.array([s.mag for s in samples], dtype=float),
            temp=np.array([s.temp for s in samples], dtype=float),
            flags=np.array([s.flags for s in samples], dtype=np.int64),
        )

    def __len__(self) -> int:
        return len(self.t_dev_s)

    def select(self, mask) -> "Samples":
        return Samples(*(getattr(self, f.name)[mask] for f in dataclasses.fields(self)))


@dataclass
class Session:
    """Everything one calibration run recorded; the input of segmentation and the solvers."""

    plan: Plan
    samples: Samples
    log_t_s: np.ndarray  # controller clock, s
    log_q_rad: np.ndarray  # (M, 6) joint angles
    segments: list = field(default_factory=list)  # SegmentRecord per executed plan segment
    time_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # host before, controller, host after
    device: dict = field(default_factory=dict)  # IDENTIFY fields (device_id, mag_part, mag_gain, ...)
    robot: list = field(default_factory=list)  # HELLO values


class SessionRecorder:
    """Writes a Session's arm-side parts to a Recorder (or nowhere, for recorder=None) as they happen."""

    def __init__(self, recorder=None) -> None:
        self.recorder = recorder

    def _put(self, topic: str, t_host_s: float, obj) -> None:
        if self.recorder is not None:
            self.recorder.add_json(topic, t_host_s, obj)

    def plan(self, t_host_s: float, plan: Plan) -> None:
        self._put(TOPIC_PLAN, t_host_s, plan.to_dict())

    def device(self, t_host_s: float, device: dict, robot: list) -> None:
        self._put(TOPIC_DEVICE, t_host_s, {"device": device, "robot": list(robot)})

    def log_chunk(self, t_host_s: float, first: int, t_s: np.ndarray, q_rad: np.ndarray) -> None:
        self._put(
            TOPIC_ROBOT_LOG,
            t_host_s,
            {"first": int(first), "t_s": [float(x) for x in t_s], "q_rad": [[float(x) for x in row] for row in q_rad]},
        )

    def time_pair(self, t_host_s: float, pair) -> None:
        self._put(
            TOPIC_ROBOT_TIME,
            t_host_s,
            {"host_before_s": float(pair[0]), "ctrl_s": float(pair[1]), "host_after_s": float(pair[2])},
        )

    def segment(self, t_host_s: float, rec: SegmentRecord) -> None:
        self._put(TOPIC_SEGMENT, t_host_s, dataclasses.asdict(rec))

    def samples(self, t_host_s: float, first: int, samples: list) -> None:
        """A chunk of DeviceSamples as arrays (flattened triads)."""
        if not samples:
            return
        self._put(
            TOPIC_SAMPLES,
            t_host_s,
            {
                "first": int(first),
                "seq": [s.seq for s in samples],
                "t_dev_s": [s.t_dev_s for s in samples],
                "t_host_s": [s.t_host_s for s in samples],
                "acc": [int(v) for s in samples for v in s.acc],
                "gyr": [int(v) for s in samples for v in s.gyr],
                "mag": [int(v) for s in samples for v in s.mag],
                "temp": [int(s.temp) for s in samples],
                "flags": [int(s.flags) for s in samples],
            },
        )


def read_session(path, plan: Plan | None = None) -> Session:
    """The Session stored in a calibration recording; `plan` overrides the recorded one (same segments expected)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such recording: {path}")
    # the recovering reader: a recording of a routine that was killed or stopped early reads up to its last
    # intact chunk, with a RecordingWarning saying what was lost (docs/recording.md)
    rec = read_recording(path, topics=list(TOPICS) + [TOPIC_SAMPLE])
    msgs: dict[str, list] = {t: [json.loads(data) for _t, data in rec.messages.get(t, [])] for t in TOPICS}
    msgs[TOPIC_SAMPLE] = [] if msgs[TOPIC_SAMPLES] else [json.loads(d) for _t, d in rec.messages.get(TOPIC_SAMPLE, [])]
    if not msgs[TOPIC_PLAN] and plan is None:
        raise ValueError(
            f"{path}: no calibration plan in this recording: it was not made by `imuarm calibrate` "
            "(pass the plan explicitly)"
        )
    stored_plan = Plan.from_dict(msgs[TOPIC_PLAN][0]) if msgs[TOPIC_PLAN] else None
    samples = (
        _join_sample_chunks(msgs[TOPIC_SAMPLES])
        if msgs[TOPIC_SAMPLES]
        else Samples.from_list([_SampleRow(**d) for d in msgs[TOPIC_SAMPLE]])
    )
    log_t, log_q = _join_log_chunks(msgs[TOPIC_ROBOT_LOG])
    dev = msgs[TOPIC_DEVICE][0] if msgs[TOPIC_DEVICE] else {"device": {}, "robot": []}
    segs = [
        SegmentRecord(**{**d, "sweep_ctrl_s": None if d["sweep_ctrl_s"] is None else tuple(d["sweep_ctrl_s"])})
        for d in msgs[TOPIC_SEGMENT]
    ]
    pairs = np.array(
        [[d["host_before_s"], d["ctrl_s"], d["host_after_s"]] for d in msgs[TOPIC_ROBOT_TIME]], dtype=float
    ).reshape(-1, 3)
    return Session(
        plan=plan or stored_plan,
        samples=samples,
        log_t_s=log_t,
        log_q_rad=log_q,
        segments=segs,
        time_pairs=pairs,
        device=dev["device"],
        robot=dev["robot"],
    )


@dataclass(frozen=True)
class _SampleRow:
    seq: int
    t_dev_s: float
    t_host_s: float
    acc: list
    gyr: list
    mag: list
    temp: int
    flags: int


def _join_sample_chunks(chunks: list) -> Samples:
    chunks = sorted(chunks, key=lambda c: c["first"])

    def cat(key, dtype, width=None):
        a = np.concatenate([np.asarray(c[key], dtype=dtype) for c in chunks])
        return a.reshape(-1, width) if width else a

    return Samples(
        seq=cat("seq", np.int64),
        t_dev_s=cat("t_dev_s", float),
        t_host_s=cat("t_host_s", float),
        acc=cat("acc", float, 3),
        gyr=cat("gyr", float, 3),
        mag=cat("mag", float, 3),
        temp=cat("temp", float),
        flags=cat("flags", np.int64),
    )


def _join_log_chunks(chunks: list) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate motion-log chunks in index order, dropping overlaps."""
    t, q, next_index = [], [], 0
    for c in sorted(chunks, key=lambda c: c["first"]):
        skip = max(0, next_index - c["first"])
        t += c["t_s"][skip:]
        q += c["q_rad"][skip:]
        next_index = max(next_index, c["first"] + len(c["t_s"]))
    return np.array(t, dtype=float), np.array(q, dtype=float).reshape(-1, 6)
