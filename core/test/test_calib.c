/* Tests of core/calib against hand-derived conversions (every number a short binary fraction: exact results). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "imuarm/calib.h"

/* TEMP_OUT for 33 degC: 35 + (-13760 + 13200) / 280 = 33 */
static const double TEMP_33C = -13760.0;

/** Check got == want exactly, element by element, and print both otherwise. */
static int check_vec(const char *file, int line, const char *what, const double got[3], double w0, double w1,
                     double w2) {
    char msg[240];
    if (got[0] == w0 && got[1] == w1 && got[2] == w2) return 1;
    snprintf(msg, sizeof msg, "%s is (%.17g, %.17g, %.17g), expected (%.17g, %.17g, %.17g)", what, got[0], got[1],
             got[2], w0, w1, w2);
    check_fail(file, line, msg);
    return 0;
}
#define CHECK_VEC(got, w0, w1, w2) check_vec(__FILE__, __LINE__, #got, (got), (w0), (w1), (w2))

static void set_diag(double m[3][3], double a, double b, double c) {
    memset(m, 0, 9 * sizeof(double));
    m[0][0] = a;
    m[1][1] = b;
    m[2][2] = c;
}

/* The hand-worked calibration of these tests (T_ref 25 degC for both triads; at 33 degC dT = 8):
 *   acc  s = 0.5, b = (1, 2, 3), c = (0.125, 0, 0), K^-1 = diag(0.5, 0.25, 2)
 *   gyr  s = 0.25, b = (0.5, 0, 0), c = (0, 0.3125, 0), K^-1 = diag(1, 1, 2), G = 0.125 in row 0, column 2
 *   mag  s = 1, h = (1, 2, 3), R K^-1 = Rz(90 deg) * 0.5
 *   mount Rx(90 deg): v_mount = (v0, -v2, v1) */
static ImuCal worked_calibration(void) {
    ImuCal c;
    memset(&c, 0, sizeof c);
    c.acc.scale = 0.5;
    c.acc.bias[0] = 1.0, c.acc.bias[1] = 2.0, c.acc.bias[2] = 3.0;
    c.acc.tempco[0] = 0.125;
    c.acc.t_ref_c = 25.0;
    set_diag(c.acc.correction, 0.5, 0.25, 2.0);
    c.gyr.scale = 0.25;
    c.gyr.bias[0] = 0.5;
    c.gyr.tempco[1] = 0.3125;
    c.gyr.t_ref_c = 25.0;
    set_diag(c.gyr.correction, 1.0, 1.0, 2.0);
    c.g_sensitivity[0][2] = 0.125;
    c.has_mag = 1;
    c.mag.scale = 1.0;
    c.mag.hard_iron_ut[0] = 1.0, c.mag.hard_iron_ut[1] = 2.0, c.mag.hard_iron_ut[2] = 3.0;
    c.mag.correction[0][1] = -0.5, c.mag.correction[1][0] = 0.5, c.mag.correction[2][2] = 0.5;
    c.has_mount = 1;
    c.mount[0][0] = 1.0, c.mount[1][2] = -1.0, c.mount[2][1] = 1.0;
    return c;
}

static const double ACC_COUNTS[3] = {12.0, 20.0, 8.0}; /* measured (6, 10, 4) m/s^2 */
static const double GYR_COUNTS[3] = {3.0, 10.0, -4.0}; /* measured (0.75, 2.5, -1) rad/s */
static const double MAG_COUNTS[3] = {5.0, 6.0, 7.0};   /* measured (5, 6, 7) uT */

static void the_die_temperature_is_that_of_the_itg3200_data_sheet(void) {
    CHECK(imu_cal_temp_counts_to_c(-13200.0) == 35.0);
    CHECK(imu_cal_temp_counts_to_c(-12920.0) == 36.0); /* 280 LSB per degC */
    CHECK(imu_cal_temp_counts_to_c(TEMP_33C) == 33.0);
    CHECK(imu_cal_temp_counts_to_c(-16000.0) == 25.0);
}

