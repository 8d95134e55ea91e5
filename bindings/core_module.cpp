// imuarm._core: a thin nanobind layer over the C core (core/), so Python runs the firmware's own code.
#include <nanobind/nanobind.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "imuarm/frame.h"
#include "imuarm/messages.h"

namespace nb = nanobind;

// Each bindings/<module>_binding.cpp defines one of these; they are called at the end of NB_MODULE.
void register_ekf6(nanobind::module_ &m);
void register_ahrs(nanobind::module_ &m);
void register_law(nanobind::module_ &m);
void register_cal(nanobind::module_ &m);
void register_limits(nanobind::module_ &m);

namespace {

using Counts3 = std::array<int16_t, 3>;
using FrameTuple = std::tuple<uint8_t, uint8_t, uint16_t, uint32_t, nb::bytes>;

const uint8_t *bytes_ptr(const nb::bytes &b) { return reinterpret_cast<const uint8_t *>(b.c_str()); }

nb::bytes to_bytes(const uint8_t *p, size_t n) { return nb::bytes(reinterpret_cast<const char *>(p), n); }

// CRC-16/CCITT-FALSE of data, continuing from init.
int crc16(const nb::bytes &data, uint16_t init) { return imu_crc16_ccitt(bytes_ptr(data), data.size(), init); }

// COBS-encode (no delimiter).
nb::bytes cobs_encode(const nb::bytes &raw) {
    std::vector<uint8_t> out(raw.size() + raw.size() / 254 + 1);
    int32_t n = imu_cobs_encode(bytes_ptr(raw), raw.size(), out.data(), out.size());
    if (n < 0) {
        throw std::runtime_error("imu_cobs_encode: output buffer too small (a bug in the binding)");
    }
    return to_bytes(out.data(), static_cast<size_t>(n));
}

// COBS-decode; ValueError for an invalid COBS string.
nb::bytes cobs_decode(const nb::bytes &encoded) {
    std::vector<uint8_t> out(encoded.size());
    int32_t n = imu_cobs_decode(bytes_ptr(encoded), encoded.size(), out.data(), out.size());
    if (n < 0) {
        throw nb::value_error("not a valid COBS string (a zero byte inside, or a block running past the end)");
    }
    return to_bytes(out.data(), static_cast<size_t>(n));
}

// Wire bytes of one frame, including the trailing 0x00.
nb::bytes frame_encode(uint8_t version, uint8_t type, uint16_t seq, uint32_t t_us, const nb::bytes &payload) {
    ImuFrameHeader h{version, type, seq, t_us};
    uint8_t out[IMU_MAX_WIRE];
    int32_t n = imu_frame_encode(&h, bytes_ptr(payload), payload.size(), out, sizeof out);
    if (n < 0) {
        throw nb::value_error(("payload of " + std::to_string(payload.size()) + " bytes exceeds the protocol's " +
                               std::to_string(IMU_MAX_PAYLOAD))
                                  .c_str());
    }
    return to_bytes(out, static_cast<size_t>(n));
}

// The C stream decoder with Python-friendly push().
struct FrameDecoder {
    ImuFrameDecoder dec;

    FrameDecoder() { imu_frame_decoder_init(&dec); }

