/* The firmware's calibration: the blob parsed into the core's ImuCal (or the nominal one); imu_cal_apply converts. */
#include "calblob.h"

#include <math.h>
#include <string.h>

#include "imuarm/chips.h"
#include "imuarm/frame.h"

typedef char float_is_32_bits[sizeof(float) == 4u ? 1 : -1];

static void set_identity(double m[3][3]) {
    int i, j;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            m[i][j] = i == j ? 1.0 : 0.0;
        }
    }
}

void imu_calblob_nominal(ImuCal *cal, ImuHmcPart part, uint8_t mag_gain) {
    static const double gain_5843[8] = IMU_HMC5843_GAIN_LSB_PER_GA;
    static const double gain_5883l[8] = IMU_HMC5883L_GAIN_LSB_PER_GA;
    const double *g = part == IMU_HMC5843 ? gain_5843 : gain_5883l;
    memset(cal, 0, sizeof *cal);
    cal->acc.scale = IMU_ACC_M_S2_PER_LSB;
    cal->gyr.scale = IMU_GYR_RAD_S_PER_LSB;
    set_identity(cal->acc.correction);
    set_identity(cal->gyr.correction);
    /* a magnetometer part always: the nominal one until a blob brings a block for this part and gain */
    cal->has_mag = 1;
    cal->mag.scale = IMU_UT_PER_GAUSS / g[mag_gain & 7u];
    set_identity(cal->mag.correction);
}

/* 3x3 inverse by the adjugate (m is not changed; not const because C99 cannot pass double[3][3] as const); 0 when
 * singular or not finite. */
