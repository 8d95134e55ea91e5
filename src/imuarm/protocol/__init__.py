"""The device protocol (docs/device-protocol.md): frames and messages, the Python twin of core/frame and core/messages."""

from imuarm.protocol.frame import (
    MAX_ENCODED,
    MAX_PAYLOAD,
    PROTOCOL_VERSION,
    Frame,
    FrameDecoder,
    FrameError,
    cobs_decode,
    cobs_encode,
    crc16,
    encode_frame,
    parse_frame,
)
from imuarm.protocol import messages

__all__ = [
    "MAX_ENCODED",
    "MAX_PAYLOAD",
    "PROTOCOL_VERSION",
    "Frame",
    "FrameDecoder",
    "FrameError",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "encode_frame",
    "parse_frame",
    "messages",
]
