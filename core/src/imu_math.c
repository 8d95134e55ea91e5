/* atan2, asin, sin, cos, exp from + - * / and sqrt only, so that host and MCU give the same bits (imu_math.h).
 *
 * Each function is range reduction + a truncated Taylor series. The reductions are written so that their
 * rounding errors are either zero (Sterbenz's lemma: a - b is exact for b/2 <= a <= 2b; products of a short
 * constant and a small integer are exact) or carried along as a low-order part (Fast2Sum: for |a| >= |b|,
 * s = a + b and e = (a - s) + b give a + b = s + e exactly). The constants are the doubles nearest the values,
 * computed with mpmath at 300 bits; a "hi, lo" pair is hi = round(v), lo = round(v - hi).
 * The series are truncated where the first term left out is far below 2^-53 of the result (bound at each series).
 */
#include "imuarm/imu_math.h"

#include <math.h> /* sqrt only: correctly rounded by IEEE 754, on both targets */
#include <stdint.h>
#include <string.h>

/* pi/2 and pi as hi + lo */
#define PIO2_HI 0x1.921fb54442d18p+0
#define PIO2_LO 0x1.1a62633145c07p-54
#define PI_HI 0x1.921fb54442d18p+1
#define PI_LO 0x1.1a62633145c07p-53

/* atan(k/16), k = 0..16, as hi, lo. */
static const double atan_k16[17][2] = {
    {0x0.0p+0, 0x0.0p+0},
    {0x1.ff55bb72cfdeap-5, -0x1.c934d86d23f1dp-60},
    {0x1.fd5ba9aac2f6ep-4, -0x1.cd37686760c17p-59},
    {0x1.7b97b4bce5b02p-3, 0x1.347b0b4f881cap-58},
    {0x1.f5b75f92c80ddp-3, 0x1.8ab6e3cf7afbdp-57},
    {0x1.362773707ebccp-2, -0x1.963a544b672d8p-57},
    {0x1.6f61941e4def1p-2, -0x1.c63aae6f6e918p-56},
    {0x1.a64eec3cc23fdp-2, -0x1.24dec1b50b7ffp-56},
    {0x1.dac670561bb4fp-2, 0x1.a2b7f222f65e2p-56},
    {0x1.0657e94db30d0p-1, -0x1.d5b495f6349e6p-56},
    {0x1.1e00babdefeb4p-1, -0x1.928df287a668fp-58},
    {0x1.345f01cce37bbp-1, 0x1.1021137c71102p-55},
    {0x1.4978fa3269ee1p-1, 0x1.2419a87f2a458p-56},
    {0x1.5d58987169b18p-1, 0x1.0028e4bc5e7cap-57},
    {0x1.700a7c5784634p-1, -0x1.8c34d25aadef6p-56},
    {0x1.819d0b7158a4dp-1, -0x1.bf76229d3b917p-56},
    {0x1.921fb54442d18p-1, 0x1.1a62633145c07p-55},
};

/* pi/2 in three parts of 33, 33 and 53 bits (Cody-Waite): n * PIO2_1 and n * PIO2_2 are exact for |n| < 2^20. */
#define PIO2_1 0x1.921fb544p+0
#define PIO2_2 0x1.0b4611a6p-34
#define PIO2_3 0x1.3198a2e037073p-69
#define TWO_OVER_PI 0x1.45f306dc9c883p-1

/* ln 2 as a 32-bit part (k * LN2_HI exact for |k| < 2^21) and the rest. */
#define LN2_HI 0x1.62e42feep-1
#define LN2_LO 0x1.a39ef35793c76p-33
#define INV_LN2 0x1.71547652b82fep+0

/* Adding and subtracting 1.5 * 2^52 rounds a double of magnitude below 2^51 to the nearest integer (ties to
 * even): the sum has no bits below 1. */
#define ROUND_MAGIC 0x1.8p52

static int sign_bit(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return (int)(u >> 63);
}

