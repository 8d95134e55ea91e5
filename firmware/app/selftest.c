/* SELF_TEST without blocking: ADXL345 electrostatic self-test and HMC58x3 positive bias, as timed steps.
 *
 * Steps are 2.5 ms apart (the ADXL345 runs at 400 Hz meanwhile); step k does:
 *   0      acc: +-16 g, 400 Hz, force off; mag: positive bias, gain 5, start measurement 1 (old gain: dropped)
 *   4..7   acc: four readings, force off            8   mag: read and drop 1, start 2; acc: force on
 *   12..15 acc: four readings, force on            16   mag: read 2 (the bias field); gyro: temperature
 *   17     restore the configuration, send the ACK
 * The settling times (4 output periods after a change) follow the ADXL345 data sheet's self-test advice.
 * Pass limits are those of the virtual handheld (imuarm.chips): ADXL345 Table 1 at 2.5 V, HMC5883L
 * 243..575 LSB at gain 5, and a die temperature of -30..85 degC for the ITG-3200, which has no self-test.
 */
#include <string.h>

#include "app_internal.h"
#include "imuarm/chips.h"

#define STEP_US 2500u
#define LAST_STEP 17u

static const int16_t acc_lo[3] = IMU_ADXL345_SELF_TEST_MIN_LSB, acc_hi[3] = IMU_ADXL345_SELF_TEST_MAX_LSB;

ImuAckStatus imu_selftest_begin(ImuApp *app, uint16_t cmd_seq, uint32_t now_us) {
    ImuSelfTest *st = &app->selftest;
    int r;
    if (app->content != 0u || st->active) {
        return IMU_ACK_INVALID_STATE;
    }
    if (app->sampler.faults & (IMU_FAULT_ACC | IMU_FAULT_GYR | IMU_FAULT_MAG)) {
        return IMU_ACK_SENSOR_FAULT; /* a chip that does not answer cannot be tested */
    }
    memset(st, 0, sizeof *st);
    st->cmd_seq = cmd_seq;
    if ((r = imu_adxl345_self_test_mode(&app->acc, 0)) != IMU_I2C_OK) {
        imu_sampler_error(app, IMU_SENSOR_ACC, r, now_us);
        st->failed_bus = 1;
    }
    if ((r = imu_hmc58x3_self_test_begin(&app->mag)) != IMU_I2C_OK) {
        imu_sampler_error(app, IMU_SENSOR_MAG, r, now_us);
        st->failed_bus = 1;
    }
    st->active = 1;
    st->step = 1u;
    st->next_us = now_us + STEP_US;
    return IMU_ACK_OK;
}

static void acc_accumulate(ImuApp *app, int32_t sum[3], uint32_t now_us) {
    int16_t v[3];
    int r = imu_adxl345_read(&app->acc, v), i;
    if (r != IMU_I2C_OK) {
        imu_sampler_error(app, IMU_SENSOR_ACC, r, now_us);
        app->selftest.failed_bus = 1;
        return;
    }
    for (i = 0; i < 3; i++) {
        sum[i] += v[i];
    }
}

/* Read the positive-bias measurement; `keep` 0 drops it. Then start the next one if asked. */
static void mag_measurement(ImuApp *app, int keep, int start_next, uint32_t now_us) {
    uint8_t status = 0u;
    int r = imu_hmc58x3_status(&app->mag, &status);
    int16_t v[3] = {0, 0, 0};
    if (r == IMU_I2C_OK && (status & IMU_HMC58X3_STATUS_RDY)) {
        r = imu_hmc58x3_read(&app->mag, v);
    }
    if (r == IMU_I2C_OK && keep) {
        memcpy(app->selftest.mag, v, sizeof v); /* not ready: zeros, which fail the limits */
    }
    if (r == IMU_I2C_OK && start_next) {
        r = imu_hmc58x3_trigger(&app->mag);
    }
    if (r != IMU_I2C_OK) {
        imu_sampler_error(app, IMU_SENSOR_MAG, r, now_us);
        app->selftest.failed_bus = 1;
    }
}

static uint8_t verdict(const ImuSelfTest *st, const int16_t delta[3]) {
    uint8_t passed = 0u;
    int i, acc_ok = 1, mag_ok = 1;
    for (i = 0; i < 3; i++) {
        acc_ok = acc_ok && delta[i] >= acc_lo[i] && delta[i] <= acc_hi[i];
        mag_ok = mag_ok && st->mag[i] >= IMU_HMC_SELF_TEST_MIN_LSB && st->mag[i] <= IMU_HMC_SELF_TEST_MAX_LSB;
    }
    if (acc_ok) passed |= IMU_SELF_TEST_ACC;
    /* T = 35 + (raw + 13200) / 280 in -30..85 degC  <=>  -31400 <= raw <= 800 */
    if (st->temp >= -31400 && st->temp <= 800) passed |= IMU_SELF_TEST_GYR;
    if (mag_ok) passed |= IMU_SELF_TEST_MAG;
    return passed;
}

static void finish(ImuApp *app, uint32_t now_us) {
    ImuSelfTest *st = &app->selftest;
    ImuMsgSelfTestResult res;
    uint8_t data[IMU_MSG_SELF_TEST_RESULT_LEN];
    size_t n;
    int i;
    if (imu_sampler_configure(app, 1, now_us) != IMU_ACK_OK) {
        st->failed_bus = 1;
    }
    for (i = 0; i < 3; i++) {
        res.acc_delta[i] = (int16_t)((st->acc_on[i] - st->acc_off[i]) / 4);
        res.mag_bias[i] = st->mag[i];
    }
    res.gyr_temp = st->temp;
    res.passed = verdict(st, res.acc_delta);
    n = imu_msg_self_test_result_pack(&res, data, sizeof data);
    st->active = 0;
    imu_app_ack(app, IMU_MSG_SELF_TEST, st->cmd_seq, st->failed_bus ? IMU_ACK_SENSOR_FAULT : IMU_ACK_OK, data, n,
                now_us);
}

static void run_step(ImuApp *app, unsigned k, uint32_t now_us) {
    ImuSelfTest *st = &app->selftest;
    int r;
    if (k >= 4u && k <= 7u) {
        acc_accumulate(app, st->acc_off, now_us);
    } else if (k == 8u) {
        mag_measurement(app, 0, 1, now_us);
        if ((r = imu_adxl345_self_test_mode(&app->acc, 1)) != IMU_I2C_OK) {
            imu_sampler_error(app, IMU_SENSOR_ACC, r, now_us);
            st->failed_bus = 1;
        }
    } else if (k >= 12u && k <= 15u) {
        acc_accumulate(app, st->acc_on, now_us);
    } else if (k == 16u) {
        int16_t g[3];
        mag_measurement(app, 1, 0, now_us);
        if ((r = imu_itg3200_read(&app->gyr, g, &st->temp)) != IMU_I2C_OK) {
            imu_sampler_error(app, IMU_SENSOR_GYR, r, now_us);
            st->failed_bus = 1;
        }
    } else if (k == LAST_STEP) {
        finish(app, now_us);
    }
}

void imu_selftest_step(ImuApp *app, uint32_t now_us) {
    ImuSelfTest *st = &app->selftest;
    if (!st->active || !imu_time_reached(now_us, st->next_us)) {
        return;
    }
    /* one step per call, the next at least STEP_US later: a late main loop lengthens the settling, never
     * shortens it */
    run_step(app, st->step, now_us);
    st->step++;
    st->next_us = now_us + STEP_US;
}
