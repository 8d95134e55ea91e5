/* The report's 6-state Euler-angle EKF (its Equations 1-10): x = [roll pitch yaw p q r], H = I, body->ENU. */
#ifndef IMUARM_EKF6_H
#define IMUARM_EKF6_H

#include <stddef.h>
#include <stdint.h>

#include "imuarm/real.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Indices into the state x, the measurement z and the rows of the covariance P. */
enum {
    IMU_EKF6_ROLL = 0, /* phi [rad], in (-pi, pi] */
    IMU_EKF6_PITCH,    /* theta [rad], in [-pi/2, pi/2] */
    IMU_EKF6_YAW,      /* psi [rad], in (-pi, pi]; 0 when body x points east, +pi/2 when it points north */
    IMU_EKF6_P,        /* body rate about x [rad/s] */
    IMU_EKF6_Q,        /* body rate about y [rad/s] */
    IMU_EKF6_R,        /* body rate about z [rad/s] */
    IMU_EKF6_N         /* number of states (6) */
};

/* Status bits returned by imu_ekf6_update (several can be set at once; 0 is a normal step). */
#define IMU_EKF6_OK 0u
#define IMU_EKF6_INITIALISED 0x01u      /* this sample initialised the state from its measurements */
#define IMU_EKF6_NO_MAG 0x02u           /* no magnetometer reading (NULL or not finite): yaw not measured */
#define IMU_EKF6_NEAR_GIMBAL_LOCK 0x04u /* |pitch| within gimbal_margin_rad of 90 deg: W used the clamped cos */
#define IMU_EKF6_BAD_DT 0x08u           /* rejected: dt <= 0 or not finite; the state is unchanged */
#define IMU_EKF6_BAD_INPUT 0x10u        /* rejected: gyr or acc not finite; the state is unchanged */
#define IMU_EKF6_BAD_SETTINGS 0x20u     /* init/set_settings: a setting is invalid, the previous ones are kept */
#define IMU_EKF6_REJECTED (IMU_EKF6_BAD_DT | IMU_EKF6_BAD_INPUT)

/* Settings (see docs/attitude.md for the defaults and why). */
typedef struct {
    /* R of Eq. 8, variances of z = [roll_acc, pitch_acc, yaw_mag] [rad^2] and [p q r]_gyro [(rad/s)^2]; > 0. */
    imu_real r_diag[6];
    /* Q of Eq. 6 per second: Q_k = q_diag * dt; angles [rad^2/s], rates [(rad/s)^2/s]; >= 0. */
    imu_real q_diag[6];
    /* Magnetic declination [rad], east of true north positive: psi = heading_magnetic - declination. */
    imu_real mag_declination_rad;
    /* Gimbal-lock margin [rad], in (0, pi/2): W(theta) uses max(|cos theta|, sin(margin)). */
    imu_real gimbal_margin_rad;
} ImuEkf6Settings;

/* The defaults: the report's variances as R, its "generous" 0.1 per step at 50 Hz as Q, no declination, 0.1 deg. */
extern const ImuEkf6Settings IMU_EKF6_SETTINGS_DEFAULT;

/* The working state; read it through the imu_ekf6_get_* functions. */
typedef struct {
    ImuEkf6Settings settings;
    imu_real x[IMU_EKF6_N];             /* state [phi theta psi p q r] */
    imu_real p[IMU_EKF6_N][IMU_EKF6_N]; /* covariance P, kept exactly symmetric */
    imu_real quat[4];                   /* (w x y z) body->ENU of x, refreshed by every change of x */
    imu_real cos_min;                   /* sin(gimbal_margin_rad), derived from the settings */
    int initialised;                    /* 0 until the first accepted sample (or set_state) */
} ImuEkf6;

/** 1 when every setting is in range (r_diag > 0, q_diag >= 0, margin in (0, pi/2), all finite), else 0. */
int imu_ekf6_settings_valid(const ImuEkf6Settings *settings);

/** Start a filter with settings (NULL: the defaults); the state is set by the first update. Returns a status. */
uint32_t imu_ekf6_init(ImuEkf6 *ekf, const ImuEkf6Settings *settings);

