/* ITG-3200 gyroscope driver (register level, I2C): FS_SEL = 3, DLPF, sample-rate divider, gyro PLL clock. */
#ifndef IMUARM_FW_ITG3200_H
#define IMUARM_FW_ITG3200_H

#include <stdint.h>

#include "imu_driver.h"
#include "imu_hal_clock.h"
#include "imu_hal_i2c.h"

#ifdef __cplusplus
extern "C" {
#endif

#define IMU_ITG3200_ADDR 0x68u /* AD0 low, as on the Sensor Stick */

/* Registers (PS-ITG-3200A section 8) */
#define IMU_ITG3200_REG_WHO_AM_I 0x00u
#define IMU_ITG3200_REG_SMPLRT_DIV 0x15u
#define IMU_ITG3200_REG_DLPF_FS 0x16u
#define IMU_ITG3200_REG_INT_CFG 0x17u
#define IMU_ITG3200_REG_TEMP_OUT_H 0x1Bu
#define IMU_ITG3200_REG_PWR_MGM 0x3Eu

#define IMU_ITG3200_FS_SEL_2000 0x18u /* FS_SEL = 3, the only setting the data sheet allows */
#define IMU_ITG3200_PWR_H_RESET 0x80u
#define IMU_ITG3200_CLK_PLL_X 0x01u     /* PLL with the X gyro as reference (data sheet: preferred to the oscillator) */
#define IMU_ITG3200_RESET_WAIT_US 1500u /* reset and PLL lock (Linux itg3200_core waits 1.5 ms) */

typedef struct {
    const ImuI2cBus *bus;
    uint8_t addr;
    uint8_t dlpf;    /* DLPF_CFG written */
    uint8_t divider; /* SMPLRT_DIV written */
} ImuItg3200;

/** SMPLRT_DIV for an output rate >= rate_hz: F_internal / (div + 1), F_internal 8 kHz at DLPF_CFG 0, else 1 kHz. */
uint8_t imu_itg3200_divider(uint8_t dlpf, uint16_t rate_hz);

/** Check WHO_AM_I (bits 6:1 = 0x34), reset, select the X-gyro PLL clock and wait for it (clock->delay_us). */
int imu_itg3200_init(ImuItg3200 *dev, const ImuI2cBus *bus, uint8_t addr, const ImuClock *clock);

/** SMPLRT_DIV, DLPF_FS = FS_SEL 3 | dlpf, no interrupts; re-selects the PLL clock (also after a bus recovery). */
int imu_itg3200_configure(ImuItg3200 *dev, uint8_t dlpf, uint16_t rate_hz);

/** Burst-read TEMP_OUT and GYRO_X/Y/Z (8 bytes from 0x1B, big-endian). */
int imu_itg3200_read(const ImuItg3200 *dev, int16_t gyr[3], int16_t *temp);

/** Temperature and X, Y, Z from the 8 data bytes. */
void imu_itg3200_decode(const uint8_t raw[8], int16_t gyr[3], int16_t *temp);

/** 1 when an axis sits at an int16 rail (the output clips there). */
int imu_itg3200_saturated(const int16_t gyr[3]);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_ITG3200_H */
