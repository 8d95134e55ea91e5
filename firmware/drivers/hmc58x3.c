/* HMC58x3 driver: identification, gain and rate, triggered single measurements, the two axis orders. */
#include "hmc58x3.h"

#include "imu_bytes.h"

/* DO codes 0..6 as periods in us: HMC5843 0.5..50 Hz, HMC5883L 0.75..75 Hz (rounded to the us). */
static const uint32_t hmc5843_period_us[7] = {2000000ul, 1000000ul, 500000ul, 200000ul, 100000ul, 50000ul, 20000ul};
static const uint32_t hmc5883l_period_us[7] = {1333333ul, 666667ul, 333333ul, 133333ul, 66667ul, 33333ul, 13333ul};

uint32_t imu_hmc58x3_period_us(ImuHmcPart part, uint8_t rate) {
    if (rate > 6u) {
        return 0u;
    }
    return part == IMU_HMC5843 ? hmc5843_period_us[rate] : hmc5883l_period_us[rate];
}

int imu_hmc58x3_init(ImuHmc58x3 *dev, const ImuI2cBus *bus, uint8_t addr, ImuHmcPart part) {
    uint8_t id[3] = {0u, 0u, 0u};
    int r;
    dev->bus = bus;
    dev->addr = addr;
    dev->part = part;
    dev->gain = 0u;
    dev->rate = 0u;
    dev->discard = 0u;
    if (part != IMU_HMC5843 && part != IMU_HMC5883L) {
        return IMU_DRV_ERR_ARG;
    }
    r = bus->read_regs(bus->ctx, addr, IMU_HMC58X3_REG_ID_A, id, sizeof id);
    if (r != IMU_I2C_OK) {
        return r;
    }
    if (id[0] != (uint8_t)'H' || id[1] != (uint8_t)'4' || id[2] != (uint8_t)'3') {
        return IMU_DRV_ERR_ID;
    }
    return imu_i2c_write_u8(bus, addr, IMU_HMC58X3_REG_MODE, IMU_HMC58X3_MODE_IDLE);
}

/* CRA: DO in bits 4:2, MS in 1:0; bits 7:5 must be 0 on the 5843, are averaging (MA) on the 5883L. */
static uint8_t cra_value(ImuHmcPart part, uint8_t rate, uint8_t ms, uint8_t average_code) {
    uint8_t v = (uint8_t)((rate << 2) | ms);
    if (part == IMU_HMC5883L) {
        v = (uint8_t)(v | (uint8_t)(average_code << 5));
    }
    return v;
}

static int write_cra_crb(ImuHmc58x3 *dev, uint8_t cra, uint8_t gain) {
    int r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_HMC58X3_REG_CRA, cra);
    if (r == IMU_I2C_OK) {
        r = imu_i2c_write_u8(dev->bus, dev->addr, IMU_HMC58X3_REG_CRB, (uint8_t)(gain << 5));
    }
    if (r == IMU_I2C_OK) {
        /* the first measurement after a gain change still uses the old gain (HMC5883L data sheet) */
        dev->discard = (uint8_t)(gain != dev->gain || dev->discard);
        dev->gain = gain;
        r = imu_hmc58x3_trigger(dev);
    }
    return r;
}

int imu_hmc58x3_configure(ImuHmc58x3 *dev, uint8_t gain, uint8_t rate) {
    int r;
    if (gain > 7u || rate > 6u) {
        return IMU_DRV_ERR_ARG;
    }
    dev->discard = 1u; /* after a (re)configuration the chip's gain state is not known: drop one */
    r = write_cra_crb(dev, cra_value(dev->part, rate, 0u, 0u), gain);
    if (r == IMU_I2C_OK) {
        dev->rate = rate;
    }
    return r;
}

int imu_hmc58x3_trigger(const ImuHmc58x3 *dev) {
    return imu_i2c_write_u8(dev->bus, dev->addr, IMU_HMC58X3_REG_MODE, IMU_HMC58X3_MODE_SINGLE);
}

int imu_hmc58x3_status(const ImuHmc58x3 *dev, uint8_t *status) {
    return imu_i2c_read_u8(dev->bus, dev->addr, IMU_HMC58X3_REG_STATUS, status);
}

void imu_hmc58x3_decode(ImuHmcPart part, const uint8_t raw[6], int16_t mag[3]) {
    int16_t second = imu_i16_from_be(raw[2], raw[3]), third = imu_i16_from_be(raw[4], raw[5]);
    mag[0] = imu_i16_from_be(raw[0], raw[1]);
    if (part == IMU_HMC5883L) {
        mag[1] = third; /* X, Z, Y on the wire */
        mag[2] = second;
    } else {
        mag[1] = second;
        mag[2] = third;
    }
}

int imu_hmc58x3_read(const ImuHmc58x3 *dev, int16_t mag[3]) {
    uint8_t raw[6];
    int r = dev->bus->read_regs(dev->bus->ctx, dev->addr, IMU_HMC58X3_REG_DATA, raw, sizeof raw);
    if (r == IMU_I2C_OK) {
        imu_hmc58x3_decode(dev->part, raw, mag);
    }
    return r;
}

int imu_hmc58x3_overflow(const int16_t mag[3]) {
    return mag[0] == IMU_HMC58X3_OVERFLOW || mag[1] == IMU_HMC58X3_OVERFLOW || mag[2] == IMU_HMC58X3_OVERFLOW;
}

int imu_hmc58x3_self_test_begin(ImuHmc58x3 *dev) {
    /* HMC5883L data sheet self test: CRA 0x71 (8-average, 15 Hz, positive bias), CRB 0xA0 (gain 5); the 5843
     * has no averaging bits: CRA 0x11 (10 Hz, positive bias) */
    uint8_t cra = cra_value(dev->part, 4u, IMU_HMC58X3_MS_POSITIVE_BIAS, 3u);
    return write_cra_crb(dev, cra, IMU_HMC58X3_SELF_TEST_GAIN);
}
