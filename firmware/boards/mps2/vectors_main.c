/* mps2-an385 image that runs the shared filter vectors, prints the quaternions' bits and the cost in SysTick
 * ticks on UART0, then leaves QEMU. Under `-icount shift=0` one tick is 40 guest instructions. */
#include "board.h"
#include "vectors.h"

static void write_uart(void *ctx, const char *text) {
    (void)ctx;
    board_puts(text);
}

/* Ticks for a loop of exactly 2 x 100000 instructions (subs, bne): checks the 40 instructions per tick. */
static uint32_t calibration_ticks(void) {
    uint32_t n = 100000u, t0 = board_ticks(0);
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    return board_ticks(0) - t0;
}

static void put_calibration(uint32_t ticks) {
    char line[40] = "CALIB 200000 ";
    char digits[11];
    int n = 0, i = 13;
    do {
        digits[n++] = (char)('0' + (int)(ticks % 10u));
        ticks /= 10u;
    } while (ticks != 0u);
    while (n > 0) {
        line[i++] = digits[--n];
    }
    line[i++] = '\n';
    line[i] = '\0';
    board_puts(line);
}

int main(void) {
    ImuVectorsIo io = {write_uart, 0, board_ticks, 0};
    board_init();
    put_calibration(calibration_ticks());
    imu_vectors_run(&io);
    board_exit(0);
    return 0;
}
