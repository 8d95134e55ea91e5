/* The Sensor Stick's chips: the data-sheet facts the C code uses, the C twin of imuarm.chips (src/imuarm/chips.py).
 *
 * One place for them in C (core calibration, firmware conversion and self-test, the chip emulators), written as
 * the same expressions as imuarm.chips so that both sides hold the same doubles; tests/test_chips_c.py checks
 * every macro here against imuarm.chips bit for bit (through imuarm._core.CHIPS, which bindings/cal_binding.cpp
 * fills from this header). Sources: imuarm.chips's docstring (ADXL345 Rev. E, PS-ITG-3200A, HMC5843/HMC5883L). */
#ifndef IMUARM_CHIPS_H
#define IMUARM_CHIPS_H

#define IMU_STANDARD_GRAVITY_M_S2 9.80665 /* the "g" of every data sheet */
#define IMU_UT_PER_GAUSS 100.0            /* 1 Ga = 1e-4 T */
#define IMU_PI 3.141592653589793          /* math.pi: the double nearest pi */

/* ADXL345: 256 LSB/g at full resolution in every range (typ.). */
#define IMU_ADXL345_LSB_PER_G 256.0
/* Self-test output change, data sheet Table 1 at 2.5 V, full resolution, LSB (x, y, z): lower and upper limits. */
#define IMU_ADXL345_SELF_TEST_MIN_LSB {50, -540, 75}
#define IMU_ADXL345_SELF_TEST_MAX_LSB {540, -50, 875}

/* ITG-3200: 14.375 LSB/(deg/s) at FS_SEL = 3; TEMP_OUT T = 35 degC + (raw + 13200) / 280. */
#define IMU_ITG3200_LSB_PER_DEG_S 14.375
#define IMU_ITG3200_TEMP_LSB_PER_C 280.0
#define IMU_ITG3200_TEMP_OFFSET_LSB (-13200.0) /* TEMP_OUT at IMU_ITG3200_TEMP_REFERENCE_C */
#define IMU_ITG3200_TEMP_REFERENCE_C 35.0

/* HMC58x3 gains in LSB/Ga for CRB GN = 0..7, as initialisers of a double[8]. */
#define IMU_HMC5843_GAIN_LSB_PER_GA {1620.0, 1300.0, 970.0, 780.0, 530.0, 460.0, 390.0, 280.0}
#define IMU_HMC5883L_GAIN_LSB_PER_GA {1370.0, 1090.0, 820.0, 660.0, 440.0, 390.0, 330.0, 230.0}
/* Positive-bias self-test at gain 5: pass limits on every axis, LSB (HMC5883L data sheet). */
#define IMU_HMC_SELF_TEST_MIN_LSB 243
#define IMU_HMC_SELF_TEST_MAX_LSB 575

/* Nominal count -> SI scales: the expressions of imuarm.chips.acc_counts_to_m_s2 and gyr_counts_to_rad_s. The
 * magnetometer's is IMU_UT_PER_GAUSS / gain (mag_counts_to_ut). */
#define IMU_ACC_M_S2_PER_LSB (IMU_STANDARD_GRAVITY_M_S2 / IMU_ADXL345_LSB_PER_G)
#define IMU_GYR_RAD_S_PER_LSB (IMU_PI / 180.0 / IMU_ITG3200_LSB_PER_DEG_S)

#endif /* IMUARM_CHIPS_H */
