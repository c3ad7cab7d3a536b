/* softik_board_sim: run an AVR firmware (ELF) in a simulated Arduino Uno (ATmega328P, 16 MHz)
 * with libsimavr, its UART bridged to a pseudo-terminal, counting step pulses.
 *
 *   softik_board_sim FIRMWARE.elf
 *
 * stdout, line by line (flushed):
 *   PTY <path>                        first line: open <path> as the board's serial port
 *   STEPS <first_us> <last_us> <c0> <c1>
 *       after each burst of step pulses (no pulse for QUIET_US of simulated time): the
 *       simulated times [us since power-on] of the burst's first and last pulse, and each
 *       motor's signed pulse count since power-on (a rising edge on STEP counts +1 when DIR is
 *       high, -1 when it is low, as the sketch drives them).
 * Pins are the sketch's (firmware/softik_board/softik_board.ino): motor 0 STEP D2 DIR D5,
 * motor 1 STEP D3 DIR D6 (PORTD bits). simavr's own messages go to stderr.
 *
 * The bridge is simavr's uart_pty part: a thread that moves bytes between the pty and UART0,
 * feeding the AVR only while its receive FIFO has room (xon/xoff irqs), so the firmware sees
 * bytes at the line's pace. It keeps the slave side open itself, so the host may open and close
 * the port at will; opening it does not reset the simulated board (a real Uno resets).
 * The simulation runs as fast as the host CPU allows, not in real time.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "avr_ioport.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "uart_pty.h"

#define N_MOTORS 2
#define QUIET_US 100000 /* a burst ends after this long without a pulse [us, simulated]; the
                          * longest gap inside a move is 0.73/sqrt(accel) s: 60 ms at 150 steps/s^2 */

static const int STEP_BIT[N_MOTORS] = {2, 3}; /* PORTD */
static const int DIR_BIT[N_MOTORS] = {5, 6};

static avr_t *avr;
static uart_pty_t pty;
static avr_irq_t *dir_irq[N_MOTORS];
static long count[N_MOTORS];
static uint32_t step_level[N_MOTORS];
static avr_cycle_count_t first = 0, last = 0;
static int in_burst = 0;
static volatile sig_atomic_t stop = 0;
static FILE *out; /* the real stdout: simavr prints its messages on stdout, sent to stderr */

static unsigned long long usec(avr_cycle_count_t cycles) {
    return (unsigned long long)(cycles / (avr->frequency / 1000000));
}

static avr_cycle_count_t burst_end(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a, (void)when, (void)param;
    fprintf(out, "STEPS %llu %llu %ld %ld\n", usec(first), usec(last), count[0], count[1]);
    fflush(out);
    in_burst = 0;
    return 0;
}

static void step_edge(avr_irq_t *irq, uint32_t value, void *param) {
    int i = (int)(intptr_t)param;
    (void)irq;
    uint32_t was = step_level[i];
    step_level[i] = value;
    if (!value || was)
        return;
    count[i] += dir_irq[i]->value ? 1 : -1;
    if (!in_burst) {
        first = avr->cycle;
        in_burst = 1;
    }
    last = avr->cycle;
    avr_cycle_timer_register_usec(avr, QUIET_US, burst_end, NULL);
}

static void on_signal(int sig) {
    (void)sig;
    stop = 1;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf\n", argv[0]);
        return 2;
    }
    out = fdopen(dup(STDOUT_FILENO), "w");
    dup2(STDERR_FILENO, STDOUT_FILENO); /* simavr's banners ("Loaded ...", uart_pty's) */
    elf_firmware_t fw = {0};
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "%s: cannot read ELF firmware %s\n", argv[0], argv[1]);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "%s: this libsimavr has no atmega328p core\n", argv[0]);
        return 1;
    }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &fw);
    avr->frequency = 16000000; /* the Uno's crystal (the ELF carries no .mmcu section) */

    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    fflush(stdout);
    if (!pty.port[0].s) {
        fprintf(stderr, "%s: could not open a pseudo-terminal\n", argv[0]);
        return 1;
    }

    for (int i = 0; i < N_MOTORS; i++) {
        avr_irq_t *step = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), STEP_BIT[i]);
        dir_irq[i] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), DIR_BIT[i]);
        avr_irq_register_notify(step, step_edge, (void *)(intptr_t)i);
    }
    fprintf(out, "PTY %s\n", pty.port[0].slavename);
    fflush(out);

    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    int state = cpu_Running;
    while (!stop && state != cpu_Done && state != cpu_Crashed)
        state = avr_run(avr);
    if (state == cpu_Crashed) {
        fprintf(stderr, "%s: the firmware crashed at pc 0x%04x\n", argv[0], avr->pc);
        return 1;
    }
    return 0;
}
