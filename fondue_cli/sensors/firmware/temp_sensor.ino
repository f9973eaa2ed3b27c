// fondue PT1000 thermometer firmware (thesis 4.2.3, fig. 4.20).
//
// An Arduino Nano (ATmega328P, 16 MHz) reads a waterproof PT1000 probe through a
// MAX31865 RTD-to-digital converter on SPI and answers one command per line on its
// USB serial port at 115200 baud. PROTOCOL.md is the contract with the host; README.md
// has the wiring. Build with the Makefile beside this file (no IDE needed), or open it in
// the Arduino IDE as it is.
//
// Build options (-D..., or Makefile variables of the same name):
//   RTD_WIRES   2, 3 or 4 wires to the probe              (default 2)
//   FILTER_HZ   mains notch of the ADC filter, 50 or 60    (default 50)
//   RREF_OHM    reference resistor on the MAX31865 board   (default 4300)
//   R0_OHM      probe resistance at 0 degC (PT1000)        (default 1000)
//   TEMP_MIN_C, TEMP_MAX_C  fault-threshold window         (default -100 .. 300)
//   CS_PIN      chip-select pin of the MAX31865            (default 10)

#include <Arduino.h>
#include <SPI.h>
#include <avr/wdt.h>
#include <math.h>

#define FW_NAME "fondue-temp"
#define FW_VERSION "1.0.0"

#ifndef RTD_WIRES
#define RTD_WIRES 2
#endif
#ifndef FILTER_HZ
#define FILTER_HZ 50
#endif
#ifndef RREF_OHM
#define RREF_OHM 4300
#endif
#ifndef R0_OHM
#define R0_OHM 1000
#endif
#ifndef TEMP_MIN_C
#define TEMP_MIN_C -100
#endif
#ifndef TEMP_MAX_C
#define TEMP_MAX_C 300
#endif
#ifndef CS_PIN
#define CS_PIN 10
#endif

#if RTD_WIRES != 2 && RTD_WIRES != 3 && RTD_WIRES != 4
#error "RTD_WIRES must be 2, 3 or 4"
#endif
#if FILTER_HZ != 50 && FILTER_HZ != 60
#error "FILTER_HZ must be 50 or 60"
#endif
#if TEMP_MIN_C < -200 || TEMP_MAX_C > 850 || TEMP_MIN_C >= TEMP_MAX_C
#error "the threshold window must lie within -200 .. 850 degC (IEC 60751)"
#endif

// ---- MAX31865 registers (datasheet table 1); writes use address | 0x80 ----
static const uint8_t REG_CONFIG = 0x00;
static const uint8_t REG_RTD_MSB = 0x01;
static const uint8_t REG_HIGH_THRESHOLD_MSB = 0x03;
static const uint8_t REG_FAULT_STATUS = 0x07;
static const uint8_t WRITE_BIT = 0x80;

static const uint8_t CFG_BIAS = 0x80;
static const uint8_t CFG_1SHOT = 0x20;
static const uint8_t CFG_3WIRE = 0x10;
static const uint8_t CFG_FAULT_CYCLE_AUTO = 0x04;  // D3:D2 = 01
static const uint8_t CFG_FAULT_CYCLE_MASK = 0x0C;
static const uint8_t CFG_FAULT_CLEAR = 0x02;
static const uint8_t CFG_FILTER_50HZ = 0x01;

// fault status bits (datasheet tables 10-12)
static const uint8_t FAULT_RTD_HIGH = 0x80;    // above the high threshold
static const uint8_t FAULT_RTD_LOW = 0x40;     // at or below the low threshold
static const uint8_t FAULT_REFIN_HIGH = 0x20;  // REFIN- > 0.85 VBIAS: open RTD element
static const uint8_t FAULT_FORCE_OPEN = 0x18;  // REFIN- or RTDIN- < 0.85 VBIAS, FORCE- open
static const uint8_t FAULT_OVUV = 0x04;        // over/under-voltage on a protected input
static const uint8_t FAULT_UNEXPLAINED = 0x02; // (not a chip bit) fault flag but no status

