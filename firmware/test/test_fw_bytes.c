/* Tests of the byte -> int16 conversions: the extreme codes, both endiannesses, both HMC axis orders. */
#include "adxl345.h"
#include "check.h"
#include "hmc58x3.h"
#include "imu_bytes.h"
#include "itg3200.h"

static void big_endian_extremes_convert_with_their_sign(void) {
    CHECK_INT(imu_i16_from_be(0x80u, 0x00u), -32768);
    CHECK_INT(imu_i16_from_be(0xFFu, 0xFFu), -1);
    CHECK_INT(imu_i16_from_be(0x7Fu, 0xFFu), 32767);
    CHECK_INT(imu_i16_from_be(0x00u, 0x00u), 0);
    CHECK_INT(imu_i16_from_be(0xFFu, 0x37u), -201); /* the Razor porting case: 65335 without the care */
}

static void little_endian_extremes_convert_with_their_sign(void) {
    CHECK_INT(imu_i16_from_le(0x00u, 0x80u), -32768);
    CHECK_INT(imu_i16_from_le(0xFFu, 0xFFu), -1);
    CHECK_INT(imu_i16_from_le(0xFFu, 0x7Fu), 32767);
    CHECK_INT(imu_i16_from_le(0x37u, 0xFFu), -201);
}

static void every_16_bit_pattern_is_its_twos_complement_value(void) {
    long u;
    for (u = 0; u <= 0xFFFF; u++) {
        long want = u >= 0x8000 ? u - 65536 : u;
        if (imu_i16_from_u16((uint16_t)u) != want) {
            CHECK_INT(imu_i16_from_u16((uint16_t)u), want);
            return;
        }
    }
}

static void adxl345_data_is_little_endian_x_y_z(void) {
    const uint8_t raw[6] = {0x00, 0x80, 0xFF, 0xFF, 0xFF, 0x7F};
    int16_t acc[3];
    imu_adxl345_decode(raw, acc);
    CHECK_INT(acc[0], -32768);
    CHECK_INT(acc[1], -1);
    CHECK_INT(acc[2], 32767);
}

static void itg3200_data_is_big_endian_temperature_then_x_y_z(void) {
    const uint8_t raw[8] = {0xC8, 0xE0, 0x80, 0x00, 0xFF, 0xFF, 0x7F, 0xFF};
    int16_t gyr[3], temp;
    imu_itg3200_decode(raw, gyr, &temp);
    CHECK_INT(temp, -14112);
    CHECK_INT(gyr[0], -32768);
    CHECK_INT(gyr[1], -1);
    CHECK_INT(gyr[2], 32767);
}

static void hmc5883l_sends_x_z_y_and_is_returned_as_x_y_z(void) {
    const uint8_t raw[6] = {0x00, 0x01, 0x80, 0x00, 0x7F, 0xFF}; /* X = 1, Z = -32768, Y = 32767 */
    int16_t mag[3];
    imu_hmc58x3_decode(IMU_HMC5883L, raw, mag);
    CHECK_INT(mag[0], 1);
    CHECK_INT(mag[1], 32767);
    CHECK_INT(mag[2], -32768);
}

static void hmc5843_sends_x_y_z(void) {
    const uint8_t raw[6] = {0x00, 0x01, 0x80, 0x00, 0xFF, 0xFF};
    int16_t mag[3];
    imu_hmc58x3_decode(IMU_HMC5843, raw, mag);
    CHECK_INT(mag[0], 1);
    CHECK_INT(mag[1], -32768);
    CHECK_INT(mag[2], -1);
}

static void minus_4096_on_any_axis_is_a_magnetometer_overflow(void) {
    const uint8_t raw[6] = {0x00, 0x10, 0xF0, 0x00, 0x07, 0xFF}; /* 16, -4096, 2047 */
    int16_t mag[3];
    imu_hmc58x3_decode(IMU_HMC5843, raw, mag);
    CHECK_INT(mag[1], -4096);
    CHECK(imu_hmc58x3_overflow(mag));
    mag[1] = -2048;
    CHECK(!imu_hmc58x3_overflow(mag));
}

static void saturation_is_at_the_limits_of_each_range(void) {
    int16_t a[3] = {511, 0, 0}, g[3] = {0, -32768, 0};
    CHECK(imu_adxl345_saturated(2u, a));
    a[0] = 510;
    CHECK(!imu_adxl345_saturated(2u, a));
    a[0] = -4096;
    CHECK(imu_adxl345_saturated(16u, a));
    a[0] = -4095;
    CHECK(!imu_adxl345_saturated(16u, a));
    CHECK(imu_itg3200_saturated(g));
    g[1] = -32767;
    CHECK(!imu_itg3200_saturated(g));
}

int main(void) {
    check_run("big-endian extremes convert with their sign", big_endian_extremes_convert_with_their_sign);
    check_run("little-endian extremes convert with their sign", little_endian_extremes_convert_with_their_sign);
    check_run("every 16-bit pattern is its two's complement value", every_16_bit_pattern_is_its_twos_complement_value);
    check_run("ADXL345 data is little-endian X Y Z", adxl345_data_is_little_endian_x_y_z);
    check_run("ITG-3200 data is big-endian temperature then X Y Z", itg3200_data_is_big_endian_temperature_then_x_y_z);
    check_run("HMC5883L sends X Z Y and is returned as X Y Z", hmc5883l_sends_x_z_y_and_is_returned_as_x_y_z);
    check_run("HMC5843 sends X Y Z", hmc5843_sends_x_y_z);
    check_run("-4096 on any axis is a magnetometer overflow", minus_4096_on_any_axis_is_a_magnetometer_overflow);
    check_run("saturation is at the limits of each range", saturation_is_at_the_limits_of_each_range);
    return check_summary();
}
