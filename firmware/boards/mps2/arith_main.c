/* mps2-an385 image that prints the bits of a + b, a - b, a * b, a / b and sqrt(|a|) for seeded pseudo-random
 * operand pairs on UART0, then leaves QEMU. tests/test_firmware_qemu.py recomputes every result on the host from
 * the printed operands. Line: "A <i> <a> <b> <a+b> <a-b> <a*b> <a/b> <sqrt|a|>", 16 hex digits each. */
#include <math.h>
#include <string.h>

#include "board.h"

#define ARITH_PAIRS 4000u
#define EXP_ONE 1023u

static uint64_t rng_state = UINT64_C(0x243F6A8885A308D3); /* fixed seed: the same pairs on every run */

/* splitmix64 */
static uint64_t next_random(void) {
    uint64_t z = (rng_state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static uint64_t make_double(uint64_t sign, uint32_t biased_exp, uint64_t frac) {
    return ((sign & 1u) << 63) | ((uint64_t)(biased_exp & 0x7FFu) << 52) | (frac & UINT64_C(0x000FFFFFFFFFFFFF));
}

/* Pair i: cycles through the classes below; the two operands swap places at random. */
static void operands(uint32_t i, uint64_t *a, uint64_t *b) {
    uint64_t r1 = next_random(), r2 = next_random(), r3 = next_random(), t;
    uint32_t ea, d;
    if (i == 0u) { /* the case libgcc's __aeabi_dsub mis-rounds: exponent difference 33 */
        *a = make_double(0u, EXP_ONE, 0u);
        *b = UINT64_C(0x3DEFF1CE393E769A);
        return;
    }
    switch (i % 4u) {
        case 0u: /* every exponent difference 0..60 in turn, random signs, magnitudes around 1 */
            ea = EXP_ONE - 30u + (uint32_t)(r3 % 61u);
            d = (i / 4u) % 61u;
            *a = make_double(r3 >> 63, ea, r1);
            *b = make_double(r3 >> 62, ea - d, r2);
            break;
        case 1u: /* a = +-1, b in [2^-44, 2^-20) (the diagnosis' sample): 1 - b wrong at b's exponent -33 */
            *a = make_double(r3 >> 63, EXP_ONE, 0u);
            *b = make_double(r3 >> 62, EXP_ONE - 44u + (uint32_t)(r3 % 24u), r2);
            break;
        case 2u: /* tiny magnitudes: subnormal operands and results */
            ea = (uint32_t)(r3 % 64u);
            d = (uint32_t)((r3 >> 8) % 61u);
            *a = make_double(r3 >> 63, ea, r1);
            *b = make_double(r3 >> 62, ea > d ? ea - d : 0u, r2 >> (r3 >> 16) % 52u);
            break;
        default: /* any finite bit patterns */
            *a = make_double(r1 >> 63, (uint32_t)(r1 >> 52) % 0x7FFu, r1);
            *b = make_double(r2 >> 63, (uint32_t)(r2 >> 52) % 0x7FFu, r2);
            break;
    }
    if ((r3 >> 20) & 1u) {
        t = *a;
        *a = *b;
        *b = t;
    }
}

static char *put_hex64(char *p, uint64_t v) {
    static const char digits[] = "0123456789abcdef";
    int shift;
    *p++ = ' ';
    for (shift = 60; shift >= 0; shift -= 4) {
        *p++ = digits[(v >> shift) & 0x0Fu];
    }
    return p;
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

int main(void) {
    uint32_t i;
    board_init();
    board_puts("ARITH\n");
    for (i = 0u; i < ARITH_PAIRS; i++) {
        char line[8 + 10 + 7 * 17 + 2], *p = line;
        uint64_t ua, ub;
        volatile double a, b; /* the operations run here, on the target, not in the compiler */
        uint32_t n = i, k = 0u;
        char digits[10];
        operands(i, &ua, &ub);
        a = double_of(ua);
        b = double_of(ub);
        *p++ = 'A';
        *p++ = ' ';
        do {
            digits[k++] = (char)('0' + (int)(n % 10u));
            n /= 10u;
        } while (n != 0u);
        while (k > 0u) {
            *p++ = digits[--k];
        }
        p = put_hex64(p, ua);
        p = put_hex64(p, ub);
        p = put_hex64(p, bits_of(a + b));
        p = put_hex64(p, bits_of(a - b));
        p = put_hex64(p, bits_of(a * b));
        p = put_hex64(p, bits_of(a / b));
        p = put_hex64(p, bits_of(sqrt(fabs(a))));
        *p++ = '\n';
        *p = '\0';
        board_puts(line);
    }
    board_puts("END\n");
    board_exit(0);
    return 0;
}
