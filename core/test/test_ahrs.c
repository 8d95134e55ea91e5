/* Tests of core/ahrs on synthetic motions whose true orientation is known (closed form or exact integration). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "imuarm/ahrs.h"

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)
#define G 9.81
#define RATE_HZ 100.0
#define DT (1.0 / RATE_HZ)

/* Float builds (-DIMU_REAL_FLOAT) get tolerances for single precision where exact numbers are compared. */
#ifdef IMU_REAL_FLOAT
#define EXACT_TOL 2e-5
#else
#define EXACT_TOL 1e-10
#endif

/* The earth's field in ENU [uT]: 49 uT, dip 66 deg (central Europe / Sydney-like magnitude). */
static const double MAG_EARTH[3] = {0.0, 20.0, -45.0};

/* ------------------------------------------------------------------------------------------------------------
 * A small simulator, written independently of the filter: truth q (body -> ENU), ideal sensors plus noise.
 * ---------------------------------------------------------------------------------------------------------- */

typedef struct {
    double q[4];            /* true orientation */
    double bias[3];         /* gyro bias, rad/s */
    double noise_gyr;       /* white noise per sample, rad/s */
    double noise_acc;       /* m/s^2 */
    double noise_mag;       /* uT */
    double mag_offset_e[3]; /* disturbance added to the earth field, uT */
    uint64_t rng;
} Sim;

static double uniform(Sim *s) {
    /* xorshift64*: seeded, so every run draws the same noise */
    s->rng ^= s->rng >> 12;
    s->rng ^= s->rng << 25;
    s->rng ^= s->rng >> 27;
    return (double)((s->rng * 2685821657736338717ull) >> 11) / 9007199254740992.0;
}

static double gauss(Sim *s) {
    double u1 = uniform(s), u2 = uniform(s);
    return sqrt(-2.0 * log(u1 + 1e-300)) * cos(2.0 * PI * u2);
}

static void sim_init(Sim *s, double yaw, double pitch, double roll) {
    /* q = qz(yaw) qy(pitch) qx(roll) */
    double cy = cos(yaw / 2), sy = sin(yaw / 2), cp = cos(pitch / 2), sp = sin(pitch / 2);
    double cr = cos(roll / 2), sr = sin(roll / 2);
    memset(s, 0, sizeof *s);
    s->q[0] = cy * cp * cr + sy * sp * sr;
    s->q[1] = cy * cp * sr - sy * sp * cr;
    s->q[2] = cy * sp * cr + sy * cp * sr;
    s->q[3] = sy * cp * cr - cy * sp * sr;
    s->rng = 0x9E3779B97F4A7C15ull;
}

