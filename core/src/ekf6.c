/* The report's 6-state Euler-angle EKF (Equations 1-10); docs/attitude.md gives the derivations and the choices. */
#include "imuarm/ekf6.h"

#include <math.h>

/* One spelling of each math function for both precisions, so that float builds never promote to double. */
#ifdef IMU_REAL_FLOAT
#define R_SIN sinf
#define R_COS cosf
#define R_ATAN2 atan2f
#define R_SQRT sqrtf
#define R_FABS fabsf
#define R_CEIL ceilf
#else
#define R_SIN sin
#define R_COS cos
#define R_ATAN2 atan2
#define R_SQRT sqrt
#define R_FABS fabs
#define R_CEIL ceil
#endif
#define RC(x) ((imu_real)(x))
#define PI_R RC(3.14159265358979323846)
#define TWO_PI_R RC(6.28318530717958647692)
#define HALF_PI_R RC(1.57079632679489661923)
#define N IMU_EKF6_N

const ImuEkf6Settings IMU_EKF6_SETTINGS_DEFAULT = {
    /* R: the report's sample variances (printed under "Q"): roll, pitch [rad^2], yaw (arbitrary) [rad^2], gyro */
    {RC(6.2e-5), RC(4.461e-3), RC(1.0), RC(2e-6), RC(2e-6), RC(3e-6)},
    /* Q per second: the report's 0.1 per step (printed under "R") at 50 Hz */
    {RC(5.0), RC(5.0), RC(5.0), RC(5.0), RC(5.0), RC(5.0)},
    RC(0.0),
    RC(1.7453292519943295e-3), /* 0.1 deg */
};

/* A 3x3 matrix (a struct, so that const pointers to it are plain C99). */
typedef struct {
    imu_real m[3][3];
} Mat3;

/* sin and cos of roll and pitch, with |cos theta| clamped (the trigonometry of W and V). */
typedef struct {
    imu_real sphi, cphi, tan_theta, sec_theta;
    int clamped;
} Trig;

/** 1 when all n values are finite. */
static int all_finite(const imu_real *v, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

imu_real imu_ekf6_wrap_pi(imu_real x) {
    if (x > PI_R || x <= -PI_R) {
        x -= TWO_PI_R * R_CEIL((x - PI_R) / TWO_PI_R);
    }
    return x;
}

/** Trigonometry of roll and pitch for W and V; |cos theta| >= cos_min so that 1/cos stays finite. */
static void euler_trig(const imu_real euler[3], imu_real cos_min, Trig *t) {
    imu_real ctheta = R_FABS(R_COS(euler[1]));
    t->sphi = R_SIN(euler[0]);
    t->cphi = R_COS(euler[0]);
    t->clamped = ctheta < cos_min;
    if (t->clamped) {
        ctheta = cos_min;
    }
    t->sec_theta = RC(1.0) / ctheta;
    t->tan_theta = R_SIN(euler[1]) * t->sec_theta;
}

/** Eq. 2: W(euler), the map from body rates to Euler rates (row-major). */
static void w_matrix(const Trig *t, Mat3 *wm) {
    imu_real(*w)[3] = wm->m;
    w[0][0] = RC(1.0);
    w[0][1] = t->sphi * t->tan_theta;
    w[0][2] = t->cphi * t->tan_theta;
    w[1][0] = RC(0.0);
    w[1][1] = t->cphi;
    w[1][2] = -t->sphi;
    w[2][0] = RC(0.0);
    w[2][1] = t->sphi * t->sec_theta;
    w[2][2] = t->cphi * t->sec_theta;
}

/** Eq. 5: V = d(W omega)/d(euler); with a = q sphi + r cphi and b = q cphi - r sphi (docs/attitude.md). */
static void v_matrix(const Trig *t, const imu_real omega[3], Mat3 *vm) {
    imu_real(*v)[3] = vm->m;
    imu_real a = omega[1] * t->sphi + omega[2] * t->cphi;
    imu_real b = omega[1] * t->cphi - omega[2] * t->sphi;
    v[0][0] = b * t->tan_theta;
    v[0][1] = a * t->sec_theta * t->sec_theta;
    v[0][2] = RC(0.0);
    v[1][0] = -a;
    v[1][1] = RC(0.0);
    v[1][2] = RC(0.0);
    v[2][0] = b * t->sec_theta;
    v[2][1] = a * t->tan_theta * t->sec_theta;
    v[2][2] = RC(0.0);
}

/** 3x3 matrix times vector. */
static void mat3_vec(const Mat3 *m, const imu_real v[3], imu_real out[3]) {
    int i;
    for (i = 0; i < 3; i++) {
        out[i] = m->m[i][0] * v[0] + m->m[i][1] * v[1] + m->m[i][2] * v[2];
    }
}

int imu_ekf6_euler_rate(const imu_real euler_rad[3], const imu_real omega[3], imu_real cos_min, imu_real out[3]) {
    Trig t;
    Mat3 w;
    euler_trig(euler_rad, cos_min, &t);
    w_matrix(&t, &w);
    mat3_vec(&w, omega, out);
    return t.clamped;
}

void imu_ekf6_euler_rate_jacobian(const imu_real euler_rad[3], const imu_real omega[3], imu_real cos_min,
                                  imu_real v[9]) {
    Trig t;
    Mat3 m;
    int i, j;
    euler_trig(euler_rad, cos_min, &t);
    v_matrix(&t, omega, &m);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            v[3 * i + j] = m.m[i][j];
        }
    }
}

