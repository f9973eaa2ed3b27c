# Builds fondue-simprobe, the firmware-in-the-loop test harness (see simprobe.c).
# It links libsimavr (GPL-3.0-or-later); it is a test tool, never part of fondue itself.
#
#   make                  build/fondue-simprobe
#   make BUILD=/some/dir  put it there
#
# Needs: apt-get install libsimavr-dev libelf-dev pkg-config gcc make

BUILD ?= build
CC ?= cc
CFLAGS ?= -O2 -g -Wall -Wextra
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr)
SIMAVR_LIBS := $(shell pkg-config --libs simavr)

.PHONY: all clean
all: $(BUILD)/fondue-simprobe

$(BUILD)/fondue-simprobe: simprobe.c
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) -o $@ $< $(SIMAVR_LIBS) -lutil -lm

clean:
	rm -rf $(BUILD)