static void qmul(const double a[4], const double b[4], double o[4]) {
    o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* v_body = R(q)^T v_earth, from the rotation matrix written out. */
static void earth_to_body(const double q[4], const double ve[3], double vb[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
    int i;
    for (i = 0; i < 3; i++) vb[i] = r[0][i] * ve[0] + r[1][i] * ve[1] + r[2][i] * ve[2];
}

/* Advance the truth by a body rate w held over DT (exact: q <- q (+) [cos(th/2), sin(th/2) axis]). */
static void sim_rotate(Sim *s, const double w[3]) {
    double n = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), th = n * DT, dq[4] = {1, 0, 0, 0}, q[4];
    int i;
    if (n > 0) {
        dq[0] = cos(th / 2);
        for (i = 0; i < 3; i++) dq[i + 1] = sin(th / 2) * w[i] / n;
    }
    qmul(s->q, dq, q);
    for (i = 0; i < 4; i++) s->q[i] = q[i];
}

/* Sensor readings of the current truth with body rate w and linear acceleration lin_e (earth frame). */
static void sim_sensors(Sim *s, const double w[3], const double lin_e[3], imu_real gyr[3], imu_real acc[3],
                        imu_real mag[3]) {
    double fe[3] = {lin_e[0], lin_e[1], lin_e[2] + G}, me[3], fb[3], mb[3];
    int i;
    for (i = 0; i < 3; i++) me[i] = MAG_EARTH[i] + s->mag_offset_e[i];
    earth_to_body(s->q, fe, fb);
    earth_to_body(s->q, me, mb);
    for (i = 0; i < 3; i++) {
        gyr[i] = (imu_real)(w[i] + s->bias[i] + s->noise_gyr * gauss(s));
        acc[i] = (imu_real)(fb[i] + s->noise_acc * gauss(s));
        mag[i] = (imu_real)(mb[i] + s->noise_mag * gauss(s));
    }
}

/* One sample: truth advances with w, the filter gets the sensors (mag NULL: 6D). */
static void step(ImuAhrs *f, Sim *s, const double w[3], const double lin_e[3], int with_mag) {
    imu_real gyr[3], acc[3], mag[3];
    sim_rotate(s, w);
    sim_sensors(s, w, lin_e, gyr, acc, mag);
    imu_ahrs_update(f, gyr, acc, with_mag ? mag : NULL, (imu_real)DT);
}

/* The BROAD benchmark's error split of e = q_est (+) q_true^-1: total, heading, inclination [deg]. */
static void errors(const ImuAhrs *f, const Sim *s, int six_d, double *total, double *heading, double *incl) {
    imu_real qe[4];
    double a[4], inv[4] = {s->q[0], -s->q[1], -s->q[2], -s->q[3]}, e[4], n;
    int i;
    if (six_d) {
        imu_ahrs_get_quaternion_6d(f, qe);
    } else {
        imu_ahrs_get_quaternion(f, qe);
    }
    for (i = 0; i < 4; i++) a[i] = qe[i];
    qmul(a, inv, e);
    n = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3]);
    for (i = 0; i < 4; i++) e[i] /= n;
    if (e[0] < 0) {
        for (i = 0; i < 4; i++) e[i] = -e[i];
    }
    *total = 2 * acos(fmin(1.0, e[0])) / DEG;
    *heading = 2 * atan(e[3] / e[0]) / DEG; /* signed: estimate minus truth, about the vertical */
    *incl = 2 * acos(fmin(1.0, sqrt(e[0] * e[0] + e[3] * e[3]))) / DEG;
}

static double total_error(const ImuAhrs *f, const Sim *s) {
    double t, h, i;
    errors(f, s, 0, &t, &h, &i);
    return t;
}

static void filter_default(ImuAhrs *f) { CHECK_INT(imu_ahrs_init(f, NULL), IMU_AHRS_OK); }

/* ------------------------------------------------------------------------------------------------------------
 * Tests
 * ---------------------------------------------------------------------------------------------------------- */

static void test_settings_are_validated(void) {
    ImuAhrsSettings s = imu_ahrs_settings_default;
    ImuAhrs f;
    CHECK(imu_ahrs_settings_valid(&s));
    s.tau_acc_s = -1;
    CHECK(!imu_ahrs_settings_valid(&s));
    CHECK_INT(imu_ahrs_init(&f, &s), IMU_AHRS_BAD_SETTINGS);
    s = imu_ahrs_settings_default;
    s.rest_gyr_rad_s = (imu_real)NAN;
    CHECK(!imu_ahrs_settings_valid(&s));
    CHECK_INT(imu_ahrs_set_settings(&f, &s), IMU_AHRS_BAD_SETTINGS);
    s = imu_ahrs_settings_default;
    s.mag_delay_s = 2 * s.mag_delay_max_s;
    CHECK(!imu_ahrs_settings_valid(&s));
}

/* With both corrections off the filter is the strapdown integral; a constant body rate w from the identity has
 * the closed form q(t) = [cos(|w| t / 2), sin(|w| t / 2) w / |w|]. */
