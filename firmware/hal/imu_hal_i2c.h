/* HAL: the I2C bus the drivers talk through (register transactions) and the pins for bus recovery. */
#ifndef IMUARM_FW_HAL_I2C_H
#define IMUARM_FW_HAL_I2C_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Outcome of one bus transaction. Every value but OK is negative, so that drivers can pass it on. */
typedef enum {
    IMU_I2C_OK = 0,
    IMU_I2C_NACK = -1,      /* the address or a data byte was not acknowledged (chip absent or busy) */
    IMU_I2C_TIMEOUT = -2,   /* the transaction did not finish within the port's bound (stretched or stuck line) */
    IMU_I2C_BUS_ERROR = -3, /* the controller could not take the bus (arbitration lost: a slave holds SDA low) */
    IMU_I2C_BAD_ARG = -4    /* the request itself was wrong (length 0 on a read, NULL buffer) */
} ImuI2cStatus;

/*
 * One I2C bus. A port implements the two register transactions with a hard time bound (IMU_I2C_TIMEOUT_US):
 * no call may wait for the bus forever. The pin functions are used only by imu_i2c_recover(), with the
 * controller detached from the pins (open drain: "1" releases the line, "0" pulls it low).
 */
typedef struct {
    /* START, addr+W, reg, data[0..n-1], STOP (n may be 0). */
    ImuI2cStatus (*write_regs)(void *ctx, uint8_t addr, uint8_t reg, const uint8_t *data, size_t n);
    /* START, addr+W, reg, repeated START, addr+R, n bytes (ACK all but the last), STOP (n >= 1). */
    ImuI2cStatus (*read_regs)(void *ctx, uint8_t addr, uint8_t reg, uint8_t *data, size_t n);
    int (*sda_read)(void *ctx);            /* level on SDA: 1 high (released), 0 held low */
    void (*scl_set)(void *ctx, int level); /* drive SCL low (0) or release it (1) */
    void (*sda_set)(void *ctx, int level); /* drive SDA low (0) or release it (1) */
    void (*half_bit_delay)(void *ctx);     /* half an SCL period (5 us at 100 kHz); may be NULL */
    void (*controller_reset)(void *ctx);   /* give the pins back to the controller and reset it; may be NULL */
    void *ctx;
} ImuI2cBus;

/* The bound a port puts on one transaction (documented contract, checked by the port, not by the core). */
#define IMU_I2C_TIMEOUT_US 2000u
/* SCL pulses that free any slave stuck mid-byte: 8 data bits and the ACK slot (NXP UM10204, 3.1.16). */
#define IMU_I2C_RECOVERY_PULSES 9u

/**
 * Bus recovery (UM10204 3.1.16 "Bus clear"): while SDA is held low, clock SCL up to 9 times so that the slave
 * that holds it finishes its byte and releases it, then generate a STOP and reset the controller.
 * Returns IMU_I2C_OK when SDA is high afterwards, IMU_I2C_BUS_ERROR when it is still held (a dead chip).
 * `pulses` (may be NULL) receives the number of SCL pulses given.
 */
ImuI2cStatus imu_i2c_recover(const ImuI2cBus *bus, unsigned *pulses);

/** Write one register. */
ImuI2cStatus imu_i2c_write_u8(const ImuI2cBus *bus, uint8_t addr, uint8_t reg, uint8_t value);

/** Read one register. */
ImuI2cStatus imu_i2c_read_u8(const ImuI2cBus *bus, uint8_t addr, uint8_t reg, uint8_t *value);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_HAL_I2C_H */
