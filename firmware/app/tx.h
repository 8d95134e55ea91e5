/* Frames out (app/tx.c): send, ACK and the saturating counters; the app's leaf, which depends on no other app file. */
#ifndef IMUARM_FW_TX_H
#define IMUARM_FW_TX_H

#include "imu_app.h"

/* Frame `payload` as message `type` at device time t_us into the transmit ring. Every frame takes the next
 * sequence number; one that does not fit is dropped and counted (tx_overruns). */
void imu_app_send(ImuApp *app, uint8_t type, const uint8_t *payload, size_t len, uint32_t t_us);
/* The ACK of command (cmd_type, cmd_seq): the reply data go with IMU_ACK_OK only. */
void imu_app_ack(ImuApp *app, uint8_t cmd_type, uint16_t cmd_seq, ImuAckStatus status, const uint8_t *data, size_t len,
                 uint32_t now_us);
/* +1 that stops at UINT16_MAX (the STATUS counters never wrap to look healthy again). */
void imu_app_sat_inc16(uint16_t *counter);

#endif /* IMUARM_FW_TX_H */