static void test_constant_rate_matches_closed_form(void) {
    ImuAhrsSettings s = imu_ahrs_settings_default;
    ImuAhrs f;
    const imu_real w[3] = {(imu_real)0.3, (imu_real)-0.2, (imu_real)0.5};
    const imu_real acc[3] = {0, 0, (imu_real)G};
    double n = sqrt(0.3 * 0.3 + 0.2 * 0.2 + 0.5 * 0.5), t = 1000 * DT;
    imu_real q[4];
    int k;
    s.tau_acc_s = 0;
    s.tau_mag_s = 0;
    CHECK_INT(imu_ahrs_init(&f, &s), IMU_AHRS_OK);
    for (k = 0; k < 1000; k++) imu_ahrs_update(&f, w, acc, NULL, (imu_real)DT);
    imu_ahrs_get_quaternion(&f, q);
    CHECK_NEAR(q[0], cos(n * t / 2), EXACT_TOL);
    CHECK_NEAR(q[1], sin(n * t / 2) * 0.3 / n, EXACT_TOL);
    CHECK_NEAR(q[2], sin(n * t / 2) * -0.2 / n, EXACT_TOL);
    CHECK_NEAR(q[3], sin(n * t / 2) * 0.5 / n, EXACT_TOL);
}

/* The first accelerometer and magnetometer samples set inclination and heading at once, from any start. */
static void test_first_sample_aligns_from_any_orientation(void) {
    const double starts[][3] = {{120, 30, -50}, {-170, -80, 10}, {45, 10, 175}};
    size_t i;
    for (i = 0; i < sizeof starts / sizeof starts[0]; i++) {
        ImuAhrs f;
        Sim s;
        const double zero[3] = {0, 0, 0};
        sim_init(&s, starts[i][0] * DEG, starts[i][1] * DEG, starts[i][2] * DEG);
        filter_default(&f);
        step(&f, &s, zero, zero, 1);
        CHECK(total_error(&f, &s) < 1e-3);
        CHECK(imu_ahrs_get_status(&f) & IMU_AHRS_INITIALISING);
    }
}

/* A rotation at a constant rate about a tilted axis with ideal sensors: the corrections agree with the gyro,
 * so the estimate follows the truth; the status leaves INITIALISING after tau_mag. */
static void test_constant_rate_with_ideal_sensors_follows_truth(void) {
    ImuAhrs f;
    Sim s;
    const double w[3] = {0.4, -0.3, 0.8}, zero[3] = {0, 0, 0};
    double worst = 0;
    int k;
    sim_init(&s, 0.5, 0.2, -0.3);
    filter_default(&f);
    for (k = 0; k < 3000; k++) {
        step(&f, &s, w, zero, 1);
        worst = fmax(worst, total_error(&f, &s));
    }
    CHECK(worst < 0.05);
    CHECK_INT(imu_ahrs_get_status(&f) & (IMU_AHRS_INITIALISING | IMU_AHRS_AT_REST), 0);
}

/* At rest with a gyro bias and noise the bias estimate converges and the orientation does not drift.
 * Tolerance: the Kalman filter averages over about sqrt(R_rest / q_drift) = 3 s, i.e. 300 samples of
 * 0.17 deg/s noise: 0.01 deg/s standard deviation; 0.05 deg/s is 5 sigma. */
static void test_bias_at_rest_converges_and_orientation_holds(void) {
    ImuAhrs f;
    Sim s;
    const double zero[3] = {0, 0, 0}, bias[3] = {0.8 * DEG, -0.5 * DEG, 0.3 * DEG};
    imu_real b[3];
    double t, h0, h1, inc;
    int k, i;
    sim_init(&s, 0.3, 0.1, 0.2);
    for (i = 0; i < 3; i++) s.bias[i] = bias[i];
    s.noise_gyr = 0.003;
    s.noise_acc = 0.02;
    s.noise_mag = 0.2;
    filter_default(&f);
    for (k = 0; k < 1000; k++) step(&f, &s, zero, zero, 0);
    CHECK(imu_ahrs_get_status(&f) & IMU_AHRS_AT_REST);
    errors(&f, &s, 1, &t, &h0, &inc);
    for (k = 0; k < 3000; k++) step(&f, &s, zero, zero, 0);
    imu_ahrs_get_bias(&f, b);
    for (i = 0; i < 3; i++) CHECK_NEAR(b[i], bias[i], 0.05 * DEG);
    errors(&f, &s, 1, &t, &h1, &inc);
    CHECK(fabs(h1 - h0) < 0.3); /* 6D heading drift over 30 s below 0.01 deg/s */
    CHECK(inc < 0.2);
}