void imu_ekf6_measure_tilt(const imu_real acc[3], imu_real roll_pitch[2]) {
    /* gravity only: acc = g [-s_theta, c_theta s_phi, c_theta c_phi] (reads +g on the axis pointing up) */
    roll_pitch[0] = R_ATAN2(acc[1], acc[2]);
    roll_pitch[1] = R_ATAN2(-acc[0], R_SQRT(acc[1] * acc[1] + acc[2] * acc[2]));
}

imu_real imu_ekf6_measure_heading(const imu_real mag[3], imu_real roll, imu_real pitch, imu_real declination_rad) {
    imu_real sphi = R_SIN(roll), cphi = R_COS(roll), stheta = R_SIN(pitch), ctheta = R_COS(pitch);
    /* m_h = Ry(theta) Rx(phi) m = Rz(psi)^T m_earth: the field in the frame turned by yaw only */
    imu_real mhx = ctheta * mag[0] + stheta * (sphi * mag[1] + cphi * mag[2]);
    imu_real mhy = cphi * mag[1] - sphi * mag[2];
    /* ENU: magnetic north is +y (turned by the declination); m_h = B_h [sin(psi + decl), cos(psi + decl)] */
    return imu_ekf6_wrap_pi(R_ATAN2(mhx, mhy) - declination_rad);
}

void imu_ekf6_euler_to_quaternion(const imu_real euler_rad[3], imu_real q[4]) {
    imu_real cr = R_COS(RC(0.5) * euler_rad[0]), sr = R_SIN(RC(0.5) * euler_rad[0]);
    imu_real cp = R_COS(RC(0.5) * euler_rad[1]), sp = R_SIN(RC(0.5) * euler_rad[1]);
    imu_real cy = R_COS(RC(0.5) * euler_rad[2]), sy = R_SIN(RC(0.5) * euler_rad[2]);
    /* q = qz(psi) qy(theta) qx(phi), Hamilton */
    q[0] = cy * cp * cr + sy * sp * sr;
    q[1] = cy * cp * sr - sy * sp * cr;
    q[2] = cy * sp * cr + sy * cp * sr;
    q[3] = sy * cp * cr - cy * sp * sr;
}

