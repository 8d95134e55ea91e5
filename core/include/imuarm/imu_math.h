/* The core's own atan2, asin, sin, cos and exp in double: the same bits on every target (host glibc, MCU newlib). */
#ifndef IMUARM_IMU_MATH_H
#define IMUARM_IMU_MATH_H

#ifdef __cplusplus
extern "C" {
#endif

/* Why: libm's transcendental functions are not correctly rounded, and glibc's and newlib's differ in the last bit
 * on some inputs, so a filter calling them gives other doubles on the MCU than on the host. These are built only
 * from + - * / and sqrt (which IEEE 754 rounds correctly everywhere), with -ffp-contract=off, an exactly specified
 * range reduction and no libm call, so they give identical bits wherever the core is compiled with its flags.
 *
 * Accuracy (core/test/test_imu_math.c measures it against long double libm): within about 1 ulp of the exact
 * result, not correctly rounded. Special values as C99 Annex F for NaN, zeros and infinities. */

/** atan2(y, x) in [-pi, pi]: the angle of (x, y). */
double imu_math_atan2(double y, double x);

/** asin(x) in [-pi/2, pi/2] for |x| <= 1; NaN outside. */
double imu_math_asin(double x);

/** sin(x) and cos(x). Accurate for |x| <= IMU_MATH_TRIG_MAX (the range reduction by pi/2 is exact-enough only
 * there: no Payne-Hanek); NaN beyond, and for infinities. */
#define IMU_MATH_TRIG_MAX 524288.0 /* 2^19 rad */
double imu_math_sin(double x);
double imu_math_cos(double x);

/** exp(x); 0 below about -745.1, +inf above about 709.78. */
double imu_math_exp(double x);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_IMU_MATH_H */