/* A step in the field (norm +17 %, heading of the field 56 deg off) is flagged and the heading stays on the
 * gyro; when the field returns the flag clears and the heading is still right. */
static void test_magnetic_disturbance_is_rejected_and_recovered(void) {
    ImuAhrs f;
    Sim s;
    const double w[3] = {0, 0, 0.2}, zero[3] = {0, 0, 0};
    double t, h, inc, worst = 0;
    int k;
    sim_init(&s, 0, 0, 0);
    s.noise_mag = 0.2;
    filter_default(&f);
    for (k = 0; k < 1500; k++) step(&f, &s, w, zero, 1);
    CHECK_INT(imu_ahrs_get_status(&f) & IMU_AHRS_MAG_DISTURBED, 0);
    s.mag_offset_e[0] = 30.0;
    for (k = 0; k < 2000; k++) {
        step(&f, &s, w, zero, 1);
        if (k == 20) CHECK(imu_ahrs_get_status(&f) & IMU_AHRS_MAG_DISTURBED);
        errors(&f, &s, 0, &t, &h, &inc);
        worst = fmax(worst, fabs(h));
    }
    CHECK(worst < 1.0);
    CHECK(imu_ahrs_get_status(&f) & IMU_AHRS_MAG_DISTURBED);
    s.mag_offset_e[0] = 0.0;
    for (k = 0; k < 100; k++) step(&f, &s, w, zero, 1);
    CHECK_INT(imu_ahrs_get_status(&f) & IMU_AHRS_MAG_DISTURBED, 0);
    errors(&f, &s, 0, &t, &h, &inc);
    CHECK(fabs(h) < 1.0);
}

/* A lasting new field (here while rotating faster than mag_new_min_gyr) becomes the reference after about
 * mag_new_s; from then on the heading follows it. */
static void test_consistent_new_field_is_accepted(void) {
    ImuAhrs f;
    Sim s;
    const double w[3] = {0, 0, 0.5}, zero[3] = {0, 0, 0};
    int k, accepted_at = -1;
    sim_init(&s, 0, 0, 0);
    filter_default(&f);
    for (k = 0; k < 1000; k++) step(&f, &s, w, zero, 1);
    s.mag_offset_e[0] = 30.0;
    for (k = 0; k < 4000 && accepted_at < 0; k++) {
        step(&f, &s, w, zero, 1);
        if (k > 100 && !(imu_ahrs_get_status(&f) & IMU_AHRS_MAG_DISTURBED)) accepted_at = k;
    }
    CHECK(accepted_at > 1900 && accepted_at < 2200); /* 20 s (mag_new_s) at 100 Hz, plus detection */
}

/* A hand shaking the sensor +-15 cm at 1 Hz in x and +-10 cm at 0.7 Hz in y: horizontal accelerations up to
 * 6 m/s^2 (a tilt from the accelerometer alone would be off by up to 31 deg). The low-pass in the almost-
 * inertial frame averages them out (two stages of 1.5 s attenuate 1 Hz 90-fold): inclination error < 1 deg.
 * Positions p = A (1 - cos wt), so that the velocity averages to zero like a hand's. */
static void test_translational_shaking_keeps_inclination(void) {
    ImuAhrs f;
    Sim s;
    const double zero[3] = {0, 0, 0}, wx = 2 * PI, wy = 2 * PI * 0.7;
    double t, h, inc, worst = 0;
    int k;
    sim_init(&s, 0.4, 0.2, -0.35);
    s.noise_acc = 0.05;
    filter_default(&f);
    for (k = 0; k < 500; k++) step(&f, &s, zero, zero, 1);
    for (k = 0; k < 3000; k++) {
        double tk = k * DT, lin[3] = {0.15 * wx * wx * cos(wx * tk), 0.10 * wy * wy * cos(wy * tk), 0};
        step(&f, &s, zero, lin, 1);
        errors(&f, &s, 0, &t, &h, &inc);
        worst = fmax(worst, inc);
    }
    CHECK(worst < 1.0);
}

