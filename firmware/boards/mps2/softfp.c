/* IEEE 754 binary64 add/subtract and conversions to double on bit patterns, integer arithmetic only (softfp.h).
 *
 * Written from the standard's rules: unpack, align the smaller operand with its shifted-out bits collapsed into
 * a sticky bit, add or subtract the significands, normalise, round to nearest even, pack.
 *
 * Working format: the 53-bit significand (hidden bit included) shifted left by 10, so that its leading bit is
 * bit 62 (bit 63 takes an addition's carry) and 10 bits lie below the last bit that is kept. Bit 0 is sticky:
 * set when any nonzero bit of the aligned operand was shifted out. An effective subtraction with an exponent
 * difference of 2 or more cancels at most one leading bit, so after normalising at least 9 bits remain below
 * the last kept bit, and the sticky bit stays at least 8 places below the round bit; the rounding sees the
 * exact result's side of every halfway point. (libgcc's ieee754-df.S puts its sticky bit right under the bits
 * it keeps for a shift of 32..53, and loses the round bit when the normalisation shifts left: difference 33.)
 * A difference of 0 or 1 loses no bit, so a massive cancellation there is exact. */
#include "softfp.h"

#define SF_SIGN UINT64_C(0x8000000000000000)
#define SF_INF UINT64_C(0x7FF0000000000000)
#define SF_FRAC UINT64_C(0x000FFFFFFFFFFFFF)
#define SF_HIDDEN UINT64_C(0x0010000000000000)
#define SF_QUIET UINT64_C(0x0008000000000000)
#define SF_EXTRA 10 /* working bits below the last kept one */
#define SF_EXP_MAX 0x7FF

/* Leading zero bits of x != 0. */
static int clz64(uint64_t x) {
#if defined(__GNUC__)
    return __builtin_clzll(x);
#else
    int n = 0;
    while (!(x & SF_SIGN)) {
        x <<= 1;
        n++;
    }
    return n;
#endif
}

static int is_nan(uint64_t x) { return (x & ~SF_SIGN) > SF_INF; }

/* sign | r * 2^(e - 1023 - 62) rounded to nearest even. r: leading 1 at bit 62, or below it only when e == 1
 * (subnormal); e: the biased exponent of bit 62, 1..0x7FE. Adding half an ulp less one, plus the last kept bit,
 * carries into the kept bits exactly when the dropped ones are above half or at half with that bit odd. Packing adds
 * the exponent to the significand with its hidden bit, so a rounding carry to 2^53 moves into the exponent (and
 * from 0x7FE to infinity) by itself, and a subnormal without the hidden bit gets exponent field 0. */
static uint64_t round_pack(uint64_t sign, int e, uint64_t r) {
    r += ((uint64_t)1u << (SF_EXTRA - 1)) - 1u + ((r >> SF_EXTRA) & 1u);
    return sign | (((uint64_t)(e - 1) << 52) + (r >> SF_EXTRA));
}

/* m >> d, 1 <= d <= 63, with bit 0 set when a nonzero bit was shifted out. On 32-bit halves: a 32-bit MCU does
 * these shifts in a few instructions, the generic 64-bit variable shift takes three times as many. */
static uint64_t shift_right_sticky(uint64_t m, int d) {
    uint32_t hi = (uint32_t)(m >> 32), lo = (uint32_t)m, lost;
    if (d >= 32) {
        lost = d > 32 ? lo | (hi << (64 - d)) : lo;
        lo = hi >> (d - 32);
        hi = 0u;
    } else {
        lost = lo << (32 - d);
        lo = (lo >> d) | (hi << (32 - d));
        hi >>= d;
    }
    return ((uint64_t)hi << 32) | lo | (uint64_t)(lost != 0u);
}

/* a + b when one of them is an infinity or a NaN. */
static uint64_t add_special(uint64_t a, uint64_t b) {
    if (is_nan(a)) {
        return a | SF_QUIET;
    }
    if (is_nan(b)) {
        return b | SF_QUIET;
    }
    if ((a & ~SF_SIGN) == SF_INF) {
        return (b & ~SF_SIGN) == SF_INF && ((a ^ b) & SF_SIGN) ? IMU_SF_DEFAULT_NAN : a; /* inf - inf: invalid */
    }
    return b;
}

