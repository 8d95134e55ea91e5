/* HAL: the UART to the radio (XBee in transparent mode), non-blocking in both directions. */
#ifndef IMUARM_FW_HAL_UART_H
#define IMUARM_FW_HAL_UART_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * A port buffers received bytes (interrupt into a ring, or the peripheral's FIFO) and accepts bytes to send as
 * long as it has room. Neither call waits.
 */
typedef struct {
    size_t (*read)(void *ctx, uint8_t *data, size_t cap);      /* received bytes, up to cap; 0 if none */
    size_t (*write)(void *ctx, const uint8_t *data, size_t n); /* bytes accepted for sending, 0..n */
    void *ctx;
} ImuUart;

#ifdef __cplusplus
}
#endif

#endif /* IMUARM_FW_HAL_UART_H */
