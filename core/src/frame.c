/* Frame layer of the device protocol: CRC-16/CCITT-FALSE, COBS, frame encode/parse and the stream decoder. */
#include "imuarm/frame.h"

#include "imuarm/messages.h"
#include "le.h"

#define COBS_MAX_CODE 0xFFu /* a code byte of 0xFF: 254 data bytes, no zero follows */

uint16_t imu_crc16_ccitt(const uint8_t *data, size_t len, uint16_t crc) {
    size_t i;
    for (i = 0; i < len; i++) {
        int bit;
        crc = (uint16_t)(crc ^ (uint16_t)((uint16_t)data[i] << 8));
        for (bit = 0; bit < 8; bit++) {
            /* MSB first: shift out the top bit and subtract (xor) the polynomial when it was set. */
            uint16_t shifted = (uint16_t)(crc << 1);
            crc = (crc & 0x8000u) ? (uint16_t)(shifted ^ 0x1021u) : shifted;
        }
    }
    return crc;
}

int32_t imu_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap) {
    size_t code_pos = 0; /* where the code byte of the current block goes */
    size_t o = 1;        /* next output position */
    uint8_t code = 1;    /* 1 + data bytes in the current block */
    size_t i;
    if (out_cap < 1u) {
        return IMU_FRAME_ERR_SPACE;
    }
    for (i = 0; i < len; i++) {
        if (in[i] != 0u) {
            if (o >= out_cap) {
                return IMU_FRAME_ERR_SPACE;
            }
            out[o++] = in[i];
            code++;
        }
        /* A zero ends a block; so does a full block (254 data bytes), unless the input ends with it. */
        if (in[i] == 0u || (code == COBS_MAX_CODE && i + 1u < len)) {
            if (o >= out_cap) {
                return IMU_FRAME_ERR_SPACE;
            }
            out[code_pos] = code;
            code_pos = o++;
            code = 1;
        }
    }
    out[code_pos] = code;
    return (int32_t)o;
}

int32_t imu_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t out_cap) {
    size_t i = 0; /* read position; always ahead of o, which makes decoding in place safe */
    size_t o = 0;
    while (i < len) {
        size_t n;
        uint8_t code = in[i++];
        if (code == 0u || (size_t)(code - 1u) > len - i) {
            return IMU_FRAME_ERR_COBS; /* a zero inside, or a block running past the end */
        }
        for (n = 1; n < code; n++) {
            if (in[i] == 0u) {
                return IMU_FRAME_ERR_COBS;
            }
            if (o >= out_cap) {
                return IMU_FRAME_ERR_SPACE;
            }
            out[o++] = in[i++];
        }
        /* Every block but a full one and the last stands for its data followed by a zero. */
        if (code != COBS_MAX_CODE && i < len) {
            if (o >= out_cap) {
                return IMU_FRAME_ERR_SPACE;
            }
            out[o++] = 0u;
        }
    }
    return (int32_t)o;
}

int32_t imu_frame_encode(const ImuFrameHeader *header, const uint8_t *payload, size_t len, uint8_t *out,
                         size_t out_cap) {
    uint8_t raw[IMU_MAX_RAW];
    size_t n = IMU_FRAME_HEADER_LEN + len;
    int32_t encoded;
    if (len > IMU_MAX_PAYLOAD) {
        return IMU_FRAME_ERR_ARG;
    }
    raw[0] = header->version;
    raw[1] = header->type;
    imu_le_put_u16(&raw[2], header->seq);
    imu_le_put_u32(&raw[4], header->t_us);
    if (len > 0u) {
        memcpy(&raw[IMU_FRAME_HEADER_LEN], payload, len);
    }
    imu_le_put_u16(&raw[n], imu_crc16_ccitt(raw, n, IMU_CRC16_INIT));
    n += IMU_FRAME_CRC_LEN;
    encoded = imu_cobs_encode(raw, n, out, out_cap);
    if (encoded < 0) {
        return encoded;
    }
    if ((size_t)encoded >= out_cap) {
        return IMU_FRAME_ERR_SPACE;
    }
    out[encoded] = 0u; /* the delimiter */
    return encoded + 1;
}