/** Keep the Euler angles in the Z-Y-X ranges: theta in [-pi/2, pi/2], phi and psi in (-pi, pi]. */
static void normalise_angles(ImuEkf6 *ekf) {
    imu_real *x = ekf->x;
    int j;
    x[IMU_EKF6_PITCH] = imu_ekf6_wrap_pi(x[IMU_EKF6_PITCH]);
    if (x[IMU_EKF6_PITCH] > HALF_PI_R || x[IMU_EKF6_PITCH] < -HALF_PI_R) {
        /* (phi, theta, psi) and (phi + pi, +-pi - theta, psi + pi) are one orientation; the map's Jacobian is
         * diag(1, -1, 1, 1, 1, 1), so P's pitch row and column change sign */
        x[IMU_EKF6_PITCH] = (x[IMU_EKF6_PITCH] > RC(0.0) ? PI_R : -PI_R) - x[IMU_EKF6_PITCH];
        x[IMU_EKF6_ROLL] += PI_R;
        x[IMU_EKF6_YAW] += PI_R;
        for (j = 0; j < N; j++) {
            if (j != IMU_EKF6_PITCH) {
                ekf->p[IMU_EKF6_PITCH][j] = -ekf->p[IMU_EKF6_PITCH][j];
                ekf->p[j][IMU_EKF6_PITCH] = -ekf->p[j][IMU_EKF6_PITCH];
            }
        }
    }
    x[IMU_EKF6_ROLL] = imu_ekf6_wrap_pi(x[IMU_EKF6_ROLL]);
    x[IMU_EKF6_YAW] = imu_ekf6_wrap_pi(x[IMU_EKF6_YAW]);
}

/** After any change of x: normalise the angles and refresh the cached quaternion. */
static void state_changed(ImuEkf6 *ekf) {
    normalise_angles(ekf);
    imu_ekf6_euler_to_quaternion(ekf->x, ekf->quat);
}

int imu_ekf6_settings_valid(const ImuEkf6Settings *s) {
    int i;
    for (i = 0; i < N; i++) {
        if (!(s->r_diag[i] > RC(0.0)) || !isfinite(s->r_diag[i]) || !(s->q_diag[i] >= RC(0.0)) ||
            !isfinite(s->q_diag[i])) {
            return 0;
        }
    }
    return isfinite(s->mag_declination_rad) && s->gimbal_margin_rad > RC(0.0) && s->gimbal_margin_rad < HALF_PI_R;
}

uint32_t imu_ekf6_set_settings(ImuEkf6 *ekf, const ImuEkf6Settings *settings) {
    if (!imu_ekf6_settings_valid(settings)) {
        return IMU_EKF6_BAD_SETTINGS;
    }
    ekf->settings = *settings;
    ekf->cos_min = R_SIN(settings->gimbal_margin_rad);
    return IMU_EKF6_OK;
}

uint32_t imu_ekf6_init(ImuEkf6 *ekf, const ImuEkf6Settings *settings) {
    int i, j;
    (void)imu_ekf6_set_settings(ekf, &IMU_EKF6_SETTINGS_DEFAULT);
    for (i = 0; i < N; i++) {
        ekf->x[i] = RC(0.0);
        for (j = 0; j < N; j++) {
            ekf->p[i][j] = RC(0.0);
        }
    }
    ekf->initialised = 0;
    imu_ekf6_euler_to_quaternion(ekf->x, ekf->quat);
    return settings != NULL ? imu_ekf6_set_settings(ekf, settings) : IMU_EKF6_OK;
}

void imu_ekf6_set_state(ImuEkf6 *ekf, const imu_real euler_rad[3], const imu_real rates_rad_s[3],
                        const imu_real cov[N * N]) {
    int i, j;
    for (i = 0; i < 3; i++) {
        ekf->x[i] = euler_rad[i];
        ekf->x[3 + i] = rates_rad_s[i];
    }
    for (i = 0; i < N; i++) {
        for (j = i; j < N; j++) {
            /* the upper triangle of cov, mirrored, so that P is exactly symmetric */
            ekf->p[i][j] = cov != NULL ? cov[N * i + j] : (i == j ? ekf->settings.r_diag[i] : RC(0.0));
            ekf->p[j][i] = ekf->p[i][j];
        }
    }
    ekf->initialised = 1;
    state_changed(ekf);
}

/** Eq. 7: z = [roll_acc, pitch_acc, yaw_mag, p, q, r]; yaw from mag de-rotated by roll and pitch. */
static void measure(const ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3],
                    imu_real roll, imu_real pitch, imu_real z[N]) {
    imu_ekf6_measure_tilt(acc, z);
    z[IMU_EKF6_YAW] =
        mag != NULL ? imu_ekf6_measure_heading(mag, roll, pitch, ekf->settings.mag_declination_rad) : RC(0.0);
    z[IMU_EKF6_P] = gyr[0];
    z[IMU_EKF6_Q] = gyr[1];
    z[IMU_EKF6_R] = gyr[2];
}

