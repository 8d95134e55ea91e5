/* imu_math.c against long double libm (64-bit mantissa on x86-64: 2^-11 ulp of a double) and C99 Annex F. */
#include <float.h>
#include <math.h>
#include <stdio.h>

#include "check.h"
#include "imuarm/imu_math.h"

/* Largest error allowed, in ulps of the double result; what the functions reach is printed (see docs/firmware.md). */
#define MAX_ULP 1.0
#define N_RANDOM 200000

static unsigned long long rng_state = 0x9E3779B97F4A7C15ull;

/* uniform in [0, 1), 53 bits (splitmix64: seeded, the same sequence on every run) */
static double uniform(void) {
    unsigned long long z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (double)(z >> 11) * 0x1p-53;
}

static double between(double lo, double hi) { return lo + (hi - lo) * uniform(); }

/* a number of random sign and magnitude 2^[lo, hi) */
static double log_uniform(int lo, int hi) {
    double v = ldexp(1.0 + uniform(), (int)floor(between((double)lo, (double)hi)));
    return uniform() < 0.5 ? -v : v;
}

/* |got - exact| in ulps of the double nearest exact */
static double ulp_error(double got, long double exact) {
    long double ulp;
    if (exact == 0.0L) return got == 0.0 ? 0.0 : 1e9;
    ulp = ldexpl(1.0L, ilogbl(exact) - (DBL_MANT_DIG - 1));
    if (ulp < 0x1p-1074L) ulp = 0x1p-1074L; /* subnormal results: the ulp is the least subnormal */
    return (double)(fabsl((long double)got - exact) / ulp);
}

typedef struct {
    const char *name;
    double worst, worst_at, worst_at2;
    long n, differ_from_libm;
} Stats;

static void record(Stats *s, double got, long double exact, double libm, double at, double at2) {
    double e = ulp_error(got, exact);
    if (!(e <= s->worst)) {
        s->worst = e;
        s->worst_at = at;
        s->worst_at2 = at2;
    }
    s->n++;
    s->differ_from_libm += got != libm;
}

static void report(const Stats *s) {
    printf("  %-6s %ld inputs: max error %.3f ulp (at %a, %a); differs from this libm's double in %ld\n", s->name, s->n,
           s->worst, s->worst_at, s->worst_at2, s->differ_from_libm);
    CHECK(s->worst < MAX_ULP);
}

static void atan2_is_within_an_ulp(void) {
    Stats s = {"atan2", 0.0, 0.0, 0.0, 0, 0};
    long i;
    for (i = 0; i < N_RANDOM; i++) {
        double y, x;
        switch (i % 4) {
            case 0: y = between(-1.0, 1.0), x = between(-1.0, 1.0); break;       /* all angles */
            case 1: y = log_uniform(-40, 40), x = log_uniform(-40, 40); break;   /* any ratio */
            case 2: x = log_uniform(-3, 3), y = x * between(-0.1, 0.1); break;   /* near the x axis (the heading) */
            default: x = between(-2.0, 2.0), y = x * between(0.99, 1.01); break; /* near the diagonal */
        }
        record(&s, imu_math_atan2(y, x), atan2l(y, x), atan2(y, x), y, x);
    }
    report(&s);
}

static void asin_is_within_an_ulp(void) {
    Stats s = {"asin", 0.0, 0.0, 0.0, 0, 0};
    long i;
    for (i = 0; i < N_RANDOM; i++) {
        double x;
        switch (i % 3) {
            case 0: x = between(-1.0, 1.0); break;
            case 1: x = (uniform() < 0.5 ? -1.0 : 1.0) * (1.0 - ldexp(uniform(), -(int)between(1.0, 50.0))); break;
            default: x = log_uniform(-60, -1); break;
        }
        record(&s, imu_math_asin(x), asinl(x), asin(x), x, 0.0);
    }
    report(&s);
}

static void sin_and_cos_are_within_an_ulp(void) {
    Stats ss = {"sin", 0.0, 0.0, 0.0, 0, 0}, sc = {"cos", 0.0, 0.0, 0.0, 0, 0};
    long i;
    for (i = 0; i < N_RANDOM; i++) {
        double x;
        switch (i % 4) {
            case 0: x = between(-0.7854, 0.7854); break; /* no reduction */
            case 1: x = between(-10.0, 10.0); break;
            case 2: x = between(-IMU_MATH_TRIG_MAX, IMU_MATH_TRIG_MAX); break;
            default: x = log_uniform(-30, 0); break;
        }
        record(&ss, imu_math_sin(x), sinl(x), sin(x), x, 0.0);
        record(&sc, imu_math_cos(x), cosl(x), cos(x), x, 0.0);
    }
    report(&ss);
    report(&sc);
}