/* Free fall (specific force 0) for 2 s: the low-passed magnitude leaves g (by 1 m/s^2 after about 1.2 s), the
 * correction is skipped and flagged, and the inclination stays right. */
static void test_free_fall_rejects_the_accelerometer(void) {
    ImuAhrs f;
    Sim s;
    const double zero[3] = {0, 0, 0}, fall[3] = {0, 0, -G};
    double t, h, inc, worst = 0;
    int k, flagged = 0;
    sim_init(&s, 0.1, 0.3, 0.2);
    s.noise_acc = 0.05;
    filter_default(&f);
    for (k = 0; k < 500; k++) step(&f, &s, zero, zero, 1);
    CHECK_INT(imu_ahrs_get_status(&f) & IMU_AHRS_ACC_REJECTED, 0);
    for (k = 0; k < 200; k++) {
        step(&f, &s, zero, fall, 1);
        flagged |= (imu_ahrs_get_status(&f) & IMU_AHRS_ACC_REJECTED) != 0;
        errors(&f, &s, 0, &t, &h, &inc);
        worst = fmax(worst, inc);
    }
    CHECK(flagged);
    CHECK(worst < 0.5);
}

/* Pitching through +-90 deg, twice round: a quaternion has no gimbal lock, the error stays small throughout. */
static void test_pitch_through_vertical_has_no_singularity(void) {
    ImuAhrs f;
    Sim s;
    const double w[3] = {0, 0.6, 0}, zero[3] = {0, 0, 0};
    double worst = 0;
    int k;
    sim_init(&s, 0.7, 0, 0);
    filter_default(&f);
    for (k = 0; k < 2500; k++) {
        double e;
        step(&f, &s, w, zero, 1);
        e = total_error(&f, &s);
        worst = fmax(worst, e == e ? e : 1e9); /* NaN counts as failure */
    }
    CHECK(worst < 0.1);
}

/* 6D (no magnetometer): the inclination is held by the accelerometer, the heading comes from the gyro alone,
 * so its error keeps its initial offset (the truth starts at 40 deg, the estimate near 0). */
static void test_six_d_keeps_inclination_and_gyro_heading(void) {
    ImuAhrs f;
    Sim s;
    const double zero[3] = {0, 0, 0};
    double t, h, h0, inc, worst = 0, drift = 0;
    int k;
    sim_init(&s, 40 * DEG, 10 * DEG, -20 * DEG);
    s.noise_acc = 0.02;
    filter_default(&f);
    step(&f, &s, zero, zero, 0);
    errors(&f, &s, 0, &t, &h0, &inc);
    for (k = 0; k < 3000; k++) {
        double tk = k * DT, w[3] = {0.8 * sin(0.9 * tk), 0.6 * cos(1.3 * tk), 0.5 * sin(0.5 * tk)};
        step(&f, &s, w, zero, 0);
        errors(&f, &s, 0, &t, &h, &inc);
        worst = fmax(worst, inc);
        drift = fmax(drift, fabs(h - h0));
    }
    CHECK(fabs(h0) > 30);
    CHECK(worst < 0.5);
    CHECK(drift < 0.5);
}

/* The magnetometer corrects heading only: with the accelerometer correction off, a field whose dip disagrees
 * by 30 deg changes the 9D estimate only by a rotation about the vertical (same inclination as 6D). */
static void test_magnetometer_does_not_tilt(void) {
    ImuAhrsSettings set = imu_ahrs_settings_default;
    ImuAhrs f;
    Sim s;
    const double w[3] = {0.2, -0.1, 0.3}, zero[3] = {0, 0, 0};
    imu_real q6[4], q9[4];
    double e[4], inv[4];
    int k;
    set.tau_acc_s = 0;
    CHECK_INT(imu_ahrs_init(&f, &set), IMU_AHRS_OK);
    sim_init(&s, 0, 0, 0);
    s.mag_offset_e[2] = 25.0; /* field (0, 20, -20): dip 45 deg instead of 66 */
    for (k = 0; k < 1000; k++) step(&f, &s, w, zero, 1);
    imu_ahrs_get_quaternion_6d(&f, q6);
    imu_ahrs_get_quaternion(&f, q9);
    /* e = q9 (+) q6^-1 must be a rotation about z: e_x = e_y = 0 */
    for (k = 0; k < 4; k++) {
        e[k] = q9[k];
        inv[k] = k ? -q6[k] : q6[k];
    }
    {
        double d[4];
        qmul(e, inv, d);
        CHECK_NEAR(d[1], 0, 1e3 * EXACT_TOL);
        CHECK_NEAR(d[2], 0, 1e3 * EXACT_TOL);
    }
}

