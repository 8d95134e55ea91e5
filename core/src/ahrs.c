/* The improved attitude filter (see ahrs.h and docs/attitude.md, "The improved filter (ahrs)").
 *
 * Structure after [V] = D. Laidig, T. Seel, "VQF: Highly accurate IMU orientation estimation with bias estimation
 * and magnetic disturbance rejection", Information Fusion 91 (2023) 187-204; its parts are cited by name:
 *   q = q_head (+) q_inc (+) q_gyr
 *   q_gyr  strapdown integration of the bias-corrected gyro: body -> almost-inertial frame I   [V: strapdown]
 *   q_inc  turns the specific force, low-passed in I, vertical              [V: inclination correction]
 *   q_head rotation about the earth vertical that points the field north  [V: heading correction]
 * The gyro bias is a 3-state Kalman filter measured at rest and, in motion, through the inclination corrections
 * [V: rest detection, bias estimation]; magnetic disturbances are found from norm and dip [V: magnetic
 * disturbance rejection]. Ours (docs/attitude.md): the float-friendly second-order low-pass (a damped oscillator,
 * not a biquad), the slow step that runs bias, rest and disturbance logic at 25 Hz on window sums, the Kalman
 * heading gain (an average of the first samples, then the steady state of a first-order filter), and the online
 * estimate of the magnetometer's latency behind the gyro, which removes the heading error a lagging magnetometer
 * makes during fast rotation.
 */
#include "imuarm/ahrs.h"

#include <math.h>

#include "imuarm/imu_math.h"

#ifdef IMU_REAL_FLOAT
#define RSQRT sqrtf
#define REXP expf
#define RATAN2 atan2f
#define RASIN asinf
#define RSIN sinf
#define RCOS cosf
#define RFABS fabsf
#else
/* The double build is the one that must match between host and MCU bit for bit: its transcendental functions are
 * the core's own (imu_math.c), not libm's, which differ between glibc and newlib in the last bit. sqrt and fabs
 * are exact or correctly rounded everywhere. (The float build keeps libm: compare it against a float build.) */
#define RSQRT sqrt
#define REXP imu_math_exp
#define RATAN2 imu_math_atan2
#define RASIN imu_math_asin
#define RSIN imu_math_sin
#define RCOS imu_math_cos
#define RFABS fabs
#endif
#define RL(x) ((imu_real)(x))
#define DEG RL(0.017453292519943295)

/* Period of the slow step (bias, rest, disturbance logic), s. */
#define SLOW_PERIOD_S RL(0.04)
/* Time constant of the high-pass reference in the latency regression, s. */
#define DELAY_HP_TAU_S RL(1.0)
/* Heading Kalman filter in normalised units: measurement noise density 1, initial variance "unknown". */
#define HEAD_P0 RL(1e9)

const ImuAhrsSettings imu_ahrs_settings_default = {
    .tau_acc_s = RL(3.0),
    .tau_mag_s = RL(9.0),
    .gravity_m_s2 = RL(9.81),
    .acc_rejection_m_s2 = RL(1.0),
    .rest_gyr_rad_s = RL(2.0) * DEG,
    .rest_acc_m_s2 = RL(0.5),
    .rest_min_s = RL(1.5),
    .rest_filter_tau_s = RL(0.5),
    .bias_sigma_init_rad_s = RL(0.5) * DEG,
    .bias_drift_rad_s_sqrt_s = RL(0.01) * DEG,
    .bias_sigma_rest_rad_s_sqrt_s = RL(0.03) * DEG,
    .bias_sigma_motion_rad_s_sqrt_s = RL(0.1) * DEG,
    .bias_max_rad_s = RL(5.0) * DEG,
    .mag_norm_rel = RL(0.1),
    .mag_dip_rad = RL(10.0) * DEG,
    .mag_new_s = RL(20.0),
    .mag_new_min_gyr_rad_s = RL(20.0) * DEG,
    .mag_max_rejection_s = RL(60.0),
    .mag_min_undisturbed_s = RL(0.5),
    .mag_delay_s = RL(0.0),
    .mag_delay_auto = 1,
    .mag_delay_max_s = RL(0.05),
    .mag_delay_memory_s = RL(60.0),
};

/* ---------------------------------------------------------------------------------------------------------
 * Vector and quaternion helpers
 * ------------------------------------------------------------------------------------------------------- */

