/* HMC5843/HMC5883L register model: ID "H43", CRA/CRB/MODE, single and continuous measurement, data-output
 * lock until all six bytes are read, RDY/LOCK status, gain that takes effect one conversion late, positive-bias
 * self-test, -4096 on overflow, and the two data orders (5843 X Y Z, 5883L X Z Y). */
#include "emul.h"
#include "imuarm/chips.h"

enum { CRA = 0x00, CRB = 0x01, MODE = 0x02, DATA = 0x03, STATUS = 0x09, ID_A = 0x0A, ID_C = 0x0C };

#define CONVERSION_US 6000u

static const double gain_5843[8] = IMU_HMC5843_GAIN_LSB_PER_GA;
static const double gain_5883l[8] = IMU_HMC5883L_GAIN_LSB_PER_GA;
/* DO codes 0..6 in units of 0.25 Hz (5843: 0.5..50 Hz; 5883L: 0.75..75 Hz) */
static const unsigned rate_q_5843[7] = {2u, 4u, 8u, 20u, 40u, 80u, 200u};
static const unsigned rate_q_5883l[7] = {3u, 6u, 12u, 30u, 60u, 120u, 300u};

double imu_emul_hmc_lsb_per_ga(int part, uint8_t gain) { return (part == 1 ? gain_5843 : gain_5883l)[gain & 7u]; }

static void put_be(uint8_t *r, long v) {
    uint16_t u = (uint16_t)((unsigned long)v & 0xFFFFu);
    r[0] = (uint8_t)(u >> 8);
    r[1] = (uint8_t)(u & 0xFFu);
}

static void convert(ImuEmulHmc58x3 *c, uint64_t t_us) {
    ImuEmulDev *d = &c->base;
    double lsb_per_ga = imu_emul_hmc_lsb_per_ga(c->part, c->gain_applied), field_ga[3];
    unsigned ms = d->regs[CRA] & 0x03u;
    long v[3];
    int i;
    if (c->read_mask != 0u) {
        c->gain_applied = (uint8_t)(d->regs[CRB] >> 5);
        return; /* output locked: a partly read data set is not overwritten (5843 data sheet p. 15) */
    }
    if (ms == 0x01u || ms == 0x02u) {
        /* bias mode: the chip reports the strap field alone (positive or negative) */
        for (i = 0; i < 3; i++) {
            field_ga[i] = ms == 0x01u ? c->self_test_ga[i] : -c->self_test_ga[i];
        }
    } else {
        ImuTruth truth;
        imu_emul_sense(d, t_us, &truth);
        for (i = 0; i < 3; i++) {
            field_ga[i] = truth.mag_ut[i] / IMU_UT_PER_GAUSS;
        }
    }
    for (i = 0; i < 3; i++) {
        v[i] = imu_emul_round(field_ga[i] * lsb_per_ga) + (ms == 0u ? imu_emul_noise(d) : 0);
        if (v[i] < -2048L || v[i] > 2047L) {
            v[i] = -4096L; /* ADC over/underflow */
        }
    }
    put_be(&d->regs[DATA], v[0]);
    if (c->part == 2) {
        put_be(&d->regs[DATA + 2], v[2]); /* HMC5883L: X, Z, Y */
        put_be(&d->regs[DATA + 4], v[1]);
    } else {
        put_be(&d->regs[DATA + 2], v[1]);
        put_be(&d->regs[DATA + 4], v[2]);
    }
    d->regs[STATUS] |= 0x01u;                       /* RDY */
    c->gain_applied = (uint8_t)(d->regs[CRB] >> 5); /* a new CRB counts from the next conversion */
    d->conversions++;
}

