/* Fake I2C bus and the parts shared by the chip emulators: routing, faults, stuck-SDA model, write log. */
#include <math.h>
#include <string.h>

#include "emul.h"

void imu_emul_base_init(ImuEmulDev *d, uint8_t addr, const ImuTruthSource *truth) {
    memset(d, 0, sizeof *d);
    d->addr = addr;
    d->truth = truth;
    d->noise_state = 0x9E3779B9u ^ addr;
}

void imu_emul_sense(const ImuEmulDev *d, uint64_t t_us, ImuTruth *out) {
    memset(out, 0, sizeof *out);
    out->temp_c = 25.0;
    if (d->truth != NULL && d->truth->sense != NULL) {
        d->truth->sense(d->truth->ctx, (double)t_us * 1e-6, out);
    }
}

int imu_emul_noise(ImuEmulDev *d) {
    uint32_t x = d->noise_state;
    if (d->noise_lsb <= 0) {
        return 0;
    }
    /* xorshift32: deterministic, so a test run repeats exactly */
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    d->noise_state = x;
    return (int)(x % (uint32_t)(2 * d->noise_lsb + 1)) - d->noise_lsb;
}

long imu_emul_round(double x) { return (long)floor(x + 0.5); }

long imu_emul_clip(long v, long lo, long hi) { return v < lo ? lo : (v > hi ? hi : v); }

void imu_emul_set_fault(ImuEmulDev *dev, ImuEmulFault fault, unsigned count) {
    dev->fault = fault;
    dev->fault_count = count;
}

int imu_emul_find_write(const ImuEmulDev *dev, uint8_t reg, unsigned n) {
    unsigned i;
    for (i = 0u; i < dev->log_n; i++) {
        if (dev->log_reg[i] == reg && n-- == 0u) {
            return (int)i;
        }
    }
    return -1;
}

/* ---- the bus ----------------------------------------------------------------------------------------- */

void imu_fakebus_init(ImuFakeBus *bus, const ImuClock *clock) {
    memset(bus, 0, sizeof *bus);
    bus->clock = clock;
    bus->scl = 1;
    bus->sda_out = 1;
}

void imu_fakebus_attach(ImuFakeBus *bus, ImuEmulDev *dev) {
    if (bus->n < sizeof bus->devs / sizeof bus->devs[0]) {
        bus->devs[bus->n++] = dev;
    }
}

ImuEmulDev *imu_fakebus_find(ImuFakeBus *bus, uint8_t addr) {
    unsigned i;
    for (i = 0u; i < bus->n; i++) {
        if (bus->devs[i]->addr == addr) {
            return bus->devs[i];
        }
    }
    return NULL;
}

/* Bring a chip's clock to the bus time (the raw clock wraps at 2^32 us; the chip keeps 64 bits). */
static void sync_time(ImuFakeBus *bus, ImuEmulDev *d) {
    uint32_t now = bus->clock != NULL ? bus->clock->now_us(bus->clock->ctx) : 0u;
    if (!d->clock_started) {
        d->clock_started = 1;
        d->t_us = now;
    } else {
        d->t_us += (uint32_t)(now - d->last_clock);
    }
    d->last_clock = now;
    if (d->update != NULL) {
        d->update(d, d->t_us);
    }
}

/* Whether the addressed chip takes part in this transaction, or the fault it shows instead. */
static ImuI2cStatus start(ImuFakeBus *bus, uint8_t addr, int is_read, ImuEmulDev **out) {
    ImuEmulDev *d;
    bus->transactions++;
    if (bus->sda_held > 0u) {
        return IMU_I2C_TIMEOUT; /* SDA low: no START possible; the port's bound expires */
    }
    d = imu_fakebus_find(bus, addr);
    if (d == NULL || d->fault == IMU_EMUL_ABSENT) {
        return IMU_I2C_NACK;
    }
    if (d->fault == IMU_EMUL_NACK || d->fault == IMU_EMUL_TIMEOUT) {
        ImuI2cStatus s = d->fault == IMU_EMUL_NACK ? IMU_I2C_NACK : IMU_I2C_TIMEOUT;
        if (d->fault_count > 0u && --d->fault_count == 0u) {
            d->fault = IMU_EMUL_OK;
        }
        return s;
    }
    if (d->fault == IMU_EMUL_STUCK && is_read) {
        d->fault = IMU_EMUL_OK;
        bus->sda_held = d->stuck_bits > 0u ? d->stuck_bits : 5u;
        return IMU_I2C_TIMEOUT;
    }
    sync_time(bus, d);
    *out = d;
    return IMU_I2C_OK;
}

static ImuI2cStatus fb_write(void *ctx, uint8_t addr, uint8_t reg, const uint8_t *data, size_t n) {
    ImuFakeBus *bus = (ImuFakeBus *)ctx;
    ImuEmulDev *d = NULL;
    ImuI2cStatus s = start(bus, addr, 0, &d);
    size_t i;
    if (s != IMU_I2C_OK) {
        bus->failures++;
        return s;
    }
    for (i = 0u; i < n; i++) {
        if (d->log_n < IMU_EMUL_LOG) {
            d->log_reg[d->log_n] = reg;
            d->log_val[d->log_n] = data[i];
            d->log_n++;
        }
        d->write_reg(d, reg, data[i]);
        d->writes++;
        reg = d->next_reg(reg);
    }
    return IMU_I2C_OK;
}

static ImuI2cStatus fb_read(void *ctx, uint8_t addr, uint8_t reg, uint8_t *data, size_t n) {
    ImuFakeBus *bus = (ImuFakeBus *)ctx;
    ImuEmulDev *d = NULL;
    ImuI2cStatus s;
    size_t i;
    if (data == NULL || n == 0u) {
        return IMU_I2C_BAD_ARG;
    }
    s = start(bus, addr, 1, &d);
    if (s != IMU_I2C_OK) {
        bus->failures++;
        return s;
    }
    for (i = 0u; i < n; i++) {
        data[i] = d->read_reg(d, reg);
        d->reads++;
        reg = d->next_reg(reg);
    }
    return IMU_I2C_OK;
}

static int fb_sda_read(void *ctx) {
    ImuFakeBus *bus = (ImuFakeBus *)ctx;
    return bus->sda_held == 0u && bus->sda_out;
}

static void fb_scl_set(void *ctx, int level) {
    ImuFakeBus *bus = (ImuFakeBus *)ctx;
    if (level && !bus->scl) {
        bus->scl_pulses++;
        if (bus->sda_held > 0u) {
            bus->sda_held--; /* the stuck slave clocks out one more bit */
        }
    }
    bus->scl = level != 0;
}

static void fb_sda_set(void *ctx, int level) {
    ImuFakeBus *bus = (ImuFakeBus *)ctx;
    if (level && !bus->sda_out && bus->scl && bus->sda_held == 0u) {
        bus->stops++; /* SDA rising while SCL is high */
    }
    bus->sda_out = level != 0;
}

static void fb_controller_reset(void *ctx) { ((ImuFakeBus *)ctx)->controller_resets++; }

ImuI2cBus imu_fakebus_hal(ImuFakeBus *bus) {
    ImuI2cBus hal;
    hal.write_regs = fb_write;
    hal.read_regs = fb_read;
    hal.sda_read = fb_sda_read;
    hal.scl_set = fb_scl_set;
    hal.sda_set = fb_sda_set;
    hal.half_bit_delay = NULL;
    hal.controller_reset = fb_controller_reset;
    hal.ctx = bus;
    return hal;
}