#define N_REC 1500

/* A recording with bias, noise and motion; the magnetometer at a quarter of the rate (NaN rows between).
 * With delay_samples > 0 the magnetometer reads the field of that many samples earlier (a latency). */
static void record(imu_real *gyr, imu_real *acc, imu_real *mag, double *truth, int delay_samples) {
    Sim s;
    static double q_hist[N_REC][4];
    const double zero[3] = {0, 0, 0};
    int k, i;
    sim_init(&s, 1.0, 0.2, 0.1);
    s.bias[0] = 0.01;
    s.bias[2] = -0.008;
    s.noise_gyr = 0.002;
    s.noise_acc = 0.03;
    s.noise_mag = 0.3;
    for (k = 0; k < N_REC; k++) {
        double tk = k * DT, a = tk > 3 ? 1.0 : 0.0;
        double w[3] = {a * 1.2 * sin(1.1 * tk), a * 0.9 * sin(0.7 * tk + 1), a * 1.5 * sin(0.4 * tk)};
        sim_rotate(&s, w);
        for (i = 0; i < 4; i++) q_hist[k][i] = truth[4 * k + i] = s.q[i];
        sim_sensors(&s, w, zero, gyr + 3 * k, acc + 3 * k, mag + 3 * k);
        if (delay_samples > 0 && k >= delay_samples) {
            double mb[3];
            earth_to_body(q_hist[k - delay_samples], MAG_EARTH, mb);
            for (i = 0; i < 3; i++) mag[3 * k + i] = (imu_real)mb[i];
        }
        if (k % 4) mag[3 * k] = mag[3 * k + 1] = mag[3 * k + 2] = (imu_real)NAN;
    }
}

static double rms_error(const imu_real *quat, const double *truth, int from) {
    double sum = 0;
    int k, n = 0;
    for (k = from; k < N_REC; k++) {
        const imu_real *q = quat + 4 * k;
        const double *t = truth + 4 * k;
        double d = fabs(q[0] * t[0] + q[1] * t[1] + q[2] * t[2] + q[3] * t[3]), ang = 2 * acos(fmin(1.0, d)) / DEG;
        sum += ang * ang;
        n++;
    }
    return sqrt(sum / n);
}

static imu_real rec_gyr[3 * N_REC], rec_acc[3 * N_REC], rec_mag[3 * N_REC], rec_q[4 * N_REC], rec_q2[4 * N_REC];
static double rec_truth[4 * N_REC];

/* imu_ahrs_batch is the streaming filter run in a loop: the same numbers, bit for bit, also in pieces. */
static void test_batch_equals_streaming(void) {
    ImuAhrs a, b;
    uint8_t st[N_REC];
    int k, same = 1;
    record(rec_gyr, rec_acc, rec_mag, rec_truth, 0);
    filter_default(&a);
    filter_default(&b);
    CHECK_INT(imu_ahrs_batch(&a, rec_gyr, rec_acc, rec_mag, 700, (imu_real)DT, rec_q, st, NULL), IMU_AHRS_OK);
    CHECK_INT(imu_ahrs_batch(&a, rec_gyr + 3 * 700, rec_acc + 3 * 700, rec_mag + 3 * 700, N_REC - 700, (imu_real)DT,
                             rec_q + 4 * 700, st + 700, NULL),
              IMU_AHRS_OK);
    for (k = 0; k < N_REC; k++) {
        imu_real q[4];
        int has_mag = rec_mag[3 * k] == rec_mag[3 * k];
        imu_ahrs_update(&b, rec_gyr + 3 * k, rec_acc + 3 * k, has_mag ? rec_mag + 3 * k : NULL, (imu_real)DT);
        imu_ahrs_get_quaternion(&b, q);
        same &= memcmp(q, rec_q + 4 * k, sizeof q) == 0 && st[k] == (uint8_t)imu_ahrs_get_status(&b);
    }
    CHECK(same);
    CHECK(rms_error(rec_q, rec_truth, 500) < 1.0); /* and the magnetometer at 25 Hz is enough */
    CHECK_INT(imu_ahrs_batch(&a, rec_gyr, rec_acc, NULL, 1, 0, rec_q, NULL, NULL), IMU_AHRS_BAD_ARGUMENT);
}