static void every_term_is_applied_at_a_known_temperature(void) {
    ImuCal c = worked_calibration();
    double acc[3], gyr[3], mag[3], t = TEMP_33C;
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, MAG_COUNTS, &t, IMU_CAL_SENSOR_FRAME, acc, gyr, mag),
              IMU_CAL_OK);
    /* f = K^-1 ((6, 10, 4) - (1 + 0.125*8, 2, 3)) = diag(0.5, 0.25, 2) (4, 8, 1) */
    CHECK_VEC(acc, 2.0, 2.0, 2.0);
    /* w = K_g^-1 ((0.75, 2.5, -1) - (0.5, 0.3125*8, 0) - G f), G f = (0.125*2, 0, 0) */
    CHECK_VEC(gyr, 0.0, 0.0, -2.0);
    /* m = 0.5 Rz(90) ((5, 6, 7) - (1, 2, 3)) = 0.5 (-4, 4, 4) */
    CHECK_VEC(mag, -2.0, 2.0, 2.0);
}

static void without_a_temperature_the_tempco_terms_are_left_out(void) {
    ImuCal c = worked_calibration();
    double acc[3], gyr[3], mag[3];
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, MAG_COUNTS, NULL, IMU_CAL_SENSOR_FRAME, acc, gyr, mag),
              IMU_CAL_OK);
    /* f = diag(0.5, 0.25, 2) (6 - 1, 10 - 2, 4 - 3) */
    CHECK_VEC(acc, 2.5, 2.0, 2.0);
    /* w = diag(1, 1, 2) ((0.75, 2.5, -1) - (0.5 + 0.125*2, 0, 0)) */
    CHECK_VEC(gyr, 0.0, 2.5, -2.0);
}

static void row_i_of_each_matrix_gives_output_axis_i(void) {
    ImuCal c = worked_calibration();
    double acc[3], gyr[3], mag[3];
    static const double ones[3] = {1.0, 1.0, 0.0};
    c.acc.scale = 1.0;
    memset(c.acc.bias, 0, sizeof c.acc.bias);
    set_diag(c.acc.correction, 1.0, 1.0, 1.0);
    c.acc.correction[0][1] = 2.0; /* f0 = x0 + 2 x1 */
    CHECK_INT(imu_cal_apply(&c, ones, GYR_COUNTS, NULL, NULL, IMU_CAL_SENSOR_FRAME, acc, gyr, mag), IMU_CAL_OK);
    CHECK_VEC(acc, 3.0, 1.0, 0.0);
    /* G's row 0, column 2 multiplies f2 = 0 now: w = diag(1, 1, 2) ((0.75, 2.5, -1) - (0.5, 0, 0)) */
    CHECK_VEC(gyr, 0.25, 2.5, -2.0);
}

static void the_mount_frame_turns_every_vector_by_the_mounting_rotation(void) {
    ImuCal c = worked_calibration();
    double acc[3], gyr[3], mag[3], t = TEMP_33C;
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, MAG_COUNTS, &t, IMU_CAL_MOUNT_FRAME, acc, gyr, mag),
              IMU_CAL_OK);
    /* Rx(90): (v0, v1, v2) -> (v0, -v2, v1) of (2, 2, 2), (0, 0, -2), (-2, 2, 2) */
    CHECK_VEC(acc, 2.0, -2.0, 2.0);
    CHECK_VEC(gyr, 0.0, 2.0, 0.0);
    CHECK_VEC(mag, -2.0, -2.0, 2.0);
}

static void without_a_mounting_rotation_the_mount_frame_is_the_sensor_frame(void) {
    ImuCal c = worked_calibration();
    double acc[3], gyr[3], mag[3], t = TEMP_33C;
    c.has_mount = 0; /* mount still holds Rx(90): it must not be used */
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, MAG_COUNTS, &t, IMU_CAL_MOUNT_FRAME, acc, gyr, mag),
              IMU_CAL_OK);
    CHECK_VEC(acc, 2.0, 2.0, 2.0);
    CHECK_VEC(gyr, 0.0, 0.0, -2.0);
    CHECK_VEC(mag, -2.0, 2.0, 2.0);
}

