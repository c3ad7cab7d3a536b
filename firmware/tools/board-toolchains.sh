#!/usr/bin/env bash
# Make sure Debian's bare-metal cross compilers for the boards table of docs/runtime.md are
# installed; install them with apt-get when they are missing and we are root (CI is). Exit 1
# with one line naming the install command otherwise. Packages: gcc-arm-none-eabi and
# libnewlib-arm-none-eabi (Cortex-M0+/M4F/M7: RP2040, Teensy 3.x, Teensy 4),
# gcc-riscv64-unknown-elf and picolibc-riscv64-unknown-elf (RV32IMC: ESP32-C3). The AVR
# toolchain comes from avr-toolchain.sh.
set -euo pipefail
packages=(gcc-arm-none-eabi libnewlib-arm-none-eabi gcc-riscv64-unknown-elf picolibc-riscv64-unknown-elf)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
cmd="apt-get update && apt-get install -y ${missing[*]}"
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null; then
  echo "the board cross compilers are missing (${missing[*]}): run as root: $cmd" >&2
  exit 1
fi
echo "installing ${missing[*]} with apt-get" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get -o DPkg::Lock::Timeout=300 update -qq
apt-get -o DPkg::Lock::Timeout=300 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