static inline imu_real dot3(const imu_real a[3], const imu_real b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline void cross3(const imu_real a[3], const imu_real b[3], imu_real out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* out = a (+) b (Hamilton). out may alias neither input. */
static inline void quat_mul(const imu_real a[4], const imu_real b[4], imu_real out[4]) {
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* out = q v q* , with v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z). out may alias v. */
static inline void quat_rotate(const imu_real q[4], const imu_real v[3], imu_real out[3]) {
    imu_real t[3], u[3] = {q[1], q[2], q[3]}, ut[3];
    cross3(u, v, t);
    t[0] *= RL(2.0);
    t[1] *= RL(2.0);
    t[2] *= RL(2.0);
    cross3(u, t, ut);
    out[0] = v[0] + q[0] * t[0] + ut[0];
    out[1] = v[1] + q[0] * t[1] + ut[1];
    out[2] = v[2] + q[0] * t[2] + ut[2];
}

static void quat_normalize(imu_real q[4]) {
    imu_real n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if (n2 > RL(0.0)) {
        imu_real s = RL(1.0) / RSQRT(n2);
        q[0] *= s;
        q[1] *= s;
        q[2] *= s;
        q[3] *= s;
    }
}

/* q_head (w, z) (+) q6 for a rotation about the earth vertical. */
static inline void quat_apply_heading(const imu_real h[2], const imu_real q6[4], imu_real out[4]) {
    out[0] = h[0] * q6[0] - h[1] * q6[3];
    out[1] = h[0] * q6[1] - h[1] * q6[2];
    out[2] = h[0] * q6[2] + h[1] * q6[1];
    out[3] = h[0] * q6[3] + h[1] * q6[0];
}

/* Gain of a first-order low-pass y += k (x - y) with time constant tau over dt (k = 1 - exp(-dt/tau)). */
static imu_real lp_gain(imu_real tau_s, imu_real dt_s) {
    return tau_s > RL(0.0) ? RL(1.0) - REXP(-dt_s / tau_s) : RL(1.0);
}

/* Second-order Butterworth low-pass as a damped oscillator, y'' = w^2 (x - y) - 2 zeta w y', zeta = 1/sqrt2,
 * w = sqrt2 / tau (DC group delay tau), integrated semi-implicitly: v += dt (w^2 (x - y) - 2 zeta w v),
 * y += dt v. Its states are the output and its rate, so single precision works at any ratio of cutoff to sample
 * rate, unlike a biquad whose poles crowd at 1. c = {w^2 dt, 2 zeta w dt, dt}. */
static void lp2_coeffs(imu_real tau_s, imu_real dt_s, imu_real c[3]) {
    imu_real w = tau_s > RL(0.0) ? RL(1.4142135623730951) / tau_s : RL(0.0);
    c[0] = w * w * dt_s;
    c[1] = RL(1.4142135623730951) * w * dt_s;
    c[2] = dt_s;
}

static inline void lp2_step(const imu_real c[3], imu_real x, imu_real *y, imu_real *v) {
    *v += c[0] * (x - *y) - c[1] * *v;
    *y += c[2] * *v;
}

static inline imu_real clamp(imu_real x, imu_real lo, imu_real hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* atan2(y, x) with a series for the small angles of steady-state corrections (|y| < 0.1 x, error < 1e-10). */
static inline imu_real small_atan2(imu_real y, imu_real x) {
    if (x > RL(0.0) && RFABS(y) < RL(0.1) * x) {
        imu_real u = y / x, u2 = u * u;
        /* atan u = u - u^3/3 + u^5/5 - u^7/7 + O(u^9) */
        return u * (RL(1.0) - u2 * (RL(1.0) / RL(3.0) - u2 * (RL(0.2) - u2 / RL(7.0))));
    }
    return RATAN2(y, x);
}

/* ---------------------------------------------------------------------------------------------------------
 * Life cycle
 * ------------------------------------------------------------------------------------------------------- */

int imu_ahrs_settings_valid(const ImuAhrsSettings *s) {
    const imu_real nonneg[] = {
        s->tau_acc_s,      s->tau_mag_s, s->acc_rejection_m_s2,    s->rest_filter_tau_s,   s->bias_drift_rad_s_sqrt_s,
        s->bias_max_rad_s, s->mag_new_s, s->mag_new_min_gyr_rad_s, s->mag_max_rejection_s, s->mag_min_undisturbed_s,
        s->mag_delay_max_s};
    const imu_real pos[] = {s->gravity_m_s2,
                            s->rest_gyr_rad_s,
                            s->rest_acc_m_s2,
                            s->rest_min_s,
                            s->bias_sigma_init_rad_s,
                            s->bias_sigma_rest_rad_s_sqrt_s,
                            s->bias_sigma_motion_rad_s_sqrt_s,
                            s->mag_norm_rel,
                            s->mag_dip_rad,
                            s->mag_delay_memory_s};
    size_t i;
    for (i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++) {
        if (!(nonneg[i] >= RL(0.0)) || nonneg[i] > RL(1e30)) return 0; /* also rejects NaN */
    }
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++) {
        if (!(pos[i] > RL(0.0)) || pos[i] > RL(1e30)) return 0;
    }
    if (!(RFABS(s->mag_delay_s) <= s->mag_delay_max_s)) return 0;
    return s->mag_delay_auto == 0 || s->mag_delay_auto == 1;
}

/* Coefficients derived from the settings alone [VQF-style separation of parameters and coefficients]. */
static void coeffs_compute(ImuAhrs *a) {
    const ImuAhrsSettings *s = &a->settings;
    ImuAhrsCoeffs *c = &a->coeffs;
    lp2_coeffs(s->tau_acc_s, SLOW_PERIOD_S, c->slow_lp);
    c->k_rest = lp_gain(s->rest_filter_tau_s, SLOW_PERIOD_S);
    c->inv_tau_mag2 = s->tau_mag_s > RL(0.0) ? RL(1.0) / (s->tau_mag_s * s->tau_mag_s) : RL(0.0);
    c->dt_s = RL(0.0);
}

/* ... and those that depend on the gyro period too (recomputed when it changes: cheap, no libm). */
static void coeffs_for_dt(ImuAhrs *a, imu_real dt_s) {
    lp2_coeffs(a->settings.tau_acc_s, dt_s, a->coeffs.acc_lp);
    a->coeffs.dt_s = dt_s;
}

void imu_ahrs_reset(ImuAhrs *a) {
    ImuAhrsSettings s = a->settings;
    imu_real sb2 = s.bias_sigma_init_rad_s * s.bias_sigma_init_rad_s;
    static const ImuAhrs zero;
    int i;
    *a = zero;
    a->settings = s;
    a->q_gyr[0] = a->q_inc[0] = a->q_head[0] = a->q6[0] = RL(1.0);
    for (i = 0; i < 3; i++) a->bias_p[i][i] = sb2;
    a->head_p = HEAD_P0;
    a->delay_s = s.mag_delay_s;
    coeffs_compute(a);
}

ImuAhrsResult imu_ahrs_init(ImuAhrs *a, const ImuAhrsSettings *settings) {
    int ok = settings == NULL || imu_ahrs_settings_valid(settings);
    a->settings = ok && settings != NULL ? *settings : imu_ahrs_settings_default;
    imu_ahrs_reset(a);
    return ok ? IMU_AHRS_OK : IMU_AHRS_BAD_SETTINGS;
}

ImuAhrsResult imu_ahrs_set_settings(ImuAhrs *a, const ImuAhrsSettings *settings) {
    if (settings == NULL || !imu_ahrs_settings_valid(settings)) return IMU_AHRS_BAD_SETTINGS;
    a->settings = *settings;
    if (!settings->mag_delay_auto) a->delay_s = settings->mag_delay_s;
    coeffs_compute(a);
    return IMU_AHRS_OK;
}

/* ---------------------------------------------------------------------------------------------------------
 * Gyroscope: strapdown integration [V: strapdown]
 * ------------------------------------------------------------------------------------------------------- */

/* dq = [cos(th/2), sin(th/2) w/|w|], th = |w| dt; Taylor series below th = 0.1 (error < 1e-15). */
static void gyro_delta(const imu_real w[3], imu_real dt_s, imu_real dq[4]) {
    imu_real th2 = dot3(w, w) * dt_s * dt_s, c, s;
    if (th2 < RL(1e-2)) {
        /* cos(th/2) = 1 - th^2/8 + th^4/384 - th^6/46080; sin(th/2)/th = 1/2 - th^2/48 + th^4/3840 - ... */
        c = RL(1.0) - th2 * (RL(1.0) / RL(8.0) - th2 * (RL(1.0) / RL(384.0) - th2 / RL(46080.0)));
        s = RL(0.5) - th2 * (RL(1.0) / RL(48.0) - th2 * (RL(1.0) / RL(3840.0) - th2 / RL(645120.0)));
    } else {
        imu_real th = RSQRT(th2);
        c = RCOS(RL(0.5) * th);
        s = RSIN(RL(0.5) * th) / th;
    }
    dq[0] = c;
    dq[1] = s * w[0] * dt_s;
    dq[2] = s * w[1] * dt_s;
    dq[3] = s * w[2] * dt_s;
}

/* Rest-detector sums: the raw gyro (its mean is the bias measurement at rest) and the bias-corrected rate. */
static void window_add_gyr(ImuAhrs *a, const imu_real gyr[3], imu_real dt_s) {
    ImuAhrsWindow *w = &a->win;
    imu_real n2 = dot3(a->gyr, a->gyr);
    w->gyr_sum[0] += gyr[0];
    w->gyr_sum[1] += gyr[1];
    w->gyr_sum[2] += gyr[2];
    w->gyr_rate2 += n2;
    if (n2 > w->gyr_norm2_max) w->gyr_norm2_max = n2;
    w->t_s += dt_s;
    w->n_gyr++;
}

static void slow_step(ImuAhrs *a);

void imu_ahrs_update_gyr(ImuAhrs *a, const imu_real gyr[3], imu_real dt_s) {
    imu_real dq[4], q[4];
    int i;
    if (!(dt_s > RL(0.0))) return;
    if (dt_s != a->coeffs.dt_s) coeffs_for_dt(a, dt_s);
    for (i = 0; i < 3; i++) a->gyr[i] = gyr[i] - a->bias[i];
    /* q_gyr(t) = q_gyr(t - dt) (+) dq(w dt)   [V: strapdown] */
    gyro_delta(a->gyr, dt_s, dq);
    quat_mul(a->q_gyr, dq, q);
    for (i = 0; i < 4; i++) a->q_gyr[i] = q[i];
    window_add_gyr(a, gyr, dt_s);
    a->mag_dt_s += dt_s;
    if (a->acc_init_n > 0) a->acc_init_s += dt_s;
    if (a->mag_seen) a->mag_init_s += dt_s;
    if (a->win.t_s >= SLOW_PERIOD_S * RL(0.999)) slow_step(a);
    quat_mul(a->q_inc, a->q_gyr, a->q6);
}

/* ---------------------------------------------------------------------------------------------------------
 * Accelerometer: low-pass in the almost-inertial frame, then inclination correction [V: inclination corr.]
 * ------------------------------------------------------------------------------------------------------- */

static void window_add_acc(ImuAhrs *a, const imu_real acc[3]) {
    ImuAhrsWindow *w = &a->win;
    imu_real d[3];
    int i;
    for (i = 0; i < 3; i++) {
        d[i] = acc[i] - a->rest_acc_lp[i];
        w->acc_dev[i] += d[i];
    }
    w->acc_dev2 += dot3(d, d);
    w->n_acc++;
}

/* Second-order low-pass (lp2_step); the first tau_acc seconds average instead (gain 1/n, rate 0), so that the
 * start needs no guess. */
static void acc_lowpass(ImuAhrs *a, const imu_real acc_i[3]) {
    int i;
    if (a->acc_init_n == 0 || a->acc_init_s < a->settings.tau_acc_s) {
        imu_real kn = RL(1.0) / (imu_real)(a->acc_init_n + 1);
        for (i = 0; i < 3; i++) {
            a->acc_lp[i] += kn * (acc_i[i] - a->acc_lp[i]);
            a->acc_lp_rate[i] = RL(0.0);
        }
        a->acc_init_n++;
        return;
    }
    for (i = 0; i < 3; i++) lp2_step(a->coeffs.acc_lp, acc_i[i], &a->acc_lp[i], &a->acc_lp_rate[i]);
}

/* Rotate q_inc so that the low-passed specific force, seen in the earth frame, points up. */
static void inclination_correct(ImuAhrs *a) {
    const ImuAhrsSettings *s = &a->settings;
    imu_real ae[3], n, w2, qc[4], q[4];
    int i;
    quat_rotate(a->q_inc, a->acc_lp, ae);
    n = RSQRT(dot3(ae, ae));
    a->acc_rejected = s->acc_rejection_m_s2 > RL(0.0) && RFABS(n - s->gravity_m_s2) > s->acc_rejection_m_s2;
    if (a->acc_rejected || !(n > RL(0.0))) return;
    /* shortest rotation taking a to e_z: q = [|a| + a_z, a_y, -a_x, 0] / sqrt(2 |a| (|a| + a_z)) */
    w2 = n + ae[2];
    if (w2 < RL(1e-6) * n) {
        qc[0] = qc[2] = qc[3] = RL(0.0); /* upside down: half a turn about x */
        qc[1] = RL(1.0);
    } else {
        imu_real f = RL(1.0) / RSQRT(RL(2.0) * n * w2);
        qc[0] = w2 * f;
        qc[1] = ae[1] * f;
        qc[2] = -ae[0] * f;
        qc[3] = RL(0.0);
    }
    /* small-angle rotation vector of the correction (earth x, y), for the bias estimate */
    a->win.corr_rad[0] += RL(2.0) * qc[1];
    a->win.corr_rad[1] += RL(2.0) * qc[2];
    quat_mul(qc, a->q_inc, q);
    for (i = 0; i < 4; i++) a->q_inc[i] = q[i];
    /* q6 = q_inc (+) q_gyr follows: qc (+) q6 */
    quat_mul(qc, a->q6, q);
    for (i = 0; i < 4; i++) a->q6[i] = q[i];
}

void imu_ahrs_update_acc(ImuAhrs *a, const imu_real acc[3]) {
    imu_real acc_i[3];
    window_add_acc(a, acc);
    /* specific force in the almost-inertial frame: a_I = q_gyr a q_gyr*   [V: inclination correction] */
    quat_rotate(a->q_gyr, acc, acc_i);
    acc_lowpass(a, acc_i);
    if (a->settings.tau_acc_s > RL(0.0)) inclination_correct(a);
}

/* ---------------------------------------------------------------------------------------------------------
 * Magnetometer: latency compensation, heading Kalman filter (latency and Kalman gain: ours)
 * ------------------------------------------------------------------------------------------------------- */

/* Latency regression. A magnetometer delayed by tau reads m(t - tau) ~ m + tau (w x m) (since dm/dt = -w x m
 * for a fixed field), so in the earth frame m_E = m_E,true + tau c with c = R (w x m). Regressing the fast part
 * of m_E on the fast part of c gives tau: r = m_E - LP(m_E), c~ = c - LP(c), tau = sum(r.c~) / sum(c~.c~).
 * Magnetometer noise n adds n . (w x n) = 0 to the numerator, so it does not bias the estimate. */
static void delay_accumulate(ImuAhrs *a, const imu_real me[3], const imu_real ce[3]) {
    imu_real r[3], ct[3], k = clamp(a->mag_dt_s / DELAY_HP_TAU_S, RL(0.0), RL(1.0));
    int i;
    if (!a->mag_seen) {
        for (i = 0; i < 3; i++) {
            a->mag_e_lp[i] = me[i];
            a->cross_e_lp[i] = ce[i];
        }
        return;
    }
    for (i = 0; i < 3; i++) {
        r[i] = me[i] - a->mag_e_lp[i];
        ct[i] = ce[i] - a->cross_e_lp[i];
        a->mag_e_lp[i] += k * r[i];
        a->cross_e_lp[i] += k * ct[i];
    }
    a->win.delay_rc += dot3(r, ct);
    a->win.delay_cc += dot3(ct, ct);
}

/* Rotate q_head by angle about the earth vertical. */
static void heading_rotate(ImuAhrs *a, imu_real angle) {
    imu_real h = RL(0.5) * angle, h2 = h * h, c, s, w = a->q_head[0], z = a->q_head[1];
    if (h2 < RL(1e-4)) {
        c = RL(1.0) - h2 * (RL(0.5) - h2 / RL(24.0));
        s = h * (RL(1.0) - h2 * (RL(1.0) / RL(6.0) - h2 / RL(120.0)));
    } else {
        c = RCOS(h);
        s = RSIN(h);
    }
    a->q_head[0] = w * c - z * s;
    a->q_head[1] = w * s + z * c;
}

/* Scalar Kalman filter on the heading offset, in normalised units (measurement noise density 1):
 * predict P += dt / tau^2 (heading random walk), measure with R = 1 / dt_mag. The steady-state gain is then
 * dt_mag / tau, a first-order filter with time constant tau_mag as in [V: heading correction]; at the start
 * (P large) the gain is 1, 1/2, 1/3, ... (an average of the first samples), then P is held at or below the
 * steady state (1 / tau). */
static void heading_update(ImuAhrs *a, const imu_real me[3]) {
    imu_real hw = a->q_head[0], hz = a->q_head[1], c = hw * hw - hz * hz, sn = RL(2.0) * hw * hz;
    imu_real x = c * me[0] - sn * me[1], y = sn * me[0] + c * me[1], dt = clamp(a->mag_dt_s, RL(1e-6), RL(0.1)), k;
    if (!(a->settings.tau_mag_s > RL(0.0))) return;
    a->head_p += a->mag_dt_s * a->coeffs.inv_tau_mag2;
    /* after the start, no gain above the steady state's: a field coming back from a disturbance is as suspect as
     * the heading that ran on the gyro meanwhile (and on BROAD's attached magnet, brief returns of norm and dip
     * to the reference otherwise pull the heading away) */
    if (a->mag_init_s > a->settings.tau_mag_s && a->head_p > a->settings.tau_mag_s * a->coeffs.inv_tau_mag2) {
        a->head_p = a->settings.tau_mag_s * a->coeffs.inv_tau_mag2;
    }
    /* no heading from a field that is (nearly) vertical, nor from a disturbed one */
    if (a->mag_disturbed || x * x + y * y < RL(1e-4) * dot3(me, me)) return;
    /* k = P / (P + R), R = 1 / dt */
    k = a->head_p * dt / (a->head_p * dt + RL(1.0));
    a->head_p *= RL(1.0) - k;
    /* disagreement: angle of the horizontal field east of north, e = atan2(m_x, m_y) */
    heading_rotate(a, k * small_atan2(x, y));
}

void imu_ahrs_update_mag(ImuAhrs *a, const imu_real mag[3]) {
    imu_real me[3], wm[3], ce[3], tau;
    int i;
    quat_rotate(a->q6, mag, me);
    cross3(a->gyr, mag, wm);
    quat_rotate(a->q6, wm, ce);
    if (a->settings.mag_delay_auto) delay_accumulate(a, me, ce);
    /* latency compensation: m_E,true ~ m_E - tau R (w x m) */
    tau = a->delay_s;
    for (i = 0; i < 3; i++) me[i] -= tau * ce[i];
    a->win.mag_norm2 += dot3(mag, mag);
    a->win.mag_up += me[2];
    a->win.n_mag++;
    heading_update(a, me);
    a->mag_seen = 1;
    a->mag_dt_s = RL(0.0);
}

void imu_ahrs_update(ImuAhrs *a, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3], imu_real dt_s) {
    imu_ahrs_update_gyr(a, gyr, dt_s);
    if (acc != NULL) imu_ahrs_update_acc(a, acc);
    if (mag != NULL) imu_ahrs_update_mag(a, mag);
}

/* ---------------------------------------------------------------------------------------------------------
 * Slow step (every SLOW_PERIOD_S, on the window sums): rest detection, gyro bias, magnetic disturbance
 * ------------------------------------------------------------------------------------------------------- */

/* Rest [V: rest detection]: the bias-corrected rate (RMS over the window) below rest_gyr_rad_s and the
 * accelerometer's RMS deviation from its low-pass below rest_acc_m_s2, both for rest_min_s. A rotation at a
 * constant rate is steady too, which is why the gyro is held against the bias, not against its own low-pass.
 * Writes the window's mean gyro (the bias measurement at rest) to gyr_mean. */
static void rest_detect(ImuAhrs *a, imu_real t_s, imu_real gyr_mean[3]) {
    const ImuAhrsSettings *s = &a->settings;
    const ImuAhrsWindow *w = &a->win;
    imu_real ng = (imu_real)w->n_gyr, na = (imu_real)w->n_acc, k = a->rest_started ? a->coeffs.k_rest : RL(1.0);
    int i, steady;
    if (w->n_gyr == 0 || w->n_acc == 0) {
        a->rest_s = RL(0.0);
        return;
    }
    steady = a->rest_started && w->gyr_rate2 < ng * s->rest_gyr_rad_s * s->rest_gyr_rad_s &&
             w->acc_dev2 < na * s->rest_acc_m_s2 * s->rest_acc_m_s2;
    for (i = 0; i < 3; i++) {
        gyr_mean[i] = w->gyr_sum[i] / ng;
        /* low-pass of the window means: lp += k (mean - lp) */
        a->rest_acc_lp[i] += k * w->acc_dev[i] / na;
    }
    a->rest_started = 1;
    a->rest_s = steady ? a->rest_s + t_s : RL(0.0);
}

static int at_rest(const ImuAhrs *a) { return a->rest_s >= a->settings.rest_min_s; }

/* inv = m^-1 for a symmetric positive definite 3x3 m (adjugate / determinant). */
static void mat3_inv_sym(imu_real m[3][3], imu_real inv[3][3]) {
    imu_real c00 = m[1][1] * m[2][2] - m[1][2] * m[1][2], c01 = m[0][2] * m[1][2] - m[0][1] * m[2][2];
    imu_real c02 = m[0][1] * m[1][2] - m[0][2] * m[1][1], c11 = m[0][0] * m[2][2] - m[0][2] * m[0][2];
    imu_real c12 = m[0][1] * m[0][2] - m[0][0] * m[1][2], c22 = m[0][0] * m[1][1] - m[0][1] * m[0][1];
    imu_real d = RL(1.0) / (m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02);
    inv[0][0] = c00 * d;
    inv[0][1] = inv[1][0] = c01 * d;
    inv[0][2] = inv[2][0] = c02 * d;
    inv[1][1] = c11 * d;
    inv[1][2] = inv[2][1] = c12 * d;
    inv[2][2] = c22 * d;
}

/* Bias prediction: random walk, P += q T I, with the variance capped at the prior (so an unobservable
 * direction, e.g. the vertical one in 6D motion, does not grow without end). */
static void bias_predict(ImuAhrs *a, imu_real t_s) {
    const ImuAhrsSettings *s = &a->settings;
    imu_real q = s->bias_drift_rad_s_sqrt_s * s->bias_drift_rad_s_sqrt_s * t_s;
    imu_real cap = s->bias_sigma_init_rad_s * s->bias_sigma_init_rad_s;
    int i;
    for (i = 0; i < 3; i++) {
        if (a->bias_p[i][i] + q <= cap) a->bias_p[i][i] += q;
    }
}

static void bias_clip(ImuAhrs *a) {
    int i;
    for (i = 0; i < 3; i++) a->bias[i] = clamp(a->bias[i], -a->settings.bias_max_rad_s, a->settings.bias_max_rad_s);
}

/* At rest the window's mean gyro measures the bias directly: z = b + v, R = sigma_rest^2 / T.
 * K = P (P + R I)^-1, b += K (z - b), P -= K P. */
static void bias_update_rest(ImuAhrs *a, imu_real t_s, const imu_real z[3]) {
    imu_real r = a->settings.bias_sigma_rest_rad_s_sqrt_s * a->settings.bias_sigma_rest_rad_s_sqrt_s / t_s;
    imu_real sm[3][3], si[3][3], k[3][3], kp[3][3], nu[3];
    int i, j, l;
    for (i = 0; i < 3; i++) {
        nu[i] = z[i] - a->bias[i];
        for (j = 0; j < 3; j++) sm[i][j] = a->bias_p[i][j] + (i == j ? r : RL(0.0));
    }
    mat3_inv_sym(sm, si);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            k[i][j] = a->bias_p[i][0] * si[0][j] + a->bias_p[i][1] * si[1][j] + a->bias_p[i][2] * si[2][j];
        }
    }
    for (i = 0; i < 3; i++) {
        a->bias[i] += k[i][0] * nu[0] + k[i][1] * nu[1] + k[i][2] * nu[2];
        for (j = 0; j < 3; j++) {
            kp[i][j] = RL(0.0);
            for (l = 0; l < 3; l++) kp[i][j] += k[i][l] * a->bias_p[l][j];
        }
    }
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) a->bias_p[i][j] -= RL(0.5) * (kp[i][j] + kp[j][i]);
    }
    bias_clip(a);
}

