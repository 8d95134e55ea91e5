"""Damaged and unfinished recordings: the readers recover what is there and say what was lost, never a traceback.

A real recording (the virtual handheld in lock-step, 3 s) is cut at many offsets and bit-flipped at seeded places;
every reader (read_samples, read_metadata, open_replay, `imuarm decode`) either recovers a prefix of the samples with
a RecordingWarning or refuses with a RecordingError, and nothing else.
"""

from __future__ import annotations

import random
import warnings

import pytest

from imuarm import cli
from imuarm.device import DeviceLink
from imuarm.record import (
    FLUSH_INTERVAL_S,
    TOPIC_SAMPLE,
    Recorder,
    RecordingError,
    RecordingWarning,
    open_replay,
    read_metadata,
    read_recording,
    read_samples,
)
from imuarm.sim.handheld import make_handheld
from imuarm.sim.link import SimLink


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """(the bytes of a finished 3 s recording, its samples)."""
    path = tmp_path_factory.mktemp("rec") / "whole.mcap"
    link = DeviceLink(SimLink(make_handheld(seed=2)))
    with Recorder(path, source="test") as rec:
        rec.attach(link)
        link.identify()
        link.start_stream()
        samples = list(link.samples(duration_s=3.0))
        link.stop_stream()
    return path.read_bytes(), samples


def _read_all(path):
    """Every reader over `path`: (samples, warnings), or RecordingError."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        samples = read_samples(path)
        read_metadata(path)
        replayed = list(open_replay(path).samples(idle_timeout_s=float("inf")))
    assert len(replayed) >= len(samples)  # the received bytes hold the frames of every sample stored
    return samples, [w.message for w in caught if issubclass(w.category, RecordingWarning)]


def test_a_finished_recording_reads_complete_without_a_warning(tmp_path, recording):
    data, samples = recording
    path = tmp_path / "r.mcap"
    path.write_bytes(data)
    got, caught = _read_all(path)
    assert got == samples and caught == []
    assert read_recording(path).report.complete


def test_the_recorder_finishes_a_chunk_every_second_of_recording(recording):
    import io

    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    data, _ = recording
    chunks = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Chunk)]
    spans = [(c.message_end_time - c.message_start_time) * 1e-9 for c in chunks]
    assert len(chunks) >= 3  # a 3 s session
    assert max(spans) <= FLUSH_INTERVAL_S + 0.02  # the flush comes with the first message past the second


def test_a_recording_cut_anywhere_gives_a_prefix_of_its_samples_and_says_what_was_lost(tmp_path, recording):
    data, samples = recording
    rng = random.Random(12)
    offsets = list(range(0, 64)) + sorted(rng.sample(range(64, len(data)), 120)) + [len(data) - 1]
    path = tmp_path / "cut.mcap"
    counts = []
    for off in offsets:
        path.write_bytes(data[:off])
        try:
            got, caught = _read_all(path)
        except RecordingError as exc:
            assert str(path) in str(exc) and ("empty file" in str(exc) or "nothing could be read" in str(exc))
            counts.append(0)
            continue
        assert got == samples[: len(got)], f"cut at {off}: not a prefix of the recorded samples"
        assert len(caught) == 2, f"cut at {off}: each reader of the messages warns once"
        report = caught[0].report
        assert report.read_bytes <= off and report.lost_bytes == off - report.read_bytes
        assert f"{report.lost_bytes} bytes lost" in str(caught[0])
        counts.append(len(got))
    assert counts == sorted(counts)  # more of the file never gives fewer samples
    assert counts[-1] == len(samples)  # only the closing magic lost: every sample is there


def test_bit_flips_anywhere_give_a_prefix_with_a_warning_or_a_clear_refusal(tmp_path, recording):
    data, samples = recording
    rng = random.Random(34)
    path = tmp_path / "flip.mcap"
    outcomes = {"complete": 0, "partial": 0, "refused": 0}
    for _ in range(250):
        damaged = bytearray(data)
        at = rng.randrange(len(damaged))
        damaged[at] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(damaged))
        try:
            got, caught = _read_all(path)
        except RecordingError as exc:
            assert str(path) in str(exc)
            outcomes["refused"] += 1
            continue
        # a flip in a chunk fails its CRC; one in unchecked bytes (metadata, indexes) may change what they say
        assert len(got) <= len(samples)
        assert [s.seq for s in got] == [s.seq for s in samples[: len(got)]] or not caught
        outcomes["partial" if caught else "complete"] += 1
    assert outcomes["partial"] > 100  # most flips land in the chunks and are caught there


def test_a_nine_byte_file_is_refused_with_a_clear_message(tmp_path, recording, capsys):
    path = tmp_path / "nine.mcap"
    path.write_bytes(recording[0][:9])
    with pytest.raises(
        RecordingError, match=r"nine.mcap: nothing could be read \(9 bytes\): the file ends inside the record at byte 8"
    ):
        read_samples(path)
    assert cli.main(["decode", "--input", str(path)]) == 2
    err = capsys.readouterr().err
    assert "imuarm decode: error: " in err and "nothing could be read (9 bytes)" in err and "Traceback" not in err


def test_an_empty_file_and_a_file_that_is_not_mcap_are_refused_by_name(tmp_path, capsys):
    empty, text = tmp_path / "empty.mcap", tmp_path / "notes.txt"
    empty.write_bytes(b"")
    text.write_text("these are not the bytes of a recording\n")
    with pytest.raises(RecordingError, match="empty file"):
        read_samples(empty)
    with pytest.raises(RecordingError, match="not an MCAP recording"):
        read_samples(text)
    assert cli.main(["decode", "--input", str(empty)]) == 2
    assert "empty file (0 bytes)" in capsys.readouterr().err
    assert cli.main(["decode", "--input", str(text)]) == 2  # a raw capture, then: but no frame in it
    assert "holds no intact device frame" in capsys.readouterr().err


def test_decode_of_a_cut_recording_writes_the_recovered_samples_and_warns_on_stderr(tmp_path, recording, capsys):
    data, samples = recording
    path, out = tmp_path / "half.mcap", tmp_path / "half.csv"
    path.write_bytes(data[: len(data) // 2])
    assert cli.main(["decode", "--input", str(path), "--csv", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("imuarm decode: warning: ") and "bytes lost" in err and "recovered" in err
    rows = out.read_text().splitlines()[1:]
    assert 0 < len(rows) < len(samples)
    assert [int(r.split(",")[0]) for r in rows] == [s.seq for s in samples[: len(rows)]]


def test_a_damaged_chunk_with_an_intact_summary_says_how_many_messages_and_seconds_were_lost(tmp_path, recording):
    data, samples = recording
    path = tmp_path / "r.mcap"
    path.write_bytes(data)
    whole = read_recording(path).report
    middle = len(data) // 2
    damaged = bytearray(data)
    damaged[middle] ^= 0x10
    path.write_bytes(bytes(damaged))
    with pytest.warns(RecordingWarning) as caught:
        rec = read_recording(path, topics=[TOPIC_SAMPLE])
    report = rec.report
    assert report.summary_messages == whole.messages  # the file's own count, from its summary
    lost = whole.messages - report.messages
    assert lost > 0 and f"with {lost} messages (the last " in str(caught[0].message)
