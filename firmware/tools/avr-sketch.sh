#!/usr/bin/env bash
# Compile one Arduino sketch for the Uno (ATmega328P, 16 MHz) with Debian's gcc-avr, avr-libc
# and arduino-core-avr, and check that it fits the chip.
#
#   firmware/tools/avr-sketch.sh SKETCH.ino OUT_DIR
#
# Writes OUT_DIR/NAME.elf, OUT_DIR/NAME.hex (NAME: the sketch's file name without .ino) and
# prints avr-size's figures. The Arduino core is compiled once into OUT_DIR/core/libcore.a.
# Unlike the Arduino IDE this does no preprocessing beyond `#include <Arduino.h>`: the sketch
# must be plain C++ (functions declared before use). Libraries other than the core are not
# searched. Exit 1 with one line when the toolchain is missing or the sketch does not fit.
# Environment: AVR_MCU (atmega328p), AVR_F_CPU (16000000L), ARDUINO_AVR (core location),
# AVR_FLASH_MAX (32256: 32 KB less the 512-byte optiboot), AVR_RAM_MAX (1536: 2 KB less 512 B
# kept for the stack).
set -euo pipefail

if [ $# -ne 2 ]; then
  echo "usage: $0 SKETCH.ino OUT_DIR" >&2
  exit 2
fi
sketch=$1
out=$2
name=$(basename "$sketch" .ino)
mcu=${AVR_MCU:-atmega328p}
fcpu=${AVR_F_CPU:-16000000L}
hw=${ARDUINO_AVR:-/usr/share/arduino/hardware/arduino/avr}
flash_max=${AVR_FLASH_MAX:-32256}
ram_max=${AVR_RAM_MAX:-1536}

for tool in avr-gcc avr-g++ avr-ar avr-objcopy avr-size; do
  if ! command -v "$tool" >/dev/null; then
    echo "$tool not found: install the AVR toolchain with 'make avr-toolchain' (apt-get install gcc-avr avr-libc arduino-core-avr)" >&2
    exit 1
  fi
done
if [ ! -f "$hw/cores/arduino/Arduino.h" ]; then
  echo "Arduino core not found in $hw: apt-get install arduino-core-avr (or set ARDUINO_AVR)" >&2
  exit 1
fi

# The flags of the core's own platform.txt (arduino:avr 1.8), less -flto: Debian's avr-gcc 5.4
# links LTO archives only through avr-gcc-ar, and the sketch fits without it.
# DECIMAL_DIG: gcc 5.4's <float.h> defines it for C99 only, never for C++, so WString.cpp's
# `FLT_MAX_DECIMAL_PLACES = DECIMAL_DIG` fails and the array bound built on it with it. Giving
# C++ the compiler's own value (__DECIMAL_DIG__, 9 on AVR) is what a C++11 <float.h> does.
defs=(-mmcu="$mcu" -DF_CPU="$fcpu" -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR)
inc=(-I"$hw/cores/arduino" -I"$hw/variants/standard")
cflags=(-c -g -Os -w -std=gnu11 -ffunction-sections -fdata-sections "${defs[@]}" "${inc[@]}")
cxxflags=(-c -g -Os -w -std=gnu++11 -fpermissive -fno-exceptions -ffunction-sections
  -fdata-sections -fno-threadsafe-statics -DDECIMAL_DIG=__DECIMAL_DIG__ "${defs[@]}" "${inc[@]}")

core=$out/core
mkdir -p "$core"
if [ ! -f "$core/libcore.a" ] || [ "$0" -nt "$core/libcore.a" ]; then
  rm -f "$core"/*.o "$core/libcore.a"
  for src in "$hw"/cores/arduino/*.c "$hw"/cores/arduino/*.cpp "$hw"/cores/arduino/*.S; do
    obj=$core/$(basename "$src").o
    case $src in
      *.c) avr-gcc "${cflags[@]}" "$src" -o "$obj" ;;
      *.cpp) avr-g++ "${cxxflags[@]}" "$src" -o "$obj" ;;
      *.S) avr-gcc -c -g -x assembler-with-cpp "${defs[@]}" "${inc[@]}" "$src" -o "$obj" ;;
    esac
  done
  avr-ar rcs "$core/libcore.a.tmp" "$core"/*.o
  mv "$core/libcore.a.tmp" "$core/libcore.a"
fi

avr-g++ "${cxxflags[@]}" -x c++ -include Arduino.h "$sketch" -o "$out/$name.o"
avr-gcc -w -Os -g -Wl,--gc-sections -mmcu="$mcu" -o "$out/$name.elf.tmp" "$out/$name.o" "$core/libcore.a" -lm
mv "$out/$name.elf.tmp" "$out/$name.elf"
avr-objcopy -O ihex -R .eeprom "$out/$name.elf" "$out/$name.hex.tmp"
mv "$out/$name.hex.tmp" "$out/$name.hex"

# Flash holds .text and .data's initial values; RAM holds .data and .bss, the stack the rest.
read -r text data bss < <(avr-size -A "$out/$name.elf" | awk '$1==".text"{t=$2} $1==".data"{d=$2} $1==".bss"{b=$2} END{print t+0, d+0, b+0}')
flash=$((text + data))
ram=$((data + bss))
echo "$name: flash $flash of $flash_max bytes, static RAM $ram of $ram_max bytes ($mcu)"
if [ "$flash" -gt "$flash_max" ]; then
  echo "$name uses $flash bytes of flash, more than the $flash_max the Uno leaves beside its bootloader" >&2
  rm -f "$out/$name.elf" "$out/$name.hex"
  exit 1
fi
if [ "$ram" -gt "$ram_max" ]; then
  echo "$name uses $ram bytes of static RAM, more than $ram_max (512 of the 2048 are kept for the stack)" >&2
  rm -f "$out/$name.elf" "$out/$name.hex"
  exit 1
fi
