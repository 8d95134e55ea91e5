/* The shared filter vectors run through the firmware's own conversion and imu_ahrs, printed bit for bit. */
#ifndef IMUARM_FW_VECTORS_H
#define IMUARM_FW_VECTORS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Where the text goes and, for cost figures, a tick counter (may be NULL: ticks print as 0). */
typedef struct {
    void (*write)(void *ctx, const char *text);
    void *ctx;
    uint32_t (*ticks)(void *ctx); /* free-running, counting up */
    void *ticks_ctx;
} ImuVectorsIo;

/**
 * Run ahrs_vectors.h twice through imu_calblob_counts_to_si (nominal scales) and imu_ahrs_update: "9d" with the
 * magnetometer where a sample is fresh and not overflowed, "6d" without it. Prints
 *   VECTORS <n> <rate_hz>
 *   Q <pass> <k> <w> <x> <y> <z> <status>      quaternion after sample k, each double as 16 hex digits
 *   COST <pass> <updates> <total ticks> <min> <max>   ticks spent in imu_ahrs_update
 *   END
 * Returns the number of lines written.
 */
unsigned imu_vectors_run(const ImuVectorsIo *io);

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_VECTORS_H */
