/* Frames out: the transmit ring, the sequence counter, ACKs, the STATUS record and its saturating counters.
 *
 * A leaf of the app: it uses only the ImuApp it is given and the core's framing, so that the main loop (app.c),
 * the command handlers, the sampler and the self-test all depend on it and it on none of them. */
#include <string.h>

#include "tx.h"

void imu_app_sat_inc16(uint16_t *counter) {
    if (*counter < UINT16_MAX) {
        (*counter)++;
    }
}

void imu_app_send(ImuApp *app, uint8_t type, const uint8_t *payload, size_t len, uint32_t t_us) {
    ImuFrameHeader h;
    uint8_t wire[IMU_MAX_WIRE];
    int32_t n;
    size_t i, tail;
    h.version = IMU_PROTOCOL_VERSION;
    h.type = type;
    h.seq = app->tx_seq;
    h.t_us = t_us;
    n = imu_frame_encode(&h, payload, len, wire, sizeof wire);
    if (n <= 0) {
        return;
    }
    /* one counter for all frames; a frame dropped for lack of room still uses its number, so the host counts
     * it as lost */
    app->tx_seq = (uint16_t)(app->tx_seq + 1u);
    if (IMU_APP_TX_CAPACITY - app->tx_len < (size_t)n) {
        imu_app_sat_inc16(&app->counters.tx_overruns);
        return;
    }
    tail = (app->tx_head + app->tx_len) % IMU_APP_TX_CAPACITY;
    for (i = 0u; i < (size_t)n; i++) {
        app->tx[(tail + i) % IMU_APP_TX_CAPACITY] = wire[i];
    }
    app->tx_len += (size_t)n;
}

void imu_app_ack(ImuApp *app, uint8_t cmd_type, uint16_t cmd_seq, ImuAckStatus status, const uint8_t *data, size_t len,
                 uint32_t now_us) {
    ImuMsgAck ack;
    uint8_t payload[IMU_MAX_PAYLOAD];
    size_t n;
    ack.cmd_type = cmd_type;
    ack.cmd_seq = cmd_seq;
    ack.status = (uint8_t)status;
    ack.data_len = status == IMU_ACK_OK ? len : 0u;
    if (ack.data_len > 0u) {
        memcpy(ack.data, data, ack.data_len);
    }
    n = imu_msg_ack_pack(&ack, payload, sizeof payload);
    if (n > 0u) {
        imu_app_send(app, IMU_MSG_ACK, payload, n, now_us);
    }
}

const uint8_t *imu_app_tx_peek(const ImuApp *app, size_t *n) {
    size_t run = IMU_APP_TX_CAPACITY - app->tx_head;
    *n = app->tx_len < run ? app->tx_len : run;
    return &app->tx[app->tx_head];
}

void imu_app_tx_consume(ImuApp *app, size_t n) {
    if (n > app->tx_len) {
        n = app->tx_len;
    }
    app->tx_head = (app->tx_head + n) % IMU_APP_TX_CAPACITY;
    app->tx_len -= n;
}

ImuMsgStatus imu_app_status(const ImuApp *app) {
    ImuMsgStatus s = app->counters;
    s.faults = app->sampler.faults;
    return s;
}
