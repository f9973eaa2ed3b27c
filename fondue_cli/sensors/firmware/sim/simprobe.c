/*
 * fondue-simprobe: firmware-in-the-loop harness for the fondue PT1000 probe.
 *
 * Runs the real firmware ELF (../temp_sensor.ino built by ../Makefile) on a simulated
 * ATmega328P at 16 MHz (libsimavr), bridges its UART0 to a pseudo-terminal, and stands in
 * for the MAX31865 RTD-to-digital converter and the PT1000 on the SPI bus, as the
 * MAX31865 datasheet (rev. 5, Maxim) specifies:
 *
 *   - registers 00h-07h read at 0Xh and written at 8Xh, address auto-increment while CS
 *     stays low (wrapping 7Fh->00h / FFh->80h), FFh from invalid addresses, read-only
 *     registers unchanged by writes;
 *   - self-clearing bits: 1-shot (D5, until the conversion is done), fault-detection cycle
 *     (D3:D2, until the cycle is done), fault-status clear (D1, at once);
 *   - a 1-shot conversion starts on the CS rising edge only, and only with VBIAS on; it
 *     takes 62.5 ms (50 Hz filter) or 52 ms (60 Hz) and compares the result with the
 *     threshold registers (high: code >= threshold, low: code <= threshold);
 *   - the fault status register latches until the fault-status clear bit is written;
 *   - SPI mode 1 or 3, MSB first, SCLK <= 5 MHz. simavr does not model CPOL/CPHA, so the
 *     harness reads SPCR at every byte.
 *
 * Anything the firmware does that the datasheet (or the fondue protocol's 115200 baud 8N1)
 * does not allow is a protocol violation: the harness prints "VIOLATION <what>" on stdout
 * and stderr and exits with status 3.
 *
 * Usage: fondue-simprobe [options] FIRMWARE.elf
 *   --temperature C   probe temperature, degC (default 20)
 *   --fault KIND      open | short | nochip | none (default none)
 *   --rref OHM        reference resistor (default 4300)   --r0 OHM  probe R0 (default 1000)
 *   --wires N         2, 3 or 4 wires to the probe (default 2)
 *   --realtime        pace the simulation to wall-clock time (otherwise as fast as it goes)
 *   --link PATH       also make PATH a symlink to the pty (removed on exit)
 *   --boot-delay-ms N start the MCU N ms after the host first opens the pty (default 50)
 *
 * The MCU is held in reset until a host opens the pty, as a Nano is reset by its USB
 * serial chip when the port is opened (and pyserial flushes its input on open, which would
 * eat anything printed before). stdout is the control channel: the first line is
 * "PTY /dev/pts/N"; then each command read on stdin is acknowledged with one line,
 * "OK ..." or "ERR ...":
 *   temp C | fault open|short|nochip|none | pause | resume | status | quit
 * End of stdin ends the harness (status 0), so that it never outlives its parent.
 *
 * Licence: this program links libsimavr, which is GPL-3.0-or-later, so the built program
 * is GPL-3.0-or-later too. It is a test tool: fondue never links it and talks to it only
 * through the pty and the pipes above.
 */

#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_cycle_timers.h"
#include "sim_time.h"
#include "avr_ioport.h"
#include "avr_spi.h"
#include "avr_uart.h"

/* ATmega328P data-space addresses (datasheet, register summary) */
#define SPCR 0x4C
#define SPSR 0x4D
#define UCSR0A 0xC0
#define UCSR0B 0xC1
#define UCSR0C 0xC2
#define UBRR0L 0xC4
#define UBRR0H 0xC5
#define SPCR_SPE 0x40
#define SPCR_DORD 0x20
#define SPCR_MSTR 0x10
#define SPCR_CPOL 0x08
#define SPCR_CPHA 0x04
#define SPSR_SPI2X 0x01
#define UCSR0A_U2X 0x02
#define UCSR0B_RXEN 0x10
#define UCSR0B_UCSZ2 0x04

