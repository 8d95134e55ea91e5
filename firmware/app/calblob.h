/* The firmware's calibration: the core's ImuCal made from the calibration blob (or nominal), applied to int16 counts. */
#ifndef IMUARM_FW_CALBLOB_H
#define IMUARM_FW_CALBLOB_H

#include <stddef.h>
#include <stdint.h>

#include "hmc58x3.h"
#include "imuarm/calib.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Calibration blob format (docs/calibration.md "Exports"; imuarm.calibration.export): header, float32 LE
 * payload blocks, CRC-16/CCITT-FALSE. */
#define IMU_CALBLOB_SIZE 512u
#define IMU_CALBLOB_HEADER_LEN 16u
#define IMU_CALBLOB_VERSION 1u
#define IMU_CALBLOB_FLAG_MAG 0x01u
#define IMU_CALBLOB_FLAG_NOISE 0x02u
#define IMU_CALBLOB_ACC_FLOATS 17u /* scale, bias[3], matrix[9], tempco[3], t_ref */
#define IMU_CALBLOB_GYR_FLOATS 26u /* the same and g_sensitivity[9] */
#define IMU_CALBLOB_MAG_FLOATS 24u /* scale, hard_iron[3], matrix[9], rotation_to_acc[9], field, dip */
#define IMU_CALBLOB_NOISE_FLOATS 31u
#define IMU_CALBLOB_NO_DEVICE 0xFFFFFFFFul

/* Why a blob was not taken (imu_calblob_parse). */
typedef enum {
    IMU_CALBLOB_OK = 0,
    IMU_CALBLOB_EMPTY = 1, /* no magic: nothing stored (the power-on state) */
    IMU_CALBLOB_BAD_VERSION = 2,
    IMU_CALBLOB_BAD_LENGTH = 3, /* payload length disagrees with the flags or the store */
    IMU_CALBLOB_BAD_CRC = 4,    /* corrupt, or only partly written so far */
    IMU_CALBLOB_OTHER_DEVICE = 5,
    IMU_CALBLOB_BAD_VALUES = 6 /* non-finite numbers, a scale <= 0 or a singular matrix */
} ImuCalBlobResult;

/** The nominal calibration (data-sheet scales of imuarm/chips.h, identity corrections, no offsets, no mount) for
 * the magnetometer part and gain code in use: what the identity calibration gives. */
void imu_calblob_nominal(ImuCal *cal, ImuHmcPart part, uint8_t mag_gain);

/**
 * Take a blob (the first `len` bytes of the store) into *cal, K inverted once (adjugate). On anything but
 * IMU_CALBLOB_OK, *cal is the nominal calibration. The magnetometer block is used only when it was made for
 * `part` at `mag_gain` (else the nominal magnetometer).
 */
ImuCalBlobResult imu_calblob_parse(ImuCal *cal, const uint8_t *blob, size_t len, uint32_t device_id, ImuHmcPart part,
                                   uint8_t mag_gain);

/** One sample's counts to m/s^2, rad/s, uT in the accelerometer's frame (mag_c may be NULL; temp_c is ITG-3200
 * TEMP_OUT): the counts as doubles through the core's imu_cal_apply, nothing else. */
void imu_calblob_counts_to_si(const ImuCal *cal, const int16_t acc_c[3], const int16_t gyr_c[3], const int16_t *mag_c,
                              int16_t temp_c, double acc[3], double gyr[3], double mag[3]);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_CALBLOB_H */
