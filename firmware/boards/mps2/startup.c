/* Cortex-M3 start-up for mps2-an385: vector table, .data copy, .bss clear, then main. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UART0_RX_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UART0_TX_Handler(void) __attribute__((weak, alias("Default_Handler")));
void TIMER0_Handler(void) __attribute__((weak, alias("Default_Handler")));

typedef void (*Vector)(void);

/* 16 system exceptions, then the board's 32 interrupts (mps2-an385: UART0 RX 0, TX 1, TIMER0 8). */
__attribute__((section(".isr_vector"), used)) static const Vector vectors[16 + 32] = {(Vector)(uintptr_t)&_estack,
                                                                                      Reset_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      0,
                                                                                      0,
                                                                                      0,
                                                                                      0,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      0,
                                                                                      Default_Handler,
                                                                                      SysTick_Handler,
                                                                                      UART0_RX_Handler,
                                                                                      UART0_TX_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      TIMER0_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler,
                                                                                      Default_Handler};

void Reset_Handler(void) {
    uint32_t *src = &_sidata, *dst = &_sdata;
#if defined(__ARM_FP)
    /* Cortex-M4F build (mps2-an386): full access to CP10/CP11 before the first FP instruction */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; dst++) {
        *dst = 0u;
    }
    (void)main();
    for (;;) {}
}

void Default_Handler(void) {
    for (;;) {}
}