// 2/4-wire, normally-off conversions, filter; VBIAS is on only around a conversion.
static const uint8_t CFG_BASE =
    (RTD_WIRES == 3 ? CFG_3WIRE : 0) | (FILTER_HZ == 50 ? CFG_FILTER_50HZ : 0);
// datasheet maximum 1-shot conversion time: 66 ms (50 Hz) or 55 ms (60 Hz)
static const uint16_t CONVERSION_MS = FILTER_HZ == 50 ? 66 : 55;
// VBIAS settles in 10.5 time constants of the input filter before a 1-shot
static const uint8_t BIAS_SETTLE_MS = 10;
static const uint16_t FULL_SCALE = 32768;  // 15-bit ratio code: R = code * RREF / 2^15

// IEC 60751 Callendar-Van Dusen coefficients
static const float CVD_A = 3.9083e-3;
static const float CVD_B = -5.775e-7;
static const float CVD_C = -4.183e-12;

// SPI mode 1 (mode 3 works too); the MAX31865 allows up to 5 MHz.
static const SPISettings MAX31865_SPI(1000000, MSBFIRST, SPI_MODE1);

static bool chip_ok;  // the MAX31865 answered its last setup and configuration

// .init3 runs before main(): after a watchdog reset the watchdog stays armed with its
// shortest period until WDRF is cleared, so disarm it before setup() can overrun it (boards
// with the old bootloader otherwise reset forever).
void early_watchdog_off(void) __attribute__((naked, used, section(".init3")));
void early_watchdog_off(void) {
  MCUSR = 0;
  wdt_disable();
}

// ---- SPI access -------------------------------------------------------------------

static void max_write(uint8_t reg, const uint8_t *data, uint8_t count) {
  SPI.beginTransaction(MAX31865_SPI);  // mode set before CS falls: the chip samples CPOL then
  digitalWrite(CS_PIN, LOW);
  SPI.transfer(reg | WRITE_BIT);
  for (uint8_t i = 0; i < count; i++) SPI.transfer(data[i]);
  digitalWrite(CS_PIN, HIGH);  // a 1-shot starts on this rising edge
  SPI.endTransaction();
}

static void max_read(uint8_t reg, uint8_t *data, uint8_t count) {
  SPI.beginTransaction(MAX31865_SPI);
  digitalWrite(CS_PIN, LOW);
  SPI.transfer(reg);
  for (uint8_t i = 0; i < count; i++) data[i] = SPI.transfer(0xFF);  // address auto-increments
  digitalWrite(CS_PIN, HIGH);
  SPI.endTransaction();
}

static void max_config(uint8_t value) { max_write(REG_CONFIG, &value, 1); }

static uint8_t max_read1(uint8_t reg) {
  uint8_t value;
  max_read(reg, &value, 1);
  return value;
}

// ---- Callendar-Van Dusen (IEC 60751) ------------------------------------------------

// R(T) = R0 (1 + A T + B T^2)                    for 0 <= T <= 850 degC
// R(T) = R0 (1 + A T + B T^2 + C (T - 100) T^3)  for -200 <= T < 0 degC
static float resistance_at(float t) {
  float r = 1.0f + CVD_A * t + CVD_B * t * t;
  if (t < 0) r += CVD_C * (t - 100.0f) * t * t * t;
  return R0_OHM * r;
}

// Inverse of resistance_at: above 0 degC the quadratic root, written without the
// cancellation of (-A + sqrt(A^2 - 4B(1 - R/R0))) / 2B; below 0 degC Newton's method on
// the quartic, started from that root.
static float celsius_at(float r) {
  float x = r / R0_OHM - 1.0f;
  float t = 2.0f * x / (CVD_A + sqrt(CVD_A * CVD_A + 4.0f * CVD_B * x));
  if (t >= 0) return t;
  for (uint8_t i = 0; i < 8; i++) {
    float f = resistance_at(t) - r;
    float df = R0_OHM * (CVD_A + 2.0f * CVD_B * t + CVD_C * (4.0f * t - 300.0f) * t * t);
    float step = f / df;
    t -= step;
    if (fabs(step) < 1e-4f) break;
  }
  return t;
}