/* Rows x, y of the rotation matrix of q (w, x, y, z). */
static void rot_rows_xy(const imu_real q[4], imu_real r[2][3]) {
    imu_real w = q[0], x = q[1], y = q[2], z = q[3];
    r[0][0] = RL(1.0) - RL(2.0) * (y * y + z * z);
    r[0][1] = RL(2.0) * (x * y - w * z);
    r[0][2] = RL(2.0) * (x * z + w * y);
    r[1][0] = RL(2.0) * (x * y + w * z);
    r[1][1] = RL(1.0) - RL(2.0) * (x * x + z * z);
    r[1][2] = RL(2.0) * (y * z - w * x);
}

/* Low-pass (the accelerometer's, at the slow rate) of rows x, y of R(q_inc (+) q_gyr) and of R b. */
static void bias_motion_lowpass(ImuAhrs *a) {
    imu_real r[2][3], x;
    int i, j;
    rot_rows_xy(a->q6, r);
    for (i = 0; i < 2; i++) {
        for (j = 0; j < 4; j++) {
            x = j < 3 ? r[i][j] : dot3(r[i], a->bias);
            if (!a->bias_lp_started) a->bias_rlp[i][j] = x;
            lp2_step(a->coeffs.slow_lp, x, &a->bias_rlp[i][j], &a->bias_rlp_rate[i][j]);
        }
    }
    a->bias_lp_started = 1;
}

