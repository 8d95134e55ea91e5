/* ITG-3200 register model: WHO_AM_I, H_RESET, sleep, clock select, FS_SEL, DLPF, divider, big-endian data. */
#include "emul.h"
#include "imuarm/chips.h"

enum {
    WHO_AM_I = 0x00,
    SMPLRT_DIV = 0x15,
    DLPF_FS = 0x16,
    INT_CFG = 0x17,
    INT_STATUS = 0x1A,
    TEMP_OUT_H = 0x1B,
    GYRO_ZOUT_L = 0x22,
    PWR_MGM = 0x3E
};

static void put_be(uint8_t *r, long v) {
    uint16_t u = (uint16_t)((unsigned long)v & 0xFFFFu);
    r[0] = (uint8_t)(u >> 8);
    r[1] = (uint8_t)(u & 0xFFu);
}

static void convert(ImuEmulItg3200 *c, uint64_t t_us) {
    ImuEmulDev *d = &c->base;
    ImuTruth truth;
    int i;
    imu_emul_sense(d, t_us, &truth);
    for (i = 0; i < 3; i++) {
        long v = 0;
        /* FS_SEL other than 3 is not specified by the data sheet: the model outputs 0 so a driver bug shows */
        if ((d->regs[DLPF_FS] & 0x18u) == 0x18u) {
            v = imu_emul_round(truth.gyr_rad_s[i] * (180.0 / IMU_PI) * IMU_ITG3200_LSB_PER_DEG_S) + c->bias_counts[i] +
                imu_emul_noise(d);
        }
        put_be(&d->regs[TEMP_OUT_H + 2 + 2 * i], imu_emul_clip(v, -32768L, 32767L));
    }
    /* TEMP_OUT = 280 LSB/degC, -13200 at 35 degC */
    put_be(&d->regs[TEMP_OUT_H],
           imu_emul_clip(imu_emul_round(IMU_ITG3200_TEMP_LSB_PER_C * (truth.temp_c - IMU_ITG3200_TEMP_REFERENCE_C) +
                                        IMU_ITG3200_TEMP_OFFSET_LSB),
                         -32768L, 32767L));
    d->regs[INT_STATUS] |= 0x01u; /* RAW_DATA_RDY */
    d->conversions++;
}

static void update(ImuEmulDev *d, uint64_t t_us) {
    ImuEmulItg3200 *c = (ImuEmulItg3200 *)d;
    uint64_t f_internal = (d->regs[DLPF_FS] & 0x07u) == 0u ? 8000u : 1000u, idx;
    if (d->regs[PWR_MGM] & 0x40u) {
        c->converted = 0; /* SLEEP */
        return;
    }
    idx = t_us * f_internal / (1000000ull * ((uint64_t)d->regs[SMPLRT_DIV] + 1u));
    if (!c->converted || idx != c->index) {
        c->converted = 1;
        c->index = idx;
        convert(c, t_us);
    }
}

static void reset_regs(ImuEmulDev *d) {
    unsigned i;
    for (i = 0u; i < 256u; i++) {
        d->regs[i] = 0u;
    }
    d->regs[WHO_AM_I] = 0x68u; /* ID bits 6:1 = 110100, AD0 = 0 */
}

static uint8_t read_reg(ImuEmulDev *d, uint8_t reg) {
    if (reg == INT_STATUS) {
        uint8_t v = d->regs[reg];
        d->regs[reg] = 0u; /* read clears */
        return v;
    }
    return d->regs[reg];
}

static void write_reg(ImuEmulDev *d, uint8_t reg, uint8_t value) {
    ImuEmulItg3200 *c = (ImuEmulItg3200 *)d;
    if (reg == PWR_MGM && (value & 0x80u)) {
        reset_regs(d); /* H_RESET: every register to its power-on value, the bit clears itself */
        c->resets++;
        c->converted = 0;
        return;
    }
    if (reg == WHO_AM_I) {
        d->regs[reg] = (uint8_t)((d->regs[reg] & 0x81u) | (value & 0x7Eu));
        return;
    }
    if (reg == INT_STATUS || (reg >= TEMP_OUT_H && reg <= GYRO_ZOUT_L)) {
        return; /* read-only */
    }
    d->regs[reg] = value;
}

static uint8_t next_reg(uint8_t reg) { return (uint8_t)(reg + 1u); }

void imu_emul_itg3200_init(ImuEmulItg3200 *chip, const ImuTruthSource *truth) {
    ImuEmulDev *d = &chip->base;
    imu_emul_base_init(d, 0x68u, truth);
    d->update = update;
    d->read_reg = read_reg;
    d->write_reg = write_reg;
    d->next_reg = next_reg;
    reset_regs(d);
    chip->resets = 0u;
    chip->bias_counts[0] = chip->bias_counts[1] = chip->bias_counts[2] = 0;
    chip->index = 0u;
    chip->converted = 0;
}