static void magnetometer_counts_without_a_magnetometer_part_are_refused(void) {
    ImuCal c = worked_calibration();
    double acc[3] = {7.0, 7.0, 7.0}, gyr[3] = {7.0, 7.0, 7.0}, mag[3] = {7.0, 7.0, 7.0};
    c.has_mag = 0;
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, MAG_COUNTS, NULL, IMU_CAL_SENSOR_FRAME, acc, gyr, mag),
              IMU_CAL_NO_MAG);
    CHECK_VEC(acc, 7.0, 7.0, 7.0); /* nothing written */
    CHECK_VEC(gyr, 7.0, 7.0, 7.0);
    CHECK_VEC(mag, 7.0, 7.0, 7.0);
    /* no magnetometer sample: fine, and mag is left alone */
    CHECK_INT(imu_cal_apply(&c, ACC_COUNTS, GYR_COUNTS, NULL, NULL, IMU_CAL_SENSOR_FRAME, acc, gyr, mag), IMU_CAL_OK);
    CHECK_VEC(acc, 2.5, 2.0, 2.0);
    CHECK_VEC(mag, 7.0, 7.0, 7.0);
}

static void the_outputs_may_overwrite_the_inputs(void) {
    ImuCal c = worked_calibration();
    double a[3], g[3], m[3], t = TEMP_33C;
    memcpy(a, ACC_COUNTS, sizeof a);
    memcpy(g, GYR_COUNTS, sizeof g);
    memcpy(m, MAG_COUNTS, sizeof m);
    CHECK_INT(imu_cal_apply(&c, a, g, m, &t, IMU_CAL_MOUNT_FRAME, a, g, m), IMU_CAL_OK);
    CHECK_VEC(a, 2.0, -2.0, 2.0);
    CHECK_VEC(g, 0.0, 2.0, 0.0);
    CHECK_VEC(m, -2.0, -2.0, 2.0);
}

static void a_calibration_with_a_bad_number_is_not_valid(void) {
    ImuCal c = worked_calibration();
    CHECK(imu_cal_valid(&c));
    c.acc.bias[1] = NAN;
    CHECK(!imu_cal_valid(&c));
    c = worked_calibration();
    c.gyr.scale = 0.0;
    CHECK(!imu_cal_valid(&c));
    c = worked_calibration();
    c.g_sensitivity[2][0] = INFINITY;
    CHECK(!imu_cal_valid(&c));
    c = worked_calibration();
    c.has_mag = 2;
    CHECK(!imu_cal_valid(&c));
    c = worked_calibration();
    c.mag.correction[1][1] = NAN;
    CHECK(!imu_cal_valid(&c));
    c.has_mag = 0; /* an unused part is not looked at */
    CHECK(imu_cal_valid(&c));
    c.mount[0][0] = NAN;
    CHECK(!imu_cal_valid(&c));
    c.has_mount = 0;
    CHECK(imu_cal_valid(&c));
}

int main(void) {
    check_run("the die temperature is that of the ITG-3200 data sheet",
              the_die_temperature_is_that_of_the_itg3200_data_sheet);
    check_run("every term is applied at a known temperature", every_term_is_applied_at_a_known_temperature);
    check_run("without a temperature the tempco terms are left out",
              without_a_temperature_the_tempco_terms_are_left_out);
    check_run("row i of each matrix gives output axis i", row_i_of_each_matrix_gives_output_axis_i);
    check_run("the mount frame turns every vector by the mounting rotation",
              the_mount_frame_turns_every_vector_by_the_mounting_rotation);
    check_run("without a mounting rotation the mount frame is the sensor frame",
              without_a_mounting_rotation_the_mount_frame_is_the_sensor_frame);
    check_run("magnetometer counts without a magnetometer part are refused",
              magnetometer_counts_without_a_magnetometer_part_are_refused);
    check_run("the outputs may overwrite the inputs", the_outputs_may_overwrite_the_inputs);
    check_run("a calibration with a bad number is not valid", a_calibration_with_a_bad_number_is_not_valid);
    return check_summary();
}
