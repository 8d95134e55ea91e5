/* Raw counts to SI for the on-board filter: nominal data-sheet scales, or the calibration blob when it is valid. */
#ifndef IMUARM_FW_CONVERT_H
#define IMUARM_FW_CONVERT_H

#include <stddef.h>
#include <stdint.h>

#include "hmc58x3.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Nominal scales, written as the same expressions as imuarm.chips so that both sides hold the same doubles. */
#define IMU_ACC_M_S2_PER_LSB (9.80665 / 256.0)                        /* ADXL345 full resolution */
#define IMU_GYR_RAD_S_PER_LSB (3.141592653589793 / 180.0 / 14.375)    /* ITG-3200, FS_SEL = 3 */
#define IMU_UT_PER_GAUSS 100.0

/* Calibration blob format (docs/calibration.md "Exports"; imuarm.calibration.export): header, float32 LE
 * payload blocks, CRC-16/CCITT-FALSE. */
#define IMU_CALIB_BLOB_SIZE 512u
#define IMU_CALIB_HEADER_LEN 16u
#define IMU_CALIB_VERSION 1u
#define IMU_CALIB_FLAG_MAG 0x01u
#define IMU_CALIB_FLAG_NOISE 0x02u
#define IMU_CALIB_ACC_FLOATS 17u    /* scale, bias[3], matrix[9], tempco[3], t_ref */
#define IMU_CALIB_GYR_FLOATS 26u    /* the same and g_sensitivity[9] */
#define IMU_CALIB_MAG_FLOATS 24u    /* scale, hard_iron[3], matrix[9], rotation_to_acc[9], field, dip */
#define IMU_CALIB_NOISE_FLOATS 31u
#define IMU_CALIB_NO_DEVICE 0xFFFFFFFFul

/* Why a blob was not taken (imu_calib_parse). */
typedef enum {
    IMU_CALIB_OK = 0,
    IMU_CALIB_EMPTY = 1,       /* no magic: nothing stored (the power-on state) */
    IMU_CALIB_BAD_VERSION = 2,
    IMU_CALIB_BAD_LENGTH = 3,  /* payload length disagrees with the flags or the store */
    IMU_CALIB_BAD_CRC = 4,     /* corrupt, or only partly written so far */
    IMU_CALIB_OTHER_DEVICE = 5,
    IMU_CALIB_BAD_VALUES = 6   /* non-finite numbers, a scale <= 0 or a singular matrix */
} ImuCalibResult;

/* Counts -> SI in the accelerometer's calibrated frame (the model of imuarm.calibration.model):
 *   acc = K_a^-1 (s_a c_a - b_a - c_a' (T - T_a))
 *   gyr = K_g^-1 (s_g c_g - b_g - c_g' (T - T_g) - G acc)
 *   mag = R K_m^-1 (s_m c_m - h)
 * With no valid blob: s c only (nominal scales), which is what the identity calibration gives. */
typedef struct {
    int valid;           /* a blob was taken */
    int mag_valid;       /* ... with a magnetometer block for this part and gain */
    double acc_scale, acc_bias[3], acc_kinv[3][3], acc_tempco[3], acc_tref_c;
    double gyr_scale, gyr_bias[3], gyr_kinv[3][3], gyr_tempco[3], gyr_tref_c, gyr_gsens[3][3];
    double mag_scale, mag_hard_ut[3], mag_corr[3][3];
    uint8_t mag_part, mag_gain;  /* what the magnetometer block was made for */
} ImuCalib;

/** Nominal conversion for the magnetometer part and gain code in use. */
void imu_calib_nominal(ImuCalib *cal, ImuHmcPart part, uint8_t mag_gain);

/**
 * Take a blob (the first `len` bytes of the store). On anything but IMU_CALIB_OK, *cal is the nominal
 * conversion. The magnetometer block is used only when it was made for `part` at `mag_gain` (else nominal mag).
 */
ImuCalibResult imu_calib_parse(ImuCalib *cal, const uint8_t *blob, size_t len, uint32_t device_id,
                               ImuHmcPart part, uint8_t mag_gain);

/** Counts to m/s^2, rad/s, uT (mag may be NULL; temp is ITG-3200 TEMP_OUT). */
void imu_calib_apply(const ImuCalib *cal, const int16_t acc_c[3], const int16_t gyr_c[3], const int16_t *mag_c,
                     int16_t temp_c, double acc[3], double gyr[3], double mag[3]);

/** 3x3 inverse by the adjugate (m is not changed; not const because C99 cannot pass double[3][3] as const); 0 when singular or not finite. */
int imu_mat3_inverse(double m[3][3], double inv[3][3]);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_CONVERT_H */
