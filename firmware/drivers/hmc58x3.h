/* HMC5843 / HMC5883L magnetometer driver (register level, I2C): the part is configured, not detected. */
#ifndef IMUARM_FW_HMC58X3_H
#define IMUARM_FW_HMC58X3_H

#include <stdint.h>

#include "imu_driver.h"
#include "imu_hal_i2c.h"

#ifdef __cplusplus
extern "C" {
#endif

#define IMU_HMC58X3_ADDR 0x1Eu

/* Registers (same map on both parts) */
#define IMU_HMC58X3_REG_CRA 0x00u
#define IMU_HMC58X3_REG_CRB 0x01u
#define IMU_HMC58X3_REG_MODE 0x02u
#define IMU_HMC58X3_REG_DATA 0x03u
#define IMU_HMC58X3_REG_STATUS 0x09u
#define IMU_HMC58X3_REG_ID_A 0x0Au

#define IMU_HMC58X3_MODE_CONTINUOUS 0x00u
#define IMU_HMC58X3_MODE_SINGLE 0x01u
#define IMU_HMC58X3_MODE_IDLE 0x02u
#define IMU_HMC58X3_STATUS_RDY 0x01u
#define IMU_HMC58X3_STATUS_LOCK 0x02u
#define IMU_HMC58X3_MS_POSITIVE_BIAS 0x01u
#define IMU_HMC58X3_OVERFLOW (-4096)
#define IMU_HMC58X3_SELF_TEST_GAIN 5u
/* A single measurement takes about 6 ms (HMC5883L: 160 Hz in single mode). */
#define IMU_HMC58X3_CONVERSION_US 6000u

/* The two parts answer with the same ID ("H43"), so the firmware is told which one it has. */
typedef enum { IMU_HMC5843 = 1, IMU_HMC5883L = 2 } ImuHmcPart;

/*
 * The driver runs the chip in single-measurement mode, triggered by the firmware at the configured data-output
 * rate: a reading is fresh exactly when the firmware asked for it and RDY says it is done. (In continuous
 * mode RDY stays set after a read, so a stale repeat cannot be told from a new conversion.)
 */
typedef struct {
    const ImuI2cBus *bus;
    uint8_t addr;
    ImuHmcPart part;
    uint8_t gain;    /* CRB GN written */
    uint8_t rate;    /* DO code: the trigger rate */
    uint8_t discard; /* 1: the pending conversion used the previous gain (data sheet) and is thrown away */
} ImuHmc58x3;

/** Period of DO code `rate` (0..6) for the part, in us; 0 for a bad code. */
uint32_t imu_hmc58x3_period_us(ImuHmcPart part, uint8_t rate);

/** Check the ID registers ('H', '4', '3') and remember the part. */
int imu_hmc58x3_init(ImuHmc58x3 *dev, const ImuI2cBus *bus, uint8_t addr, ImuHmcPart part);

/** CRA (rate code, normal measurement; no averaging on the 5883L), CRB (gain), then trigger a conversion. */
int imu_hmc58x3_configure(ImuHmc58x3 *dev, uint8_t gain, uint8_t rate);

/** Start one measurement (MODE = single). */
int imu_hmc58x3_trigger(const ImuHmc58x3 *dev);

/** Read STATUS (RDY, LOCK). */
int imu_hmc58x3_status(const ImuHmc58x3 *dev, uint8_t *status);

/** Burst-read the six data bytes (all six: the chip locks its output until they are read) into X, Y, Z. */
int imu_hmc58x3_read(const ImuHmc58x3 *dev, int16_t mag[3]);

/** X, Y, Z from the six data bytes: big-endian, in the part's order (HMC5843 X Y Z, HMC5883L X Z Y). */
void imu_hmc58x3_decode(ImuHmcPart part, const uint8_t raw[6], int16_t mag[3]);

/** 1 when an axis reads -4096 (ADC overflow or underflow; not a measurement). */
int imu_hmc58x3_overflow(const int16_t mag[3]);

/** Positive-bias self-test set-up: CRA with MS = 01 (the 5883L averages 8), CRB gain 5, trigger. */
int imu_hmc58x3_self_test_begin(ImuHmc58x3 *dev);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_HMC58X3_H */
