/* The improved attitude filter (AHRS): quaternion, gyro bias, rest detection, magnetic disturbance rejection. */
#ifndef IMUARM_AHRS_H
#define IMUARM_AHRS_H

#include <stddef.h>
#include <stdint.h>

#include "imuarm/real.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Status bits of imu_ahrs_get_status(). */
#define IMU_AHRS_INITIALISING 0x01u  /* the estimate is still converging from its start (first tau_acc / tau_mag) */
#define IMU_AHRS_AT_REST 0x02u       /* gyro and accelerometer steady for rest_min_s: bias is measured directly */
#define IMU_AHRS_MAG_DISTURBED 0x04u /* field norm or dip away from the learned reference: heading not corrected */
#define IMU_AHRS_ACC_REJECTED 0x08u  /* sustained acceleration: the inclination correction was skipped */

/* Parameters of the filter. Units are in the names; the defaults (imu_ahrs_settings_default) are documented
 * with their reasons in docs/attitude.md. A time constant of 0 switches that correction off. */
typedef struct {
    imu_real tau_acc_s;               /* time constant of the accelerometer low-pass in the almost-inertial frame */
    imu_real tau_mag_s;               /* steady-state time constant of the heading correction */
    imu_real gravity_m_s2;            /* local gravity, for acceleration rejection */
    imu_real acc_rejection_m_s2;      /* reject inclination corrections when |low-passed acc| - g exceeds this */
    imu_real rest_gyr_rad_s;          /* rest: RMS of the bias-corrected rate below this */
    imu_real rest_acc_m_s2;           /* rest: RMS deviation of the accelerometer from its low-pass below this */
    imu_real rest_min_s;              /* rest: both steady for at least this long */
    imu_real rest_filter_tau_s;       /* time constant of the rest detector's low-pass */
    imu_real bias_sigma_init_rad_s;   /* prior standard deviation of the gyro bias (also the cap of its variance) */
    imu_real bias_drift_rad_s_sqrt_s; /* bias random walk, rad/s per sqrt(s) */
    imu_real bias_sigma_rest_rad_s_sqrt_s;   /* noise of the rest measurement of the bias, rad/s per sqrt(s) */
    imu_real bias_sigma_motion_rad_s_sqrt_s; /* noise of the in-motion (inclination) measurement, rad/s per sqrt(s) */
    imu_real bias_max_rad_s;                 /* bias estimate clipped to +-this per axis */
    imu_real mag_norm_rel;          /* disturbed when |m| differs from the reference by more than this fraction */
    imu_real mag_dip_rad;           /* disturbed when the dip differs from the reference by more than this */
    imu_real mag_new_s;             /* accept a new, consistent field after this long (while moving) */
    imu_real mag_new_min_gyr_rad_s; /* ... counting only time rotating faster than this */
    imu_real mag_max_rejection_s;   /* accept whatever field there is after this long rejecting */
    imu_real mag_min_undisturbed_s; /* after a disturbance, use the field again once undisturbed this long */
    imu_real mag_delay_s;           /* latency of the magnetometer behind the gyro (initial value if auto) */
    int mag_delay_auto;             /* 1: estimate that latency from the data (rotation vs field change) */
    imu_real mag_delay_max_s;       /* the estimate is clipped to +-this */
    imu_real mag_delay_memory_s;    /* forgetting time of the latency estimator */
} ImuAhrsSettings;

extern const ImuAhrsSettings imu_ahrs_settings_default;

/* Coefficients derived from the settings (and, for acc_lp, the gyro period: recomputed when dt changes). */
typedef struct {
    imu_real dt_s;         /* gyro sample period the coefficients are for */
    imu_real acc_lp[3];    /* second-order low-pass of the accelerometer (lp2_step in ahrs.c), per sample */
    imu_real slow_lp[3];   /* the same low-pass at the slow-step period */
    imu_real k_rest;       /* rest low-pass gain per slow step */
    imu_real inv_tau_mag2; /* 1 / tau_mag^2, the heading's process noise in normalised units */
} ImuAhrsCoeffs;

/* Sums over the current slow-step window (reset after each slow step). */
typedef struct {
    imu_real t_s;           /* time in the window */
    imu_real gyr_sum[3];    /* sum of the raw gyro */
    imu_real gyr_rate2;     /* sum of |gyr - bias|^2 */
    imu_real acc_dev[3];    /* sum of (acc - rest low-pass) */
    imu_real acc_dev2;      /* sum of |acc - rest low-pass|^2 */
    imu_real corr_rad[2];   /* sum of the inclination correction angles (earth x, y) */
    imu_real mag_norm2;     /* sum of |m|^2 */
    imu_real mag_up;        /* sum of the vertical component of the unit field in the earth frame */
    imu_real delay_rc;      /* sum of r . c (latency regression, see ahrs.c) */
    imu_real delay_cc;      /* sum of c . c */
    imu_real gyr_norm2_max; /* largest |gyr - bias|^2 */
    int32_t n_gyr, n_acc, n_mag;
} ImuAhrsWindow;

