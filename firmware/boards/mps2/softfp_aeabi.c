/* The Cortex-M3 image's double add/subtract and int/float -> double conversions: softfp.c instead of libgcc's.
 *
 * libgcc's soft-float __aeabi_dsub/__aeabi_dadd (ieee754-df.S, thumb/v7-m/nofp, arm-none-eabi-gcc 12.2.1)
 * mis-round an effective subtraction whose exponent difference is exactly 33: for a shift of 32..53 its Lad_x
 * collapses the subtrahend's low word into a sticky bit placed just under the bits it keeps, and the normalising
 * left shift (Lad_a) then loses the round bit. 1.0 - 0x1.ff1ce393e769ap-33 (0x3deff1ce393e769a) gives
 * 0x3fefffffffe00e31 instead of the correctly rounded 0x3fefffffffe00e32 (x86-64, exact arithmetic); on the
 * arithmetic image's 4 000 pairs 24 of the 68 effective subtractions at difference 33 are wrong, nothing else. That
 * made 360 of the 9D filter's 1 500 updates differ from the host's in the last bit (docs/firmware.md).
 *
 * All entry points of libgcc's archive member _arm_addsubdf3.o are defined here, also the conversions it holds
 * (i2d, ui2d, l2d, ul2d, f2d) and the GNU names: with one of them missing, a reference to it would pull that member
 * in, and its other symbols would collide with these. Under the soft-float EABI a double travels in a register
 * pair like a uint64_t; memcpy moves the bits without any floating-point operation (which would call back here). */
#include <string.h>

#include "softfp.h"

/* Soft-float EABI only (the M3 images). A hard-float build (an M4F) passes doubles to these helpers in core
 * registers too, but a C definition there would take them in VFP registers: nothing is replaced then (libgcc's
 * double add/subtract stays in such an image; its float build, -DIMU_REAL_FLOAT, hardly uses them). */
#if defined(__ARM_EABI__) && !defined(__ARM_FP)

double __aeabi_dadd(double a, double b);
double __aeabi_dsub(double a, double b);
double __aeabi_drsub(double a, double b);
double __aeabi_i2d(int x);
double __aeabi_ui2d(unsigned x);
double __aeabi_l2d(long long x);
double __aeabi_ul2d(unsigned long long x);
double __aeabi_f2d(float x);
double __adddf3(double a, double b);
double __subdf3(double a, double b);
double __floatsidf(int x);
double __floatunsidf(unsigned x);
double __floatdidf(long long x);
double __floatundidf(unsigned long long x);
double __extendsfdf2(float x);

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

double __aeabi_dadd(double a, double b) { return double_of(imu_sf_add(bits_of(a), bits_of(b))); }

double __aeabi_dsub(double a, double b) { return double_of(imu_sf_sub(bits_of(a), bits_of(b))); }

double __aeabi_drsub(double a, double b) /* b - a */
{
    return double_of(imu_sf_sub(bits_of(b), bits_of(a)));
}

double __aeabi_i2d(int x) { return double_of(imu_sf_from_i32((int32_t)x)); }

double __aeabi_ui2d(unsigned x) { return double_of(imu_sf_from_u32((uint32_t)x)); }

double __aeabi_l2d(long long x) { return double_of(imu_sf_from_i64((int64_t)x)); }

double __aeabi_ul2d(unsigned long long x) { return double_of(imu_sf_from_u64((uint64_t)x)); }

double __aeabi_f2d(float x) {
    uint32_t f;
    memcpy(&f, &x, sizeof f);
    return double_of(imu_sf_from_f32(f));
}

/* The GNU names of the same functions (the member defines both). */
double __adddf3(double a, double b) __attribute__((alias("__aeabi_dadd")));
double __subdf3(double a, double b) __attribute__((alias("__aeabi_dsub")));
double __floatsidf(int x) __attribute__((alias("__aeabi_i2d")));
double __floatunsidf(unsigned x) __attribute__((alias("__aeabi_ui2d")));
double __floatdidf(long long x) __attribute__((alias("__aeabi_l2d")));
double __floatundidf(unsigned long long x) __attribute__((alias("__aeabi_ul2d")));
double __extendsfdf2(float x) __attribute__((alias("__aeabi_f2d")));
#else
typedef int imu_softfp_aeabi_not_built; /* ISO C wants a declaration in every translation unit */
#endif
