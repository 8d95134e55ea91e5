/* Raw counts to calibrated SI for one sample (see calib.h and docs/calibration.md, "Model").
 *
 * Names as in docs/calibration.md: s the nominal scale (counts_to_si), n the counts, measured = s n; per triad
 * K (matrix), b (bias), c (tempco), T_ref (t_ref_c), G (the gyro's g-sensitivity); for the magnetometer K_m, h,
 * R (rotation_to_acc). Each step does the operations of imuarm.calibration.model in its order (elementwise
 * products and sums left to right, each row of a 3x3 product as (m0 x0 + m1 x1) + m2 x2), so that the only
 * difference to numpy is how its BLAS rounds the 3x3 products.
 */
#include "imuarm/calib.h"

#include <math.h>
#include <stddef.h>

/* out = m x, each row summed left to right. out must not alias x. */
static void mat3_apply(const double m[3][3], const double x[3], double out[3]) {
    int r;
    for (r = 0; r < 3; r++) {
        out[r] = m[r][0] * x[0] + m[r][1] * x[1] + m[r][2] * x[2];
    }
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

static int triad_valid(const ImuCalInertial *t) {
    return t->scale > 0.0 && isfinite(t->scale) && all_finite(t->bias, 3) && all_finite(&t->correction[0][0], 9) &&
           all_finite(t->tempco, 3) && isfinite(t->t_ref_c);
}

int imu_cal_valid(const ImuCal *cal) {
    if (!triad_valid(&cal->acc) || !triad_valid(&cal->gyr) || !all_finite(&cal->g_sensitivity[0][0], 9)) return 0;
    if (cal->has_mag != 0 && cal->has_mag != 1) return 0;
    if (cal->has_mount != 0 && cal->has_mount != 1) return 0;
    if (cal->has_mag) {
        const ImuCalMagnetometer *m = &cal->mag;
        if (!(m->scale > 0.0) || !isfinite(m->scale) || !all_finite(m->hard_iron_ut, 3) ||
            !all_finite(&m->correction[0][0], 9)) {
            return 0;
        }
    }
    return !cal->has_mount || all_finite(&cal->mount[0][0], 9);
}

/* T = 35 + (raw - (-13200)) / 280 */
double imu_cal_temp_counts_to_c(double temp_counts) {
    return IMU_ITG3200_TEMP_REFERENCE_C + (temp_counts - IMU_ITG3200_TEMP_OFFSET_LSB) / IMU_ITG3200_TEMP_LSB_PER_C;
}

/* The triad's offset without G f: b + c (T - T_ref), or b alone without a temperature (SensorCal._offset). */
static void triad_offset(const ImuCalInertial *t, const double *temp_c, double off[3]) {
    int i;
    if (temp_c == NULL) {
        for (i = 0; i < 3; i++) off[i] = t->bias[i];
        return;
    }
    {
        double dt = *temp_c - t->t_ref_c; /* dT = T - T_ref */
        for (i = 0; i < 3; i++) off[i] = t->bias[i] + dt * t->tempco[i];
    }
}

/* f = K_a^-1 (s_a n_a - b_a - c_a dT) */
static void acc_apply(const ImuCalInertial *t, const double counts[3], const double *temp_c, double f[3]) {
    double off[3], x[3];
    int i;
    triad_offset(t, temp_c, off);
    for (i = 0; i < 3; i++) x[i] = counts[i] * t->scale - off[i];
    mat3_apply(t->correction, x, f);
}

/* w = K_g^-1 (s_g n_g - (b_g + c_g dT + G f)), f the calibrated specific force of the same sample */
static void gyr_apply(const ImuCal *cal, const double counts[3], const double *temp_c, const double f[3], double w[3]) {
    const ImuCalInertial *t = &cal->gyr;
    double off[3], gf[3], x[3];
    int i;
    triad_offset(t, temp_c, off);
    mat3_apply(cal->g_sensitivity, f, gf);
    for (i = 0; i < 3; i++) x[i] = counts[i] * t->scale - (off[i] + gf[i]);
    mat3_apply(t->correction, x, w);
}

/* m = R K_m^-1 (s_m n_m - h) */
static void mag_apply(const ImuCalMagnetometer *mc, const double counts[3], double m[3]) {
    double x[3];
    int i;
    for (i = 0; i < 3; i++) x[i] = counts[i] * mc->scale - mc->hard_iron_ut[i];
    mat3_apply(mc->correction, x, m);
}

/* v_mount = mounting_rotation v_sensor, in place */
static void to_mount(const ImuCal *cal, double v[3]) {
    double s[3];
    s[0] = v[0];
    s[1] = v[1];
    s[2] = v[2];
    mat3_apply(cal->mount, s, v);
}

ImuCalResult imu_cal_apply(const ImuCal *cal, const double acc_counts[3], const double gyr_counts[3],
                           const double *mag_counts, const double *temp_counts, ImuCalFrame frame, double acc[3],
                           double gyr[3], double mag[3]) {
    double temp_c, f[3], w[3], m[3];
    const double *t = NULL;
    int i, rotate = frame == IMU_CAL_MOUNT_FRAME && cal->has_mount;
    if (mag_counts != NULL && !cal->has_mag) return IMU_CAL_NO_MAG;
    if (temp_counts != NULL) {
        temp_c = imu_cal_temp_counts_to_c(*temp_counts);
        t = &temp_c;
    }
    /* into locals first: the outputs may alias the inputs, and w needs f */
    acc_apply(&cal->acc, acc_counts, t, f);
    gyr_apply(cal, gyr_counts, t, f, w);
    if (mag_counts != NULL) mag_apply(&cal->mag, mag_counts, m);
    if (rotate) {
        to_mount(cal, f);
        to_mount(cal, w);
        if (mag_counts != NULL) to_mount(cal, m);
    }
    for (i = 0; i < 3; i++) {
        acc[i] = f[i];
        gyr[i] = w[i];
        if (mag_counts != NULL) mag[i] = m[i];
    }
    return IMU_CAL_OK;
}
