/* Driver tests against the register emulators: init sequences, conversions, both HMC parts, error paths. */
#include "adxl345.h"
#include "check.h"
#include "fw_rig.h"
#include "hmc58x3.h"
#include "itg3200.h"

static Rig rig;

/* ---- ADXL345 ------------------------------------------------------------------------------------------ */

static void adxl345_is_configured_in_standby_then_set_measuring(void) {
    ImuAdxl345 dev;
    const ImuEmulDev *d = &rig.acc.base;
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_DRV_OK);
    CHECK_INT(imu_adxl345_configure(&dev, 4u, 200u), IMU_DRV_OK);
    CHECK_INT(d->regs[0x31], 0x09); /* FULL_RES | +-4 g */
    CHECK_INT(d->regs[0x2C], 0x0B); /* 200 Hz */
    CHECK_INT(d->regs[0x2D], 0x08); /* measure */
    CHECK_INT(d->regs[0x38], 0x00); /* FIFO bypass */
    /* standby before the format is written, measure after it */
    CHECK(imu_emul_find_write(d, 0x2D, 1u) < imu_emul_find_write(d, 0x31, 0u));
    CHECK(imu_emul_find_write(d, 0x31, 0u) < imu_emul_find_write(d, 0x2D, 2u));
    CHECK_INT(d->log_val[imu_emul_find_write(d, 0x2D, 2u)], 0x08);
}

static void adxl345_rate_codes_match_the_data_sheet(void) {
    CHECK_INT(imu_adxl345_rate_code(25u), 0x08);
    CHECK_INT(imu_adxl345_rate_code(100u), 0x0A);
    CHECK_INT(imu_adxl345_rate_code(800u), 0x0D);
    CHECK_INT(imu_adxl345_rate_code(30u), 0);
    CHECK_INT(imu_adxl345_format(16u), 0x0B);
    CHECK_INT(imu_adxl345_format(3u), 0);
}

static void adxl345_with_another_devid_is_refused(void) {
    ImuAdxl345 dev;
    rig_init(&rig, 2, 0u);
    rig.acc.base.regs[0x00] = 0x00u;
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_DRV_ERR_ID);
}

static void adxl345_reads_256_lsb_per_g_with_sign_in_every_range(void) {
    ImuAdxl345 dev;
    int16_t acc[3];
    rig_init(&rig, 2, 0u);
    rig.fixed.acc_m_s2[0] = -9.80665;
    rig.fixed.acc_m_s2[1] = 0.5 * 9.80665;
    rig.fixed.acc_m_s2[2] = 9.80665;
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_DRV_OK);
    CHECK_INT(imu_adxl345_configure(&dev, 16u, 100u), IMU_DRV_OK);
    rig.time.now_us += 20000u;
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_OK);
    CHECK_INT(acc[0], -256);
    CHECK_INT(acc[1], 128);
    CHECK_INT(acc[2], 256);
    CHECK(!imu_adxl345_saturated(16u, acc));
}

static void adxl345_clips_and_reports_saturation_at_2_g(void) {
    ImuAdxl345 dev;
    int16_t acc[3];
    rig_init(&rig, 2, 0u);
    rig.fixed.acc_m_s2[2] = -3.0 * 9.80665;
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_DRV_OK);
    CHECK_INT(imu_adxl345_configure(&dev, 2u, 100u), IMU_DRV_OK);
    rig.time.now_us += 20000u;
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_OK);
    CHECK_INT(acc[2], -512);
    CHECK(imu_adxl345_saturated(2u, acc));
}

static void adxl345_errors_are_returned_not_waited_for(void) {
    ImuAdxl345 dev;
    int16_t acc[3] = {7, 7, 7};
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_DRV_OK);
    imu_emul_set_fault(&rig.acc.base, IMU_EMUL_NACK, 2u);
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_NACK);
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_NACK);
    CHECK_INT(acc[0], 7); /* untouched on failure */
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_OK);
    imu_emul_set_fault(&rig.acc.base, IMU_EMUL_TIMEOUT, 1u);
    CHECK_INT(imu_adxl345_read(&dev, acc), IMU_I2C_TIMEOUT);
    imu_emul_set_fault(&rig.acc.base, IMU_EMUL_ABSENT, 0u);
    CHECK_INT(imu_adxl345_init(&dev, &rig.bus, IMU_ADXL345_ADDR), IMU_I2C_NACK);
}