ImuFrameStatus imu_frame_parse(const uint8_t *raw, size_t len, ImuFrame *out) {
    size_t payload_len;
    if (len < IMU_MIN_RAW || len > IMU_MAX_RAW) {
        return IMU_FRAME_ERR_LENGTH;
    }
    payload_len = len - IMU_MIN_RAW;
    if (imu_le_get_u16(&raw[len - IMU_FRAME_CRC_LEN]) !=
        imu_crc16_ccitt(raw, len - IMU_FRAME_CRC_LEN, IMU_CRC16_INIT)) {
        return IMU_FRAME_ERR_CRC;
    }
    out->header.version = raw[0];
    out->header.type = raw[1];
    out->header.seq = imu_le_get_u16(&raw[2]);
    out->header.t_us = imu_le_get_u32(&raw[4]);
    out->payload_len = payload_len;
    if (payload_len > 0u) {
        memcpy(out->payload, &raw[IMU_FRAME_HEADER_LEN], payload_len);
    }
    /* The payload length for the type is the message layer's check (imu_msg_payload_ok): a device answers a
     * command of the wrong length with BAD_LENGTH, so such a frame must reach it. */
    return raw[0] == IMU_PROTOCOL_VERSION ? IMU_FRAME_OK : IMU_FRAME_ERR_VERSION;
}

void imu_frame_decoder_init(ImuFrameDecoder *dec) {
    memset(dec, 0, sizeof *dec);
    dec->error = IMU_FRAME_OK;
}

/** Add n to a counter, stopping at its maximum. */
static uint32_t saturating_add(uint32_t counter, size_t n) {
    return (n > (size_t)(UINT32_MAX - counter)) ? UINT32_MAX : counter + (uint32_t)n;
}

/** Count a dropped frame of `len` bytes and report it. */
static ImuDecodeResult decoder_reject(ImuFrameDecoder *dec, ImuFrameStatus reason, size_t len) {
    dec->error = reason;
    dec->frames_corrupt = saturating_add(dec->frames_corrupt, 1u);
    dec->bytes_discarded = saturating_add(dec->bytes_discarded, len);
    return IMU_DECODE_CORRUPT;
}

/** Decode and check the bytes collected before a delimiter. */
static ImuDecodeResult decoder_finish(ImuFrameDecoder *dec, ImuFrame *out) {
    size_t len = dec->len;
    int32_t raw_len;
    ImuFrameStatus status;
    dec->len = 0;
    if (dec->overlong) {
        dec->overlong = false; /* its bytes were counted as they were dropped */
        return decoder_reject(dec, IMU_FRAME_ERR_LENGTH, 0u);
    }
    if (len == 0u) {
        return IMU_DECODE_NONE; /* an empty frame: a sender's flush, not an error */
    }
    raw_len = imu_cobs_decode(dec->buf, len, dec->buf, sizeof dec->buf);
    if (raw_len < 0) {
        return decoder_reject(dec, IMU_FRAME_ERR_COBS, len);
    }
    status = imu_frame_parse(dec->buf, (size_t)raw_len, out);
    if (status == IMU_FRAME_ERR_VERSION) {
        dec->frames_version = saturating_add(dec->frames_version, 1u);
        return IMU_DECODE_VERSION;
    }
    if (status != IMU_FRAME_OK) {
        return decoder_reject(dec, status, len);
    }
    dec->frames_ok = saturating_add(dec->frames_ok, 1u);
    return IMU_DECODE_FRAME;
}

ImuDecodeResult imu_frame_decoder_push(ImuFrameDecoder *dec, uint8_t byte, ImuFrame *out) {
    if (byte == 0u) {
        return decoder_finish(dec, out);
    }
    if (dec->overlong) {
        dec->bytes_discarded = saturating_add(dec->bytes_discarded, 1u);
    } else if (dec->len < IMU_MAX_ENCODED) {
        dec->buf[dec->len++] = byte;
    } else {
        /* Longer than any legal frame: drop what was kept and everything up to the next delimiter. */
        dec->bytes_discarded = saturating_add(dec->bytes_discarded, dec->len + 1u);
        dec->len = 0;
        dec->overlong = true;
    }
    return IMU_DECODE_NONE;
}

const char *imu_frame_status_name(ImuFrameStatus status) {
    switch (status) {
        case IMU_FRAME_OK: return "ok";
        case IMU_FRAME_ERR_COBS: return "cobs";
        case IMU_FRAME_ERR_LENGTH: return "length";
        case IMU_FRAME_ERR_CRC: return "crc";
        case IMU_FRAME_ERR_VERSION: return "version";
        case IMU_FRAME_ERR_SPACE: return "space";
        case IMU_FRAME_ERR_ARG: return "arg";
    }
    return "unknown";
}