uint32_t imu_ekf6_initialise(ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3]) {
    imu_real z[N], tilt[2];
    if (!all_finite(gyr, 3) || !all_finite(acc, 3)) {
        return IMU_EKF6_BAD_INPUT;
    }
    if (mag != NULL && !all_finite(mag, 3)) {
        mag = NULL;
    }
    /* no prior: the yaw measurement is de-rotated by the accelerometer's own roll and pitch */
    imu_ekf6_measure_tilt(acc, tilt);
    measure(ekf, gyr, acc, mag, tilt[0], tilt[1], z);
    imu_ekf6_set_state(ekf, z, z + 3, NULL);
    return IMU_EKF6_INITIALISED | (mag == NULL ? IMU_EKF6_NO_MAG : IMU_EKF6_OK);
}

/** Eq. 6 with M = [[F, G], [0, I]] (F = I + V dt, G = W dt) on the blocks P = [[A, B], [B^T, C]]. */
static void predict_covariance(imu_real p[N][N], const Mat3 *fm, const Mat3 *gm, const imu_real qk[N]) {
    const imu_real(*f)[3] = fm->m, (*g)[3] = gm->m;
    imu_real u[3][3], b[3][3], a;
    int i, j, k;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            /* U = F A + G B^T and B' = F B + G C: the top block row of M P */
            u[i][j] = RC(0.0);
            b[i][j] = RC(0.0);
            for (k = 0; k < 3; k++) {
                u[i][j] += f[i][k] * p[k][j] + g[i][k] * p[j][3 + k];
                b[i][j] += f[i][k] * p[k][3 + j] + g[i][k] * p[3 + k][3 + j];
            }
        }
    }
    for (i = 0; i < 3; i++) {
        for (j = i; j < 3; j++) {
            /* A' = U F^T + B' G^T + Q_angles (upper triangle, mirrored) */
            a = i == j ? qk[i] : RC(0.0);
            for (k = 0; k < 3; k++) {
                a += u[i][k] * f[j][k] + b[i][k] * g[j][k];
            }
            p[i][j] = a;
            p[j][i] = a;
        }
        for (j = 0; j < 3; j++) {
            /* the top-right block B' and its transpose; C' = C + Q_rates */
            p[i][3 + j] = b[i][j];
            p[3 + j][i] = b[i][j];
        }
        p[3 + i][3 + i] += qk[3 + i];
    }
}

/** Time update, Eqs. 2-6: theta- = theta + W omega dt, omega- = omega, P- = M P M^T + Q dt. */
static uint32_t predict(ImuEkf6 *ekf, imu_real dt) {
    Trig t;
    Mat3 w, v, f, g;
    imu_real rate[3], qk[N];
    int i, j;
    euler_trig(ekf->x, ekf->cos_min, &t);
    w_matrix(&t, &w);
    v_matrix(&t, ekf->x + 3, &v);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            /* Eq. 5: A = I + V dt, B = W dt */
            f.m[i][j] = (i == j ? RC(1.0) : RC(0.0)) + v.m[i][j] * dt;
            g.m[i][j] = w.m[i][j] * dt;
        }
    }
    for (i = 0; i < N; i++) {
        qk[i] = ekf->settings.q_diag[i] * dt;
    }
    predict_covariance(ekf->p, &f, &g, qk);
    /* Eqs. 3-4: the angles integrate the Euler rates of Eq. 2; the rates are held */
    mat3_vec(&w, ekf->x + 3, rate);
    for (i = 0; i < 3; i++) {
        ekf->x[i] += rate[i] * dt;
    }
    normalise_angles(ekf);
    return t.clamped ? IMU_EKF6_NEAR_GIMBAL_LOCK : IMU_EKF6_OK;
}

/** Eqs. 8-10 for the one row i of H = I (R diagonal, so rows can be taken one after the other). */
static void correct_one(ImuEkf6 *ekf, int i, imu_real innovation) {
    imu_real pi[N], k;
    /* Eq. 8: K = P- H^T (H P- H^T + R)^-1, here the column P-[:, i] / (P-[i][i] + R_i) */
    imu_real s = ekf->p[i][i] + ekf->settings.r_diag[i];
    int j, l;
    for (j = 0; j < N; j++) {
        pi[j] = ekf->p[i][j];
    }
    for (j = 0; j < N; j++) {
        k = pi[j] / s;
        /* Eq. 9: x+ = x- + K (z - H x-) */
        ekf->x[j] += k * innovation;
        /* Eq. 10: P+ = P- - K H P- (upper triangle, mirrored) */
        for (l = j; l < N; l++) {
            ekf->p[j][l] -= k * pi[l];
            ekf->p[l][j] = ekf->p[j][l];
        }
    }
}

