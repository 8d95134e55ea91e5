/* Calibration blob parsing and the counts -> SI conversion that feeds the on-board filter. */
#include "convert.h"

#include <math.h>
#include <string.h>

#include "imuarm/frame.h"

/* HMC58x3 gains, LSB/Ga, CRB code 0..7 (data sheets; the same tables as imuarm.chips). */
static const double gain_5843[8] = {1620.0, 1300.0, 970.0, 780.0, 530.0, 460.0, 390.0, 280.0};
static const double gain_5883l[8] = {1370.0, 1090.0, 820.0, 660.0, 440.0, 390.0, 330.0, 230.0};

typedef char float_is_32_bits[sizeof(float) == 4u ? 1 : -1];

static void set_identity(double m[3][3])
{
    int i, j;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            m[i][j] = i == j ? 1.0 : 0.0;
        }
    }
}

void imu_calib_nominal(ImuCalib *cal, ImuHmcPart part, uint8_t mag_gain)
{
    const double *g = part == IMU_HMC5843 ? gain_5843 : gain_5883l;
    memset(cal, 0, sizeof *cal);
    cal->acc_scale = IMU_ACC_M_S2_PER_LSB;
    cal->gyr_scale = IMU_GYR_RAD_S_PER_LSB;
    cal->mag_scale = IMU_UT_PER_GAUSS / g[mag_gain & 7u];
    set_identity(cal->acc_kinv);
    set_identity(cal->gyr_kinv);
    set_identity(cal->mag_corr);
    cal->mag_part = (uint8_t)part;
    cal->mag_gain = mag_gain;
}

int imu_mat3_inverse(double m[3][3], double inv[3][3])
{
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

static uint16_t get_u16(const uint8_t *b)
{
    return (uint16_t)((uint16_t)b[0] | ((uint16_t)b[1] << 8));
}

static uint32_t get_u32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

/* Reads consecutive float32 LE values of the payload; `bad` is set by a non-finite one. */
typedef struct {
    const uint8_t *p;
    int bad;
} FloatReader;

static double next_f32(FloatReader *r)
{
    uint32_t u = get_u32(r->p);
    float f;
    memcpy(&f, &u, sizeof f);
    r->p += 4;
    if (!isfinite(f)) {
        r->bad = 1;
    }
    return (double)f;
}

static void next_vec(FloatReader *r, double *v, int n)
{
    int i;
    for (i = 0; i < n; i++) {
        v[i] = next_f32(r);
    }
}

static void next_mat(FloatReader *r, double m[3][3])
{
    next_vec(r, m[0], 3);
    next_vec(r, m[1], 3);
    next_vec(r, m[2], 3);
}

/* One triad block: scale, bias, K, tempco, t_ref (K is inverted here, once). */
static int read_triad(FloatReader *r, double *scale, double bias[3], double kinv[3][3], double tempco[3],
                      double *tref)
{
    double k[3][3];
    *scale = next_f32(r);
    next_vec(r, bias, 3);
    next_mat(r, k);
    next_vec(r, tempco, 3);
    *tref = next_f32(r);
    return !r->bad && *scale > 0.0 && imu_mat3_inverse(k, kinv);
}

static int read_mag(FloatReader *r, ImuCalib *cal)
{
    double k[3][3], kinv[3][3], rot[3][3], field_dip[2];
    int i, j;
    cal->mag_scale = next_f32(r);
    next_vec(r, cal->mag_hard_ut, 3);
    next_mat(r, k);
    next_mat(r, rot);
    next_vec(r, field_dip, 2);
    if (r->bad || !(cal->mag_scale > 0.0) || !imu_mat3_inverse(k, kinv)) {
        return 0;
    }
    /* field in the accelerometer frame: R K^-1 (m - h) */
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            cal->mag_corr[i][j] = rot[i][0] * kinv[0][j] + rot[i][1] * kinv[1][j] + rot[i][2] * kinv[2][j];
        }
    }
    return 1;
}

