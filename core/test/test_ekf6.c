/* Tests of core/ekf6 against hand-derived single steps, finite differences and the report's equations. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "imuarm/ekf6.h"

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)
#define G 9.81

/* The earth's field in ENU for the tests [uT]: north (+y) and down. */
static const imu_real MAG_EARTH[3] = {0.0, 20.0, -40.0};

/** Body->earth rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll), written out independently of the filter. */
static void rotation_zyx(const imu_real e[3], double r[3][3]) {
    double cf = cos(e[0]), sf = sin(e[0]), ct = cos(e[1]), st = sin(e[1]), cp = cos(e[2]), sp = sin(e[2]);
    r[0][0] = cp * ct;
    r[0][1] = cp * st * sf - sp * cf;
    r[0][2] = cp * st * cf + sp * sf;
    r[1][0] = sp * ct;
    r[1][1] = sp * st * sf + cp * cf;
    r[1][2] = sp * st * cf - cp * sf;
    r[2][0] = -st;
    r[2][1] = ct * sf;
    r[2][2] = ct * cf;
}

/** What an ideal accelerometer (+g up) and magnetometer read at rest in the orientation e. */
static void sensors_at(const imu_real e[3], imu_real acc[3], imu_real mag[3]) {
    double r[3][3];
    int i;
    rotation_zyx(e, r);
    for (i = 0; i < 3; i++) {
        /* body = R^T earth */
        acc[i] = G * r[2][i];
        mag[i] = r[0][i] * MAG_EARTH[0] + r[1][i] * MAG_EARTH[1] + r[2][i] * MAG_EARTH[2];
    }
}

/** A filter with the defaults in the state (euler, rates) and covariance c * I. */
static void filter_at(ImuEkf6 *ekf, const ImuEkf6Settings *s, const imu_real e[3], const imu_real w[3], double c) {
    imu_real cov[36] = {0};
    int i;
    for (i = 0; i < 6; i++) {
        cov[7 * i] = c;
    }
    imu_ekf6_init(ekf, s);
    imu_ekf6_set_state(ekf, e, w, cov);
}

static void zero_rates_and_agreeing_measurements_keep_the_state(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {0.1, -0.2, 0.3}, w[3] = {0, 0, 0}, acc[3], mag[3], x[6];
    int i;
    sensors_at(e, acc, mag);
    filter_at(&ekf, NULL, e, w, 1e-3);
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, mag, 0.01), IMU_EKF6_OK);
    imu_ekf6_get_state(&ekf, x);
    for (i = 0; i < 3; i++) {
        CHECK_NEAR(x[i], e[i], 1e-12);
        CHECK_NEAR(x[3 + i], 0.0, 1e-15);
    }
}

static void a_pure_rate_about_each_axis_at_zero_attitude_integrates_that_angle(void) {
    /* R so large that the update does nothing: the time update alone, W = I at roll = pitch = 0 */
    ImuEkf6Settings s = IMU_EKF6_SETTINGS_DEFAULT;
    ImuEkf6 ekf;
    imu_real zero[3] = {0, 0, 0}, acc[3] = {0, 0, G}, mag[3] = {0, 20, -40}, x[6];
    int axis, i;
    for (i = 0; i < 6; i++) {
        s.r_diag[i] = 1e14;
    }
    for (axis = 0; axis < 3; axis++) {
        imu_real w[3] = {0, 0, 0};
        w[axis] = 0.5;
        filter_at(&ekf, &s, zero, w, 1e-6);
        imu_ekf6_update(&ekf, w, acc, mag, 0.02);
        imu_ekf6_get_state(&ekf, x);
        for (i = 0; i < 3; i++) {
            check_begin("pure rate about axis %d integrates angle %d", axis, i);
            CHECK_NEAR(x[i], i == axis ? 0.5 * 0.02 : 0.0, 1e-12);
            check_end();
        }
    }
}

