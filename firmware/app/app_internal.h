/* Functions shared by the app's files (not part of its public interface). */
#ifndef IMUARM_FW_APP_INTERNAL_H
#define IMUARM_FW_APP_INTERNAL_H

#include "imu_app.h"
#include "tx.h"

/* Dependencies point one way: app.c (main loop) -> commands.c -> selftest.c -> sampler.c -> tx.c (the leaf). */

/* commands.c */
void imu_app_execute(ImuApp *app, const ImuFrame *frame, uint32_t now_us);
/* Parse the store again (after WRITE_CALIB, a gain change or a load at boot). */
void imu_app_recalibrate(ImuApp *app);

/* sampler.c */
void imu_sampler_start_all(ImuApp *app, uint32_t now_us);
void imu_sampler_stream_start(ImuApp *app, uint32_t now_us);
/* Apply the settings to the working chips: IMU_ACK_OK, or IMU_ACK_SENSOR_FAULT when one did not answer. */
ImuAckStatus imu_sampler_configure(ImuApp *app, int mag_too, uint32_t now_us);
/* Read what is due; fills the SAMPLE and says whether the magnetometer reading is new. */
void imu_sampler_take(ImuApp *app, uint32_t now_us, ImuMsgSample *sample, int *mag_fresh);
/* Retries of faulted sensors. */
void imu_sampler_maintain(ImuApp *app, uint32_t now_us);
/* Count a failed transaction of `sensor` and recover the bus when SDA is stuck. */
void imu_sampler_error(ImuApp *app, int sensor, int result, uint32_t now_us);
/* Earliest time the sampler has work while idle: a retry of a faulted sensor, the magnetometer refresh (0: none). */
int imu_sampler_next_retry(const ImuApp *app, uint32_t *t_us);

/* selftest.c */
ImuAckStatus imu_selftest_begin(ImuApp *app, uint16_t cmd_seq, uint32_t now_us);
void imu_selftest_step(ImuApp *app, uint32_t now_us);

#endif /* IMUARM_FW_APP_INTERNAL_H */