/* A magnetometer 30 ms behind the gyro: the latency estimate finds it (within 4 ms) and the compensated filter
 * is more accurate than one told there is no latency. */
static void test_magnetometer_latency_is_estimated(void) {
    ImuAhrsSettings off = imu_ahrs_settings_default;
    ImuAhrs f;
    double err_auto, err_off;
    record(rec_gyr, rec_acc, rec_mag, rec_truth, 3);
    filter_default(&f);
    imu_ahrs_batch(&f, rec_gyr, rec_acc, rec_mag, N_REC, (imu_real)DT, rec_q, NULL, NULL);
    CHECK_NEAR(imu_ahrs_get_mag_delay(&f), 0.030, 0.004);
    err_auto = rms_error(rec_q, rec_truth, 800);
    off.mag_delay_auto = 0;
    CHECK_INT(imu_ahrs_init(&f, &off), IMU_AHRS_OK);
    imu_ahrs_batch(&f, rec_gyr, rec_acc, rec_mag, N_REC, (imu_real)DT, rec_q2, NULL, NULL);
    err_off = rms_error(rec_q2, rec_truth, 800);
    CHECK(err_auto < err_off);
}

/* The offline (forward-backward) estimate has no start-up transient and is at least as accurate. */
static void test_offline_is_at_least_as_accurate(void) {
    ImuAhrs f;
    record(rec_gyr, rec_acc, rec_mag, rec_truth, 0);
    filter_default(&f);
    imu_ahrs_batch(&f, rec_gyr, rec_acc, rec_mag, N_REC, (imu_real)DT, rec_q, NULL, NULL);
    CHECK_INT(imu_ahrs_batch_offline(NULL, rec_gyr, rec_acc, rec_mag, N_REC, (imu_real)DT, rec_q2), IMU_AHRS_OK);
    CHECK(rms_error(rec_q2, rec_truth, 0) <= rms_error(rec_q, rec_truth, 0));
    CHECK(rms_error(rec_q2, rec_truth, 0) < 0.5);
}

int main(void) {
    check_run("settings are validated", test_settings_are_validated);
    check_run("constant rate matches the closed form", test_constant_rate_matches_closed_form);
    check_run("first sample aligns from any orientation", test_first_sample_aligns_from_any_orientation);
    check_run("constant rate with ideal sensors follows the truth",
              test_constant_rate_with_ideal_sensors_follows_truth);
    check_run("bias at rest converges and the orientation holds", test_bias_at_rest_converges_and_orientation_holds);
    check_run("magnetic disturbance is rejected and recovered", test_magnetic_disturbance_is_rejected_and_recovered);
    check_run("a consistent new field is accepted", test_consistent_new_field_is_accepted);
    check_run("translational shaking keeps the inclination", test_translational_shaking_keeps_inclination);
    check_run("free fall rejects the accelerometer", test_free_fall_rejects_the_accelerometer);
    check_run("pitch through vertical has no singularity", test_pitch_through_vertical_has_no_singularity);
    check_run("6D keeps inclination and gyro heading", test_six_d_keeps_inclination_and_gyro_heading);
    check_run("the magnetometer does not tilt", test_magnetometer_does_not_tilt);
    check_run("batch equals streaming", test_batch_equals_streaming);
    check_run("magnetometer latency is estimated", test_magnetometer_latency_is_estimated);
    check_run("offline is at least as accurate", test_offline_is_at_least_as_accurate);
    return check_summary();
}