static void the_jacobian_v_matches_central_differences_of_w_omega(void) {
    static const imu_real points[4][6] = {{0.3, -0.4, 1.0, 0.7, -1.1, 0.4},
                                          {-2.5, 1.2, -3.0, -0.3, 0.9, 2.0},
                                          {1.4, 0.05, 0.2, 1.5, 0.2, -0.8},
                                          {3.0, -1.3, 2.0, -2.0, -0.5, 1.0}};
    const imu_real h = 1e-6;
    imu_real v[9], up[3], down[3], e[3];
    int n, i, j;
    for (n = 0; n < 4; n++) {
        imu_ekf6_euler_rate_jacobian(points[n], points[n] + 3, 1e-3, v);
        for (j = 0; j < 3; j++) {
            memcpy(e, points[n], sizeof e);
            e[j] += h;
            imu_ekf6_euler_rate(e, points[n] + 3, 1e-3, up);
            e[j] -= 2 * h;
            imu_ekf6_euler_rate(e, points[n] + 3, 1e-3, down);
            for (i = 0; i < 3; i++) {
                check_begin("V[%d][%d] at point %d", i, j, n);
                CHECK_NEAR(v[3 * i + j], (up[i] - down[i]) / (2 * h), 1e-6 * (1.0 + fabs(v[3 * i + j])));
                check_end();
            }
        }
    }
}

static void the_euler_rates_are_those_of_equation_2(void) {
    /* roll 30 deg, pitch 45 deg: W = [[1, s t, c t], [0, c, -s], [0, s/c45, c/c45]] with s = 1/2, c = sqrt(3)/2 */
    imu_real e[3] = {30 * DEG, 45 * DEG, 0.7}, w[3] = {0.1, 0.2, 0.3}, out[3];
    double s = 0.5, c = sqrt(3.0) / 2, c45 = sqrt(0.5);
    CHECK_INT(imu_ekf6_euler_rate(e, w, 1e-3, out), 0);
    CHECK_NEAR(out[0], 0.1 + s * 1.0 * 0.2 + c * 1.0 * 0.3, 1e-15);
    CHECK_NEAR(out[1], c * 0.2 - s * 0.3, 1e-15);
    CHECK_NEAR(out[2], (s * 0.2 + c * 0.3) / c45, 1e-15);
}

/** Cholesky of a 6x6: 1 when every pivot is positive (P positive definite). */
static int positive_definite(const imu_real p[36]) {
    double l[6][6] = {{0}};
    int i, j, k;
    for (j = 0; j < 6; j++) {
        double d = p[7 * j];
        for (k = 0; k < j; k++) {
            d -= l[j][k] * l[j][k];
        }
        if (!(d > 0)) {
            return 0;
        }
        l[j][j] = sqrt(d);
        for (i = j + 1; i < 6; i++) {
            double a = p[6 * i + j];
            for (k = 0; k < j; k++) {
                a -= l[i][k] * l[j][k];
            }
            l[i][j] = a / l[j][j];
        }
    }
    return 1;
}

static void p_stays_symmetric_positive_definite_through_a_long_motion(void) {
    ImuEkf6 ekf;
    imu_real e[3], w[3], acc[3], mag[3], cov[36];
    int k, i, j, bad = 0;
    imu_ekf6_init(&ekf, NULL);
    for (k = 0; k < 5000 && !bad; k++) {
        double t = 0.01 * k;
        e[0] = 1.2 * sin(0.9 * t);
        e[1] = 0.8 * sin(0.5 * t + 1);
        e[2] = 3.0 * sin(0.3 * t);
        w[0] = 0.9 * cos(0.7 * t);
        w[1] = -0.4 * sin(1.3 * t);
        w[2] = 0.6;
        sensors_at(e, acc, mag);
        imu_ekf6_update(&ekf, w, acc, mag, 0.01);
        imu_ekf6_get_covariance(&ekf, cov);
        for (i = 0; i < 6; i++) {
            for (j = 0; j < 6; j++) {
                bad |= cov[6 * i + j] != cov[6 * j + i];
            }
        }
        bad |= !positive_definite(cov);
    }
    CHECK(!bad);
    CHECK_INT(k, 5000);
}