/** Replace the settings (e.g. R from a calibration file) keeping the state; BAD_SETTINGS keeps the old ones. */
uint32_t imu_ekf6_set_settings(ImuEkf6 *ekf, const ImuEkf6Settings *settings);

/** Set the state: Euler angles [rad] (normalised to the Z-Y-X ranges), rates [rad/s], P (row-major 6x6, or
 *  NULL for diag(r_diag)). */
void imu_ekf6_set_state(ImuEkf6 *ekf, const imu_real euler_rad[3], const imu_real rates_rad_s[3],
                        const imu_real cov[IMU_EKF6_N * IMU_EKF6_N]);

/** Set the state from one sample: x = z (roll and pitch from acc, yaw from mag or 0), P = diag(r_diag). */
uint32_t imu_ekf6_initialise(ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3]);

/** One filter step: gyr [rad/s], acc [m/s^2, +g up at rest], mag [any unit] or NULL, dt_s since the previous
 *  sample [s]. The first accepted sample initialises (dt unused). Returns IMU_EKF6_* status bits. */
uint32_t imu_ekf6_update(ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3],
                         imu_real dt_s);

/** Run n samples (rows of gyr, acc, mag: n x 3 row-major; mag may be NULL, a non-finite row skips yaw; dt_s: n)
 *  writing quat_out (n x 4, w x y z; NaN before initialisation) and status_out (n, or NULL). Returns the number
 *  of rejected samples. */
size_t imu_ekf6_run(ImuEkf6 *ekf, size_t n, const imu_real *gyr, const imu_real *acc, const imu_real *mag,
                    const imu_real *dt_s, imu_real *quat_out, uint32_t *status_out);

/** Euler angles [roll pitch yaw] [rad] (NaN before initialisation). */
void imu_ekf6_get_euler(const ImuEkf6 *ekf, imu_real euler_rad[3]);

/** Full state [roll pitch yaw p q r] (NaN before initialisation). */
void imu_ekf6_get_state(const ImuEkf6 *ekf, imu_real x[IMU_EKF6_N]);

/** Orientation (w x y z), body->ENU, from the Z-Y-X Euler angles (NaN before initialisation). */
void imu_ekf6_get_quaternion(const ImuEkf6 *ekf, imu_real q[4]);

/** Covariance P, row-major 6x6. */
void imu_ekf6_get_covariance(const ImuEkf6 *ekf, imu_real cov[IMU_EKF6_N * IMU_EKF6_N]);

/* The filter's pieces, public so that tests can check them one by one. */

/** Eq. 2: Euler rates = W(euler) omega, with |cos theta| clamped to >= cos_min; returns 1 if clamped. */
int imu_ekf6_euler_rate(const imu_real euler_rad[3], const imu_real omega[3], imu_real cos_min, imu_real out[3]);

/** Eq. 5: V = d(W omega)/d(euler) (row-major 3x3), with the same clamp as imu_ekf6_euler_rate. */
void imu_ekf6_euler_rate_jacobian(const imu_real euler_rad[3], const imu_real omega[3], imu_real cos_min,
                                  imu_real v[9]);

/** Roll and pitch [rad] of an accelerometer sensing gravity only: atan2(ay, az), atan2(-ax, sqrt(ay^2+az^2)). */
void imu_ekf6_measure_tilt(const imu_real acc[3], imu_real roll_pitch[2]);

/** Yaw [rad] in (-pi, pi] from mag de-rotated by roll and pitch: atan2(mh_x, mh_y) - declination. */
imu_real imu_ekf6_measure_heading(const imu_real mag[3], imu_real roll, imu_real pitch, imu_real declination_rad);

/** Quaternion (w x y z) body->earth of Z-Y-X Euler angles [roll pitch yaw]: q = qz(yaw) qy(pitch) qx(roll). */
void imu_ekf6_euler_to_quaternion(const imu_real euler_rad[3], imu_real q[4]);

/** x wrapped into (-pi, pi]. */
imu_real imu_ekf6_wrap_pi(imu_real x);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_EKF6_H */
