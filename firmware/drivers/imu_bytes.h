/* Register bytes to int16 without sign bugs on any int width (16-bit int MCUs included). */
#ifndef IMUARM_FW_BYTES_H
#define IMUARM_FW_BYTES_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Why the care: `(hi << 8) | lo` promotes hi to int. On a 16-bit-int MCU 0xFF << 8 overflows int (undefined);
 * on a 32-bit one the result is 65335 instead of -201 unless it is cast back (the Razor AHRS porting bug).
 * Here the byte is widened to uint16_t *before* the shift, and the 16-bit pattern is turned into a signed value
 * arithmetically, which is defined for every value (no implementation-defined unsigned->signed conversion).
 */
static inline int16_t imu_i16_from_u16(uint16_t u) {
    if (u <= 0x7FFFu) {
        return (int16_t)u;
    }
    /* u - 65536, computed without leaving the int16_t range: -(0xFFFF - u) - 1 */
    return (int16_t)(-(int16_t)(uint16_t)(0xFFFFu - u) - 1);
}

/** Big-endian pair (ITG-3200, HMC58x3: high byte first). */
static inline int16_t imu_i16_from_be(uint8_t hi, uint8_t lo) {
    return imu_i16_from_u16((uint16_t)(((uint16_t)hi << 8) | (uint16_t)lo));
}

/** Little-endian pair (ADXL345: DATAx0 is the low byte). */
static inline int16_t imu_i16_from_le(uint8_t lo, uint8_t hi) { return imu_i16_from_be(hi, lo); }

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_BYTES_H */
