# Builds the fondue PT1000 firmware for an Arduino Nano (ATmega328P, 16 MHz) with plain
# avr-gcc and Debian's Arduino AVR core: no IDE, no arduino-mk.
#
#   make                          build/temp_sensor.elf and build/temp_sensor.hex
#   make RTD_WIRES=3 FILTER_HZ=60 build options (see temp_sensor.ino)
#   make BUILD=/some/dir          put every output there
#   make upload PORT=/dev/ttyUSB0 flash with avrdude (apt-get install avrdude)
#
# Needs: apt-get install gcc-avr avr-libc binutils-avr arduino-core-avr make

ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
BUILD ?= build
PORT ?= /dev/ttyUSB0
# 57600 for Nanos with the old bootloader
UPLOAD_BAUD ?= 115200

RTD_WIRES ?= 2
FILTER_HZ ?= 50
RREF_OHM ?= 4300
R0_OHM ?= 1000
TEMP_MIN_C ?= -100
TEMP_MAX_C ?= 300

MCU := atmega328p
F_CPU := 16000000L
CC := avr-gcc
CXX := avr-g++
OBJCOPY := avr-objcopy
SIZE := avr-size

CORE := $(ARDUINO_AVR)/cores/arduino
VARIANT := $(ARDUINO_AVR)/variants/eightanaloginputs
SPI_LIB := $(ARDUINO_AVR)/libraries/SPI/src

# DECIMAL_DIG: Debian's core (1.8.x) expects a newer avr-libc than gcc-avr 5.4 ships with
OPTIONS := -DRTD_WIRES=$(RTD_WIRES) -DFILTER_HZ=$(FILTER_HZ) -DRREF_OHM=$(RREF_OHM) \
	-DR0_OHM=$(R0_OHM) -DTEMP_MIN_C=$(TEMP_MIN_C) -DTEMP_MAX_C=$(TEMP_MAX_C)
CPPFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_NANO \
	-DARDUINO_ARCH_AVR -DDECIMAL_DIG=9 -I$(CORE) -I$(VARIANT) -I$(SPI_LIB) -MMD -MP
COMMON := -Os -g -Wall -ffunction-sections -fdata-sections
CFLAGS := $(COMMON) -std=gnu11
CXXFLAGS := $(COMMON) -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics
LDFLAGS := -mmcu=$(MCU) -Os -Wl,--gc-sections

CORE_C := $(wildcard $(CORE)/*.c)
CORE_CPP := $(wildcard $(CORE)/*.cpp)
CORE_S := $(wildcard $(CORE)/*.S)
CORE_OBJ := $(patsubst $(CORE)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S)) \
	$(BUILD)/core/SPI.cpp.o

.PHONY: all clean upload size
all: $(BUILD)/temp_sensor.elf $(BUILD)/temp_sensor.hex

$(BUILD)/core/%.c.o: $(CORE)/%.c | $(BUILD)/core
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE)/%.cpp | $(BUILD)/core
	$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@
$(BUILD)/core/%.S.o: $(CORE)/%.S | $(BUILD)/core
	$(CC) $(CPPFLAGS) -x assembler-with-cpp -c $< -o $@
$(BUILD)/core/SPI.cpp.o: $(SPI_LIB)/SPI.cpp | $(BUILD)/core
	$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@

# the build options are kept in a file that changes only when they do, so that changing
# one (or going back to an older set) rebuilds the sketch
SKETCH_OBJ := $(BUILD)/temp_sensor.o
OPTIONS_FILE := $(BUILD)/options
$(shell mkdir -p $(BUILD) && echo '$(OPTIONS)' | cmp -s - $(OPTIONS_FILE) || echo '$(OPTIONS)' > $(OPTIONS_FILE))
$(SKETCH_OBJ): temp_sensor.ino $(OPTIONS_FILE) | $(BUILD)/core
	$(CXX) $(CPPFLAGS) $(CXXFLAGS) $(OPTIONS) -x c++ -include Arduino.h -c $< -o $@

$(BUILD)/core.a: $(CORE_OBJ)
	rm -f $@
	avr-ar rcs $@ $^

$(BUILD)/temp_sensor.elf: $(SKETCH_OBJ) $(BUILD)/core.a
	$(CC) $(LDFLAGS) -o $@ $^ -lm
	$(SIZE) -C --mcu=$(MCU) $@ | grep -E 'Program|Data' || true

$(BUILD)/temp_sensor.hex: $(BUILD)/temp_sensor.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD)/core:
	mkdir -p $@

upload: $(BUILD)/temp_sensor.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b $(UPLOAD_BAUD) -D -U flash:w:$<:i

size: $(BUILD)/temp_sensor.elf
	$(SIZE) -C --mcu=$(MCU) $<

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/core/*.d $(BUILD)/*.d)