static void update(ImuEmulDev *d, uint64_t t_us) {
    ImuEmulHmc58x3 *c = (ImuEmulHmc58x3 *)d;
    unsigned md = d->regs[MODE] & 0x03u;
    if (c->single_pending && t_us >= c->single_done_us) {
        c->single_pending = 0;
        convert(c, c->single_done_us);
        d->regs[MODE] = (uint8_t)((d->regs[MODE] & 0xFCu) | 0x03u); /* back to idle */
    } else if (md == 0u) {
        unsigned do_code = (d->regs[CRA] >> 2) & 0x07u;
        unsigned q = do_code > 6u ? 1u : (c->part == 1 ? rate_q_5843 : rate_q_5883l)[do_code];
        uint64_t idx = t_us * q / 4000000ull;
        if (idx != c->cont_index) {
            c->cont_index = idx;
            convert(c, t_us);
        }
    }
    d->regs[STATUS] = (uint8_t)((d->regs[STATUS] & 0x01u) | (c->read_mask != 0u ? 0x02u : 0u));
}

static uint8_t read_reg(ImuEmulDev *d, uint8_t reg) {
    ImuEmulHmc58x3 *c = (ImuEmulHmc58x3 *)d;
    uint8_t v = d->regs[reg];
    if (reg >= DATA && reg < DATA + 6) {
        c->read_mask = (uint8_t)(c->read_mask | (1u << (reg - DATA)));
        if (c->read_mask == 0x3Fu) {
            c->read_mask = 0u; /* all six read: unlocked */
        }
        d->regs[STATUS] = (uint8_t)((d->regs[STATUS] & 0x01u) | (c->read_mask != 0u ? 0x02u : 0u));
    }
    return v;
}

static void write_reg(ImuEmulDev *d, uint8_t reg, uint8_t value) {
    ImuEmulHmc58x3 *c = (ImuEmulHmc58x3 *)d;
    if (reg > MODE) {
        return; /* data, status and ID are read-only */
    }
    if (reg == CRA && c->part == 1) {
        value &= 0x1Fu; /* bits 7:5 must be 0 on the HMC5843 */
    }
    d->regs[reg] = value;
    if (reg == MODE) {
        unsigned md = value & 0x03u;
        c->single_pending = md == 1u;
        if (md == 1u) {
            c->single_done_us = d->t_us + CONVERSION_US;
            d->regs[STATUS] &= (uint8_t)~0x01u; /* RDY clears when a new measurement starts */
        }
        if (md == 0u) {
            unsigned do_code = (d->regs[CRA] >> 2) & 0x07u;
            unsigned q = do_code > 6u ? 1u : (c->part == 1 ? rate_q_5843 : rate_q_5883l)[do_code];
            c->cont_index = d->t_us * q / 4000000ull;
        }
    }
}

static uint8_t next_reg(uint8_t reg) { return reg >= ID_C ? 0u : (uint8_t)(reg + 1u); }

void imu_emul_hmc58x3_init(ImuEmulHmc58x3 *chip, int part, const ImuTruthSource *truth) {
    ImuEmulDev *d = &chip->base;
    imu_emul_base_init(d, 0x1Eu, truth);
    d->update = update;
    d->read_reg = read_reg;
    d->write_reg = write_reg;
    d->next_reg = next_reg;
    chip->part = part == 1 ? 1 : 2;
    d->regs[CRA] = 0x10u;
    d->regs[CRB] = 0x20u;
    d->regs[MODE] = chip->part == 2 ? 0x01u : 0x02u; /* 5883L powers up in single mode, the 5843 in sleep */
    d->regs[ID_A] = (uint8_t)'H';
    d->regs[ID_A + 1] = (uint8_t)'4';
    d->regs[ID_A + 2] = (uint8_t)'3';
    chip->gain_applied = 1u;
    chip->single_pending = 0;
    chip->single_done_us = 0u;
    chip->cont_index = 0u;
    chip->read_mask = 0u;
    /* HMC5883L data sheet, self test: the straps add 1.16 Ga on X and Y, 1.08 Ga on Z */
    chip->self_test_ga[0] = 1.16;
    chip->self_test_ga[1] = 1.16;
    chip->self_test_ga[2] = 1.08;
}