/* In motion [V: bias estimation in motion]: a bias error db turns the I frame at R db, which the inclination
 * corrections answer, through the accelerometer's low-pass, at the rate -LP(R db). So
 * z = LP(R b) - (correction angle) / T = LP(R) b: a measurement of b with H = LP(R)_xy, R = sigma_motion^2 / T.
 * K = P H' S^-1, S = H P H' + R. */
static void bias_update_motion(ImuAhrs *a, imu_real t_s) {
    imu_real r = a->settings.bias_sigma_motion_rad_s_sqrt_s * a->settings.bias_sigma_motion_rad_s_sqrt_s / t_s;
    imu_real ph[3][2], sm[2][2], si[2][2], k[3][2], nu[2], det;
    int i, j;
    for (i = 0; i < 2; i++) nu[i] = a->bias_rlp[i][3] - a->win.corr_rad[i] / t_s - dot3(a->bias_rlp[i], a->bias);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 2; j++) ph[i][j] = dot3(a->bias_p[i], a->bias_rlp[j]);
    }
    for (i = 0; i < 2; i++) {
        for (j = 0; j < 2; j++) sm[i][j] = dot3(a->bias_rlp[i], (imu_real[3]){ph[0][j], ph[1][j], ph[2][j]});
        sm[i][i] += r;
    }
    det = sm[0][0] * sm[1][1] - sm[0][1] * sm[1][0];
    si[0][0] = sm[1][1] / det;
    si[1][1] = sm[0][0] / det;
    si[0][1] = -sm[0][1] / det;
    si[1][0] = -sm[1][0] / det;
    for (i = 0; i < 3; i++) {
        k[i][0] = ph[i][0] * si[0][0] + ph[i][1] * si[1][0];
        k[i][1] = ph[i][0] * si[0][1] + ph[i][1] * si[1][1];
        a->bias[i] += k[i][0] * nu[0] + k[i][1] * nu[1];
    }
    /* P -= K (P H')' */
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) a->bias_p[i][j] -= k[i][0] * ph[j][0] + k[i][1] * ph[j][1];
    }
    bias_clip(a);
}