static void exp_is_within_an_ulp(void) {
    Stats s = {"exp", 0.0, 0.0, 0.0, 0, 0};
    long i;
    for (i = 0; i < N_RANDOM; i++) {
        double x;
        switch (i % 3) {
            case 0: x = between(-1.0, 1.0); break;
            case 1: x = between(-708.0, 709.0); break;
            default: x = log_uniform(-40, -2); break; /* -dt/tau of the filter's low-pass gains */
        }
        record(&s, imu_math_exp(x), expl(x), exp(x), x, 0.0);
    }
    report(&s);
}

static int negative_zero(double v) { return v == 0.0 && signbit(v); }

static void special_values_are_those_of_c99_annex_f(void) {
    double pi = 3.141592653589793, inf = INFINITY, nan = NAN;
    CHECK(imu_math_atan2(0.0, 1.0) == 0.0 && !negative_zero(imu_math_atan2(0.0, 1.0)));
    CHECK(negative_zero(imu_math_atan2(-0.0, 1.0)) && negative_zero(imu_math_atan2(-0.0, 0.0)));
    CHECK(imu_math_atan2(0.0, -0.0) == pi && imu_math_atan2(-0.0, -1.0) == -pi);
    CHECK(imu_math_atan2(1.0, 0.0) == pi / 2 && imu_math_atan2(-1.0, -0.0) == -pi / 2);
    CHECK(imu_math_atan2(1.0, 1.0) == pi / 4 && imu_math_atan2(1.0, -1.0) == 3 * pi / 4);
    CHECK(imu_math_atan2(inf, inf) == pi / 4 && imu_math_atan2(-inf, -inf) == -3 * pi / 4);
    CHECK(imu_math_atan2(1.0, inf) == 0.0 && imu_math_atan2(1.0, -inf) == pi && imu_math_atan2(inf, 5.0) == pi / 2);
    CHECK(isnan(imu_math_atan2(nan, 1.0)) && isnan(imu_math_atan2(1.0, nan)));
    CHECK(imu_math_asin(1.0) == pi / 2 &&
          imu_math_asin(-1.0) == -pi / 2); /* the double nearest pi/2, from the table's pi/2 */
    CHECK(negative_zero(imu_math_asin(-0.0)) && isnan(imu_math_asin(1.0000000000000002)) && isnan(imu_math_asin(nan)));
    CHECK(imu_math_sin(0.0) == 0.0 && negative_zero(imu_math_sin(-0.0)) && imu_math_cos(0.0) == 1.0);
    CHECK(isnan(imu_math_sin(inf)) && isnan(imu_math_cos(-inf)) && isnan(imu_math_sin(nan)));
    CHECK(isnan(imu_math_cos(2.0 * IMU_MATH_TRIG_MAX)));
    CHECK(imu_math_exp(0.0) == 1.0 && imu_math_exp(-inf) == 0.0);
    CHECK(imu_math_exp(inf) == inf && imu_math_exp(710.0) == inf && isnan(imu_math_exp(nan)));
    CHECK(imu_math_exp(-745.0) == 0x1p-1074); /* e^-745 = 0.57 * 2^-1074: the least subnormal */
}

/* The identities the filter leans on, with expectations that need no libm: sin^2 + cos^2 = 1, asin(sin) = id. */
static void identities_hold_to_rounding(void) {
    long i;
    double worst_pyth = 0.0, worst_inv = 0.0;
    for (i = 0; i < 20000; i++) {
        double x = between(-1.5, 1.5), s = imu_math_sin(x), c = imu_math_cos(x);
        double p = fabs(s * s + c * c - 1.0), inv = fabs(imu_math_asin(s) - x);
        worst_pyth = p > worst_pyth ? p : worst_pyth;
        worst_inv = inv > worst_inv ? inv : worst_inv;
    }
    CHECK(worst_pyth <= 4.0 * DBL_EPSILON);
    CHECK(worst_inv <= 1e-15 / 0.07); /* asin's slope 1/cos(x) is at most 1/cos(1.5) = 14 */
}

int main(void) {
    check_run("atan2 is within an ulp", atan2_is_within_an_ulp);
    check_run("asin is within an ulp", asin_is_within_an_ulp);
    check_run("sin and cos are within an ulp", sin_and_cos_are_within_an_ulp);
    check_run("exp is within an ulp", exp_is_within_an_ulp);
    check_run("special values are those of C99 Annex F", special_values_are_those_of_c99_annex_f);
    check_run("identities hold to rounding", identities_hold_to_rounding);
    return check_summary();
}