static int mat3_inverse(double m[3][3], double inv[3][3]) {
    /* inverse = adjugate / determinant, cofactors of the first row reused for the determinant */
    double c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    double c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    double c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    if (!(fabs(det) > 1e-12) || !isfinite(det)) {
        return 0;
    }
    inv[0][0] = c00 / det;
    inv[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det;
    inv[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det;
    inv[1][0] = c01 / det;
    inv[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
    inv[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det;
    inv[2][0] = c02 / det;
    inv[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det;
    inv[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
    return 1;
}

static uint16_t get_u16(const uint8_t *b) { return (uint16_t)((uint16_t)b[0] | ((uint16_t)b[1] << 8)); }

static uint32_t get_u32(const uint8_t *b) {
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

/* Reads consecutive float32 LE values of the payload; `bad` is set by a non-finite one. */
typedef struct {
    const uint8_t *p;
    int bad;
} FloatReader;

static double next_f32(FloatReader *r) {
    uint32_t u = get_u32(r->p);
    float f;
    memcpy(&f, &u, sizeof f);
    r->p += 4;
    if (!isfinite(f)) {
        r->bad = 1;
    }
    return (double)f;
}

static void next_vec(FloatReader *r, double *v, int n) {
    int i;
    for (i = 0; i < n; i++) {
        v[i] = next_f32(r);
    }
}

static void next_mat(FloatReader *r, double m[3][3]) {
    next_vec(r, m[0], 3);
    next_vec(r, m[1], 3);
    next_vec(r, m[2], 3);
}

/* One triad block: scale, bias, K, tempco, t_ref (K is inverted here, once: correction = K^-1). */
static int read_triad(FloatReader *r, ImuCalInertial *t) {
    double k[3][3];
    t->scale = next_f32(r);
    next_vec(r, t->bias, 3);
    next_mat(r, k);
    next_vec(r, t->tempco, 3);
    t->t_ref_c = next_f32(r);
    return !r->bad && t->scale > 0.0 && mat3_inverse(k, t->correction);
}

static int read_mag(FloatReader *r, ImuCalMagnetometer *mag) {
    double k[3][3], kinv[3][3], rot[3][3], field_dip[2];
    int i, j;
    mag->scale = next_f32(r);
    next_vec(r, mag->hard_iron_ut, 3);
    next_mat(r, k);
    next_mat(r, rot);
    next_vec(r, field_dip, 2);
    if (r->bad || !(mag->scale > 0.0) || !mat3_inverse(k, kinv)) {
        return 0;
    }
    /* field in the accelerometer frame: R K^-1 (m - h), so correction = R K^-1 */
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            mag->correction[i][j] = rot[i][0] * kinv[0][j] + rot[i][1] * kinv[1][j] + rot[i][2] * kinv[2][j];
        }
    }
    return 1;
}

/* Header checks: magic, version, length against flags and store, CRC, device. */
static ImuCalBlobResult check_header(const uint8_t *blob, size_t len, uint32_t device_id, size_t *payload_len) {
    uint8_t flags;
    size_t n, expected;
    uint32_t dev;
    if (len < IMU_CALBLOB_HEADER_LEN + 2u || memcmp(blob, "IMCL", 4u) != 0) {
        return IMU_CALBLOB_EMPTY;
    }
    if (blob[4] != IMU_CALBLOB_VERSION) {
        return IMU_CALBLOB_BAD_VERSION;
    }
    flags = blob[5];
    n = get_u16(&blob[6]);
    expected = 4u * (IMU_CALBLOB_ACC_FLOATS + IMU_CALBLOB_GYR_FLOATS +
                     ((flags & IMU_CALBLOB_FLAG_MAG) ? IMU_CALBLOB_MAG_FLOATS : 0u) +
                     ((flags & IMU_CALBLOB_FLAG_NOISE) ? IMU_CALBLOB_NOISE_FLOATS : 0u));
    if (n != expected || IMU_CALBLOB_HEADER_LEN + n + 2u > len) {
        return IMU_CALBLOB_BAD_LENGTH;
    }
    if (imu_crc16_ccitt(blob, IMU_CALBLOB_HEADER_LEN + n, IMU_CRC16_INIT) !=
        get_u16(&blob[IMU_CALBLOB_HEADER_LEN + n])) {
        return IMU_CALBLOB_BAD_CRC;
    }
    dev = get_u32(&blob[8]);
    if (dev != IMU_CALBLOB_NO_DEVICE && dev != device_id) {
        return IMU_CALBLOB_OTHER_DEVICE;
    }
    *payload_len = n;
    return IMU_CALBLOB_OK;
}

ImuCalBlobResult imu_calblob_parse(ImuCal *cal, const uint8_t *blob, size_t len, uint32_t device_id, ImuHmcPart part,
                                   uint8_t mag_gain) {
    ImuCal c;
    FloatReader r;
    size_t n = 0u;
    ImuCalBlobResult res = check_header(blob, len, device_id, &n);
    imu_calblob_nominal(cal, part, mag_gain);
    if (res != IMU_CALBLOB_OK) {
        return res;
    }
    c = *cal;
    r.p = &blob[IMU_CALBLOB_HEADER_LEN];
    r.bad = 0;
    if (!read_triad(&r, &c.acc) || !read_triad(&r, &c.gyr)) {
        return IMU_CALBLOB_BAD_VALUES;
    }
    next_mat(&r, c.g_sensitivity);
    if (r.bad) {
        return IMU_CALBLOB_BAD_VALUES;
    }
    /* the magnetometer block counts only for the part and gain it was made with */
    if ((blob[5] & IMU_CALBLOB_FLAG_MAG) && blob[13] == (uint8_t)part && blob[14] == mag_gain) {
        if (!read_mag(&r, &c.mag)) {
            return IMU_CALBLOB_BAD_VALUES;
        }
    }
    *cal = c;
    return IMU_CALBLOB_OK;
}

void imu_calblob_counts_to_si(const ImuCal *cal, const int16_t acc_c[3], const int16_t gyr_c[3], const int16_t *mag_c,
                              int16_t temp_c, double acc[3], double gyr[3], double mag[3]) {
    double a[3], g[3], m[3], t = (double)temp_c; /* every int16 is exact in a double */
    int i;
    for (i = 0; i < 3; i++) {
        a[i] = (double)acc_c[i];
        g[i] = (double)gyr_c[i];
        m[i] = mag_c != NULL ? (double)mag_c[i] : 0.0;
    }
    /* cal->has_mag is always 1 here (imu_calblob_nominal), so IMU_CAL_NO_MAG cannot come back */
    (void)imu_cal_apply(cal, a, g, mag_c != NULL ? m : NULL, &t, IMU_CAL_SENSOR_FRAME, acc, gyr, mag);
}
