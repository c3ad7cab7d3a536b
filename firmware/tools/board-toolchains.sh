#!/usr/bin/env bash
# Make sure Debian's bare-metal cross compilers for the boards table of docs/runtime.md are
# installed; install them with apt-get when they are missing and we are root (CI is). Exit 1
# with one line naming the install command otherwise. Packages: gcc-arm-none-eabi and
# libnewlib-arm-none-eabi (Cortex-M0+/M4F/M7: RP2040, Teensy 3.x, Teensy 4),
# gcc-riscv64-unknown-elf and picolibc-riscv64-unknown-elf (RV32IMC: ESP32-C3). The AVR
# toolchain comes from avr-toolchain.sh.
exec "$(dirname "$0")/apt-packages.sh" "the board cross compilers" \
  gcc-arm-none-eabi libnewlib-arm-none-eabi gcc-riscv64-unknown-elf picolibc-riscv64-unknown-elf
