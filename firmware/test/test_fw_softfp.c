/* Tests of boards/mps2/softfp.c (the M3 image's double add/subtract and conversions) against the host's hardware:
 * every result bit for bit equal to what the host's IEEE 754 double +, - and int/float -> double casts give, on
 * seeded random operands and on the classes where a soft-float add goes wrong. On x86-64 the add and subtract run
 * as addsd/subsd with a fixed operand order, so that NaN results are compared to the bit too; elsewhere a NaN
 * result only has to be a quiet NaN. */
#include <float.h>
#include <inttypes.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "softfp.h"

#if defined(__x86_64__) && defined(__GNUC__)
#define HOST_NAN_EXACT 1 /* SSE2: a NaN a comes back quieted, else a NaN b; inf - inf gives 0xFFF8... */
#else
#define HOST_NAN_EXACT 0
#endif

#define SIGN UINT64_C(0x8000000000000000)
#define INF UINT64_C(0x7FF0000000000000)
#define QUIET UINT64_C(0x0008000000000000)

static uint64_t rng = UINT64_C(0x0123456789ABCDEF);
static unsigned long compared; /* results compared with the hardware, over all tests */

/* splitmix64 */
static uint64_t next_random(void) {
    uint64_t z = (rng += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static uint64_t bits_of(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static double double_of(uint64_t u) {
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

static uint64_t make_double(uint64_t sign, uint32_t biased_exp, uint64_t frac) {
    return ((sign & 1u) << 63) | ((uint64_t)(biased_exp & 0x7FFu) << 52) | (frac & UINT64_C(0x000FFFFFFFFFFFFF));
}

static int is_nan(uint64_t x) { return (x & ~SIGN) > INF; }

/* The host's a + b and a - b, operand order fixed. */
static uint64_t hw_add(uint64_t a, uint64_t b) {
    double x = double_of(a), y = double_of(b);
#if HOST_NAN_EXACT
    __asm__("addsd %1, %0" : "+x"(x) : "x"(y));
    return bits_of(x);
#else
    volatile double vx = x, vy = y;
    return bits_of(vx + vy);
#endif
}

static uint64_t hw_sub(uint64_t a, uint64_t b) {
    double x = double_of(a), y = double_of(b);
#if HOST_NAN_EXACT
    __asm__("subsd %1, %0" : "+x"(x) : "x"(y));
    return bits_of(x);
#else
    volatile double vx = x, vy = y;
    return bits_of(vx - vy);
#endif
}

/* One result: equal bits (or, without HOST_NAN_EXACT, both NaN); the first few differences printed. */
static int same(const char *what, uint64_t a, uint64_t b, uint64_t got, uint64_t want) {
    static int printed;
    compared++;
    if (got == want || (!HOST_NAN_EXACT && is_nan(got) && is_nan(want))) {
        return 1;
    }
    if (printed++ < 8) {
        printf("  %s(%016" PRIx64 ", %016" PRIx64 "): %016" PRIx64 ", want %016" PRIx64 "\n", what, a, b, got, want);
    }
    check_fail(__FILE__, __LINE__, what);
    return 0;
}

/* a + b, a - b, b + a, b - a: all four against the hardware. */
static int same_add_sub(uint64_t a, uint64_t b) {
    return same("add", a, b, imu_sf_add(a, b), hw_add(a, b)) & same("sub", a, b, imu_sf_sub(a, b), hw_sub(a, b)) &
           same("add", b, a, imu_sf_add(b, a), hw_add(b, a)) & same("sub", b, a, imu_sf_sub(b, a), hw_sub(b, a));
}

/* A random double with biased exponent e (0: subnormal) and random sign and fraction. */
static uint64_t random_with_exp(uint32_t e) {
    uint64_t r = next_random();
    return make_double(r >> 63, e, r);
}

static void the_libgcc_case_rounds_correctly(void) {
    /* 1.0 - 0x1.ff1ce393e769ap-33: exact value 1 - b = 0x1.fffffffe00e31|8c6...p-1, rounds up (libgcc: ...e31) */
    CHECK_INT(imu_sf_sub(UINT64_C(0x3FF0000000000000), UINT64_C(0x3DEFF1CE393E769A)), 0x3FEFFFFFFFE00E32);
    CHECK_INT(imu_sf_add(UINT64_C(0x3FF0000000000000), UINT64_C(0xBDEFF1CE393E769A)), 0x3FEFFFFFFFE00E32);
    CHECK_INT(imu_sf_sub(UINT64_C(0x3DEFF1CE393E769A), UINT64_C(0x3FF0000000000000)), 0xBFEFFFFFFFE00E32);
    CHECK(same_add_sub(UINT64_C(0x3FF0000000000000), UINT64_C(0x3DEFF1CE393E769A)));
}

static void random_bit_patterns_match_the_hardware(void) {
    long i;
    for (i = 0; i < 500000; i++) { /* any patterns, NaNs and infinities included */
        if (!same_add_sub(next_random(), next_random())) {
            return;
        }
    }
}

static void random_operands_of_nearby_magnitude_match_the_hardware(void) {
    long i;
    for (i = 0; i < 500000; i++) { /* exponent difference 0..63 (where the rounding is decided), any range */
        uint64_t r = next_random();
        uint32_t ea = (uint32_t)(r % 0x7FFu), d = (uint32_t)((r >> 16) % 64u);
        if (!same_add_sub(random_with_exp(ea), random_with_exp(ea > d ? ea - d : 0u))) {
            return;
        }
    }
}

static void every_exponent_difference_for_addition_and_subtraction(void) {
    uint32_t d;
    for (d = 0u; d <= 60u; d++) {
        int k;
        for (k = 0; k < 4000; k++) {
            uint64_t a = random_with_exp(1023u) & ~SIGN, b = random_with_exp(1023u - d) & ~SIGN;
            if (k & 1) {
                a = make_double(0u, 1023u, (k & 2) ? 0u : UINT64_C(0xFFFFFFFFFFFFF)); /* 1 or 2 - ulp */
            }
            /* same signs: effective addition; opposite: effective subtraction (as add and as sub) */
            if (!same_add_sub(a, b) || !same_add_sub(a, b | SIGN) || !same_add_sub(a | SIGN, b)) {
                printf("  exponent difference %u\n", (unsigned)d);
                return;
            }
        }
    }
}

static void sparse_operands_put_a_lone_bit_at_every_round_and_sticky_position(void) {
    /* b with two fraction bits j, k besides its hidden bit, at every exponent difference 0..63 from a: near ties
     * decided by one bit anywhere among the shifted-out ones */
    const uint64_t as[] = {UINT64_C(0x3FF0000000000000), UINT64_C(0x3FF0000000000001), UINT64_C(0x3FFFFFFFFFFFFFFF),
                           UINT64_C(0x3FF8000000000000)};
    uint32_t d;
    for (d = 0u; d < 64u; d++) {
        int j, k;
        size_t i;
        for (j = 0; j < 52; j++) {
            for (k = 0; k <= j; k++) {
                uint64_t b = make_double(0u, 1023u - d, (UINT64_C(1) << j) | (UINT64_C(1) << k));
                for (i = 0; i < sizeof as / sizeof as[0]; i++) {
                    if (!same_add_sub(as[i], b) || !same_add_sub(as[i], b | SIGN)) {
                        printf("  exponent difference %u, bits %d %d\n", (unsigned)d, j, k);
                        return;
                    }
                }
            }
        }
    }
}

static void ties_round_to_even(void) {
    int k;
    /* 1 + 2^-53: tie, stays 1 (even); (1 + 2^-52) + 2^-53: tie, up to 1 + 2^-51 */
    CHECK_INT(imu_sf_add(UINT64_C(0x3FF0000000000000), UINT64_C(0x3CA0000000000000)), 0x3FF0000000000000);
    CHECK_INT(imu_sf_add(UINT64_C(0x3FF0000000000001), UINT64_C(0x3CA0000000000000)), 0x3FF0000000000002);
    /* 1 - 2^-54: tie below 1 (ulp 2^-53 there), to 1 (even) */
    CHECK_INT(imu_sf_sub(UINT64_C(0x3FF0000000000000), UINT64_C(0x3C90000000000000)), 0x3FF0000000000000);
    for (k = 0; k < 200000; k++) {
        uint64_t r = next_random();
        uint32_t e = 60u + (uint32_t)(r % 1900u), j = (uint32_t)((r >> 12) % 4u);
        uint64_t a = random_with_exp(e);
        /* half an ulp of a, a quarter (a tie after a cancellation at a power of two), and just off both */
        uint64_t half = make_double(r >> 40, e - 53u - (j & 1u), 0u);
        uint64_t off = make_double(r >> 41, e - 53u - (j & 1u), j & 2u ? 1u : UINT64_C(0xFFFFFFFFFFFFF));
        if (!same_add_sub(a, half) || !same_add_sub(a, off) || !same_add_sub(a, make_double(r >> 42, e - 52u, 0u))) {
            return;
        }
    }
}

static void carries_into_the_exponent_and_overflow(void) {
    const uint64_t max = UINT64_C(0x7FEFFFFFFFFFFFFF);
    uint32_t e;
    CHECK_INT(imu_sf_add(max, max), INF);
    CHECK_INT(imu_sf_sub(max | SIGN, max), INF | SIGN);
    CHECK_INT(imu_sf_add(max, UINT64_C(0x7C90000000000000)), INF); /* + half an ulp: tie, odd -> up, overflow */
    CHECK_INT(imu_sf_add(max, UINT64_C(0x7C8FFFFFFFFFFFFF)), max); /* just under half an ulp: stays */
    CHECK_INT(imu_sf_add(UINT64_C(0x3FFFFFFFFFFFFFFF), UINT64_C(0x3CB0000000000000)), 0x4000000000000000);
    for (e = 1u; e < 0x7FFu; e++) {
        int k;
        for (k = 0; k < 200; k++) { /* significands of all ones (and random) plus a little: carries */
            uint64_t a = make_double(0u, e, k & 1 ? UINT64_C(0xFFFFFFFFFFFFF) : next_random());
            uint32_t d = (uint32_t)(next_random() % 56u);
            if (!same_add_sub(a, random_with_exp(e > d ? e - d : 0u) & ~SIGN) || !same_add_sub(a, random_with_exp(e))) {
                return;
            }
        }
    }
}

static void cancellation_gives_zero_with_the_right_sign(void) {
    int k;
    CHECK_INT(imu_sf_add(0u, 0u), 0);                                                     /* +0 + +0 = +0 */
    CHECK_INT(imu_sf_add(SIGN, SIGN), (long long)SIGN);                                   /* -0 + -0 = -0 */
    CHECK_INT(imu_sf_add(SIGN, 0u), 0);                                                   /* -0 + +0 = +0 */
    CHECK_INT(imu_sf_sub(SIGN, 0u), (long long)SIGN);                                     /* -0 - +0 = -0 */
    CHECK_INT(imu_sf_sub(0u, 0u), 0);                                                     /* +0 - +0 = +0 */
    CHECK_INT(imu_sf_sub(0u, SIGN), 0);                                                   /* +0 - -0 = +0 */
    CHECK_INT(imu_sf_sub(UINT64_C(0xBFF0000000000000), UINT64_C(0xBFF0000000000000)), 0); /* -1 - -1 = +0 */
    CHECK_INT(imu_sf_add(UINT64_C(0x8000000000000001), UINT64_C(0x0000000000000001)), 0);
    for (k = 0; k < 100000; k++) {
        uint64_t a = next_random() & ~UINT64_C(0x4000000000000000); /* finite: exponent field <= 0x3FF */
        uint64_t z = k & 1 ? SIGN : 0u;
        if (!same_add_sub(a, a) || !same_add_sub(a, a ^ SIGN) || !same_add_sub(a, z) || !same_add_sub(z, a)) {
            return;
        }
    }
    CHECK(same_add_sub(0u, 0u) && same_add_sub(0u, SIGN) && same_add_sub(SIGN, SIGN));
}

static void subnormal_operands_and_results(void) {
    int k;
    const uint64_t min_normal = UINT64_C(0x0010000000000000);
    CHECK_INT(imu_sf_add(1u, 1u), 2);                          /* smallest subnormal twice */
    CHECK_INT(imu_sf_sub(min_normal, 1u), 0x000FFFFFFFFFFFFF); /* normal - subnormal = largest subnormal */
    CHECK_INT(imu_sf_add(UINT64_C(0x000FFFFFFFFFFFFF), 1u), 0x0010000000000000); /* into the normal range */
    CHECK(same_add_sub(min_normal, 1u) && same_add_sub(1u, 1u | SIGN));
    for (k = 0; k < 300000; k++) {
        uint64_t r = next_random();
        uint32_t ea = (uint32_t)(r % 64u), eb = (uint32_t)((r >> 8) % 64u);
        uint64_t a = random_with_exp(ea), b = random_with_exp(eb);
        if (k & 1) {
            b = (b & SIGN) | ((b & ~SIGN) >> ((r >> 16) % 53u)); /* a few-bit subnormal */
        }
        if (!same_add_sub(a, b)) {
            return;
        }
    }
}

static void infinities_and_nans(void) {
    const uint64_t one = UINT64_C(0x3FF0000000000000), snan = UINT64_C(0x7FF0000000000123);
    const uint64_t qnan = UINT64_C(0xFFF8000000000456);
    const uint64_t special[] = {0u,
                                SIGN,
                                1u,
                                one,
                                one | SIGN,
                                UINT64_C(0x7FEFFFFFFFFFFFFF),
                                INF,
                                INF | SIGN,
                                snan,
                                snan | SIGN,
                                qnan,
                                qnan & ~SIGN,
                                UINT64_C(0x7FF8000000000000),
                                UINT64_C(0x7FFFFFFFFFFFFFFF),
                                UINT64_C(0x7FF0000000000001)};
    size_t i, j, n = sizeof special / sizeof special[0];
    CHECK_INT(imu_sf_sub(INF, INF), (long long)IMU_SF_DEFAULT_NAN);
    CHECK_INT(imu_sf_add(INF | SIGN, INF), (long long)IMU_SF_DEFAULT_NAN);
    CHECK_INT(imu_sf_add(INF, INF), (long long)INF);
    CHECK_INT(imu_sf_sub(one, INF), (long long)(INF | SIGN));
    CHECK_INT(imu_sf_add(snan, one), (long long)(snan | QUIET)); /* quieted, payload kept */
    CHECK_INT(imu_sf_sub(one, snan), (long long)(snan | QUIET)); /* its sign not flipped */
    CHECK_INT(imu_sf_add(qnan, snan), (long long)qnan);          /* the first NaN */
    CHECK_INT(imu_sf_sub(INF, qnan), (long long)qnan);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            CHECK(same_add_sub(special[i], special[j]));
        }
    }
}

static void int_conversions_match_the_hardware(void) {
    const int32_t i32[] = {0, 1, -1, 2, -2, INT32_MAX, INT32_MIN, INT32_MIN + 1, 0x7FFFFF, -0x1000000};
    const uint32_t u32[] = {0u, 1u, 2u, 0x80000000u, 0xFFFFFFFFu, 0x7FFFFFFFu, 0x80000001u};
    const uint64_t u64[] = {0u,
                            1u,
                            UINT64_C(1) << 53,
                            (UINT64_C(1) << 53) + 1u,
                            (UINT64_C(1) << 53) + 3u,
                            (UINT64_C(1) << 54) + 2u,
                            (UINT64_C(1) << 54) + 6u,
                            UINT64_C(1) << 63,
                            (UINT64_C(1) << 63) + 1024u,
                            (UINT64_C(1) << 63) + 1025u,
                            (UINT64_C(1) << 63) + 3072u,
                            UINT64_MAX,
                            UINT64_MAX - 1024u,
                            UINT64_MAX - 2048u,
                            UINT64_C(0x7FFFFFFFFFFFFFFF),
                            UINT64_C(0x001FFFFFFFFFFFFF),
                            UINT64_C(0x003FFFFFFFFFFFFF)};
    size_t i;
    long k;
    for (i = 0; i < sizeof i32 / sizeof i32[0]; i++) {
        CHECK(same("i2d", (uint64_t)(uint32_t)i32[i], 0u, imu_sf_from_i32(i32[i]), bits_of((double)i32[i])));
    }
    for (i = 0; i < sizeof u32 / sizeof u32[0]; i++) {
        CHECK(same("ui2d", u32[i], 0u, imu_sf_from_u32(u32[i]), bits_of((double)u32[i])));
    }
    for (i = 0; i < sizeof u64 / sizeof u64[0]; i++) {
        int64_t s = (int64_t)(u64[i] & ~SIGN);
        CHECK(same("ul2d", u64[i], 0u, imu_sf_from_u64(u64[i]), bits_of((double)u64[i])));
        CHECK(same("l2d", (uint64_t)s, 0u, imu_sf_from_i64(s), bits_of((double)s)));
        CHECK(same("l2d", (uint64_t)-s, 0u, imu_sf_from_i64(-s), bits_of((double)-s)));
    }
    CHECK(same("l2d", SIGN, 0u, imu_sf_from_i64(INT64_MIN), bits_of((double)INT64_MIN)));
    CHECK(same("l2d", INT64_MAX, 0u, imu_sf_from_i64(INT64_MAX), bits_of((double)INT64_MAX)));
    for (k = 0; k < 1000000; k++) {
        uint64_t r = next_random(), u = r >> (next_random() % 64u); /* every width */
        int32_t s32 = (int32_t)(uint32_t)u;
        int64_t s64 = (int64_t)(k & 1 ? u : r);
        if (!same("ul2d", u, 0u, imu_sf_from_u64(u), bits_of((double)u)) ||
            !same("l2d", (uint64_t)s64, 0u, imu_sf_from_i64(s64), bits_of((double)s64)) ||
            !same("ui2d", (uint32_t)u, 0u, imu_sf_from_u32((uint32_t)u), bits_of((double)(uint32_t)u)) ||
            !same("i2d", (uint32_t)s32, 0u, imu_sf_from_i32(s32), bits_of((double)s32))) {
            return;
        }
    }
}

static uint64_t hw_f2d(uint32_t f) {
    float x;
    memcpy(&x, &f, sizeof x);
    return bits_of((double)x);
}

static void float_to_double_matches_the_hardware(void) {
    const uint32_t special[] = {0u,          0x80000000u, 1u,          0x80000001u, 0x007FFFFFu, 0x00400000u,
                                0x00000100u, 0x00800000u, 0x7F7FFFFFu, 0x3F800000u, 0x7F800000u, 0xFF800000u,
                                0x7FC00000u, 0xFFC00000u, 0x7F800001u, 0xFF800123u, 0x7FBFFFFFu, 0x7FFFFFFFu};
    size_t i;
    long k;
    CHECK_INT(imu_sf_from_f32(0x7F800001u), 0x7FF8000020000000); /* signalling NaN: quieted, payload moved up */
    CHECK_INT(imu_sf_from_f32(1u), 0x36A0000000000000);          /* 2^-149 */
    for (i = 0; i < sizeof special / sizeof special[0]; i++) {
        CHECK(same("f2d", special[i], 0u, imu_sf_from_f32(special[i]), hw_f2d(special[i])));
    }
    for (k = 0; k < 1000000; k++) {
        uint32_t f = (uint32_t)next_random();
        if (k & 1) {
            f &= 0x807FFFFFu | ((uint32_t)(k >> 1) % 3u == 0u ? 0x7F800000u : 0u); /* subnormals, inf/NaN */
        }
        if (!same("f2d", f, 0u, imu_sf_from_f32(f), hw_f2d(f))) {
            return;
        }
    }
}

int main(void) {
    check_run("the libgcc case (1 - 0x1.ff1ce393e769ap-33) rounds correctly", the_libgcc_case_rounds_correctly);
    check_run("random bit patterns match the hardware", random_bit_patterns_match_the_hardware);
    check_run("random operands of nearby magnitude match the hardware",
              random_operands_of_nearby_magnitude_match_the_hardware);
    check_run("every exponent difference 0..60, addition and subtraction",
              every_exponent_difference_for_addition_and_subtraction);
    check_run("a lone bit at every round and sticky position",
              sparse_operands_put_a_lone_bit_at_every_round_and_sticky_position);
    check_run("ties round to even", ties_round_to_even);
    check_run("carries into the exponent and overflow", carries_into_the_exponent_and_overflow);
    check_run("cancellation gives zero with the right sign", cancellation_gives_zero_with_the_right_sign);
    check_run("subnormal operands and results", subnormal_operands_and_results);
    check_run("infinities and NaNs", infinities_and_nans);
    check_run("int32/uint32/int64/uint64 -> double match the hardware", int_conversions_match_the_hardware);
    check_run("float -> double matches the hardware", float_to_double_matches_the_hardware);
    printf("%lu results compared with the host's hardware (NaN bits %s)\n", compared,
           HOST_NAN_EXACT ? "included" : "not compared");
    return check_summary();
}