/* ---- ITG-3200 ----------------------------------------------------------------------------------------- */

static void itg3200_is_reset_then_clocked_from_the_x_gyro_pll(void) {
    ImuItg3200 dev;
    const ImuEmulDev *d = &rig.gyr.base;
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_itg3200_init(&dev, &rig.bus, IMU_ITG3200_ADDR, &rig.clock), IMU_DRV_OK);
    CHECK_INT(rig.gyr.resets, 1);
    CHECK(rig.time.now_us >= 2u * IMU_ITG3200_RESET_WAIT_US); /* waited after reset and after the clock switch */
    CHECK_INT(imu_itg3200_configure(&dev, 3u, 100u), IMU_DRV_OK);
    CHECK_INT(d->regs[0x3E] & 0x07, 1); /* CLK_SEL = PLL with X gyro reference, not the oscillator */
    CHECK_INT(d->regs[0x16], 0x18 | 3); /* FS_SEL = 3, DLPF_CFG = 3 */
    CHECK_INT(d->regs[0x15], 9);        /* 1 kHz / (9 + 1) = 100 Hz */
    CHECK(imu_emul_find_write(d, 0x3E, 0u) < imu_emul_find_write(d, 0x3E, 1u));
    CHECK_INT(d->log_val[imu_emul_find_write(d, 0x3E, 0u)], 0x80);
}

static void itg3200_divider_keeps_the_output_rate_at_or_above_the_sample_rate(void) {
    CHECK_INT(imu_itg3200_divider(0u, 800u), 9);  /* 8 kHz / 10 */
    CHECK_INT(imu_itg3200_divider(3u, 800u), 0);  /* 1 kHz */
    CHECK_INT(imu_itg3200_divider(3u, 25u), 39);  /* 25 Hz */
    CHECK_INT(imu_itg3200_divider(0u, 25u), 255); /* 31.25 Hz, the largest divider */
}

static void itg3200_with_another_who_am_i_is_refused(void) {
    ImuItg3200 dev;
    rig_init(&rig, 2, 0u);
    rig.gyr.base.regs[0x00] = 0x12u;
    CHECK_INT(imu_itg3200_init(&dev, &rig.bus, IMU_ITG3200_ADDR, &rig.clock), IMU_DRV_ERR_ID);
}

static void itg3200_reads_14_375_lsb_per_deg_s_and_the_temperature(void) {
    ImuItg3200 dev;
    int16_t gyr[3], temp = 0;
    rig_init(&rig, 2, 0u);
    rig.fixed.gyr_rad_s[0] = 10.0 * 3.141592653589793 / 180.0;
    rig.fixed.gyr_rad_s[1] = -50.0 * 3.141592653589793 / 180.0;
    rig.fixed.gyr_rad_s[2] = -3000.0 * 3.141592653589793 / 180.0; /* beyond the rails */
    rig.fixed.temp_c = 35.0;
    CHECK_INT(imu_itg3200_init(&dev, &rig.bus, IMU_ITG3200_ADDR, &rig.clock), IMU_DRV_OK);
    CHECK_INT(imu_itg3200_configure(&dev, 3u, 100u), IMU_DRV_OK);
    rig.time.now_us += 20000u;
    CHECK_INT(imu_itg3200_read(&dev, gyr, &temp), IMU_I2C_OK);
    CHECK_INT(gyr[0], 144);
    CHECK_INT(gyr[1], -719);
    CHECK_INT(gyr[2], -32768);
    CHECK(imu_itg3200_saturated(gyr));
    CHECK_INT(temp, -13200);
}

/* ---- HMC58x3 ------------------------------------------------------------------------------------------ */