/* 2^k, exactly, for -1022 <= k <= 1023 (the exponent field of a normal double). */
static double pow2(int k) {
    uint64_t u = (uint64_t)(k + 1023) << 52;
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

/* a b = p + e exactly (Dekker's product with Veltkamp's split, no FMA needed), for |a|, |b| < 2^995 and products
 * far from underflow. */
static double two_prod(double a, double b, double *e) {
    double p = a * b, ca = 134217729.0 * a, cb = 134217729.0 * b; /* 2^27 + 1 */
    double ah = ca - (ca - a), al = a - ah, bh = cb - (cb - b), bl = b - bh;
    *e = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
    return p;
}

/* ---- atan2 and asin ------------------------------------------------------------------------------------- */

/* atan(r) = hi + lo for 0 <= r <= 1, |lo| < ulp(hi).
 * atan r = atan c + atan t, t = (r - c) / (1 + r c), c = k/16 the nearest sixteenth, so |t| <= 1/32; below 3/64,
 * c = 0 and t = r: there |t| would be as large as the result, and t's rounding would count in full. */
static void atan_unit(double r, double *hi, double *lo) {
    int k = r < 0.046875 ? 0 : (int)(r * 16.0 + 0.5);
    double c = (double)k * 0.0625;
    double n = r - c;                                  /* exact: Sterbenz (c/2 <= r <= 2c) for k >= 1 */
    double p = r * c, d = 1.0 + p, ed = (1.0 - d) + p; /* d + ed = 1 + p exactly (Fast2Sum, p <= 1) */
    double q = n / d, t = q - q * (ed / d);            /* n / (d + ed) = q (1 - ed/d) to first order */
    double t2 = t * t;
    /* atan t = t - t^3/3 + t^5/5 - ... + t^13/13; the first term left out, t^15/15, is below 2^-65 t (|t| < 3/64) */
    double corr =
        t *
        (t2 * (-1.0 / 3.0 + t2 * (1.0 / 5.0 + t2 * (-1.0 / 7.0 + t2 * (1.0 / 9.0 + t2 * (-1.0 / 11.0 + t2 / 13.0))))));
    double s = atan_k16[k][0] + t, e = (atan_k16[k][0] - s) + t; /* Fast2Sum: |atan(k/16)| >= |t| for k >= 1 */
    *hi = s;
    *lo = e + (atan_k16[k][1] + corr);
}

/* (hi, lo) = (c_hi + c_lo) - (hi + lo), for |c_hi| >= |hi|: the difference of the high parts exactly (Fast2Sum). */
static void sub_from(double c_hi, double c_lo, double *hi, double *lo) {
    double s = c_hi - *hi, e = (c_hi - s) - *hi;
    *lo = (c_lo - *lo) + e;
    *hi = s;
}

/* |y| / |x| = r + r_lo (|x| >= |y| > 0): the quotient's rounding error from the exact remainder |y| - r |x| (Sterbenz
 * and two_prod make it exact). Where the operands are so large or small that the product could overflow or
 * underflow, r_lo = 0 (the result is then off by the quotient's rounding, up to half an ulp more). */
static double quotient(double ay, double ax, double *r_lo) {
    double r = ay / ax, e, p;
    *r_lo = 0.0;
    if (ax < 0x1p450 && ay > 0x1p-450) {
        p = two_prod(r, ax, &e);
        *r_lo = ((ay - p) - e) / ax;
    }
    return r;
}

/* atan2 as hi + lo for finite ay >= 0, ax >= 0 not both 0, then pi minus that when x_neg. */
static void atan2_hilo(double ay, double ax, int x_neg, double *hi, double *lo) {
    double r, r_lo;
    if (ay <= ax) {
        r = quotient(ay, ax, &r_lo);
        atan_unit(r, hi, lo);        /* first octant: atan(|y| / |x|) */
        *lo += r_lo / (1.0 + r * r); /* atan(r + r_lo) = atan r + r_lo / (1 + r^2) to first order */
    } else {
        r = quotient(ax, ay, &r_lo);
        atan_unit(r, hi, lo); /* second: pi/2 - atan(|x| / |y|) */
        *lo += r_lo / (1.0 + r * r);
        sub_from(PIO2_HI, PIO2_LO, hi, lo);
    }
    if (x_neg) sub_from(PI_HI, PI_LO, hi, lo); /* left half plane: pi - angle */
}

double imu_math_atan2(double y, double x) {
    double ax = fabs(x), ay = fabs(y), hi, lo, a;
    int x_neg = sign_bit(x), y_neg = sign_bit(y);
    if (x != x || y != y) return x + y; /* NaN */
    if (ay == 0.0) {
        a = x_neg ? PI_HI : 0.0; /* atan2(+-0, x): +-0 for x = +0 or x > 0, +-pi for x = -0 or x < 0 */
        return y_neg ? -a : a;
    }
    if (ay == INFINITY || ax == INFINITY) {
        /* the angle of a point at infinity: pi/4 when both are, else 0 or pi/2 */
        hi = ay != INFINITY ? 0.0 : (ax == INFINITY ? 0.5 * PIO2_HI : PIO2_HI);
        lo = ay != INFINITY ? 0.0 : (ax == INFINITY ? 0.5 * PIO2_LO : PIO2_LO);
        if (x_neg) sub_from(PI_HI, PI_LO, &hi, &lo);
    } else {
        atan2_hilo(ay, ax, x_neg, &hi, &lo);
    }
    a = hi + lo;
    return y_neg ? -a : a;
}

/* asin x = atan2(x, c), c = sqrt(1 - x^2). 1 - x^2 = s + s_lo is formed exactly: for |x| < 1/2 as 1 - x x with the
 * product's and the difference's errors kept, for |x| >= 1/2 as (1 - |x|)(1 + |x|), where 1 - |x| is exact
 * (Sterbenz) and so is the error of 1 + |x| (Fast2Sum). c = sqrt(s) + c_lo, c_lo = (s + s_lo - c^2) / (2c), and
 * atan2(x, c + c_lo) = atan2(x, c) - x c_lo / (x^2 + c^2), with x^2 + c^2 = 1. */
double imu_math_asin(double x) {
    double ax = fabs(x), s, s_lo, c, cc, e, c_lo, hi, lo, a;
    if (!(ax <= 1.0)) return (x - x) / (x - x); /* NaN, also for a NaN x */
    if (ax == 0.0) return x;                    /* +-0 */
    if (ax < 0.5) {
        double px = two_prod(ax, ax, &e);
        s = 1.0 - px;
        s_lo = ((1.0 - s) - px) - e;
    } else {
        double u = 1.0 - ax, v = 1.0 + ax, ev = (1.0 - v) + ax;
        s = two_prod(u, v, &e);
        s_lo = e + u * ev;
    }
    if (s == 0.0) {
        hi = PIO2_HI; /* |x| = 1 */
        lo = PIO2_LO;
    } else {
        c = sqrt(s);
        cc = two_prod(c, c, &e);
        c_lo = ((s - cc) + (s_lo - e)) / (2.0 * c);
        atan2_hilo(ax, c, 0, &hi, &lo);
        lo -= ax * c_lo;
    }
    a = hi + lo;
    return x < 0.0 ? -a : a;
}

/* ---- sin and cos ------------------------------------------------------------------------------------------ */

/* sin(r + r_lo) for |r| <= pi/4, |r_lo| <= ulp(r): r - r^3/3! + ... + r^17/17! (the first term left out,
 * r^19/19!, is below 2^-62 r), plus r_lo cos r with cos r = 1 - r^2/2 (the rest is below 2^-6 of r_lo). */
static double sin_poly(double r, double r_lo) {
    double z = r * r;
    double p = 1.0 / 120.0 +
               z * (-1.0 / 5040.0 +
                    z * (1.0 / 362880.0 +
                         z * (-1.0 / 39916800.0 + z * (1.0 / 6227020800.0 +
                                                       z * (-1.0 / 1307674368000.0 + z * (1.0 / 355687428096000.0))))));
    return r + (r_lo * (1.0 - 0.5 * z) + r * (z * (-1.0 / 6.0 + z * p)));
}

/* cos(r + r_lo) for |r| <= pi/4: 1 - r^2/2 + r^4/4! - ... + r^16/16! (the first term left out, r^18/18!, is below
 * 2^-58), minus r_lo sin r with sin r = r. 1 - r^2/2 is summed as w + ((1 - w) - r^2/2), w = 1 - r^2/2 rounded:
 * the second part is its rounding error. */
static double cos_poly(double r, double r_lo) {
    double z = r * r, hz = 0.5 * z, w = 1.0 - hz;
    double p = 1.0 / 24.0 +
               z * (-1.0 / 720.0 +
                    z * (1.0 / 40320.0 +
                         z * (-1.0 / 3628800.0 +
                              z * (1.0 / 479001600.0 + z * (-1.0 / 87178291200.0 + z * (1.0 / 20922789888000.0))))));
    return w + (((1.0 - w) - hz) + (z * z * p - r * r_lo));
}

/* x = n pi/2 + r + r_lo, |r| <= pi/4 (a little more from rounding n), by Cody-Waite; returns n mod 4.
 * For |x| <= 2^19, |n| < 2^20, so n PIO2_1 and n PIO2_2 are exact, x - n PIO2_1 is exact (Sterbenz), and the
 * rounding of the next difference is kept (Fast2Sum). */
static int reduce_pio2(double x, double *r, double *r_lo) {
    double fn = (x * TWO_OVER_PI + ROUND_MAGIC) - ROUND_MAGIC;
    double a = x - fn * PIO2_1, b = fn * PIO2_2, r1 = a - b, e1 = ((a - r1) - b) - fn * PIO2_3;
    long n = (long)fn;
    *r = r1 + e1;
    *r_lo = (r1 - *r) + e1;
    return (int)(n & 3L);
}

double imu_math_sin(double x) {
    double r, r_lo;
    if (!(fabs(x) <= IMU_MATH_TRIG_MAX)) return (x - x) / (x - x); /* NaN (x infinite, NaN or too large) */
    if (x == 0.0) return x; /* keeps the sign of -0, which r + r * (...) would not */
    switch (reduce_pio2(x, &r, &r_lo)) {
        case 0: return sin_poly(r, r_lo);
        case 1: return cos_poly(r, r_lo);
        case 2: return -sin_poly(r, r_lo);
        default: return -cos_poly(r, r_lo);
    }
}

double imu_math_cos(double x) {
    double r, r_lo;
    if (!(fabs(x) <= IMU_MATH_TRIG_MAX)) return (x - x) / (x - x);
    switch (reduce_pio2(x, &r, &r_lo)) {
        case 0: return cos_poly(r, r_lo);
        case 1: return -sin_poly(r, r_lo);
        case 2: return -cos_poly(r, r_lo);
        default: return sin_poly(r, r_lo);
    }
}

/* ---- exp ---------------------------------------------------------------------------------------------------- */

/* e^r for |r| <= ln2/2 (+ rounding): 1 + r + r^2/2! + ... + r^13/13!; the left-out r^14/14! is below 2^-57. */
static double exp_poly(double r) {
    double p =
        1.0 / 6.0 +
        r * (1.0 / 24.0 +
             r * (1.0 / 120.0 +
                  r * (1.0 / 720.0 +
                       r * (1.0 / 5040.0 +
                            r * (1.0 / 40320.0 + r * (1.0 / 362880.0 + r * (1.0 / 3628800.0 +
                                                                            r * (1.0 / 39916800.0 +
                                                                                 r * (1.0 / 479001600.0 +
                                                                                      r * (1.0 / 6227020800.0))))))))));
    return 1.0 + (r + r * r * (0.5 + r * p));
}

/* e^x = 2^k e^r, x = k ln2 + r, k = round(x / ln2): |k| <= 1075, so k LN2_HI is exact and x - k LN2_HI too. */
double imu_math_exp(double x) {
    double fk, r, y;
    int k;
    if (x != x) return x + x;
    if (x > 709.782712893384) return INFINITY; /* above ln(DBL_MAX) */
    if (x < -745.1332191019412) return 0.0;    /* below ln of half the least subnormal: rounds to 0 */
    fk = (x * INV_LN2 + ROUND_MAGIC) - ROUND_MAGIC;
    k = (int)fk;
    r = (x - fk * LN2_HI) - fk * LN2_LO;
    y = exp_poly(r);
    /* scale in steps that keep every factor a normal power of two: one rounding at most (in the last step) */
    if (k > 1000) return y * pow2(1000) * pow2(k - 1000);
    if (k < -1000) return y * pow2(-1000) * pow2(k + 1000);
    return y * pow2(k);
}