static int mag_matches(const ImuAhrsSettings *s, imu_real norm, imu_real dip, imu_real ref_norm, imu_real ref_dip) {
    return RFABS(norm - ref_norm) < s->mag_norm_rel * ref_norm && RFABS(dip - ref_dip) < s->mag_dip_rad;
}

/* The reference is the running mean of the undisturbed field over the first mag_new_s, then a low-pass. */
static void mag_reference_track(ImuAhrs *a, imu_real norm, imu_real dip, imu_real t_s) {
    imu_real span = a->mag_ref_s + t_s, tau = span < a->settings.mag_new_s ? span : a->settings.mag_new_s;
    imu_real k = tau > RL(0.0) ? clamp(t_s / tau, RL(0.0), RL(1.0)) : RL(1.0);
    a->mag_ref_norm += k * (norm - a->mag_ref_norm);
    a->mag_ref_dip += k * (dip - a->mag_ref_dip);
    a->mag_ref_s = span;
}

/* A disturbed window. A field that stays consistent for mag_new_s of rotation (a homogeneous field is
 * consistent under rotation; a local source is not) becomes the new reference, and any field does after
 * mag_max_rejection_s, so that the heading cannot stay on the gyro alone for ever. */
static void mag_reject(ImuAhrs *a, imu_real norm, imu_real dip, imu_real t_s) {
    const ImuAhrsSettings *s = &a->settings;
    int moving = a->win.gyr_norm2_max > s->mag_new_min_gyr_rad_s * s->mag_new_min_gyr_rad_s;
    a->mag_disturbed = 1;
    a->mag_undist_s = RL(0.0);
    a->mag_reject_s += t_s;
    if (a->mag_cand_norm > RL(0.0) && mag_matches(s, norm, dip, a->mag_cand_norm, a->mag_cand_dip)) {
        if (moving) a->mag_cand_s += t_s;
    } else {
        a->mag_cand_norm = norm;
        a->mag_cand_dip = dip;
        a->mag_cand_s = RL(0.0);
    }
    if (a->mag_cand_s >= s->mag_new_s || a->mag_reject_s >= s->mag_max_rejection_s) {
        a->mag_ref_norm = norm;
        a->mag_ref_dip = dip;
        a->mag_ref_s = t_s;
        a->mag_disturbed = 0;
        a->mag_reject_s = a->mag_cand_s = a->mag_cand_norm = RL(0.0);
    }
}

