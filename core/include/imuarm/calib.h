/* The per-sample calibration (host and firmware): raw counts to calibrated SI (docs/calibration.md "Model"). */
#ifndef IMUARM_CALIB_H
#define IMUARM_CALIB_H

#include "imuarm/chips.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The one per-sample calibration in C: the host (imuarm._core.Cal) and the firmware (app/calblob.c, which fills an
 * ImuCal from the float32 blob) both run imu_cal_apply. Its names (imu_cal_, ImuCal*) are none of those the header
 * imuarm.calibration.export.to_c_header writes (ImuCalData, ImuCalTriad, ImuCalMag, IMU_CAL_DATA, IMU_CAL_HAS_*,
 * IMU_CAL_BLOB_*), so that a file can include both.
 *
 * The model is the one of imuarm.calibration.model (Calibration.apply_counts, SensorCal.apply, MagCal.apply),
 * with the same operations in the same order, so the two agree to the rounding of the 3x3 products (numpy's
 * BLAS may fuse and reorder those; this code never does: -ffp-contract=off). The chips' constants (the
 * temperature conversion, the nominal scales) are in imuarm/chips.h. */

/* One inertial triad (accelerometer or gyro): measured = K true + b + c (T - T_ref) [+ G f]. */
typedef struct {
    double scale;            /* nominal data-sheet scale: m/s^2 or rad/s per LSB (Calibration.counts_to_si) */
    double bias[3];          /* b at t_ref_c: m/s^2 or rad/s */
    double correction[3][3]; /* K^-1 (SensorCal.correction), row-major */
    double tempco[3];        /* c: bias change per degC, m/s^2/degC or rad/s/degC */
    double t_ref_c;          /* T_ref: the temperature where bias holds, degC */
} ImuCalInertial;

/* The magnetometer: measured = K_m R^T m + h, m in the accelerometer frame. */
typedef struct {
    double scale;            /* nominal data-sheet scale, uT per LSB */
    double hard_iron_ut[3];  /* h, uT */
    double correction[3][3]; /* R K_m^-1 (MagCal.correction), row-major */
} ImuCalMagnetometer;

/* A whole calibration, as the host uses it per sample. Plain data: fill it (imuarm._core.Cal does, from a
 * Calibration) and check it with imu_cal_valid. */
typedef struct {
    ImuCalInertial acc;
    ImuCalInertial gyr;
    double g_sensitivity[3][3]; /* G of the gyro, (rad/s)/(m/s^2), against the calibrated specific force */
    int has_mag;                /* 1: mag is a calibration; 0: none (imu_cal_apply refuses magnetometer counts) */
    ImuCalMagnetometer mag;
    int has_mount;      /* 1: mount is the mounting rotation; 0: the mount frame is the sensor frame */
    double mount[3][3]; /* v_mount = mount v_sensor (Calibration.mounting_rotation), row-major */
} ImuCal;

/* Which frame imu_cal_apply returns. */
typedef enum {
    IMU_CAL_SENSOR_FRAME = 0, /* the accelerometer's calibrated frame (Calibration.apply_counts) */
    IMU_CAL_MOUNT_FRAME = 1   /* the device body frame: the sensor frame turned by mount (Calibration.to_mount) */
} ImuCalFrame;

typedef enum {
    IMU_CAL_OK = 0,
    IMU_CAL_NO_MAG = 1 /* magnetometer counts given, but the calibration has no magnetometer part */
} ImuCalResult;

/* 1 when every number is finite, the scales are > 0 and has_mag / has_mount are 0 or 1; else 0. The matrices
 * are taken as given (Calibration has checked that they are invertible and that mount is a rotation). */
int imu_cal_valid(const ImuCal *cal);

/* ITG-3200 TEMP_OUT counts to degC (imuarm.chips.temp_counts_to_c). */
double imu_cal_temp_counts_to_c(double temp_counts);

/* One sample of raw counts to acc [m/s^2], gyr [rad/s] and mag [uT] in `frame`.
 * mag_counts NULL: no magnetometer sample (mag is not written); given with cal->has_mag 0: IMU_CAL_NO_MAG and
 * nothing is written. temp_counts NULL: no temperature (the tempco terms are left out, as at T = T_ref).
 * The counts are doubles (exact for any int16); the outputs may alias the inputs. */
ImuCalResult imu_cal_apply(const ImuCal *cal, const double acc_counts[3], const double gyr_counts[3],
                           const double *mag_counts, const double *temp_counts, ImuCalFrame frame, double acc[3],
                           double gyr[3], double mag[3]);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_CALIB_H */
