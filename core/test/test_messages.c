/* Tests of core/messages: 16-bit sign handling, float bytes, length rules and refusals. */
#include <string.h>

#include "check.h"
#include "imuarm/messages.h"

/** A SAMPLE payload whose 16-bit fields are all `lo`, `hi` (little-endian). */
static void fill_sample_payload(uint8_t *p, uint8_t lo, uint8_t hi) {
    size_t i;
    for (i = 0; i < 20u; i += 2u) {
        p[i] = lo;
        p[i + 1u] = hi;
    }
    p[20] = 0;
}

/** Unpack a SAMPLE of all-equal 16-bit fields and check every field is `want`. */
static void check_sample_words(uint8_t lo, uint8_t hi, int want) {
    uint8_t p[IMU_MSG_SAMPLE_LEN];
    ImuMsgSample s;
    size_t i;
    fill_sample_payload(p, lo, hi);
    if (!CHECK_INT(imu_msg_sample_unpack(p, sizeof p, &s), IMU_MSG_OK)) {
        return;
    }
    for (i = 0; i < 3u; i++) {
        CHECK_INT(s.acc[i], want);
        CHECK_INT(s.gyr[i], want);
        CHECK_INT(s.mag[i], want);
    }
    CHECK_INT(s.temp, want);
}

static void words_0x8000_0xffff_0x7fff_read_as_signed_16_bit(void) {
    check_sample_words(0x00, 0x80, -32768);
    check_sample_words(0xFF, 0xFF, -1);
    check_sample_words(0xFF, 0x7F, 32767);
    check_sample_words(0x37, 0xFF, -201); /* the Razor porting bug: 65335 when the int16 cast is missing */
}

static void negative_counts_pack_as_twos_complement(void) {
    ImuMsgSample s = {{-32768, -1, 32767}, {0, 1, -2}, {-4096, 0, 0}, -13200, 0x1F};
    static const uint8_t want[] = {0x00, 0x80, 0xFF, 0xFF, 0xFF, 0x7F, 0x00, 0x00, 0x01, 0x00, 0xFE,
                                   0xFF, 0x00, 0xF0, 0x00, 0x00, 0x00, 0x00, 0x70, 0xCC, 0x1F};
    uint8_t out[IMU_MSG_SAMPLE_LEN];
    CHECK_INT(imu_msg_sample_pack(&s, out, sizeof out), IMU_MSG_SAMPLE_LEN);
    CHECK_BYTES(out, sizeof out, want, sizeof want);
}

static void attitude_floats_are_ieee_little_endian(void) {
    ImuMsgAttitude a = {{1.0f, -0.0f, 0.5f, -2.0f}, 0x05};
    static const uint8_t want[] = {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x80, 0x00,
                                   0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0xC0, 0x05};
    uint8_t out[IMU_MSG_ATTITUDE_LEN];
    ImuMsgAttitude back;
    CHECK_INT(imu_msg_attitude_pack(&a, out, sizeof out), IMU_MSG_ATTITUDE_LEN);
    CHECK_BYTES(out, sizeof out, want, sizeof want);
    CHECK_INT(imu_msg_attitude_unpack(out, sizeof out, &back), IMU_MSG_OK);
    CHECK(memcmp(&back.q, &a.q, sizeof a.q) == 0); /* bit for bit, so -0.0 keeps its sign */
}

static void unpack_refuses_a_wrong_length(void) {
    uint8_t p[IMU_MAX_PAYLOAD];
    ImuMsgSample s;
    ImuMsgStatus st;
    ImuMsgIdentifyInfo id;
    ImuMsgAck ack;
    memset(p, 0, sizeof p);
    CHECK_INT(imu_msg_sample_unpack(p, IMU_MSG_SAMPLE_LEN - 1u, &s), IMU_MSG_ERR_LENGTH);
    CHECK_INT(imu_msg_sample_unpack(p, IMU_MSG_SAMPLE_LEN + 1u, &s), IMU_MSG_ERR_LENGTH);
    CHECK_INT(imu_msg_status_unpack(p, 10u, &st), IMU_MSG_ERR_LENGTH);
    CHECK_INT(imu_msg_identify_info_unpack(p, 24u, &id), IMU_MSG_ERR_LENGTH);
    CHECK_INT(imu_msg_ack_unpack(p, 3u, &ack), IMU_MSG_ERR_LENGTH);
    CHECK_INT(imu_msg_ack_unpack(p, IMU_MAX_PAYLOAD, &ack), IMU_MSG_OK);
    CHECK_INT(ack.data_len, IMU_MSG_ACK_DATA_MAX);
}

