/* Generic I2C helpers on the HAL: one-register access and bus recovery by clocking out a stuck slave. */
#include "imu_hal_i2c.h"

static void half_bit(const ImuI2cBus *bus) {
    if (bus->half_bit_delay != NULL) {
        bus->half_bit_delay(bus->ctx);
    }
}

ImuI2cStatus imu_i2c_recover(const ImuI2cBus *bus, unsigned *pulses) {
    unsigned n = 0u;
    ImuI2cStatus result;
    /* A slave that was sending when the master lost track holds SDA low on a 0 bit; each SCL pulse moves it
     * one bit on, and after at most 8 bits and the (missing) ACK it lets go. */
    bus->sda_set(bus->ctx, 1);
    while (n < IMU_I2C_RECOVERY_PULSES && bus->sda_read(bus->ctx) == 0) {
        bus->scl_set(bus->ctx, 0);
        half_bit(bus);
        bus->scl_set(bus->ctx, 1);
        half_bit(bus);
        n++;
    }
    result = bus->sda_read(bus->ctx) != 0 ? IMU_I2C_OK : IMU_I2C_BUS_ERROR;
    if (result == IMU_I2C_OK) {
        /* STOP: SDA low to high while SCL is high, so every slave sees the transaction end */
        bus->scl_set(bus->ctx, 0);
        half_bit(bus);
        bus->sda_set(bus->ctx, 0);
        half_bit(bus);
        bus->scl_set(bus->ctx, 1);
        half_bit(bus);
        bus->sda_set(bus->ctx, 1);
        half_bit(bus);
    }
    if (bus->controller_reset != NULL) {
        bus->controller_reset(bus->ctx);
    }
    if (pulses != NULL) {
        *pulses = n;
    }
    return result;
}

ImuI2cStatus imu_i2c_write_u8(const ImuI2cBus *bus, uint8_t addr, uint8_t reg, uint8_t value) {
    return bus->write_regs(bus->ctx, addr, reg, &value, 1u);
}

ImuI2cStatus imu_i2c_read_u8(const ImuI2cBus *bus, uint8_t addr, uint8_t reg, uint8_t *value) {
    return bus->read_regs(bus->ctx, addr, reg, value, 1u);
}