static void the_yaw_innovation_across_pi_takes_the_short_way(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {0, 0, 179 * DEG}, meas[3] = {0, 0, -179 * DEG}, w[3] = {0, 0, 0}, acc[3], mag[3], x[3];
    sensors_at(meas, acc, mag);
    filter_at(&ekf, NULL, e, w, 1.0);
    imu_ekf6_update(&ekf, w, acc, mag, 0.01);
    imu_ekf6_get_euler(&ekf, x);
    /* moved toward 180 = -180 (by some share of the 2 deg), not back through 0 */
    CHECK(imu_ekf6_wrap_pi(x[2] - 179 * DEG) > 0.1 * DEG);
    CHECK(imu_ekf6_wrap_pi(x[2] - 179 * DEG) <= 2 * DEG);
    CHECK(fabs(x[2]) > 178 * DEG);
}

static void the_roll_innovation_across_pi_takes_the_short_way(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {-179 * DEG, 0, 0}, meas[3] = {179 * DEG, 0, 0}, w[3] = {0, 0, 0}, acc[3], mag[3], x[3];
    sensors_at(meas, acc, mag);
    filter_at(&ekf, NULL, e, w, 1.0);
    imu_ekf6_update(&ekf, w, acc, mag, 0.01);
    imu_ekf6_get_euler(&ekf, x);
    CHECK(imu_ekf6_wrap_pi(x[0] + 179 * DEG) < -0.1 * DEG);
    CHECK(fabs(x[0]) > 178 * DEG);
}

static void near_ninety_degrees_pitch_the_output_is_finite_and_flagged(void) {
    static const imu_real pitches[3] = {89.95 * DEG, PI / 2, -PI / 2};
    ImuEkf6 ekf;
    imu_real w[3] = {0.3, 0.01, -0.4}, acc[3], mag[3], x[6], q[4], cov[36];
    uint32_t status;
    int n, k, i, finite = 1, flagged = 0;
    for (n = 0; n < 3; n++) {
        imu_real e[3] = {0.2, 0, 1.0};
        e[1] = pitches[n];
        sensors_at(e, acc, mag);
        filter_at(&ekf, NULL, e, w, 1e-2);
        for (k = 0; k < 50; k++) {
            status = imu_ekf6_update(&ekf, w, acc, mag, 0.01);
            flagged |= (status & IMU_EKF6_NEAR_GIMBAL_LOCK) != 0u;
            imu_ekf6_get_state(&ekf, x);
            imu_ekf6_get_quaternion(&ekf, q);
            imu_ekf6_get_covariance(&ekf, cov);
            for (i = 0; i < 36; i++) {
                finite &= isfinite(cov[i]) && (i >= 6 || isfinite(x[i])) && (i >= 4 || isfinite(q[i]));
            }
        }
        check_begin("pitch %.4f rad: finite and flagged", pitches[n]);
        CHECK(finite);
        CHECK(flagged);
        CHECK_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
        check_end();
    }
}

static void a_non_positive_or_non_finite_dt_is_rejected_and_changes_nothing(void) {
    static const double dts[4] = {0.0, -0.01, NAN, INFINITY};
    ImuEkf6 ekf, before;
    imu_real e[3] = {0.1, 0.2, 0.3}, w[3] = {0.5, 0.5, 0.5}, acc[3], mag[3];
    int n;
    sensors_at(e, acc, mag);
    filter_at(&ekf, NULL, e, w, 1e-2);
    for (n = 0; n < 4; n++) {
        before = ekf;
        check_begin("dt = %g is rejected", dts[n]);
        CHECK_INT(imu_ekf6_update(&ekf, w, acc, mag, dts[n]), IMU_EKF6_BAD_DT);
        CHECK(memcmp(&before, &ekf, sizeof ekf) == 0);
        check_end();
    }
}