/* Header checks: magic, version, length against flags and store, CRC, device. */
static ImuCalibResult check_header(const uint8_t *blob, size_t len, uint32_t device_id, size_t *payload_len)
{
    uint8_t flags;
    size_t n, expected;
    uint32_t dev;
    if (len < IMU_CALIB_HEADER_LEN + 2u || memcmp(blob, "IMCL", 4u) != 0) {
        return IMU_CALIB_EMPTY;
    }
    if (blob[4] != IMU_CALIB_VERSION) {
        return IMU_CALIB_BAD_VERSION;
    }
    flags = blob[5];
    n = get_u16(&blob[6]);
    expected = 4u * (IMU_CALIB_ACC_FLOATS + IMU_CALIB_GYR_FLOATS + ((flags & IMU_CALIB_FLAG_MAG) ? IMU_CALIB_MAG_FLOATS : 0u) +
                     ((flags & IMU_CALIB_FLAG_NOISE) ? IMU_CALIB_NOISE_FLOATS : 0u));
    if (n != expected || IMU_CALIB_HEADER_LEN + n + 2u > len) {
        return IMU_CALIB_BAD_LENGTH;
    }
    if (imu_crc16_ccitt(blob, IMU_CALIB_HEADER_LEN + n, IMU_CRC16_INIT) != get_u16(&blob[IMU_CALIB_HEADER_LEN + n])) {
        return IMU_CALIB_BAD_CRC;
    }
    dev = get_u32(&blob[8]);
    if (dev != IMU_CALIB_NO_DEVICE && dev != device_id) {
        return IMU_CALIB_OTHER_DEVICE;
    }
    *payload_len = n;
    return IMU_CALIB_OK;
}

ImuCalibResult imu_calib_parse(ImuCalib *cal, const uint8_t *blob, size_t len, uint32_t device_id,
                               ImuHmcPart part, uint8_t mag_gain)
{
    ImuCalib c;
    FloatReader r;
    size_t n = 0u;
    ImuCalibResult res = check_header(blob, len, device_id, &n);
    imu_calib_nominal(cal, part, mag_gain);
    if (res != IMU_CALIB_OK) {
        return res;
    }
    c = *cal;
    r.p = &blob[IMU_CALIB_HEADER_LEN];
    r.bad = 0;
    if (!read_triad(&r, &c.acc_scale, c.acc_bias, c.acc_kinv, c.acc_tempco, &c.acc_tref_c) ||
        !read_triad(&r, &c.gyr_scale, c.gyr_bias, c.gyr_kinv, c.gyr_tempco, &c.gyr_tref_c)) {
        return IMU_CALIB_BAD_VALUES;
    }
    next_mat(&r, c.gyr_gsens);
    if (r.bad) {
        return IMU_CALIB_BAD_VALUES;
    }
    /* the magnetometer block counts only for the part and gain it was made with */
    if ((blob[5] & IMU_CALIB_FLAG_MAG) && blob[13] == (uint8_t)part && blob[14] == mag_gain) {
        if (!read_mag(&r, &c)) {
            return IMU_CALIB_BAD_VALUES;
        }
        c.mag_valid = 1;
    }
    c.valid = 1;
    *cal = c;
    return IMU_CALIB_OK;
}

/* out = M v, summed left to right (the order the host's twin of this code uses). */
static void mat_vec(const double m[3][3], const double v[3], double out[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        out[i] = m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
    }
}

void imu_calib_apply(const ImuCalib *cal, const int16_t acc_c[3], const int16_t gyr_c[3], const int16_t *mag_c,
                     int16_t temp_c, double acc[3], double gyr[3], double mag[3])
{
    int i;
    if (!cal->valid) {
        for (i = 0; i < 3; i++) {
            acc[i] = (double)acc_c[i] * cal->acc_scale;
            gyr[i] = (double)gyr_c[i] * cal->gyr_scale;
            if (mag_c != NULL) {
                mag[i] = (double)mag_c[i] * cal->mag_scale;
            }
        }
        return;
    }
    {
        /* T = 35 degC + (TEMP_OUT + 13200) / 280 */
        double t_c = 35.0 + ((double)temp_c + 13200.0) / 280.0, am[3], gm[3], ga[3], mm[3];
        for (i = 0; i < 3; i++) {
            am[i] = cal->acc_scale * (double)acc_c[i] - cal->acc_bias[i] - cal->acc_tempco[i] * (t_c - cal->acc_tref_c);
        }
        mat_vec(cal->acc_kinv, am, acc);
        mat_vec(cal->gyr_gsens, acc, ga);
        for (i = 0; i < 3; i++) {
            gm[i] = cal->gyr_scale * (double)gyr_c[i] - cal->gyr_bias[i] - cal->gyr_tempco[i] * (t_c - cal->gyr_tref_c) -
                    ga[i];
        }
        mat_vec(cal->gyr_kinv, gm, gyr);
        if (mag_c != NULL) {
            for (i = 0; i < 3; i++) {
                mm[i] = cal->mag_scale * (double)mag_c[i] - cal->mag_hard_ut[i]; /* nominal block: h = 0, R K^-1 = I */
            }
            mat_vec(cal->mag_corr, mm, mag);
        }
    }
}