/* Disturbance detection [V: magnetic disturbance rejection]: norm and dip of the window's field against the
 * learned reference. */
static void mag_step(ImuAhrs *a, imu_real t_s) {
    const ImuAhrsSettings *s = &a->settings;
    const ImuAhrsWindow *w = &a->win;
    imu_real n = (imu_real)w->n_mag, norm, dip;
    if (w->n_mag == 0) return;
    norm = RSQRT(w->mag_norm2 / n);
    if (!(norm > RL(0.0))) return;
    dip = RASIN(clamp(w->mag_up / (n * norm), RL(-1.0), RL(1.0)));
    if (!(a->mag_ref_norm > RL(0.0))) {
        a->mag_ref_norm = norm;
        a->mag_ref_dip = dip;
        a->mag_ref_s = t_s;
        return;
    }
    if (!mag_matches(s, norm, dip, a->mag_ref_norm, a->mag_ref_dip)) {
        mag_reject(a, norm, dip, t_s);
        return;
    }
    a->mag_undist_s += t_s;
    a->mag_reject_s = a->mag_cand_s = a->mag_cand_norm = RL(0.0);
    if (a->mag_undist_s >= s->mag_min_undisturbed_s) a->mag_disturbed = 0;
    if (!a->mag_disturbed) mag_reference_track(a, norm, dip, t_s);
}

