/* Test rig: a fake clock, the three chip emulators on a fake bus, a static or scripted truth. */
#ifndef IMUARM_FW_RIG_H
#define IMUARM_FW_RIG_H

#include <string.h>

#include "emul.h"
#include "motion.h"

typedef struct {
    uint32_t now_us;
} FakeTime;

static inline uint32_t fake_now(void *ctx) { return ((FakeTime *)ctx)->now_us; }

static inline void fake_delay(void *ctx, uint32_t us) {
    ((FakeTime *)ctx)->now_us += us; /* a busy wait on the fake clock just moves time on */
}

typedef struct {
    FakeTime time;
    ImuClock clock;
    ImuMotion motion;
    ImuTruth fixed; /* used when use_fixed: the truth every chip senses */
    int use_fixed;
    ImuTruthSource truth;
    ImuFakeBus fake;
    ImuI2cBus bus;
    ImuEmulAdxl345 acc;
    ImuEmulItg3200 gyr;
    ImuEmulHmc58x3 mag;
} Rig;

static inline void rig_sense(void *ctx, double t_s, ImuTruth *out) {
    Rig *r = (Rig *)ctx;
    if (r->use_fixed) {
        *out = r->fixed;
    } else {
        imu_motion_sense(&r->motion, t_s, out);
    }
}

/* A rig whose chips feel `fixed` (zero rates, 1 g up on z, a field) until a test changes it. */
static inline void rig_init(Rig *r, int mag_part, uint32_t t0_us) {
    memset(r, 0, sizeof *r);
    r->time.now_us = t0_us;
    r->clock.now_us = fake_now;
    r->clock.delay_us = fake_delay;
    r->clock.ctx = &r->time;
    imu_motion_init(&r->motion, IMU_MOTION_STATIC);
    r->use_fixed = 1;
    r->fixed.acc_m_s2[2] = 9.80665;
    r->fixed.mag_ut[0] = 10.0;
    r->fixed.mag_ut[1] = -20.0;
    r->fixed.mag_ut[2] = 30.0;
    r->fixed.temp_c = 30.0;
    r->truth.sense = rig_sense;
    r->truth.ctx = r;
    imu_fakebus_init(&r->fake, &r->clock);
    imu_emul_adxl345_init(&r->acc, &r->truth);
    imu_emul_itg3200_init(&r->gyr, &r->truth);
    imu_emul_hmc58x3_init(&r->mag, mag_part, &r->truth);
    imu_fakebus_attach(&r->fake, &r->acc.base);
    imu_fakebus_attach(&r->fake, &r->gyr.base);
    imu_fakebus_attach(&r->fake, &r->mag.base);
    r->bus = imu_fakebus_hal(&r->fake);
}

#endif /* IMUARM_FW_RIG_H */
