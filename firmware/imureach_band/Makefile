# Build for the Arduino Uno with Debian's arduino-mk (apt install arduino-mk): `make`, `make upload`.
# `make LEGACY=1` builds the original device's stream instead of the framed protocol.
BOARD_TAG = uno
ARDUINO_LIBS = Wire
ifdef LEGACY
CPPFLAGS += -DIMUREACH_LEGACY
endif
include /usr/share/arduino/Arduino.mk
