"""The C core's framing (imuarm._core, the firmware's code) against the Python twin, on arbitrary input."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from imuarm import _core
from imuarm.protocol import frame as fr
from imuarm.protocol import messages as m


def test_both_implementations_carry_the_same_constants():
    assert (_core.PROTOCOL_VERSION, _core.MAX_PAYLOAD, _core.MAX_ENCODED) == (
        fr.PROTOCOL_VERSION,
        fr.MAX_PAYLOAD,
        fr.MAX_ENCODED,
    )
    assert _core.SCHEMA_HASH == m.SCHEMA_HASH


@given(st.binary(max_size=300))
def test_crc_and_cobs_agree_on_any_bytes(data):
    assert _core.crc16(data) == fr.crc16(data)
    assert _core.cobs_encode(data) == fr.cobs_encode(data)


@given(
    st.integers(0, 255),
    st.integers(0, 255),
    st.integers(0, 65535),
    st.integers(0, 2**32 - 1),
    st.binary(max_size=fr.MAX_PAYLOAD),
)
def test_frame_encoding_is_byte_identical(version, type_, seq, t_us, payload):
    assert _core.frame_encode(version, type_, seq, t_us, payload) == fr.encode_frame(
        type_, seq, t_us, payload, version=version
    )


_frames = st.builds(
    lambda t, s, p: fr.encode_frame(t, s, 0, p),
    st.integers(0, 255),
    st.integers(0, 65535),
    st.binary(max_size=fr.MAX_PAYLOAD),
)
_streams = st.lists(st.one_of(_frames, st.binary(max_size=120)), max_size=12).map(b"".join)


@settings(max_examples=300)
@given(_streams, st.integers(1, 64))
def test_stream_decoders_agree_on_frames_and_counts_for_any_stream(stream, chunk):
    py, c = fr.FrameDecoder(), _core.FrameDecoder()
    got_py, got_c = [], []
    for i in range(0, len(stream), chunk):
        got_py += [(f.version, f.type, f.seq, f.t_us, f.payload) for f in py.push(stream[i : i + chunk])]
        got_c += c.push(stream[i : i + chunk])
    assert got_c == got_py
    assert (c.frames_corrupt, c.bytes_discarded) == (py.stats.frames_corrupt, py.stats.bytes_discarded)


@given(st.tuples(*[st.integers(-32768, 32767)] * 10), st.integers(0, 255))
def test_sample_payloads_are_byte_identical(v, flags):
    s = m.Sample(v[0:3], v[3:6], v[6:9], v[9], flags)
    assert _core.pack_sample(s.acc, s.gyr, s.mag, s.temp, s.flags) == s.pack()
    assert _core.unpack_sample(s.pack()) == (s.acc, s.gyr, s.mag, s.temp, s.flags)
