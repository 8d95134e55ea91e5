/* HAL: the device clock (free-running microseconds) and the short waits of sensor start-up. */
#ifndef IMUARM_FW_HAL_CLOCK_H
#define IMUARM_FW_HAL_CLOCK_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * now_us is the device time of the protocol (t_us): a free-running counter that wraps at 2^32 us. The app never
 * reads it itself (time is passed in); the board reads it and hands it over. delay_us is a busy wait used only
 * while a chip starts (ITG-3200 reset and PLL lock, about 2 ms), never in the sampling path.
 */
typedef struct {
    uint32_t (*now_us)(void *ctx);
    void (*delay_us)(void *ctx, uint32_t us);
    void *ctx;
} ImuClock;

/** 1 when time a is at or after time b on the wrapping us counter (they are less than 2^31 us apart). */
static inline int imu_time_reached(uint32_t a, uint32_t b) { return ((uint32_t)(a - b) & 0x80000000ul) == 0u; }

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_HAL_CLOCK_H */