#define F_CPU 16000000u
#define PROTOCOL_BAUD 115200.0

/* MAX31865 configuration bits */
#define CFG_BIAS 0x80
#define CFG_AUTO 0x40
#define CFG_1SHOT 0x20
#define CFG_3WIRE 0x10
#define CFG_FAULT_CYCLE 0x0C
#define CFG_FAULT_CLEAR 0x02
#define CFG_50HZ 0x01
/* fault status bits */
#define FAULT_RTD_HIGH 0x80
#define FAULT_RTD_LOW 0x40
#define FAULT_REFIN_HIGH 0x20

#define BIAS_SETTLE_US 1050 /* 10.5 time constants of a 100 us input filter */
#define FAULT_CYCLE_US 600  /* automatic fault-detection cycle, worst case */
#define SLICE 4000          /* instructions between two looks at the pty and stdin */

enum fault { FAULT_NONE, FAULT_OPEN, FAULT_SHORT, FAULT_NOCHIP };
static const char *fault_names[] = {"none", "open", "short", "nochip"};

static struct {
	double celsius, rref, r0;
	int wires, realtime, boot_delay_ms;
	enum fault fault;
	const char *link, *elf;
} opt = {20.0, 4300.0, 1000.0, 2, 0, 50, FAULT_NONE, NULL, NULL};

static avr_t *avr;
static FILE *ctl; /* the control channel: the original stdout */
static int master = -1;
static char slave_name[128];

static struct {
	uint8_t reg[8];
	int cs_low, byte_index, cpol_at_select;
	uint8_t addr;
	int oneshot_requested, cycle_requested;
	int converting, cycle_running;
	uint16_t sampled_code;
	avr_cycle_count_t bias_on_since;
	unsigned conversions;
} chip;

/* ---- helpers --------------------------------------------------------------------- */

static double sim_seconds(void) { return avr ? (double)avr->cycle / F_CPU : 0.0; }

static void ctl_line(const char *fmt, ...) {
	va_list ap;
	va_start(ap, fmt);
	vfprintf(ctl, fmt, ap);
	va_end(ap);
	fputc('\n', ctl);
	fflush(ctl);
}

