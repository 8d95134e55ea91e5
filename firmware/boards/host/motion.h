/* Scripted motions that feed the chip emulators: lying still, turning steadily, or a tumble with pauses. */
#ifndef IMUARM_FW_MOTION_H
#define IMUARM_FW_MOTION_H

#include "emul.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    IMU_MOTION_STATIC = 0, /* still, tilted 10 deg about x */
    IMU_MOTION_ROTATE,     /* 0.3 s still, then a steady 45 deg/s about the body z axis */
    IMU_MOTION_TUMBLE      /* repeating 12 s cycle: still, yaw, still, a turn about all three axes */
} ImuMotionKind;

typedef struct {
    ImuMotionKind kind;
    double q0[4];             /* body -> ENU at t = 0 (w, x, y, z) */
    double gyr_bias_rad_s[3]; /* added to the gyro truth (a zero-rate offset the filter must learn) */
    double temp_c;
    double field_enu_ut[3]; /* the earth field (east, north, up) */
    double gravity_m_s2;
} ImuMotion;

/** A motion of `kind` with the defaults (field 20 uT north, 44 uT down; gyro bias 0.3 deg/s on z; 28 degC). */
void imu_motion_init(ImuMotion *m, ImuMotionKind kind);

/** Truth at t_s (ImuTruthSource.sense; ctx is an ImuMotion). */
void imu_motion_sense(void *ctx, double t_s, ImuTruth *out);

/** Body -> ENU orientation and body rate at t_s. */
void imu_motion_pose(const ImuMotion *m, double t_s, double q[4], double w_rad_s[3]);

/** Parse "static", "rotate" or "tumble"; -1 for anything else. */
int imu_motion_parse(const char *name);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_MOTION_H */