/* Latency estimate from the forgetting sums (normalised by |m_ref|^2), with a prior as strong as 0.1 s of
 * rotation at 1 rad/s across the field pulling towards mag_delay_s. The sums forget (memory mag_delay_memory_s)
 * only while the rotation brings news (above 0.5 rad/s), so that rest does not wash out what motion taught. */
static void delay_step(ImuAhrs *a, imu_real t_s) {
    const ImuAhrsSettings *s = &a->settings;
    const ImuAhrsWindow *w = &a->win;
    imu_real n2 = a->mag_ref_norm * a->mag_ref_norm, cc, f, lam;
    if (!s->mag_delay_auto || w->n_mag == 0 || !(n2 > RL(0.0)) || a->mag_disturbed) return;
    cc = w->delay_cc / n2;
    f = cc > RL(0.25) * (imu_real)w->n_mag ? clamp(RL(1.0) - t_s / s->mag_delay_memory_s, RL(0.0), RL(1.0)) : RL(1.0);
    a->delay_rc = f * a->delay_rc + w->delay_rc / n2;
    a->delay_cc = f * a->delay_cc + cc;
    lam = RL(0.1) * (imu_real)w->n_mag / t_s;
    a->delay_s =
        clamp((a->delay_rc + lam * s->mag_delay_s) / (a->delay_cc + lam), -s->mag_delay_max_s, s->mag_delay_max_s);
}

static void slow_step(ImuAhrs *a) {
    static const ImuAhrsWindow empty;
    imu_real t = a->win.t_s, gm[3] = {RL(0.0), RL(0.0), RL(0.0)}, hn;
    rest_detect(a, t, gm);
    bias_predict(a, t);
    bias_motion_lowpass(a);
    if (at_rest(a)) {
        bias_update_rest(a, t, gm);
    } else if (a->settings.tau_acc_s > RL(0.0) && a->win.n_acc > 0 && !a->acc_rejected &&
               a->acc_init_s >= a->settings.tau_acc_s) {
        bias_update_motion(a, t);
    }
    mag_step(a, t);
    delay_step(a, t);
    quat_normalize(a->q_gyr);
    quat_normalize(a->q_inc);
    hn = RSQRT(a->q_head[0] * a->q_head[0] + a->q_head[1] * a->q_head[1]);
    a->q_head[0] /= hn;
    a->q_head[1] /= hn;
    a->win = empty;
}

/* ---------------------------------------------------------------------------------------------------------
 * Outputs
 * ------------------------------------------------------------------------------------------------------- */

/* Products of unit quaternions that are renormalised every slow step: unit to rounding, no normalisation here. */
void imu_ahrs_get_quaternion_6d(const ImuAhrs *a, imu_real q[4]) {
    int i;
    for (i = 0; i < 4; i++) q[i] = a->q6[i];
}

void imu_ahrs_get_quaternion(const ImuAhrs *a, imu_real q[4]) { quat_apply_heading(a->q_head, a->q6, q); }

uint32_t imu_ahrs_get_status(const ImuAhrs *a) {
    uint32_t st = 0u;
    if (a->acc_init_n == 0 || a->acc_init_s < a->settings.tau_acc_s ||
        (a->mag_seen && a->mag_init_s < a->settings.tau_mag_s)) {
        st |= IMU_AHRS_INITIALISING;
    }
    if (at_rest(a)) st |= IMU_AHRS_AT_REST;
    if (a->mag_disturbed) st |= IMU_AHRS_MAG_DISTURBED;
    if (a->acc_rejected) st |= IMU_AHRS_ACC_REJECTED;
    return st;
}

void imu_ahrs_get_bias(const ImuAhrs *a, imu_real bias[3]) {
    bias[0] = a->bias[0];
    bias[1] = a->bias[1];
    bias[2] = a->bias[2];
}

imu_real imu_ahrs_get_bias_sigma(const ImuAhrs *a) {
    imu_real m = a->bias_p[0][0];
    if (a->bias_p[1][1] > m) m = a->bias_p[1][1];
    if (a->bias_p[2][2] > m) m = a->bias_p[2][2];
    return RSQRT(m > RL(0.0) ? m : RL(0.0));
}

imu_real imu_ahrs_get_mag_delay(const ImuAhrs *a) { return a->delay_s; }

