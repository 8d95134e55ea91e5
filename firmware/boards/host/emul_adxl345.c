/* ADXL345 register model: DEVID, standby/measure, DATA_FORMAT ranges and resolution, ODR, self-test force. */
#include "emul.h"
#include "imuarm/chips.h"

enum {
    DEVID = 0x00,
    BW_RATE = 0x2C,
    POWER_CTL = 0x2D,
    INT_SOURCE = 0x30,
    DATA_FORMAT = 0x31,
    DATAX0 = 0x32,
    FIFO_STATUS = 0x39
};

/* Index of the conversion in progress at t_us: ODR of BW_RATE code c is 3200 / 2^(15 - c) Hz. */
static uint64_t conversion_index(const ImuEmulDev *d, uint64_t t_us) {
    unsigned code = d->regs[BW_RATE] & 0x0Fu;
    return t_us * 3200u / (1000000ull << (15u - code));
}

static void convert(ImuEmulAdxl345 *c, uint64_t t_us) {
    ImuEmulDev *d = &c->base;
    ImuTruth truth;
    uint8_t fmt = d->regs[DATA_FORMAT];
    unsigned range = fmt & 0x03u;
    int full = (fmt & 0x08u) != 0;
    /* full resolution: 256 LSB/g and 10 + range bits; 10-bit mode: 256 >> range LSB/g */
    double lsb_per_g = full ? 256.0 : (double)(256u >> range);
    long limit = full ? (512L << range) : 512L;
    int i;
    imu_emul_sense(d, t_us, &truth);
    for (i = 0; i < 3; i++) {
        long v = imu_emul_round(truth.acc_m_s2[i] / IMU_STANDARD_GRAVITY_M_S2 * lsb_per_g) + imu_emul_noise(d);
        uint16_t u;
        if (fmt & 0x80u) {
            v += imu_emul_round((double)c->self_test_counts[i] * lsb_per_g / 256.0);
        }
        v = imu_emul_clip(v, -limit, limit - 1);
        u = (uint16_t)((unsigned long)v & 0xFFFFu);
        d->regs[DATAX0 + 2 * i] = (uint8_t)(u & 0xFFu); /* little-endian: DATAx0 is the low byte */
        d->regs[DATAX0 + 2 * i + 1] = (uint8_t)(u >> 8);
    }
    d->regs[INT_SOURCE] |= 0x80u; /* DATA_READY */
    d->conversions++;
}

static void update(ImuEmulDev *d, uint64_t t_us) {
    ImuEmulAdxl345 *c = (ImuEmulAdxl345 *)d;
    uint64_t idx;
    if (!(d->regs[POWER_CTL] & 0x08u)) {
        c->converted = 0; /* standby: no conversions; the next measure period starts afresh */
        return;
    }
    idx = conversion_index(d, t_us);
    if (!c->converted || idx != c->index) {
        /* registers hold the latest finished conversion; between transactions only, so bursts are coherent */
        c->converted = 1;
        c->index = idx;
        convert(c, t_us);
    }
}

static uint8_t read_reg(ImuEmulDev *d, uint8_t reg) {
    if (reg >= DATAX0 && reg < DATAX0 + 6) {
        d->regs[INT_SOURCE] &= (uint8_t)~0x80u;
    }
    return d->regs[reg];
}

static void write_reg(ImuEmulDev *d, uint8_t reg, uint8_t value) {
    if (reg == DEVID || reg == INT_SOURCE || reg == FIFO_STATUS || (reg >= DATAX0 && reg < DATAX0 + 6)) {
        return; /* read-only */
    }
    d->regs[reg] = value;
}

static uint8_t next_reg(uint8_t reg) { return (uint8_t)(reg + 1u); }

void imu_emul_adxl345_init(ImuEmulAdxl345 *chip, const ImuTruthSource *truth) {
    ImuEmulDev *d = &chip->base;
    imu_emul_base_init(d, 0x53u, truth);
    d->update = update;
    d->read_reg = read_reg;
    d->write_reg = write_reg;
    d->next_reg = next_reg;
    d->regs[DEVID] = 0xE5u;
    d->regs[BW_RATE] = 0x0Au;
    d->regs[INT_SOURCE] = 0x02u;
    chip->index = 0u;
    chip->converted = 0;
    /* ADXL345 data sheet, Table 1 (typical self-test output change at 2.5 V): X +0.75 g, Y -0.75 g, Z +1.1 g */
    chip->self_test_counts[0] = 192;
    chip->self_test_counts[1] = -192;
    chip->self_test_counts[2] = 282;
}
