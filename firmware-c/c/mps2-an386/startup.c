/* Start-up for QEMU's mps2-an386 (Cortex-M4F) with newlib's semihosting
 * runtime (rdimon): the vector table, the FPU switched on, then newlib's
 * crt0 `_start` (bss, argv from the semihosting command line, main, exit). */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t __stack_top;
extern void _start(void);

void reset_handler(void);
void fault_handler(void);

/* Initial stack pointer, reset and the fault vectors. */
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&__stack_top,
    (uintptr_t)reset_handler,
    (uintptr_t)fault_handler, /* NMI */
    (uintptr_t)fault_handler, /* HardFault */
    (uintptr_t)fault_handler, /* MemManage */
    (uintptr_t)fault_handler, /* BusFault */
    (uintptr_t)fault_handler, /* UsageFault */
};

void reset_handler(void) {
    /* CPACR: full access to CP10 and CP11 (the FPU) before any float. */
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
    *cpacr |= 0xFu << 20;
    __asm volatile("dsb\n\tisb" ::: "memory");
    /* FPSCR = 0: round to nearest, no flush-to-zero, no default NaN (the
     * mode the library's outputs are bit-exact in; see docs/embedding.md). */
    __asm volatile("vmsr fpscr, %0" ::"r"(0u));
    _start();
    for (;;) {
    }
}

void fault_handler(void) { exit(3); }

/* The library's panic hook: a real application turns the gates off here. */
void gfm_panic(void) {
    exit(4);
}