    // Feed bytes; return the frames (of any protocol version) they complete, in order.
    nb::list push(const nb::bytes &data) {
        nb::list frames;
        const uint8_t *p = bytes_ptr(data);
        ImuFrame f;
        for (size_t i = 0; i < data.size(); i++) {
            ImuDecodeResult r = imu_frame_decoder_push(&dec, p[i], &f);
            if (r == IMU_DECODE_FRAME || r == IMU_DECODE_VERSION) {
                frames.append(FrameTuple(f.header.version, f.header.type, f.header.seq, f.header.t_us,
                                         to_bytes(f.payload, f.payload_len)));
            }
        }
        return frames;
    }
};

// SAMPLE payload (21 B) from raw counts.
nb::bytes pack_sample(const Counts3 &acc, const Counts3 &gyr, const Counts3 &mag, int16_t temp, uint8_t flags) {
    ImuMsgSample s{};
    for (size_t i = 0; i < 3; i++) {
        s.acc[i] = acc[i];
        s.gyr[i] = gyr[i];
        s.mag[i] = mag[i];
    }
    s.temp = temp;
    s.flags = flags;
    uint8_t out[IMU_MSG_SAMPLE_LEN];
    return to_bytes(out, imu_msg_sample_pack(&s, out, sizeof out));
}

// (acc, gyr, mag, temp, flags) of a SAMPLE payload; ValueError unless it is 21 bytes.
nb::tuple unpack_sample(const nb::bytes &payload) {
    ImuMsgSample s;
    if (imu_msg_sample_unpack(bytes_ptr(payload), payload.size(), &s) != IMU_MSG_OK) {
        throw nb::value_error(("SAMPLE payload of " + std::to_string(payload.size()) + " bytes, expected " +
                               std::to_string(IMU_MSG_SAMPLE_LEN))
                                  .c_str());
    }
    return nb::make_tuple(nb::make_tuple(s.acc[0], s.acc[1], s.acc[2]), nb::make_tuple(s.gyr[0], s.gyr[1], s.gyr[2]),
                          nb::make_tuple(s.mag[0], s.mag[1], s.mag[2]), s.temp, s.flags);
}

} // namespace

NB_MODULE(_core, m) {
    m.doc() = "The C core of imuarm (frames, messages), compiled with the firmware's flags.";
    m.attr("PROTOCOL_VERSION") = IMU_PROTOCOL_VERSION;
    m.attr("MAX_PAYLOAD") = IMU_MAX_PAYLOAD;
    m.attr("MAX_ENCODED") = IMU_MAX_ENCODED;
    m.attr("SCHEMA_HASH") = static_cast<uint32_t>(IMU_SCHEMA_HASH);

    m.def("crc16", &crc16, nb::arg("data"), nb::arg("init") = 0xFFFF,
          "CRC-16/CCITT-FALSE of data (imu_crc16_ccitt), continuing from init.");
    m.def("cobs_encode", &cobs_encode, nb::arg("raw"), "COBS-encode raw bytes; no delimiter is appended.");
    m.def("cobs_decode", &cobs_decode, nb::arg("encoded"),
          "Undo COBS (delimiter not included); ValueError for an invalid string.");
    m.def("frame_encode", &frame_encode, nb::arg("version"), nb::arg("type"), nb::arg("seq"), nb::arg("t_us"),
          nb::arg("payload"), "Wire bytes of one frame: COBS(header | payload | crc16) followed by 0x00.");
    m.def("pack_sample", &pack_sample, nb::arg("acc"), nb::arg("gyr"), nb::arg("mag"), nb::arg("temp"),
          nb::arg("flags"), "SAMPLE payload (21 bytes) of raw counts.");
    m.def("unpack_sample", &unpack_sample, nb::arg("payload"),
          "(acc, gyr, mag, temp, flags) of a 21-byte SAMPLE payload; ValueError for another length.");

    nb::class_<FrameDecoder>(m, "FrameDecoder", "Stream decoder (imu_frame_decoder_push): bytes in, frames out.")
        .def(nb::init<>())
        .def("push", &FrameDecoder::push, nb::arg("data"),
             "Feed bytes; returns the completed frames as (version, type, seq, t_us, payload) tuples. Frames of "
             "another protocol version are returned too (and counted in frames_version); corrupt ones are counted.")
        .def_prop_ro("frames_ok", [](const FrameDecoder &d) { return d.dec.frames_ok; })
        .def_prop_ro("frames_corrupt", [](const FrameDecoder &d) { return d.dec.frames_corrupt; })
        .def_prop_ro("frames_version", [](const FrameDecoder &d) { return d.dec.frames_version; })
        .def_prop_ro("bytes_discarded", [](const FrameDecoder &d) { return d.dec.bytes_discarded; })
        .def_prop_ro(
            "last_error", [](const FrameDecoder &d) { return std::string(imu_frame_status_name(d.dec.error)); },
            "Reason of the last corrupt frame: 'cobs', 'length' or 'crc' ('ok' before any).");

    register_ekf6(m);
    register_ahrs(m);
    register_law(m);
    register_cal(m);
    register_limits(m);
}
