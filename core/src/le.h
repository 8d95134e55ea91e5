/* Little-endian byte assembly shared by frame.c and messages.c; correct on 16-bit-int MCUs (cast, then shift). */
#ifndef IMUARM_LE_H
#define IMUARM_LE_H

#include <stdint.h>
#include <string.h>

/* The float <-> uint32 copies below need a 32-bit IEEE float; this typedef fails to compile otherwise. */
typedef char imu_le_float_is_32_bits[(sizeof(float) == 4u) ? 1 : -1];

/** Write v as 2 little-endian bytes. */
static inline void imu_le_put_u16(uint8_t *b, uint16_t v) {
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)(v >> 8);
}

/** Write v as 4 little-endian bytes. */
static inline void imu_le_put_u32(uint8_t *b, uint32_t v) {
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)((v >> 8) & 0xFFu);
    b[2] = (uint8_t)((v >> 16) & 0xFFu);
    b[3] = (uint8_t)(v >> 24);
}

/** Write a two's complement int16 as 2 little-endian bytes. */
static inline void imu_le_put_i16(uint8_t *b, int16_t v) {
    imu_le_put_u16(b, (uint16_t)v); /* conversion to unsigned is modulo 2^16: well defined */
}

/** Write a float as its IEEE-754 binary32 bits, little-endian. */
static inline void imu_le_put_f32(uint8_t *b, float v) {
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    imu_le_put_u32(b, bits);
}

/** Read 2 little-endian bytes. */
static inline uint16_t imu_le_get_u16(const uint8_t *b) {
    return (uint16_t)((uint16_t)((uint16_t)b[1] << 8) | (uint16_t)b[0]);
}

/** Read 4 little-endian bytes. */
static inline uint32_t imu_le_get_u32(const uint8_t *b) {
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

/** Read 2 little-endian bytes as a two's complement int16 (0x8000 -> -32768, 0xFFFF -> -1). */
static inline int16_t imu_le_get_i16(const uint8_t *b) {
    uint16_t u = imu_le_get_u16(b);
    /* Subtract 2^16 for the negative half: no implementation-defined unsigned->signed conversion. */
    return (u < 0x8000u) ? (int16_t)u : (int16_t)(-(int16_t)(0xFFFFu - u) - 1);
}

/** Read 4 little-endian bytes as IEEE-754 binary32. */
static inline float imu_le_get_f32(const uint8_t *b) {
    uint32_t bits = imu_le_get_u32(b);
    float v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

#endif /* IMUARM_LE_H */