static void pack_refuses_a_small_buffer(void) {
    ImuMsgSample s;
    ImuMsgIdentifyInfo id;
    uint8_t out[IMU_MAX_PAYLOAD];
    memset(&s, 0, sizeof s);
    memset(&id, 0, sizeof id);
    CHECK_INT(imu_msg_sample_pack(&s, out, IMU_MSG_SAMPLE_LEN - 1u), 0);
    CHECK_INT(imu_msg_identify_info_pack(&id, out, IMU_MSG_IDENTIFY_INFO_LEN - 1u), 0);
}

static void calib_chunks_check_their_length_field(void) {
    ImuMsgWriteCalib w;
    uint8_t out[IMU_MAX_PAYLOAD];
    static const uint8_t mismatch[] = {0x02, 0x00, 0x03, 0xAA, 0xBB};
    memset(&w, 0, sizeof w);
    w.length = IMU_CALIB_CHUNK_MAX + 1u;
    CHECK_INT(imu_msg_write_calib_pack(&w, out, sizeof out), 0);
    w.length = IMU_CALIB_CHUNK_MAX;
    CHECK_INT(imu_msg_write_calib_pack(&w, out, sizeof out), 3u + IMU_CALIB_CHUNK_MAX);
    CHECK_INT(imu_msg_write_calib_unpack(mismatch, sizeof mismatch, &w), IMU_MSG_ERR_RANGE);
    CHECK_INT(imu_msg_calib_data_unpack(mismatch, 2u, &w), IMU_MSG_ERR_LENGTH);
}

static void ack_packs_its_data_after_the_header(void) {
    ImuMsgAck ack;
    uint8_t out[IMU_MAX_PAYLOAD];
    static const uint8_t want[] = {0x40, 0x34, 0x12, 0x00, 0xEF, 0xBE, 0xAD, 0xDE};
    memset(&ack, 0, sizeof ack);
    ack.cmd_type = IMU_MSG_PING;
    ack.cmd_seq = 0x1234u;
    ack.status = IMU_ACK_OK;
    ack.data_len = 4u;
    memcpy(ack.data, &want[4], 4u);
    CHECK_INT(imu_msg_ack_pack(&ack, out, sizeof out), sizeof want);
    CHECK_BYTES(out, sizeof want, want, sizeof want);
    ack.data_len = IMU_MSG_ACK_DATA_MAX + 1u;
    CHECK_INT(imu_msg_ack_pack(&ack, out, sizeof out), 0);
}

static void payload_rules_follow_the_message_table(void) {
    CHECK(imu_msg_payload_ok(IMU_MSG_SAMPLE, 21u));
    CHECK(!imu_msg_payload_ok(IMU_MSG_SAMPLE, 20u));
    CHECK(imu_msg_payload_ok(IMU_MSG_ATTITUDE, 17u));
    CHECK(!imu_msg_payload_ok(IMU_MSG_ACK, 3u));
    CHECK(imu_msg_payload_ok(IMU_MSG_ACK, 4u));
    CHECK(imu_msg_payload_ok(IMU_MSG_ACK, 29u));
    CHECK(imu_msg_payload_ok(IMU_MSG_STATUS, 11u));
    CHECK(!imu_msg_payload_ok(IMU_MSG_IDENTIFY, 1u));
    CHECK(imu_msg_payload_ok(IMU_MSG_GET_STATUS, 0u));
    CHECK(!imu_msg_payload_ok(IMU_MSG_WRITE_CALIB, 2u));
    CHECK(imu_msg_payload_ok(IMU_MSG_WRITE_CALIB, 67u));
    CHECK(imu_msg_payload_ok(0x7Eu, 13u)); /* unknown command: left to the device to refuse */
}

int main(void) {
    check_run("words 0x8000 0xffff 0x7fff read as signed 16 bit", words_0x8000_0xffff_0x7fff_read_as_signed_16_bit);
    check_run("negative counts pack as two's complement", negative_counts_pack_as_twos_complement);
    check_run("attitude floats are IEEE little-endian", attitude_floats_are_ieee_little_endian);
    check_run("unpack refuses a wrong length", unpack_refuses_a_wrong_length);
    check_run("pack refuses a small buffer", pack_refuses_a_small_buffer);
    check_run("calib chunks check their length field", calib_chunks_check_their_length_field);
    check_run("ack packs its data after the header", ack_packs_its_data_after_the_header);
    check_run("payload rules follow the message table", payload_rules_follow_the_message_table);
    return check_summary();
}