static void hmc58x3_configuration_writes_rate_gain_and_starts_a_measurement(void) {
    ImuHmc58x3 dev;
    const ImuEmulDev *d = &rig.mag.base;
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_configure(&dev, 1u, 6u), IMU_DRV_OK);
    CHECK_INT(d->regs[0x00], 6 << 2);
    CHECK_INT(d->regs[0x01], 1 << 5);
    CHECK_INT(d->log_val[imu_emul_find_write(d, 0x02, 1u)], IMU_HMC58X3_MODE_SINGLE);
    CHECK(dev.discard);
    CHECK_INT(imu_hmc58x3_period_us(IMU_HMC5883L, 6u), 13333);
    CHECK_INT(imu_hmc58x3_period_us(IMU_HMC5843, 6u), 20000);
}

static void hmc58x3_without_the_h43_id_is_refused(void) {
    ImuHmc58x3 dev;
    rig_init(&rig, 2, 0u);
    rig.mag.base.regs[0x0B] = (uint8_t)'5';
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_ERR_ID);
}

/* Read one triggered measurement of a part configured at gain 1, discarding the old-gain one first. */
static void measure(ImuHmc58x3 *dev, int16_t mag[3]) {
    uint8_t st = 0u;
    rig.time.now_us += 7000u;
    CHECK_INT(imu_hmc58x3_status(dev, &st), IMU_I2C_OK);
    CHECK(st & IMU_HMC58X3_STATUS_RDY);
    CHECK_INT(imu_hmc58x3_read(dev, mag), IMU_I2C_OK);
    CHECK_INT(imu_hmc58x3_trigger(dev), IMU_I2C_OK);
}

static void both_hmc_parts_give_x_y_z_with_their_own_gains(void) {
    int part;
    for (part = 1; part <= 2; part++) {
        ImuHmc58x3 dev;
        int16_t mag[3];
        double lsb = part == 1 ? 1300.0 : 1090.0; /* gain code 1 */
        rig_init(&rig, part, 0u);
        CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, (ImuHmcPart)part), IMU_DRV_OK);
        CHECK_INT(imu_hmc58x3_configure(&dev, 1u, 6u), IMU_DRV_OK);
        measure(&dev, mag);
        measure(&dev, mag);
        CHECK_INT(mag[0], imu_emul_round(0.10 * lsb));
        CHECK_INT(mag[1], imu_emul_round(-0.20 * lsb));
        CHECK_INT(mag[2], imu_emul_round(0.30 * lsb));
    }
}

static void the_first_hmc_measurement_after_a_gain_change_uses_the_old_gain(void) {
    ImuHmc58x3 dev;
    int16_t mag[3];
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_configure(&dev, 1u, 6u), IMU_DRV_OK);
    measure(&dev, mag);
    measure(&dev, mag);
    CHECK_INT(mag[0], 109);
    CHECK_INT(imu_hmc58x3_configure(&dev, 7u, 6u), IMU_DRV_OK); /* 230 LSB/Ga */
    measure(&dev, mag);
    CHECK_INT(mag[0], 109); /* still gain 1: the driver's discard flag is why the app drops it */
    CHECK(dev.discard);
    measure(&dev, mag);
    CHECK_INT(mag[0], 23);
}

static void hmc_output_stays_locked_until_all_six_bytes_are_read(void) {
    ImuHmc58x3 dev;
    uint8_t part[3];
    int16_t mag[3];
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_configure(&dev, 1u, 6u), IMU_DRV_OK);
    measure(&dev, mag);
    measure(&dev, mag);
    CHECK_INT(rig.bus.read_regs(rig.bus.ctx, IMU_HMC58X3_ADDR, 0x03u, part, 3u), IMU_I2C_OK); /* half a set */
    rig.fixed.mag_ut[0] = 40.0;
    CHECK_INT(imu_hmc58x3_trigger(&dev), IMU_I2C_OK);
    rig.time.now_us += 7000u;
    CHECK_INT(imu_hmc58x3_read(&dev, mag), IMU_I2C_OK);
    CHECK_INT(mag[0], 109); /* the conversion during the lock was not written */
    CHECK_INT(imu_hmc58x3_trigger(&dev), IMU_I2C_OK);
    measure(&dev, mag);
    CHECK_INT(mag[0], 436);
}