static uint16_t code_at(float celsius) {
  return (uint16_t)(resistance_at(celsius) * FULL_SCALE / RREF_OHM + 0.5f);
}

// ---- MAX31865 operations ------------------------------------------------------------

// Put the chip in a known state: normally off, VBIAS off, faults cleared, threshold
// window written. Returns whether it answers (the configuration reads back).
static bool max_setup() {
  max_config(CFG_BASE | CFG_FAULT_CLEAR);
  uint16_t threshold_low = code_at(TEMP_MIN_C);  // 15-bit codes, as the RTD data
  uint16_t threshold_high = code_at(TEMP_MAX_C);
  uint8_t window[4] = {
      (uint8_t)(threshold_high >> 7), (uint8_t)(threshold_high << 1),
      (uint8_t)(threshold_low >> 7), (uint8_t)(threshold_low << 1)};
  max_write(REG_HIGH_THRESHOLD_MSB, window, 4);
  uint8_t back[4];
  max_read(REG_HIGH_THRESHOLD_MSB, back, 4);
  chip_ok = max_read1(REG_CONFIG) == CFG_BASE && memcmp(back, window, 4) == 0;
  return chip_ok;
}

// Automatic fault-detection cycle (config 100X010Xb); the D3:D2 bits self-clear when it is
// done, about 0.6 ms later. Returns the latched fault status afterwards.
static uint8_t max_fault_cycle() {
  max_config(CFG_BASE | CFG_BIAS | CFG_FAULT_CYCLE_AUTO);
  for (uint8_t i = 0; i < 50; i++) {
    delayMicroseconds(100);
    if ((max_read1(REG_CONFIG) & CFG_FAULT_CYCLE_MASK) == 0) break;
  }
  max_config(CFG_BASE);
  return max_read1(REG_FAULT_STATUS);
}

static const char *fault_name(uint8_t status, uint16_t code) {
  // below R0 / 10 (100 ohm for a PT1000), far under IEC 60751's -200 degC
  const uint16_t short_code = (uint16_t)(R0_OHM / 10.0 * FULL_SCALE / RREF_OHM);
  if ((status & FAULT_REFIN_HIGH) || ((status & FAULT_RTD_HIGH) && code >= 0x7FF0))
    return "OPEN";
  if ((status & FAULT_RTD_LOW) && code < short_code) return "SHORT";
  if (status & FAULT_OVUV) return "OVUV";
  if (status & FAULT_FORCE_OPEN) return "WIRING";
  if (status & FAULT_RTD_HIGH) return "HIGH";
  if (status & FAULT_RTD_LOW) return "LOW";
  return "UNKNOWN";
}

// One 1-shot conversion: VBIAS on, let it settle, trigger, wait the conversion time, read,
// VBIAS off. Returns the fault status (0 = good, -1 = the chip does not answer) and the
// 15-bit code.
static int16_t max_convert(uint16_t *code) {
  max_config(CFG_BASE | CFG_BIAS);
  if (max_read1(REG_CONFIG) != (CFG_BASE | CFG_BIAS)) {
    chip_ok = false;
    return -1;
  }
  delay(BIAS_SETTLE_MS);
  max_config(CFG_BASE | CFG_BIAS | CFG_1SHOT);
  delay(CONVERSION_MS);
  uint8_t raw[2];
  max_read(REG_RTD_MSB, raw, 2);
  max_config(CFG_BASE);
  *code = ((uint16_t)raw[0] << 8 | raw[1]) >> 1;
  if (!(raw[1] & 0x01)) return 0;
  uint8_t status = max_fault_cycle();
  return status ? status : FAULT_UNEXPLAINED;
}

// ---- commands -----------------------------------------------------------------------

static void print_hex8(uint8_t value) {
  Serial.print(F("0x"));
  if (value < 0x10) Serial.print('0');
  Serial.print(value, HEX);
}

