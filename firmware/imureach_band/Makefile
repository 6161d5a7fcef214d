# Build for the Arduino Uno with Debian's arduino-mk (apt install arduino-mk): `make`, `make upload`.
# `make LEGACY=1` builds the original device's stream instead of the framed protocol.
BOARD_TAG = uno
ARDUINO_LIBS = Wire
# Debian's Arduino core uses DECIMAL_DIG, which its avr-libc's <float.h> leaves undefined in C++11
CPPFLAGS += -DDECIMAL_DIG=17
ifdef LEGACY
CPPFLAGS += -DIMUREACH_LEGACY
OBJDIR = build-$(BOARD_TAG)-legacy
endif
include /usr/share/arduino/Arduino.mk
