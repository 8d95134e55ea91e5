/* Runs the shared vectors through the firmware's conversion and the core's filter and prints the exact bits. */
#include "vectors.h"

#include <string.h>

#include "ahrs_vectors.h"
#include "calblob.h"
#include "imuarm/ahrs.h"

/* Small formatting without stdio (the device image has no printf). */
static char *put_str(char *p, const char *s) {
    while (*s != '\0') {
        *p++ = *s++;
    }
    return p;
}

static char *put_u32(char *p, uint32_t v) {
    char tmp[10];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0) {
        *p++ = tmp[--n];
    }
    return p;
}

/* The bytes of an imu_real (double: 16 hex digits, float: 8), most significant first. */
static char *put_hex_real(char *p, const imu_real *x) {
    static const char digits[] = "0123456789abcdef";
    uint8_t b[sizeof(imu_real)];
    size_t i;
    memcpy(b, x, sizeof b);
    for (i = sizeof b; i-- > 0u;) { /* little-endian targets: most significant byte last */
        *p++ = digits[b[i] >> 4];
        *p++ = digits[b[i] & 0x0Fu];
    }
    return p;
}

static uint32_t ticks(const ImuVectorsIo *io) { return io->ticks != NULL ? io->ticks(io->ticks_ctx) : 0u; }

/* "Q <pass> <k> <w> <x> <y> <z> <status>" */
static void write_q(const ImuVectorsIo *io, const char *name, unsigned k, const imu_real q[4], uint32_t status) {
    char line[160], *p = line;
    int i;
    p = put_str(p, "Q ");
    p = put_str(p, name);
    *p++ = ' ';
    p = put_u32(p, k);
    for (i = 0; i < 4; i++) {
        *p++ = ' ';
        p = put_hex_real(p, &q[i]);
    }
    *p++ = ' ';
    p = put_u32(p, status);
    p = put_str(p, "\n");
    *p = '\0';
    io->write(io->ctx, line);
}

/* "COST <pass> <updates> <total ticks> <min> <max>" */
static void write_cost(const ImuVectorsIo *io, const char *name, const uint32_t v[4]) {
    char line[96], *p = put_str(line, "COST ");
    int i;
    p = put_str(p, name);
    for (i = 0; i < 4; i++) {
        *p++ = ' ';
        p = put_u32(p, v[i]);
    }
    p = put_str(p, "\n");
    *p = '\0';
    io->write(io->ctx, line);
}

/* One pass over the vectors (use_mag 0: the 6D run), as the firmware's attitude step does it. */
static unsigned run_pass(const ImuVectorsIo *io, const char *name, int use_mag, ImuAhrs *ahrs) {
    ImuCal cal;
    uint32_t cost[4] = {IMU_VECTORS_N, 0u, UINT32_MAX, 0u}; /* updates, total, min, max ticks */
    unsigned k;
    imu_calblob_nominal(&cal, IMU_HMC5883L, (uint8_t)IMU_VECTORS_MAG_GAIN);
    (void)imu_ahrs_init(ahrs, NULL);
    for (k = 0u; k < IMU_VECTORS_N; k++) {
        const int16_t *row = imu_vectors[k];
        int fresh = use_mag && (row[10] & 0x01) && !(row[10] & 0x08), i;
        double a[3], g[3], m[3];
        imu_real acc[3], gyr[3], mag[3], q[4];
        uint32_t t0, dt;
        imu_calblob_counts_to_si(&cal, &row[0], &row[3], fresh ? &row[6] : NULL, row[9], a, g, m);
        for (i = 0; i < 3; i++) {
            acc[i] = (imu_real)a[i];
            gyr[i] = (imu_real)g[i];
            mag[i] = (imu_real)m[i];
        }
        t0 = ticks(io);
        imu_ahrs_update(ahrs, gyr, acc, fresh ? mag : NULL, (imu_real)(1.0 / (double)IMU_VECTORS_RATE_HZ));
        dt = ticks(io) - t0;
        cost[1] += dt;
        cost[2] = dt < cost[2] ? dt : cost[2];
        cost[3] = dt > cost[3] ? dt : cost[3];
        imu_ahrs_get_quaternion(ahrs, q);
        write_q(io, name, k, q, imu_ahrs_get_status(ahrs));
    }
    write_cost(io, name, cost);
    return IMU_VECTORS_N + 1u;
}

unsigned imu_vectors_run(const ImuVectorsIo *io) {
    static ImuAhrs ahrs; /* large: not on a small MCU stack */
    char line[48];
    char *p = put_str(line, "VECTORS ");
    unsigned lines;
    p = put_u32(p, IMU_VECTORS_N);
    p = put_str(p, " ");
    p = put_u32(p, IMU_VECTORS_RATE_HZ);
    p = put_str(p, "\n");
    *p = '\0';
    io->write(io->ctx, line);
    lines = 1u + run_pass(io, "9d", 1, &ahrs) + run_pass(io, "6d", 0, &ahrs);
    io->write(io->ctx, "END\n");
    return lines + 1u;
}