void imu_ahrs_set_bias(ImuAhrs *a, const imu_real bias[3], imu_real sigma_rad_s) {
    int i, j;
    for (i = 0; i < 3; i++) {
        a->bias[i] = bias[i];
        for (j = 0; j < 3; j++) a->bias_p[i][j] = i == j ? sigma_rad_s * sigma_rad_s : RL(0.0);
    }
    bias_clip(a);
}

/* ---------------------------------------------------------------------------------------------------------
 * Batch: whole recordings in C (no per-sample call from Python)
 * ------------------------------------------------------------------------------------------------------- */

static int row_valid(const imu_real *v) { return v[0] == v[0] && v[1] == v[1] && v[2] == v[2]; }

/* acc and mag of row k (skipping rows with a NaN), after the gyro has been applied. */
static void batch_correct(ImuAhrs *a, const imu_real *acc, const imu_real *mag, size_t k) {
    if (row_valid(acc + 3 * k)) imu_ahrs_update_acc(a, acc + 3 * k);
    if (mag != NULL && row_valid(mag + 3 * k)) imu_ahrs_update_mag(a, mag + 3 * k);
}

ImuAhrsResult imu_ahrs_batch(ImuAhrs *a, const imu_real *gyr, const imu_real *acc, const imu_real *mag, size_t n,
                             imu_real dt_s, imu_real *quat, uint8_t *status, imu_real *bias) {
    size_t k;
    if (a == NULL || gyr == NULL || acc == NULL || !(dt_s > RL(0.0))) return IMU_AHRS_BAD_ARGUMENT;
    for (k = 0; k < n; k++) {
        imu_ahrs_update_gyr(a, gyr + 3 * k, dt_s);
        batch_correct(a, acc, mag, k);
        if (quat != NULL) imu_ahrs_get_quaternion(a, quat + 4 * k);
        if (status != NULL) status[k] = (uint8_t)imu_ahrs_get_status(a);
        if (bias != NULL) imu_ahrs_get_bias(a, bias + 3 * k);
    }
    return IMU_AHRS_OK;
}

/* Turn the state around for running time backwards: the reversed gyro is -w - b, so the bias (and what is
 * built from it) changes sign, and a latency becomes a lead. Orientation and low-passed vectors stay. */
static void reverse_time(ImuAhrs *a) {
    static const ImuAhrsWindow empty;
    int i;
    a->win = empty; /* a window of sums from both directions would mix signs */
    for (i = 0; i < 3; i++) {
        a->bias[i] = -a->bias[i];
        a->gyr[i] = -a->gyr[i];
        a->cross_e_lp[i] = -a->cross_e_lp[i];
    }
    /* running backwards, the low-passes' rates change sign; R b changes sign with b */
    for (i = 0; i < 3; i++) a->acc_lp_rate[i] = -a->acc_lp_rate[i];
    for (i = 0; i < 2; i++) {
        int j;
        for (j = 0; j < 3; j++) a->bias_rlp_rate[i][j] = -a->bias_rlp_rate[i][j];
        a->bias_rlp[i][3] = -a->bias_rlp[i][3]; /* value flips with b, so its rate keeps its sign */
    }
    a->delay_s = -a->delay_s;
    a->delay_rc = -a->delay_rc;
    a->settings.mag_delay_s = -a->settings.mag_delay_s;
}

/* Backward pass: the state at sample k+1 goes to sample k with the reversed gyro of sample k+1. */
static void offline_backward(ImuAhrs *a, const imu_real *gyr, const imu_real *acc, const imu_real *mag, size_t n,
                             imu_real dt_s, imu_real *quat) {
    size_t k = n;
    reverse_time(a);
    while (k-- > 0) {
        if (k + 1 < n) {
            const imu_real *g = gyr + 3 * (k + 1);
            imu_real gr[3] = {-g[0], -g[1], -g[2]};
            imu_ahrs_update_gyr(a, gr, dt_s);
            batch_correct(a, acc, mag, k);
        }
        imu_ahrs_get_quaternion(a, quat + 4 * k);
    }
    reverse_time(a);
}

/* Second forward pass, averaging with the backward estimate already in quat: q = normalise(q_f + q_b). */
static void offline_forward_average(ImuAhrs *a, const imu_real *gyr, const imu_real *acc, const imu_real *mag, size_t n,
                                    imu_real dt_s, imu_real *quat) {
    size_t k;
    int i;
    for (k = 0; k < n; k++) {
        imu_real qf[4], *qb = quat + 4 * k, sgn;
        if (k > 0) {
            imu_ahrs_update_gyr(a, gyr + 3 * k, dt_s);
            batch_correct(a, acc, mag, k);
        }
        imu_ahrs_get_quaternion(a, qf);
        sgn = qf[0] * qb[0] + qf[1] * qb[1] + qf[2] * qb[2] + qf[3] * qb[3] < RL(0.0) ? RL(-1.0) : RL(1.0);
        for (i = 0; i < 4; i++) qb[i] = qf[i] + sgn * qb[i];
        quat_normalize(qb);
    }
}

ImuAhrsResult imu_ahrs_batch_offline(const ImuAhrsSettings *settings, const imu_real *gyr, const imu_real *acc,
                                     const imu_real *mag, size_t n, imu_real dt_s, imu_real *quat) {
    ImuAhrs a;
    if (gyr == NULL || acc == NULL || quat == NULL || !(dt_s > RL(0.0))) return IMU_AHRS_BAD_ARGUMENT;
    if (imu_ahrs_init(&a, settings) != IMU_AHRS_OK) return IMU_AHRS_BAD_SETTINGS;
    if (n == 0) return IMU_AHRS_OK;
    /* pass 1 converges (bias, latency, field reference); its end state starts the backward pass */
    imu_ahrs_batch(&a, gyr, acc, mag, n, dt_s, NULL, NULL, NULL);
    offline_backward(&a, gyr, acc, mag, n, dt_s, quat);
    offline_forward_average(&a, gyr, acc, mag, n, dt_s, quat);
    return IMU_AHRS_OK;
}
