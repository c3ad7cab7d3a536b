#!/usr/bin/env bash
# Make sure Debian's AVR toolchain and simavr are installed; install them with apt-get when
# they are missing and we are root (CI is). Exit 1 with one line naming the install command
# otherwise. Packages: gcc-avr avr-libc arduino-core-avr (compile for the Uno), simavr
# libsimavr-dev libelf-dev (build the simulation harness).
exec "$(dirname "$0")/apt-packages.sh" "the AVR toolchain" \
  gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev libelf-dev
