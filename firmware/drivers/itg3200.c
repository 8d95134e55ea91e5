/* ITG-3200 driver: identification, reset, PLL clock, rate and low-pass, burst reads. */
#include "itg3200.h"

#include "imu_bytes.h"

uint8_t imu_itg3200_divider(uint8_t dlpf, uint16_t rate_hz) {
    uint16_t f_internal = dlpf == 0u ? 8000u : 1000u;
    uint16_t div;
    if (rate_hz == 0u || rate_hz >= f_internal) {
        return 0u;
    }
    /* largest divider whose rate f/(div+1) is still >= rate_hz, so that every timer tick sees a new value */
    div = (uint16_t)(f_internal / rate_hz - 1u);
    return div > 255u ? 255u : (uint8_t)div;
}

int imu_itg3200_init(ImuItg3200 *dev, const ImuI2cBus *bus, uint8_t addr, const ImuClock *clock) {
    uint8_t id = 0u;
    int r;
    dev->bus = bus;
    dev->addr = addr;
    dev->dlpf = 0u;
    dev->divider = 0u;
    r = imu_i2c_read_u8(bus, addr, IMU_ITG3200_REG_WHO_AM_I, &id);
    if (r != IMU_I2C_OK) {
        return r;
    }
    if (((id >> 1) & 0x3Fu) != 0x34u) {
        return IMU_DRV_ERR_ID;
    }
    r = imu_i2c_write_u8(bus, addr, IMU_ITG3200_REG_PWR_MGM, IMU_ITG3200_PWR_H_RESET);
    if (r != IMU_I2C_OK) {
        return r;
    }
    if (clock != NULL && clock->delay_us != NULL) {
        clock->delay_us(clock->ctx, IMU_ITG3200_RESET_WAIT_US);
    }
    r = imu_i2c_write_u8(bus, addr, IMU_ITG3200_REG_PWR_MGM, IMU_ITG3200_CLK_PLL_X);
    if (r == IMU_I2C_OK && clock != NULL && clock->delay_us != NULL) {
        clock->delay_us(clock->ctx, IMU_ITG3200_RESET_WAIT_US);
    }
    return r;
}

int imu_itg3200_configure(ImuItg3200 *dev, uint8_t dlpf, uint16_t rate_hz) {
    uint8_t div = imu_itg3200_divider(dlpf, rate_hz), fs = 0u;
    int r;
    if (dlpf > 6u || rate_hz == 0u) {
        return IMU_DRV_ERR_ARG;
    }
    r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_ITG3200_REG_PWR_MGM, IMU_ITG3200_CLK_PLL_X);
    if (r == IMU_I2C_OK) {
        r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_ITG3200_REG_SMPLRT_DIV, div);
    }
    if (r == IMU_I2C_OK) {
        r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_ITG3200_REG_DLPF_FS, (uint8_t)(IMU_ITG3200_FS_SEL_2000 | dlpf));
    }
    if (r == IMU_I2C_OK) {
        r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_ITG3200_REG_INT_CFG, 0x00u);
    }
    if (r == IMU_I2C_OK) {
        r = imu_i2c_read_u8(dev->bus, dev->addr, IMU_ITG3200_REG_DLPF_FS, &fs);
    }
    if (r == IMU_I2C_OK && fs != (uint8_t)(IMU_ITG3200_FS_SEL_2000 | dlpf)) {
        r = IMU_DRV_ERR_VERIFY;
    }
    if (r == IMU_I2C_OK) {
        dev->dlpf = dlpf;
        dev->divider = div;
    }
    return r;
}

void imu_itg3200_decode(const uint8_t raw[8], int16_t gyr[3], int16_t *temp) {
    *temp = imu_i16_from_be(raw[0], raw[1]);
    gyr[0] = imu_i16_from_be(raw[2], raw[3]);
    gyr[1] = imu_i16_from_be(raw[4], raw[5]);
    gyr[2] = imu_i16_from_be(raw[6], raw[7]);
}

int imu_itg3200_read(const ImuItg3200 *dev, int16_t gyr[3], int16_t *temp) {
    uint8_t raw[8];
    int r = dev->bus->read_regs(dev->bus->ctx, dev->addr, IMU_ITG3200_REG_TEMP_OUT_H, raw, sizeof raw);
    if (r == IMU_I2C_OK) {
        imu_itg3200_decode(raw, gyr, temp);
    }
    return r;
}

int imu_itg3200_saturated(const int16_t gyr[3]) {
    int i;
    for (i = 0; i < 3; i++) {
        if (gyr[i] >= INT16_MAX || gyr[i] <= INT16_MIN) {
            return 1;
        }
    }
    return 0;
}