static void a_non_finite_gyro_or_accelerometer_is_rejected(void) {
    ImuEkf6 ekf, before;
    imu_real e[3] = {0.1, 0.2, 0.3}, w[3] = {0.5, NAN, 0.5}, acc[3], mag[3];
    sensors_at(e, acc, mag);
    filter_at(&ekf, NULL, e, w, 1e-2);
    before = ekf;
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, mag, 0.01), IMU_EKF6_BAD_INPUT);
    w[1] = 0.5;
    acc[2] = INFINITY;
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, mag, 0.01), IMU_EKF6_BAD_INPUT);
    CHECK(memcmp(&before, &ekf, sizeof ekf) == 0);
}

static void without_a_magnetometer_yaw_is_not_measured(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {0.1, 0.2, 0.3}, off[3] = {0.1, 0.2, -1.0}, w[3] = {0, 0, 0}, acc[3], mag[3], x[3];
    imu_real nan_mag[3] = {NAN, NAN, NAN};
    sensors_at(off, acc, mag);
    filter_at(&ekf, NULL, e, w, 1e-2);
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, NULL, 0.01), IMU_EKF6_NO_MAG);
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, nan_mag, 0.01), IMU_EKF6_NO_MAG);
    imu_ekf6_get_euler(&ekf, x);
    CHECK_NEAR(x[2], 0.3, 1e-12);
    /* with it, the same step pulls yaw toward -1 */
    imu_ekf6_update(&ekf, w, acc, mag, 0.01);
    imu_ekf6_get_euler(&ekf, x);
    CHECK(x[2] < 0.29);
}

static void the_first_sample_initialises_from_its_measurements(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {-0.4, 0.3, 2.0}, w[3] = {0.1, 0.2, 0.3}, acc[3], mag[3], x[6], cov[36];
    int i;
    sensors_at(e, acc, mag);
    imu_ekf6_init(&ekf, NULL);
    imu_ekf6_get_euler(&ekf, x);
    CHECK(isnan(x[0]));
    CHECK_INT(imu_ekf6_update(&ekf, w, acc, mag, -1.0), IMU_EKF6_INITIALISED);
    imu_ekf6_get_state(&ekf, x);
    imu_ekf6_get_covariance(&ekf, cov);
    for (i = 0; i < 3; i++) {
        CHECK_NEAR(x[i], e[i], 1e-12);
        CHECK_NEAR(x[3 + i], w[i], 0.0);
    }
    for (i = 0; i < 6; i++) {
        CHECK_NEAR(cov[7 * i], IMU_EKF6_SETTINGS_DEFAULT.r_diag[i], 0.0);
    }
}

static void tilt_and_heading_of_ideal_sensors_are_the_orientation(void) {
    static const imu_real cases[4][3] = {
        {0, 0, 0}, {0, 0, 90 * DEG}, {30 * DEG, 20 * DEG, 40 * DEG}, {-150 * DEG, -70 * DEG, -170 * DEG}};
    imu_real acc[3], mag[3], rp[2];
    int n;
    for (n = 0; n < 4; n++) {
        sensors_at(cases[n], acc, mag);
        imu_ekf6_measure_tilt(acc, rp);
        check_begin("tilt and heading of case %d", n);
        CHECK_NEAR(rp[0], cases[n][0], 1e-12);
        CHECK_NEAR(rp[1], cases[n][1], 1e-12);
        CHECK_NEAR(imu_ekf6_measure_heading(mag, rp[0], rp[1], 0.0), cases[n][2], 1e-12);
        check_end();
    }
}