static void violation(const char *fmt, ...) {
	char what[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(what, sizeof what, fmt, ap);
	va_end(ap);
	fprintf(stderr, "simprobe: VIOLATION at t=%.6f s: %s\n", sim_seconds(), what);
	ctl_line("VIOLATION %s (t=%.6f s)", what, sim_seconds());
	exit(3);
}

static void remove_link(void) {
	if (opt.link) unlink(opt.link);
}

static void on_signal(int sig) {
	(void)sig;
	exit(0); /* runs remove_link */
}

/* IEC 60751 Callendar-Van Dusen: R = R0 (1 + A t + B t^2 [+ C (t - 100) t^3 below 0 degC]) */
static double cvd_resistance(double t) {
	const double A = 3.9083e-3, B = -5.775e-7, C = -4.183e-12;
	double r = 1.0 + A * t + B * t * t;
	if (t < 0) r += C * (t - 100.0) * t * t * t;
	return opt.r0 * r;
}

/* the ADC's ratio code R / RREF * 2^15, rounded, at full scale when the probe is open */
static uint16_t probe_code(void) {
	if (opt.fault == FAULT_OPEN) return 0x7FFF;
	if (opt.fault == FAULT_SHORT) return 0;
	double code = floor(cvd_resistance(opt.celsius) / opt.rref * 32768.0 + 0.5);
	return code < 0 ? 0 : code > 0x7FFF ? 0x7FFF : (uint16_t)code;
}

/* ---- MAX31865 ---------------------------------------------------------------------- */

static avr_cycle_count_t conversion_done(avr_t *a, avr_cycle_count_t when, void *param) {
	(void)a; (void)when; (void)param;
	uint16_t code = chip.sampled_code;
	uint16_t high = (uint16_t)(chip.reg[3] << 8 | chip.reg[4]) >> 1;
	uint16_t low = (uint16_t)(chip.reg[5] << 8 | chip.reg[6]) >> 1;
	chip.reg[1] = code >> 7;
	chip.reg[2] = (uint8_t)(code << 1);
	if (code >= high) chip.reg[7] |= FAULT_RTD_HIGH;
	if (code <= low) chip.reg[7] |= FAULT_RTD_LOW;
	chip.reg[0] &= ~CFG_1SHOT;
	chip.converting = 0;
	return 0;
}

static avr_cycle_count_t fault_cycle_done(avr_t *a, avr_cycle_count_t when, void *param) {
	(void)a; (void)when; (void)param;
	if (opt.fault == FAULT_OPEN) chip.reg[7] |= FAULT_REFIN_HIGH;
	chip.reg[0] &= ~CFG_FAULT_CYCLE;
	chip.cycle_running = 0;
	return 0;
}

static void start_conversion(void) {
	if (!(chip.reg[0] & CFG_BIAS))
		violation("1-shot conversion triggered with VBIAS off (config 0x%02x)", chip.reg[0]);
	double settled = avr_cycles_to_usec(avr, avr->cycle - chip.bias_on_since);
	if (settled < BIAS_SETTLE_US)
		violation("1-shot conversion %.0f us after VBIAS was switched on; the input filter "
		          "needs 10.5 time constants (>= %d us)", settled, BIAS_SETTLE_US);
	int three_wire = (chip.reg[0] & CFG_3WIRE) != 0;
	if (three_wire != (opt.wires == 3))
		violation("converter set for %s connection but the probe has %d wires",
		          three_wire ? "a 3-wire" : "a 2/4-wire", opt.wires);
	chip.sampled_code = probe_code(); /* the RTD voltage is sampled when CS goes high */
	chip.converting = 1;
	chip.conversions++;
	chip.reg[0] |= CFG_1SHOT;
	uint32_t us = chip.reg[0] & CFG_50HZ ? 62500 : 52000;
	avr_cycle_timer_register_usec(avr, us, conversion_done, NULL);
}

static void start_fault_cycle(void) {
	chip.cycle_running = 1;
	chip.reg[0] = (chip.reg[0] & ~CFG_FAULT_CYCLE) | 0x04; /* reads 01b while it runs */
	avr_cycle_timer_register_usec(avr, FAULT_CYCLE_US, fault_cycle_done, NULL);
}

static void write_config(uint8_t v) {
	uint8_t old = chip.reg[0];
	if (chip.converting)
		violation("configuration written (0x%02x) during a conversion", v);
	if (chip.cycle_running)
		violation("configuration written (0x%02x) during the fault-detection cycle", v);
	if ((old & CFG_AUTO) && ((old ^ v) & CFG_50HZ))
		violation("50/60 Hz filter changed in automatic conversion mode");
	if ((v & CFG_FAULT_CLEAR) && (v & (CFG_1SHOT | CFG_FAULT_CYCLE)))
		violation("fault-status clear written as 0x%02x: D5, D3 and D2 must be 0 with it", v);
	int cycle = (v & CFG_FAULT_CYCLE) >> 2;
	if (cycle == 1) {
		if ((v & 0xE2) != 0x80)
			violation("automatic fault detection needs 100X010Xb (VBIAS on, normally off, no "
			          "1-shot), got 0x%02x", v);
		chip.cycle_requested = 1;
	} else if (cycle) {
		violation("manual fault-detection cycle (D3:D2 = %d) requested; the fondue firmware "
		          "uses the automatic one and this harness emulates only that", cycle);
	}
	if (v & CFG_1SHOT) {
		if (v & CFG_AUTO) violation("1-shot written in automatic conversion mode (0x%02x)", v);
		chip.oneshot_requested = 1;
	}
	if (!(old & CFG_BIAS) && (v & CFG_BIAS)) chip.bias_on_since = avr->cycle;
	if (v & CFG_FAULT_CLEAR) chip.reg[7] = 0;
	/* D1 self-clears at once; D5 and D3:D2 read back set only once the chip acts on them */
	chip.reg[0] = v & ~(CFG_FAULT_CLEAR | CFG_1SHOT | CFG_FAULT_CYCLE);
}

static void write_register(uint8_t reg, uint8_t v) {
	if (reg == 0) write_config(v);
	else if (reg >= 3 && reg <= 6) chip.reg[reg] = v;
	else if (reg < 8) violation("write of 0x%02x to read-only register %02Xh", v, reg);
	else violation("write of 0x%02x to invalid address %02Xh", v, reg | 0x80);
}

static uint8_t read_register(uint8_t reg) {
	if (reg >= 8) return 0xFF;
	if ((reg == 1 || reg == 2) && chip.converting)
		violation("RTD register %02Xh read during a conversion (the result is not ready)", reg);
	if (reg == 7 && chip.cycle_running)
		violation("fault status read before the fault-detection cycle finished");
	if ((reg == 1 || reg == 2) && (chip.reg[0] & CFG_AUTO) && (chip.reg[0] & CFG_BIAS)) {
		/* automatic mode converts continuously: model it as always fresh */
		chip.sampled_code = probe_code();
		conversion_done(avr, 0, NULL);
	}
	if (reg == 2) return (chip.reg[2] & 0xFE) | (chip.reg[7] ? 1 : 0);
	return chip.reg[reg];
}

static void check_spi_mode(void) {
	uint8_t spcr = avr->data[SPCR];
	if ((spcr & (SPCR_SPE | SPCR_MSTR)) != (SPCR_SPE | SPCR_MSTR))
		violation("SPI byte with SPCR=0x%02x: the AVR must be the enabled master", spcr);
	if (!(spcr & SPCR_CPHA))
		violation("SPI mode %d (SPCR=0x%02x); the MAX31865 supports modes 1 and 3 only",
		          (spcr & SPCR_CPOL) ? 2 : 0, spcr);
	if (spcr & SPCR_DORD) violation("SPI sends LSB first; the MAX31865 wants MSB first");
	if ((spcr & SPCR_CPOL) != chip.cpol_at_select)
		violation("SPI clock polarity changed after CS fell (the MAX31865 samples it then)");
	static const int divider[4] = {4, 16, 64, 128};
	int div = divider[spcr & 3] / (avr->data[SPSR] & SPSR_SPI2X ? 2 : 1);
	if (F_CPU / div > 5000000)
		violation("SCLK at %u Hz; the MAX31865 allows 5 MHz at most", F_CPU / div);
}

/* a byte clocked out by the AVR (MOSI); the answer goes back on MISO */
static void spi_byte(struct avr_irq_t *irq, uint32_t mosi, void *param) {
	(void)irq;
	avr_irq_t *miso_irq = param;
	check_spi_mode();
	if (!chip.cs_low) violation("SPI byte 0x%02x clocked while CS (D10) is high", mosi);
	uint8_t miso = 0xFF;
	if (chip.byte_index++ == 0) {
		chip.addr = mosi;
	} else {
		if (chip.addr & 0x80) write_register(chip.addr & 0x7F, mosi);
		else miso = read_register(chip.addr);
		chip.addr = (chip.addr & 0x80) | ((chip.addr + 1) & 0x7F);
	}
	if (opt.fault == FAULT_NOCHIP) miso = 0xFF; /* nothing drives MISO */
	avr_raise_irq(miso_irq, miso);
}

static void cs_changed(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq; (void)param;
	int low = !value;
	if (low == chip.cs_low) return;
	chip.cs_low = low;
	if (low) {
		chip.byte_index = 0;
		chip.cpol_at_select = avr->data[SPCR] & SPCR_CPOL;
		chip.oneshot_requested = chip.cycle_requested = 0;
		return;
	}
	if (opt.fault == FAULT_NOCHIP) return;
	if (chip.oneshot_requested) start_conversion();
	if (chip.cycle_requested) start_fault_cycle();
}

/* ---- UART <-> pty ------------------------------------------------------------------ */

static struct {
	uint8_t rx[4096], tx[8192];
	size_t rx_head, rx_len, tx_len;
	int feeding, host_open, checked;
	avr_irq_t *input;
} uart;

static double uart_baud(void) {
	unsigned ubrr = (avr->data[UBRR0L] | avr->data[UBRR0H] << 8) & 0x0FFF;
	return (double)F_CPU / ((avr->data[UCSR0A] & UCSR0A_U2X ? 8 : 16) * (ubrr + 1.0));
}

static void check_uart(void) {
	if (uart.checked) return;
	uart.checked = 1;
	double baud = uart_baud();
	if (fabs(baud / PROTOCOL_BAUD - 1.0) > 0.025)
		violation("UART0 runs at %.0f baud; the protocol is %.0f baud", baud, PROTOCOL_BAUD);
	if ((avr->data[UCSR0C] & 0x3E) != 0x06 || (avr->data[UCSR0B] & UCSR0B_UCSZ2))
		violation("UART0 frame is not 8N1 (UCSR0B=0x%02x UCSR0C=0x%02x)",
		          avr->data[UCSR0B], avr->data[UCSR0C]);
}

/* one byte from the host per character time, as a real line delivers them */
static avr_cycle_count_t feed_byte(avr_t *a, avr_cycle_count_t when, void *param) {
	(void)param;
	if (!uart.rx_len) {
		uart.feeding = 0;
		return 0;
	}
	uint8_t byte = uart.rx[uart.rx_head];
	uart.rx_head = (uart.rx_head + 1) % sizeof uart.rx;
	uart.rx_len--;
	if (a->data[UCSR0B] & UCSR0B_RXEN) { /* with the receiver off the byte is lost */
		check_uart();
		avr_raise_irq(uart.input, byte);
	}
	double cycles = 10.0 * F_CPU / uart_baud();
	return when + (avr_cycle_count_t)cycles;
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq; (void)param;
	check_uart();
	if (uart.tx_len < sizeof uart.tx) uart.tx[uart.tx_len++] = (uint8_t)value;
}

static void set_raw(void) {
	struct termios tio;
	if (tcgetattr(master, &tio) == 0) {
		cfmakeraw(&tio);
		tcsetattr(master, TCSANOW, &tio); /* on a master this sets the slave side */
	}
}

/* ---- stdin commands ---------------------------------------------------------------- */

static int running = 0, paused = 0;

static void command(char *line) {
	char word[32] = "", arg[64] = "";
	int n = sscanf(line, "%31s %63s", word, arg);
	if (n <= 0) return;
	if (!strcmp(word, "temp") && n == 2) {
		char *end;
		double t = strtod(arg, &end);
		if (*end || !(t >= -200.0 && t <= 850.0)) {
			ctl_line("ERR temp wants degC within -200 .. 850 (IEC 60751), got %s", arg);
			return;
		}
		opt.celsius = t;
		ctl_line("OK temp %.3f r=%.3f code=%u", t, cvd_resistance(t), probe_code());
	} else if (!strcmp(word, "fault") && n == 2) {
		for (int i = 0; i < 4; i++)
			if (!strcmp(arg, fault_names[i])) {
				opt.fault = (enum fault)i;
				ctl_line("OK fault %s", arg);
				return;
			}
		ctl_line("ERR fault wants open, short, nochip or none, got %s", arg);
	} else if (!strcmp(word, "pause")) {
		paused = 1;
		ctl_line("OK pause");
	} else if (!strcmp(word, "resume")) {
		paused = 0;
		ctl_line("OK resume");
	} else if (!strcmp(word, "status")) {
		ctl_line("OK status t=%.6f conversions=%u host=%d running=%d paused=%d fault=%s "
		         "temp=%.3f", sim_seconds(), chip.conversions, uart.host_open, running, paused,
		         fault_names[opt.fault], opt.celsius);
	} else if (!strcmp(word, "quit")) {
		ctl_line("OK quit");
		exit(0);
	} else {
		ctl_line("ERR unknown command: %s (temp C, fault KIND, pause, resume, status, quit)",
		         word);
	}
}

static void read_stdin(void) {
	static char buf[512];
	static size_t len;
	ssize_t r = read(STDIN_FILENO, buf + len, sizeof buf - 1 - len);
	if (r <= 0) {
		if (r < 0 && (errno == EAGAIN || errno == EINTR)) return;
		exit(0); /* our parent is gone */
	}
	len += (size_t)r;
	char *start = buf, *nl;
	while ((nl = memchr(start, '\n', len - (size_t)(start - buf)))) {
		*nl = '\0';
		command(start);
		start = nl + 1;
	}
	len -= (size_t)(start - buf);
	memmove(buf, start, len);
	if (len == sizeof buf - 1) len = 0; /* an absurd line: drop it */
}

/* ---- main loop --------------------------------------------------------------------- */

static double wall_now(void) {
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static double opened_at = -1, pace_wall;
static avr_cycle_count_t pace_cycle;

static void service(int timeout_ms) {
	struct pollfd fds[2] = {
		{master, POLLIN | (uart.tx_len && uart.host_open ? POLLOUT : 0), 0},
		{STDIN_FILENO, POLLIN, 0},
	};
	if (poll(fds, 2, timeout_ms) < 0) return;
	int open_now = !(fds[0].revents & POLLHUP);
	if (open_now && !uart.host_open) {
		set_raw(); /* a closed pty forgets its settings; an echoing one would loop */
		if (opened_at < 0) opened_at = wall_now();
	}
	uart.host_open = open_now;
	if (!open_now) uart.tx_len = 0; /* nobody listens: the bytes are lost */
	if (open_now && (fds[0].revents & POLLIN) && uart.rx_len < sizeof uart.rx) {
		uint8_t buf[512];
		size_t room = sizeof uart.rx - uart.rx_len;
		ssize_t r = read(master, buf, room < sizeof buf ? room : sizeof buf);
		for (ssize_t i = 0; i < r; i++)
			uart.rx[(uart.rx_head + uart.rx_len++) % sizeof uart.rx] = buf[i];
		if (r > 0 && !uart.feeding && running) {
			uart.feeding = 1;
			avr_cycle_timer_register(avr, 1, feed_byte, NULL);
		}
	}
	if (uart.tx_len && open_now) {
		ssize_t w = write(master, uart.tx, uart.tx_len);
		if (w > 0) {
			memmove(uart.tx, uart.tx + w, uart.tx_len - (size_t)w);
			uart.tx_len -= (size_t)w;
		}
	}
	if (fds[1].revents & (POLLIN | POLLHUP)) read_stdin();
	else if (!open_now && timeout_ms > 0 && poll(&fds[1], 1, timeout_ms) > 0)
		read_stdin(); /* a hung-up master polls ready at once: wait on stdin alone */
}

static void pace(void) {
	double ahead = (double)(avr->cycle - pace_cycle) / F_CPU - (wall_now() - pace_wall);
	if (ahead > 0.002) {
		struct timespec ts = {(time_t)ahead, (long)((ahead - (time_t)ahead) * 1e9)};
		nanosleep(&ts, NULL);
	} else if (ahead < -0.1) { /* fell behind (slow machine): do not try to catch up */
		pace_wall = wall_now();
		pace_cycle = avr->cycle;
	}
}

static void usage(void) {
	fprintf(stderr,
	        "usage: fondue-simprobe [--temperature C] [--fault open|short|nochip|none] "
	        "[--rref OHM] [--r0 OHM] [--wires 2|3|4] [--realtime] [--link PATH] "
	        "[--boot-delay-ms N] FIRMWARE.elf\n");
	exit(2);
}

int main(int argc, char **argv) {
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		const char *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "--realtime")) { opt.realtime = 1; continue; }
		if (a[0] != '-') { opt.elf = a; continue; }
		if (!v) usage();
		i++;
		if (!strcmp(a, "--temperature")) opt.celsius = atof(v);
		else if (!strcmp(a, "--rref")) opt.rref = atof(v);
		else if (!strcmp(a, "--r0")) opt.r0 = atof(v);
		else if (!strcmp(a, "--wires")) opt.wires = atoi(v);
		else if (!strcmp(a, "--link")) opt.link = v;
		else if (!strcmp(a, "--boot-delay-ms")) opt.boot_delay_ms = atoi(v);
		else if (!strcmp(a, "--fault")) {
			int found = 0;
			for (int k = 0; k < 4; k++)
				if (!strcmp(v, fault_names[k])) { opt.fault = (enum fault)k; found = 1; }
			if (!found) usage();
		} else usage();
	}
	if (!opt.elf || opt.wires < 2 || opt.wires > 4 || opt.rref <= 0 || opt.r0 <= 0) usage();

	/* libsimavr prints on stdout: keep the original stdout for the control channel only */
	ctl = fdopen(dup(STDOUT_FILENO), "w");
	dup2(STDERR_FILENO, STDOUT_FILENO);
	signal(SIGTERM, on_signal);
	signal(SIGINT, on_signal);
	signal(SIGHUP, on_signal);
	signal(SIGPIPE, SIG_IGN);
	atexit(remove_link);

	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	if (elf_read_firmware(opt.elf, &fw) != 0) {
		fprintf(stderr, "simprobe: cannot read firmware %s\n", opt.elf);
		return 2;
	}
	avr = avr_make_mcu_by_name("atmega328p");
	if (!avr) return 2;
	avr_init(avr);
	fw.frequency = avr->frequency = F_CPU;
	avr_load_firmware(avr, &fw);

	uint32_t flags = 0; /* no console echo of UART lines, no usleep on polled UCSR0A */
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	uart.input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
	                        uart_out, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT),
	                        spi_byte, avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT));
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 2), cs_changed,
	                        NULL);

	/* MAX31865 power-on state */
	memset(&chip, 0, sizeof chip);
	chip.reg[3] = chip.reg[4] = 0xFF;

	int slave;
	if (openpty(&master, &slave, slave_name, NULL, NULL) < 0) {
		perror("simprobe: openpty");
		return 2;
	}
	fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
	set_raw();
	close(slave); /* the master now sees POLLHUP until a host opens the slave */
	if (opt.link) {
		unlink(opt.link);
		if (symlink(slave_name, opt.link) != 0) {
			perror("simprobe: symlink");
			return 2;
		}
	}
	fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
	ctl_line("PTY %s", slave_name);

	for (;;) {
		if (!running) {
			service(20);
			if (opened_at >= 0 && wall_now() - opened_at >= opt.boot_delay_ms / 1000.0) {
				running = 1;
				pace_wall = wall_now();
				pace_cycle = avr->cycle;
				uart.rx_len = 0; /* bytes sent before the MCU ran are lost, as on a Nano */
			}
			continue;
		}
		if (paused) {
			service(20);
			pace_wall = wall_now();
			pace_cycle = avr->cycle;
			continue;
		}
		for (int i = 0; i < SLICE; i++) {
			int state = avr_run(avr);
			if (state == cpu_Done || state == cpu_Crashed) {
				fprintf(stderr, "simprobe: firmware %s at t=%.6f s\n",
				        state == cpu_Done ? "stopped" : "crashed", sim_seconds());
				ctl_line("CRASHED firmware %s", state == cpu_Done ? "stopped" : "crashed");
				return 4;
			}
		}
		service(0);
		if (opt.realtime) pace();
	}
}