static uint64_t add_core(uint64_t a, uint64_t b) {
    uint64_t ma, mb, r, sign;
    int ea = (int)((a >> 52) & SF_EXP_MAX), eb = (int)((b >> 52) & SF_EXP_MAX), d;
    if (ea == SF_EXP_MAX || eb == SF_EXP_MAX) {
        return add_special(a, b);
    }
    if ((a & ~SF_SIGN) < (b & ~SF_SIGN)) { /* |a| >= |b| from here on */
        uint64_t t = a;
        a = b;
        b = t;
        d = ea;
        ea = eb;
        eb = d;
    }
    if ((b & ~SF_SIGN) == 0u) {
        /* x + 0 = x; 0 + 0 is -0 only when both are -0 (round to nearest) */
        return (a & ~SF_SIGN) == 0u ? a & b : a;
    }
    sign = a & SF_SIGN;
    ma = a & SF_FRAC;
    mb = b & SF_FRAC;
    if (ea != 0) {
        ma |= SF_HIDDEN;
    } else {
        ea = 1; /* subnormal: exponent 1, no hidden bit */
    }
    if (eb != 0) {
        mb |= SF_HIDDEN;
    } else {
        eb = 1;
    }
    ma <<= SF_EXTRA;
    mb <<= SF_EXTRA;
    d = ea - eb;
    if (d >= 64) {
        mb = 1u; /* b != 0: all of it is below the sticky position */
    } else if (d > 0) {
        mb = shift_right_sticky(mb, d);
    }
    if ((a ^ b) & SF_SIGN) {
        r = ma - mb; /* >= 0: |a| >= |b| */
        if (r == 0u) {
            return 0u; /* x - x = +0 in round to nearest */
        }
        if (!(r & (SF_SIGN >> 1))) {
            int shift = clz64(r) - 1; /* leading 1 back to bit 62 ... */
            if (shift > ea - 1) {
                shift = ea - 1; /* ... or as far as the exponent allows: subnormal */
            }
            r <<= shift;
            ea -= shift;
        }
    } else {
        r = ma + mb;
        if (r & SF_SIGN) { /* carry: one place right, keeping the lost bit as sticky */
            r = (r >> 1) | (r & 1u);
            ea++;
            if (ea == SF_EXP_MAX) {
                return sign | SF_INF; /* >= 2^1024: overflow */
            }
        }
    }
    return round_pack(sign, ea, r);
}

uint64_t imu_sf_add(uint64_t a, uint64_t b) { return add_core(a, b); }

uint64_t imu_sf_sub(uint64_t a, uint64_t b) {
    return add_core(a, is_nan(b) ? b : b ^ SF_SIGN); /* a NaN's sign is not flipped */
}

uint64_t imu_sf_from_u32(uint32_t x) {
    int n;
    if (x == 0u) {
        return 0u;
    }
    n = clz64(x); /* 32..63: leading 1 at bit 63 - n, weight 2^(63 - n) */
    return ((uint64_t)(1023 + 63 - n - 1) << 52) + ((uint64_t)x << (n - 11)); /* leading 1 to bit 52 */
}

uint64_t imu_sf_from_i32(int32_t x) {
    uint32_t m = x < 0 ? 0u - (uint32_t)x : (uint32_t)x;
    return (x < 0 ? SF_SIGN : 0u) | imu_sf_from_u32(m);
}

uint64_t imu_sf_from_u64(uint64_t x) {
    int n;
    if (x == 0u) {
        return 0u;
    }
    n = clz64(x);
    x <<= n; /* leading 1 at bit 63, weight 2^(63 - n); to bit 62 with the lost bit as sticky */
    return round_pack(0u, 1023 + 63 - n, (x >> 1) | (x & 1u));
}

uint64_t imu_sf_from_i64(int64_t x) {
    uint64_t m = x < 0 ? 0u - (uint64_t)x : (uint64_t)x;
    return (x < 0 ? SF_SIGN : 0u) | imu_sf_from_u64(m);
}

uint64_t imu_sf_from_f32(uint32_t f) {
    uint64_t sign = (uint64_t)(f >> 31) << 63;
    uint32_t e = (f >> 23) & 0xFFu, m = f & 0x7FFFFFu;
    if (e == 0xFFu) { /* inf, or NaN: quieted, payload kept at the top of the fraction */
        return sign | SF_INF | ((uint64_t)m << 29) | (m != 0u ? SF_QUIET : 0u);
    }
    if (e == 0u) {
        int n;
        if (m == 0u) {
            return sign;
        }
        /* subnormal m * 2^-149: leading 1 at bit k = 63 - n, weight 2^(k - 149); normal in double */
        n = clz64(m);
        return sign | (((uint64_t)(63 - n - 149 + 1023 - 1) << 52) + ((uint64_t)m << (n - 11)));
    }
    return sign | ((uint64_t)(e + (1023u - 127u)) << 52) | ((uint64_t)m << 29);
}