static void a_declination_east_is_subtracted_from_the_magnetic_heading(void) {
    /* magnetic north 10 deg east of true north: a body x pointing true east sees the field 10 deg "ahead" */
    double d = 10 * DEG;
    imu_real mag[3] = {20 * sin(d), 20 * cos(d), -40};
    CHECK_NEAR(imu_ekf6_measure_heading(mag, 0, 0, 0), d, 1e-12);
    CHECK_NEAR(imu_ekf6_measure_heading(mag, 0, 0, d), 0.0, 1e-12);
}

static void the_quaternion_is_that_of_z_y_x_euler_angles(void) {
    imu_real yaw90[3] = {0, 0, 90 * DEG}, roll90[3] = {90 * DEG, 0, 0}, e[3] = {0.3, -0.5, 2.2}, q[4];
    double r[3][3], s = sqrt(0.5);
    imu_ekf6_euler_to_quaternion(yaw90, q);
    CHECK_NEAR(q[0], s, 1e-15);
    CHECK_NEAR(q[3], s, 1e-15);
    imu_ekf6_euler_to_quaternion(roll90, q);
    CHECK_NEAR(q[0], s, 1e-15);
    CHECK_NEAR(q[1], s, 1e-15);
    /* the rotation matrix of q equals Rz Ry Rx (first column and third row checked) */
    imu_ekf6_euler_to_quaternion(e, q);
    rotation_zyx(e, r);
    CHECK_NEAR(1 - 2 * (q[2] * q[2] + q[3] * q[3]), r[0][0], 1e-15);
    CHECK_NEAR(2 * (q[1] * q[2] + q[0] * q[3]), r[1][0], 1e-15);
    CHECK_NEAR(2 * (q[1] * q[3] - q[0] * q[2]), r[2][0], 1e-15);
    CHECK_NEAR(2 * (q[2] * q[3] + q[0] * q[1]), r[2][1], 1e-15);
}

static void a_pitch_beyond_ninety_is_stored_as_the_same_orientation_in_range(void) {
    ImuEkf6 ekf;
    imu_real e[3] = {0.2, 100 * DEG, -0.5}, w[3] = {0, 0, 0}, x[3], q[4], q_want[4], cov[36] = {0};
    int i;
    for (i = 0; i < 6; i++) {
        cov[7 * i] = 1e-2;
    }
    cov[1] = cov[6] = 1e-3;
    cov[6 * 1 + 1] = 2e-2;
    imu_ekf6_euler_to_quaternion(e, q_want);
    imu_ekf6_init(&ekf, NULL);
    imu_ekf6_set_state(&ekf, e, w, cov);
    imu_ekf6_get_euler(&ekf, x);
    imu_ekf6_get_quaternion(&ekf, q);
    CHECK_NEAR(x[1], 80 * DEG, 1e-12);
    CHECK_NEAR(x[0], 0.2 - PI, 1e-12);
    CHECK_NEAR(x[2], PI - 0.5, 1e-12);
    /* the same rotation: q or -q */
    CHECK_NEAR(fabs(q[0] * q_want[0] + q[1] * q_want[1] + q[2] * q_want[2] + q[3] * q_want[3]), 1.0, 1e-12);
    /* pitch' = 180 deg - pitch: its covariance with roll changes sign, its variance does not */
    imu_ekf6_get_covariance(&ekf, cov);
    CHECK(cov[1] == -1e-3 && cov[6] == -1e-3);
    CHECK(cov[7] == 2e-2);
}