static void hmc_overflow_reads_minus_4096(void) {
    ImuHmc58x3 dev;
    int16_t mag[3];
    rig_init(&rig, 2, 0u);
    rig.fixed.mag_ut[2] = 250.0; /* 2.5 Ga: beyond 2047 LSB at 1090 LSB/Ga */
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_configure(&dev, 1u, 6u), IMU_DRV_OK);
    measure(&dev, mag);
    measure(&dev, mag);
    CHECK_INT(mag[2], -4096);
    CHECK(imu_hmc58x3_overflow(mag));
}

static void hmc5843_never_gets_the_5883l_averaging_bits(void) {
    ImuHmc58x3 dev;
    rig_init(&rig, 1, 0u);
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5843), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_self_test_begin(&dev), IMU_DRV_OK);
    CHECK_INT(rig.mag.base.log_val[imu_emul_find_write(&rig.mag.base, 0x00, 0u)], 0x11);
    rig_init(&rig, 2, 0u);
    CHECK_INT(imu_hmc58x3_init(&dev, &rig.bus, IMU_HMC58X3_ADDR, IMU_HMC5883L), IMU_DRV_OK);
    CHECK_INT(imu_hmc58x3_self_test_begin(&dev), IMU_DRV_OK);
    CHECK_INT(rig.mag.base.regs[0x00], 0x71); /* the data sheet's self-test value */
    CHECK_INT(rig.mag.base.regs[0x01], 0xA0);
}

int main(void) {
    check_run("ADXL345 is configured in standby, then set measuring",
              adxl345_is_configured_in_standby_then_set_measuring);
    check_run("ADXL345 rate codes match the data sheet", adxl345_rate_codes_match_the_data_sheet);
    check_run("ADXL345 with another DEVID is refused", adxl345_with_another_devid_is_refused);
    check_run("ADXL345 reads 256 LSB/g with sign", adxl345_reads_256_lsb_per_g_with_sign_in_every_range);
    check_run("ADXL345 clips and reports saturation at 2 g", adxl345_clips_and_reports_saturation_at_2_g);
    check_run("ADXL345 errors are returned, not waited for", adxl345_errors_are_returned_not_waited_for);
    check_run("ITG-3200 is reset, then clocked from the X gyro PLL", itg3200_is_reset_then_clocked_from_the_x_gyro_pll);
    check_run("ITG-3200 divider keeps the output rate at or above the sample rate",
              itg3200_divider_keeps_the_output_rate_at_or_above_the_sample_rate);
    check_run("ITG-3200 with another WHO_AM_I is refused", itg3200_with_another_who_am_i_is_refused);
    check_run("ITG-3200 reads 14.375 LSB/(deg/s) and the temperature",
              itg3200_reads_14_375_lsb_per_deg_s_and_the_temperature);
    check_run("HMC58x3 configuration writes rate, gain and starts a measurement",
              hmc58x3_configuration_writes_rate_gain_and_starts_a_measurement);
    check_run("HMC58x3 without the H43 ID is refused", hmc58x3_without_the_h43_id_is_refused);
    check_run("both HMC parts give X Y Z with their own gains", both_hmc_parts_give_x_y_z_with_their_own_gains);
    check_run("the first HMC measurement after a gain change uses the old gain",
              the_first_hmc_measurement_after_a_gain_change_uses_the_old_gain);
    check_run("HMC output stays locked until all six bytes are read",
              hmc_output_stays_locked_until_all_six_bytes_are_read);
    check_run("HMC overflow reads -4096", hmc_overflow_reads_minus_4096);
    check_run("HMC5843 never gets the 5883L averaging bits", hmc5843_never_gets_the_5883l_averaging_bits);
    return check_summary();
}
