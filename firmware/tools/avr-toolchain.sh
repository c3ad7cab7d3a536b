#!/usr/bin/env bash
# Make sure Debian's AVR toolchain and simavr are installed; install them with apt-get when
# they are missing and we are root (CI is). Exit 1 with one line naming the install command
# otherwise. Packages: gcc-avr avr-libc arduino-core-avr (compile for the Uno), simavr
# libsimavr-dev libelf-dev (build the simulation harness).
set -euo pipefail
packages=(gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev libelf-dev)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
cmd="apt-get update && apt-get install -y ${missing[*]}"
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null; then
  echo "the AVR toolchain is missing (${missing[*]}): run as root: $cmd" >&2
  exit 1
fi
echo "installing ${missing[*]} with apt-get" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get -o DPkg::Lock::Timeout=300 update -qq
apt-get -o DPkg::Lock::Timeout=300 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