/* The filter. Treat the fields as private: use the functions below. */
typedef struct {
    ImuAhrsSettings settings;
    ImuAhrsCoeffs coeffs;
    /* orientation: q = q_head (+) q_inc (+) q_gyr, body -> almost-inertial -> inclination-corrected -> ENU */
    imu_real q_gyr[4];  /* strapdown integration of the bias-corrected gyro */
    imu_real q_inc[4];  /* inclination correction */
    imu_real q_head[2]; /* heading correction (w, z) about the earth vertical */
    imu_real q6[4];     /* q_inc (+) q_gyr, kept up to date */
    imu_real gyr[3];    /* last bias-corrected rate, rad/s */
    /* accelerometer low-pass in the almost-inertial frame: output and its rate */
    imu_real acc_lp[3], acc_lp_rate[3];
    imu_real acc_init_s; /* time since the first accelerometer sample */
    int32_t acc_init_n;
    /* gyro bias Kalman filter */
    imu_real bias[3];
    imu_real bias_p[3][3];
    imu_real bias_rlp[2][4], bias_rlp_rate[2][4]; /* low-passed rows x, y of R, and of R * bias (column 3) */
    int bias_lp_started;
    /* rest detection */
    imu_real rest_acc_lp[3];
    imu_real rest_s;
    int rest_started;
    /* heading Kalman filter and magnetic disturbance logic */
    imu_real head_p;                    /* variance of the heading (normalised: measurement noise density 1) */
    imu_real mag_dt_s;                  /* time since the last magnetometer sample */
    imu_real mag_ref_norm, mag_ref_dip; /* learned reference (dip in rad); norm <= 0: none yet */
    imu_real mag_ref_s;                 /* how long the reference has been averaged */
    imu_real mag_cand_norm, mag_cand_dip, mag_cand_s; /* candidate new reference and how long it held */
    imu_real mag_init_s;                              /* time since the first magnetometer sample */
    imu_real mag_undist_s, mag_reject_s;
    int mag_disturbed;
    int mag_seen;
    /* magnetometer latency estimator */
    imu_real delay_s;
    imu_real delay_rc, delay_cc; /* forgetting sums */
    imu_real mag_e_lp[3], cross_e_lp[3];
    int acc_rejected;
    ImuAhrsWindow win;
} ImuAhrs;

typedef enum { IMU_AHRS_OK = 0, IMU_AHRS_BAD_SETTINGS = 1, IMU_AHRS_BAD_ARGUMENT = 2 } ImuAhrsResult;

/* Reset to the start state with these settings (NULL: the defaults). BAD_SETTINGS leaves a defaults filter. */
ImuAhrsResult imu_ahrs_init(ImuAhrs *ahrs, const ImuAhrsSettings *settings);
/* Change the settings, keeping the state. BAD_SETTINGS (and no change) when a value is out of range. */
ImuAhrsResult imu_ahrs_set_settings(ImuAhrs *ahrs, const ImuAhrsSettings *settings);
/* 1 when the settings are usable (positive times and thresholds, finite values), else 0. */
int imu_ahrs_settings_valid(const ImuAhrsSettings *settings);
/* Start again from the initial state, keeping the settings. */
void imu_ahrs_reset(ImuAhrs *ahrs);

/* Propagate with a gyro sample (rad/s, body frame) over dt_s seconds. Call first for each sample. */
void imu_ahrs_update_gyr(ImuAhrs *ahrs, const imu_real gyr[3], imu_real dt_s);
/* Correct inclination with an accelerometer sample (m/s^2, specific force, body frame). */
void imu_ahrs_update_acc(ImuAhrs *ahrs, const imu_real acc[3]);
/* Correct heading with a magnetometer sample (any unit, body frame, calibrated). Never call it for 6D. */
void imu_ahrs_update_mag(ImuAhrs *ahrs, const imu_real mag[3]);
/* gyr, then acc, then mag (mag may be NULL: no new magnetometer sample). */
void imu_ahrs_update(ImuAhrs *ahrs, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3], imu_real dt_s);

/* Orientation (w, x, y, z), Hamilton, body -> ENU earth. */
void imu_ahrs_get_quaternion(const ImuAhrs *ahrs, imu_real q[4]);
/* Orientation without the heading correction (6D: inclination right, heading from the gyro only). */
void imu_ahrs_get_quaternion_6d(const ImuAhrs *ahrs, imu_real q[4]);
/* IMU_AHRS_* bits. */
uint32_t imu_ahrs_get_status(const ImuAhrs *ahrs);
/* Estimated gyro bias, rad/s, body frame (subtracted from the gyro before integration). */
void imu_ahrs_get_bias(const ImuAhrs *ahrs, imu_real bias[3]);
/* Standard deviation of the bias estimate, rad/s (largest over the axes). */
imu_real imu_ahrs_get_bias_sigma(const ImuAhrs *ahrs);
/* Estimated (or set) magnetometer latency behind the gyro, s. */
imu_real imu_ahrs_get_mag_delay(const ImuAhrs *ahrs);
/* Set the gyro bias estimate (rad/s) and its standard deviation (rad/s), e.g. from a calibration. */
void imu_ahrs_set_bias(ImuAhrs *ahrs, const imu_real bias[3], imu_real sigma_rad_s);

/* Run a whole recording: n samples, arrays row-major n x 3 (gyr, acc, mag) at period dt_s. mag NULL: 6D.
 * A row of acc or mag holding a NaN means "no sample of that sensor here" (sensors at different rates).
 * quat (n x 4) receives the orientation after each sample; status (n) and bias (n x 3) may be NULL.
 * The filter continues from its current state, so calling it in pieces equals one call. */
ImuAhrsResult imu_ahrs_batch(ImuAhrs *ahrs, const imu_real *gyr, const imu_real *acc, const imu_real *mag, size_t n,
                             imu_real dt_s, imu_real *quat, uint8_t *status, imu_real *bias);

/* Offline (non-causal) estimate of a whole recording: forward pass to converge, backward pass, second
 * forward pass started from the backward pass's end state, and the two directions averaged per sample.
 * Same arrays as imu_ahrs_batch; settings NULL: the defaults. */
ImuAhrsResult imu_ahrs_batch_offline(const ImuAhrsSettings *settings, const imu_real *gyr, const imu_real *acc,
                                     const imu_real *mag, size_t n, imu_real dt_s, imu_real *quat);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_AHRS_H */