static void report_nochip(const __FlashStringHelper *command) {
  Serial.print(F("ERR "));
  Serial.print(command);
  Serial.print(F(" NOCHIP config="));
  print_hex8(max_read1(REG_CONFIG));
  Serial.println();
}

static void cmd_get() {
  uint16_t code;
  int16_t status = chip_ok || max_setup() ? max_convert(&code) : -1;
  if (status < 0) {
    report_nochip(F("GET"));
    return;
  }
  if (status) {
    Serial.print(F("ERR GET FAULT "));
    Serial.print(fault_name(status, code));
    Serial.print(F(" status="));
    print_hex8((uint8_t)status);
    Serial.println();
    return;
  }
  float ohm = (float)code * RREF_OHM / FULL_SCALE;
  Serial.print(F("OK GET t="));
  Serial.print(celsius_at(ohm), 3);
  Serial.print(F(" r="));
  Serial.print(ohm, 3);
  Serial.print(F(" code="));
  Serial.println(code);
}

static void cmd_id() {
  Serial.print(F("OK ID " FW_NAME " " FW_VERSION));
  Serial.print(F(" rref=")); Serial.print(RREF_OHM);
  Serial.print(F(" r0=")); Serial.print(R0_OHM);
  Serial.print(F(" wires=")); Serial.print(RTD_WIRES);
  Serial.print(F(" filter=")); Serial.print(FILTER_HZ);
  Serial.print(F(" min=")); Serial.print(TEMP_MIN_C);
  Serial.print(F(" max=")); Serial.print(TEMP_MAX_C);
  Serial.print(F(" chip="));
  Serial.println(chip_ok ? F("ok") : F("missing"));
}

static void cmd_clear() {
  if (!chip_ok && !max_setup()) {
    report_nochip(F("CLEAR"));
    return;
  }
  max_config(CFG_BASE | CFG_FAULT_CLEAR);
  Serial.println(F("OK CLEAR"));
}

// ---- line reader --------------------------------------------------------------------

static const uint8_t LINE_MAX = 31;
static char line[LINE_MAX + 1];
static uint8_t line_len;
static bool line_too_long;
static bool line_bad_byte;

static void handle_line() {
  if (line_bad_byte) {
    Serial.println(F("ERR LINE BADBYTE"));
    return;
  }
  if (line_too_long) {
    Serial.print(F("ERR LINE TOOLONG max="));
    Serial.println(LINE_MAX);
    return;
  }
  char *start = line;
  while (*start == ' ') start++;
  char *end = line + line_len;
  while (end > start && end[-1] == ' ') end--;
  *end = '\0';
  if (start == end) return;  // empty line: no answer (the host sends one to resync)
  for (char *p = start; *p; p++) *p = toupper(*p);
  if (strcmp(start, "GET") == 0) cmd_get();
  else if (strcmp(start, "ID") == 0) cmd_id();
  else if (strcmp(start, "CLEAR") == 0) cmd_clear();
  else if (strcmp(start, "HELP") == 0) Serial.println(F("OK HELP GET ID CLEAR HELP"));
  else {
    Serial.print(F("ERR LINE UNKNOWN "));
    Serial.println(start);
  }
}

void setup() {
  wdt_enable(WDTO_2S);  // nothing below may hang for good: the watchdog restarts the board
  pinMode(CS_PIN, OUTPUT);
  digitalWrite(CS_PIN, HIGH);
  Serial.begin(115200);
  SPI.begin();
  max_setup();
  Serial.print(F("# " FW_NAME " " FW_VERSION " ready"));
  Serial.println(chip_ok ? F("") : F(", MAX31865 not answering"));
}

void loop() {
  wdt_reset();
  while (Serial.available() > 0) {
    int c = Serial.read();
    if (c == '\r') continue;
    if (c == '\n') {
      line[line_len] = '\0';
      handle_line();
      line_len = 0;
      line_too_long = line_bad_byte = false;
      wdt_reset();
    } else if (c < 0x20 || c > 0x7E) {
      line_bad_byte = true;
    } else if (line_len >= LINE_MAX) {
      line_too_long = true;
    } else {
      line[line_len++] = (char)c;
    }
  }
}