/** Measurement update, Eqs. 7-10; without mag the yaw row of H is dropped. */
static void correct(ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3]) {
    imu_real z[N], nu;
    int i;
    /* Eq. 7 with the a-priori roll and pitch for the magnetometer's de-rotation */
    measure(ekf, gyr, acc, mag, ekf->x[IMU_EKF6_ROLL], ekf->x[IMU_EKF6_PITCH], z);
    for (i = 0; i < N; i++) {
        if (i == IMU_EKF6_YAW && mag == NULL) {
            continue;
        }
        nu = z[i] - ekf->x[i];
        if (i == IMU_EKF6_ROLL || i == IMU_EKF6_YAW) {
            /* the report's "check statements" at +-pi: the shorter way round */
            nu = imu_ekf6_wrap_pi(nu);
        }
        correct_one(ekf, i, nu);
    }
}

uint32_t imu_ekf6_update(ImuEkf6 *ekf, const imu_real gyr[3], const imu_real acc[3], const imu_real mag[3],
                         imu_real dt_s) {
    uint32_t status;
    if (!all_finite(gyr, 3) || !all_finite(acc, 3)) {
        return IMU_EKF6_BAD_INPUT;
    }
    if (!ekf->initialised) {
        return imu_ekf6_initialise(ekf, gyr, acc, mag);
    }
    if (!(dt_s > RC(0.0)) || !isfinite(dt_s)) {
        return IMU_EKF6_BAD_DT;
    }
    if (mag != NULL && !all_finite(mag, 3)) {
        mag = NULL;
    }
    status = predict(ekf, dt_s);
    correct(ekf, gyr, acc, mag);
    state_changed(ekf);
    if (R_FABS(ekf->x[IMU_EKF6_PITCH]) > HALF_PI_R - ekf->settings.gimbal_margin_rad) {
        status |= IMU_EKF6_NEAR_GIMBAL_LOCK;
    }
    return status | (mag == NULL ? IMU_EKF6_NO_MAG : IMU_EKF6_OK);
}

size_t imu_ekf6_run(ImuEkf6 *ekf, size_t n, const imu_real *gyr, const imu_real *acc, const imu_real *mag,
                    const imu_real *dt_s, imu_real *quat_out, uint32_t *status_out) {
    size_t k, rejected = 0;
    uint32_t status;
    for (k = 0; k < n; k++) {
        status = imu_ekf6_update(ekf, gyr + 3 * k, acc + 3 * k, mag != NULL ? mag + 3 * k : NULL, dt_s[k]);
        rejected += (status & IMU_EKF6_REJECTED) != 0u;
        imu_ekf6_get_quaternion(ekf, quat_out + 4 * k);
        if (status_out != NULL) {
            status_out[k] = status;
        }
    }
    return rejected;
}

/** n copies of NaN, or of the values, depending on initialisation. */
static void copy_or_nan(const ImuEkf6 *ekf, const imu_real *from, imu_real *to, int n) {
    int i;
    for (i = 0; i < n; i++) {
        to[i] = ekf->initialised ? from[i] : (imu_real)NAN;
    }
}

void imu_ekf6_get_euler(const ImuEkf6 *ekf, imu_real euler_rad[3]) { copy_or_nan(ekf, ekf->x, euler_rad, 3); }

void imu_ekf6_get_state(const ImuEkf6 *ekf, imu_real x[N]) { copy_or_nan(ekf, ekf->x, x, N); }

void imu_ekf6_get_quaternion(const ImuEkf6 *ekf, imu_real q[4]) { copy_or_nan(ekf, ekf->quat, q, 4); }

void imu_ekf6_get_covariance(const ImuEkf6 *ekf, imu_real cov[N * N]) {
    int i, j;
    for (i = 0; i < N; i++) {
        for (j = 0; j < N; j++) {
            cov[N * i + j] = ekf->p[i][j];
        }
    }
}
