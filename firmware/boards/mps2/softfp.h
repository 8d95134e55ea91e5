/* IEEE 754 binary64 addition, subtraction and int/float -> double conversion on the bit patterns (uint64_t), in
 * portable C99 without any floating-point arithmetic. Round to nearest, ties to even; no exception flags.
 *
 * Why: the Cortex-M3 image's soft-float double add/subtract from libgcc (ieee754-df.S, arm-none-eabi-gcc 12.2.1)
 * mis-rounds some effective subtractions whose exponent difference is 33, e.g. 1.0 - 0x1.ff1ce393e769ap-33 gives
 * 0x3fefffffffe00e31 instead of 0x3fefffffffe00e32. boards/mps2/softfp_aeabi.c puts these routines in place of
 * libgcc's; on the host, firmware/test/test_fw_softfp.c checks them against the hardware's double arithmetic.
 *
 * NaN results follow x86-64 SSE2 (the host of the Python extension), so that host and MCU agree there too:
 * a NaN operand comes back quieted (a's if a is a NaN, else b's), and an invalid operation (inf - inf) gives the
 * default NaN IMU_SF_DEFAULT_NAN. */
#ifndef IMUARM_FW_SOFTFP_H
#define IMUARM_FW_SOFTFP_H

#include <stdint.h>

/** x86-64's default NaN ("real indefinite"): negative, quiet, zero payload. */
#define IMU_SF_DEFAULT_NAN UINT64_C(0xFFF8000000000000)

/** a + b, correctly rounded. */
uint64_t imu_sf_add(uint64_t a, uint64_t b);

/** a - b, correctly rounded. */
uint64_t imu_sf_sub(uint64_t a, uint64_t b);

/** (double)x: exact. */
uint64_t imu_sf_from_i32(int32_t x);
uint64_t imu_sf_from_u32(uint32_t x);

/** (double)x: correctly rounded (exact below 2^53 in magnitude). */
uint64_t imu_sf_from_i64(int64_t x);
uint64_t imu_sf_from_u64(uint64_t x);

/** (double)f for the binary32 bit pattern f: exact; a NaN is quieted, its payload kept in the top bits. */
uint64_t imu_sf_from_f32(uint32_t f);

#endif /* IMUARM_FW_SOFTFP_H */