/** The time update of P written as the report's Eq. 6 with full 6x6 matrices, for comparison. */
static void naive_predict(const imu_real x[6], const imu_real p[36], const imu_real qd[6], double dt, double out[36]) {
    imu_real v[9], wcol[3], unit[3], m[36] = {0};
    int i, j, k, l;
    imu_ekf6_euler_rate_jacobian(x, x + 3, sin(0.1 * DEG), v);
    for (j = 0; j < 3; j++) {
        /* column j of W: W e_j */
        unit[0] = unit[1] = unit[2] = 0;
        unit[j] = 1;
        imu_ekf6_euler_rate(x, unit, sin(0.1 * DEG), wcol);
        for (i = 0; i < 3; i++) {
            m[6 * i + j] = (i == j) + v[3 * i + j] * dt;
            m[6 * i + 3 + j] = wcol[i] * dt;
            m[6 * (3 + i) + 3 + j] = (i == j);
        }
    }
    for (i = 0; i < 6; i++) {
        for (j = 0; j < 6; j++) {
            out[6 * i + j] = i == j ? qd[i] * dt : 0.0;
            for (k = 0; k < 6; k++) {
                for (l = 0; l < 6; l++) {
                    out[6 * i + j] += m[6 * i + k] * p[6 * k + l] * m[6 * j + l];
                }
            }
        }
    }
}

static void the_block_time_update_of_p_equals_m_p_mt_plus_q(void) {
    ImuEkf6Settings s = IMU_EKF6_SETTINGS_DEFAULT;
    ImuEkf6 ekf;
    imu_real e[3] = {0.4, -0.6, 1.0}, w[3] = {0.8, -0.3, 1.5}, acc[3], mag[3], cov[36], x[6];
    double want[36], dt = 0.05;
    int i, j;
    for (i = 0; i < 6; i++) {
        /* R so large that the measurement update leaves P- (relative change ~1e-12) */
        s.r_diag[i] = 1e12;
        for (j = 0; j < 6; j++) {
            cov[6 * i + j] = i == j ? 0.1 + 0.01 * i : 0.01 / (1 + i + j);
        }
    }
    imu_ekf6_init(&ekf, &s);
    imu_ekf6_set_state(&ekf, e, w, cov);
    imu_ekf6_get_state(&ekf, x);
    naive_predict(x, cov, s.q_diag, dt, want);
    sensors_at(e, acc, mag);
    imu_ekf6_update(&ekf, w, acc, mag, dt);
    imu_ekf6_get_covariance(&ekf, cov);
    for (i = 0; i < 36; i++) {
        check_begin("P-[%d][%d]", i / 6, i % 6);
        CHECK_NEAR(cov[i], want[i], 1e-9 * (1 + fabs(want[i])));
        check_end();
    }
}

static void the_batch_run_equals_one_update_per_sample(void) {
    enum { n = 200 };
    static imu_real gyr[3 * n], acc[3 * n], mag[3 * n], dt[n], quat[4 * n];
    static uint32_t status[n];
    ImuEkf6 a, b;
    imu_real q[4], e[3];
    int k, same = 1;
    for (k = 0; k < n; k++) {
        e[0] = 0.01 * k;
        e[1] = -0.005 * k;
        e[2] = 0.02 * k;
        sensors_at(e, acc + 3 * k, mag + 3 * k);
        gyr[3 * k] = 1.0;
        gyr[3 * k + 1] = -0.5;
        gyr[3 * k + 2] = 2.0;
        dt[k] = k == 50 ? 0.0 : 0.01;
    }
    mag[3 * 70] = NAN;
    imu_ekf6_init(&a, NULL);
    imu_ekf6_init(&b, NULL);
    CHECK_INT(imu_ekf6_run(&a, n, gyr, acc, mag, dt, quat, status), 1);
    for (k = 0; k < n; k++) {
        same &= imu_ekf6_update(&b, gyr + 3 * k, acc + 3 * k, mag + 3 * k, dt[k]) == status[k];
        imu_ekf6_get_quaternion(&b, q);
        same &= memcmp(q, quat + 4 * k, sizeof q) == 0;
    }
    CHECK(same);
    CHECK_INT(status[0], IMU_EKF6_INITIALISED);
    CHECK_INT(status[50], IMU_EKF6_BAD_DT);
    CHECK_INT(status[70], IMU_EKF6_NO_MAG);
}

