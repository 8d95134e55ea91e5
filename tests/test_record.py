"""Recordings (MCAP) and their replay, and the `imuarm decode` tool on recordings and raw captures."""

from __future__ import annotations

import csv
import io
import json

from mcap.reader import make_reader

from imuarm import cli
from imuarm.device import DeviceLink
from imuarm.protocol import messages as m
from imuarm.protocol.frame import FrameDecoder
from imuarm.record import (
    TOPIC_RX,
    TOPIC_SAMPLE,
    TOPIC_TX,
    Recorder,
    open_replay,
    read_metadata,
    read_samples,
    same_samples,
)
from imuarm.sim.faults import Fault, LinkFaults
from imuarm.sim.handheld import make_handheld
from imuarm.sim.link import SimLink


def _record(path, faults=None, seconds=1.0):
    link = DeviceLink(SimLink(make_handheld(seed=2, faults=faults)))
    with Recorder(path, source="test") as rec:
        rec.attach(link)
        link.identify()
        link.start_stream()
        samples = list(link.samples(duration_s=seconds))
        link.stop_stream()
    return link, samples


def test_recording_holds_the_link_bytes_exactly_and_the_decoded_samples(tmp_path):
    path = tmp_path / "s.mcap"
    rx = bytearray()
    link, samples = _record(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _s, channel, msg in reader.iter_messages(topics=[TOPIC_RX, TOPIC_TX]):
            if channel.topic == TOPIC_RX:
                rx += msg.data
        summary = reader.get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert topics == {TOPIC_RX, TOPIC_TX, TOPIC_SAMPLE}
    # the received bytes hold every sample frame: re-decoding them gives the same samples
    frames = [f for f in FrameDecoder().push(bytes(rx)) if f.type == m.MsgType.SAMPLE]
    assert [f.seq for f in frames] == [s.seq for s in samples]
    assert read_samples(path) == samples


def test_replay_gives_the_same_samples_and_statistics_as_the_live_link(tmp_path):
    path = tmp_path / "s.mcap"
    faults = LinkFaults(seed=4, schedule=[Fault("drop", probability=0.05), Fault("corrupt", probability=0.05)])
    link, samples = _record(path, faults, seconds=3.0)
    assert link.stats.frames_lost > 0 and link.stats.frames_corrupt > 0
    replay = open_replay(path)
    assert same_samples(list(replay.samples()), samples)
    assert replay.stats == link.stats


def test_metadata_names_the_device_and_the_link_statistics(tmp_path):
    path = tmp_path / "s.mcap"
    link, _ = _record(path)
    meta = read_metadata(path)
    assert meta["imuarm.session"]["schema_hash"] == f"{m.SCHEMA_HASH:08x}"
    assert meta["imuarm.device"]["device_id"] == str(link.info.device_id)
    assert meta["imuarm.link_stats"]["frames_ok"] == str(link.stats.frames_ok)


def test_decode_of_a_raw_capture_counts_corrupt_and_lost_frames(tmp_path, capsys):
    frames = [m.encode(m.Sample((i, 0, 256), (0, 0, 0), (0, 0, 0), 0, 1), seq=i, t_us=i * 10_000) for i in range(50)]
    frames[10] = frames[10][:5] + bytes([frames[10][5] ^ 0x01]) + frames[10][6:]  # a bit error
    del frames[20:23]  # three frames lost
    capture = tmp_path / "capture.bin"
    capture.write_bytes(b"\x55\xaa\x13" + b"".join(frames))  # starts mid-frame, as a capture does
    assert cli.main(["decode", "--input", str(capture), "--json", "--csv", str(tmp_path / "s.csv")]) == 0
    stats = json.loads(capsys.readouterr().out)
    # the garbage spoils frame 0 it is glued to (not "lost": nothing came before it), the bit error frame 10
    assert stats["frames_corrupt"] == 1 + 1
    assert stats["frames_lost"] == 1 + 3
    assert stats["samples"] == 50 - 1 - 1 - 3
    rows = list(csv.DictReader(io.StringIO((tmp_path / "s.csv").read_text())))
    assert [int(r["ax"]) for r in rows[:3]] == [1, 2, 3] and rows[0]["az"] == "256"


def test_decode_of_a_recording_prints_the_recorded_statistics(tmp_path, capsys):
    path = tmp_path / "s.mcap"
    link, _ = _record(path)
    assert cli.main(["decode", "--input", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == link.stats.as_dict()


def test_decode_of_a_missing_file_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["decode", "--input", str(tmp_path / "nope.bin")]) == 2
    assert "no such recording" in capsys.readouterr().err
