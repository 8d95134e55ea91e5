/* mps2-an385 board support: CMSDK APB UART0 and timer0, SysTick, NVIC, semihosting exit. */
#include "board.h"

#define REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* CMSDK APB UART0 */
#define UART0 0x40004000u
#define UART_DATA REG(UART0 + 0x00u)
#define UART_STATE REG(UART0 + 0x04u)
#define UART_CTRL REG(UART0 + 0x08u)
#define UART_INT REG(UART0 + 0x0Cu)
#define UART_BAUDDIV REG(UART0 + 0x10u)
#define UART_STATE_TXFULL 0x01u
#define UART_STATE_RXFULL 0x02u
#define UART_CTRL_TX_EN 0x01u
#define UART_CTRL_RX_EN 0x02u
#define UART_CTRL_TX_INT 0x04u
#define UART_CTRL_RX_INT 0x08u
/* CMSDK APB timer0 */
#define TIMER0 0x40000000u
#define TIMER_CTRL REG(TIMER0 + 0x00u)
#define TIMER_VALUE REG(TIMER0 + 0x04u)
#define TIMER_RELOAD REG(TIMER0 + 0x08u)
#define TIMER_INT REG(TIMER0 + 0x0Cu)
/* Cortex-M system control */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER0 REG(0xE000E100u)

#define SYSCLK_HZ 25000000u
#define TICKS_PER_US (SYSCLK_HZ / 1000000u)
#define SYSTICK_RELOAD 0x00FFFFFFu /* full 24 bits: 0.67 s per wrap at 25 MHz */
#define IRQ_UART0_RX 0u
#define IRQ_UART0_TX 1u
#define IRQ_TIMER0 8u

#define RX_RING 256u

static volatile uint8_t rx_ring[RX_RING];
static volatile uint32_t rx_head, rx_tail; /* written by the ISR / by the main loop only */
static volatile uint32_t systick_wraps;

void SysTick_Handler(void);
void UART0_RX_Handler(void);
void UART0_TX_Handler(void);
void TIMER0_Handler(void);

void SysTick_Handler(void) { systick_wraps++; }

/* Move what the UART holds into the ring. */
static void rx_drain(void) {
    while (UART_STATE & UART_STATE_RXFULL) {
        uint8_t b = (uint8_t)UART_DATA;
        if (rx_head - rx_tail < RX_RING) {
            rx_ring[rx_head % RX_RING] = b; /* a full ring drops: the host's retry covers it */
            rx_head++;
        }
    }
}

void UART0_RX_Handler(void) {
    /* clear first, then drain: a byte that lands after the last check raises the interrupt again (cleared
     * after the drain, it would sit in the data register with no interrupt, and reception would stop) */
    UART_INT = 0x02u;
    rx_drain();
}

void UART0_TX_Handler(void) {
    UART_INT = 0x01u; /* the wake-up was the point */
    UART_CTRL &= ~UART_CTRL_TX_INT;
}

void TIMER0_Handler(void) {
    TIMER_INT = 0x01u;
    TIMER_CTRL = 0u;
}

uint32_t board_ticks(void *ctx) {
    uint32_t wraps, val;
    (void)ctx;
    do {
        wraps = systick_wraps;
        val = SYST_CVR;
    } while (wraps != systick_wraps);
    return (wraps << 24) | (SYSTICK_RELOAD - val);
}

static uint32_t now_us(void *ctx) {
    /* 2^32 ticks / 25 = 171.8 s; the 32-bit us counter must wrap at 2^32 us, so extend to 64 bits */
    static uint32_t last_ticks, high;
    uint32_t t = board_ticks(ctx);
    uint64_t ticks64;
    if (t < last_ticks) {
        high++;
    }
    last_ticks = t;
    ticks64 = ((uint64_t)high << 32) | t;
    return (uint32_t)(ticks64 / TICKS_PER_US);
}

static void delay_us(void *ctx, uint32_t us) {
    uint32_t t0 = now_us(ctx);
    while (now_us(ctx) - t0 < us) {}
}

static size_t uart_read(void *ctx, uint8_t *data, size_t cap) {
    size_t n = 0u;
    (void)ctx;
    __asm__ volatile("cpsid i" ::: "memory");
    rx_drain(); /* belt and braces: never rely on the interrupt alone */
    __asm__ volatile("cpsie i" ::: "memory");
    while (n < cap && rx_tail != rx_head) {
        data[n++] = rx_ring[rx_tail % RX_RING];
        rx_tail++;
    }
    return n;
}

static size_t uart_write(void *ctx, const uint8_t *data, size_t n) {
    size_t i = 0u;
    (void)ctx;
    while (i < n && !(UART_STATE & UART_STATE_TXFULL)) {
        UART_DATA = data[i++];
    }
    return i;
}

static const ImuUart uart_hal = {uart_read, uart_write, 0};
static const ImuClock clock_hal = {now_us, delay_us, 0};

const ImuUart *board_uart(void) { return &uart_hal; }

const ImuClock *board_clock(void) { return &clock_hal; }

void board_init(void) {
    UART_BAUDDIV = 16u;
    UART_CTRL = UART_CTRL_TX_EN | UART_CTRL_RX_EN | UART_CTRL_RX_INT;
    SYST_RVR = SYSTICK_RELOAD;
    SYST_CVR = 0u;
    SYST_CSR = 0x7u; /* processor clock, interrupt on wrap, enable */
    while (SYST_CVR == 0u) {
        /* the cleared counter reloads on its first tick; reading 0 before that would look like a wrap */
    }
    NVIC_ISER0 = (1u << IRQ_UART0_RX) | (1u << IRQ_UART0_TX) | (1u << IRQ_TIMER0);
    __asm__ volatile("cpsie i" ::: "memory");
}

void board_puts(const char *s) {
    while (*s != '\0') {
        while (UART_STATE & UART_STATE_TXFULL) {}
        UART_DATA = (uint8_t)*s++;
    }
}

int board_rx_pending(void) { return rx_tail != rx_head || (UART_STATE & UART_STATE_RXFULL) != 0u; }

int board_tx_ready(void) { return !(UART_STATE & UART_STATE_TXFULL); }

void board_sleep(uint32_t wait_us, int tx_waiting) {
    /* interrupts off around the check: a byte arriving between check and WFI still ends the WFI */
    __asm__ volatile("cpsid i" ::: "memory");
    if (!board_rx_pending() && !(tx_waiting && board_tx_ready())) {
        if (tx_waiting) {
            UART_CTRL |= UART_CTRL_TX_INT;
        }
        if (wait_us > 0u) {
            TIMER_CTRL = 0u;
            TIMER_INT = 0x01u;
            TIMER_RELOAD = 0u;
            TIMER_VALUE = wait_us * TICKS_PER_US;
            TIMER_CTRL = 0x09u; /* enable, interrupt */
            __asm__ volatile("wfi" ::: "memory");
        }
    }
    __asm__ volatile("cpsie i" ::: "memory");
}

void board_exit(int status) {
    /* ARM semihosting SYS_EXIT_EXTENDED (0x20): {ADP_Stopped_ApplicationExit, status} */
    volatile uint32_t block[2];
    block[0] = 0x20026u;
    block[1] = (uint32_t)status;
    __asm__ volatile("mov r0, #0x20\n\tmov r1, %0\n\tbkpt 0xab" : : "r"(block) : "r0", "r1", "memory");
    for (;;) {}
}