static void invalid_settings_are_refused_and_the_old_ones_kept(void) {
    ImuEkf6Settings s = IMU_EKF6_SETTINGS_DEFAULT;
    ImuEkf6 ekf;
    CHECK_INT(imu_ekf6_init(&ekf, NULL), IMU_EKF6_OK);
    s.r_diag[2] = 0.0;
    CHECK_INT(imu_ekf6_set_settings(&ekf, &s), IMU_EKF6_BAD_SETTINGS);
    CHECK(ekf.settings.r_diag[2] == 1.0);
    s = IMU_EKF6_SETTINGS_DEFAULT;
    s.q_diag[0] = -1.0;
    CHECK_INT(imu_ekf6_init(&ekf, &s), IMU_EKF6_BAD_SETTINGS);
    s = IMU_EKF6_SETTINGS_DEFAULT;
    s.gimbal_margin_rad = 0.0;
    CHECK(!imu_ekf6_settings_valid(&s));
    CHECK(imu_ekf6_settings_valid(&IMU_EKF6_SETTINGS_DEFAULT));
}

static void wrap_pi_maps_into_the_half_open_interval(void) {
    CHECK_NEAR(imu_ekf6_wrap_pi(PI), PI, 0.0);
    CHECK_NEAR(imu_ekf6_wrap_pi(-PI), PI, 0.0);
    CHECK_NEAR(imu_ekf6_wrap_pi(3 * PI / 2), -PI / 2, 1e-15);
    CHECK_NEAR(imu_ekf6_wrap_pi(-7 * PI / 2), PI / 2, 1e-14);
    CHECK_NEAR(imu_ekf6_wrap_pi(0.5), 0.5, 0.0);
}

int main(void) {
    check_run("zero rates and agreeing measurements keep the state",
              zero_rates_and_agreeing_measurements_keep_the_state);
    check_run("a pure rate about each axis integrates that angle",
              a_pure_rate_about_each_axis_at_zero_attitude_integrates_that_angle);
    check_run("the Euler rates are those of Eq. 2", the_euler_rates_are_those_of_equation_2);
    check_run("V matches central differences", the_jacobian_v_matches_central_differences_of_w_omega);
    check_run("the block time update equals M P M^T + Q", the_block_time_update_of_p_equals_m_p_mt_plus_q);
    check_run("P stays symmetric positive definite", p_stays_symmetric_positive_definite_through_a_long_motion);
    check_run("the yaw innovation across pi takes the short way", the_yaw_innovation_across_pi_takes_the_short_way);
    check_run("the roll innovation across pi takes the short way", the_roll_innovation_across_pi_takes_the_short_way);
    check_run("near 90 deg pitch: finite and flagged", near_ninety_degrees_pitch_the_output_is_finite_and_flagged);
    check_run("a bad dt is rejected", a_non_positive_or_non_finite_dt_is_rejected_and_changes_nothing);
    check_run("a non-finite gyro or acc is rejected", a_non_finite_gyro_or_accelerometer_is_rejected);
    check_run("without a magnetometer yaw is not measured", without_a_magnetometer_yaw_is_not_measured);
    check_run("the first sample initialises", the_first_sample_initialises_from_its_measurements);
    check_run("tilt and heading of ideal sensors", tilt_and_heading_of_ideal_sensors_are_the_orientation);
    check_run("a declination east is subtracted", a_declination_east_is_subtracted_from_the_magnetic_heading);
    check_run("the quaternion is that of Z-Y-X Euler angles", the_quaternion_is_that_of_z_y_x_euler_angles);
    check_run("a pitch beyond 90 deg is normalised", a_pitch_beyond_ninety_is_stored_as_the_same_orientation_in_range);
    check_run("the batch run equals one update per sample", the_batch_run_equals_one_update_per_sample);
    check_run("invalid settings are refused", invalid_settings_are_refused_and_the_old_ones_kept);
    check_run("wrap_pi maps into (-pi, pi]", wrap_pi_maps_into_the_half_open_interval);
    return check_summary();
}
