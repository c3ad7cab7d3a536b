# The C IK solver's flash, RAM and stack on microcontroller targets (docs/runtime.md, the boards
# table): AVR (Uno, Mega 2560), Cortex-M0+/M4F/M7 (RP2040, Teensy 3.x, Teensy 4), RV32IMC
# (ESP32-C3), for bundles of 46, 148 and 400 regions. Included by the Makefile; not part of
# make test (it installs cross compilers and takes about a minute).

.PHONY: board-toolchains boards

board-toolchains: ## Install gcc-arm-none-eabi, newlib, gcc-riscv64-unknown-elf, picolibc with apt-get when missing (root)
	@firmware/tools/board-toolchains.sh

boards: $(STAMP) ## Measure the C solver on AVR, Cortex-M and RISC-V targets (build/boards/sizes.md)
	@firmware/tools/avr-toolchain.sh
	@firmware/tools/board-toolchains.sh
	@mkdir -p build/boards
	$(PY) firmware/tools/board_sizes.py build/boards > build/boards/sizes.md.tmp
	mv build/boards/sizes.md.tmp build/boards/sizes.md
	@cat build/boards/sizes.md
