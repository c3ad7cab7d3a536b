# The AVR side: compile sketches for the Arduino Uno and run them in simavr. Included by the
# Makefile; other sketches reuse the recipe (docs: firmware/README.md).
#   firmware/tools/avr-sketch.sh SKETCH.ino OUT_DIR   compiles any sketch against the core
#   build/firmware/softik_board_sim FIRMWARE.elf       runs any ATmega328P ELF, UART on a pty

FW_BUILD := build/firmware
FW_SKETCH := firmware/softik_board/softik_board.ino
FW_SIM_SRC := firmware/sim/softik_board_sim.c

.PHONY: avr-toolchain firmware firmware-sim firmware-test

avr-toolchain: ## Install gcc-avr, avr-libc, arduino-core-avr, simavr with apt-get when missing (root)
	@firmware/tools/avr-toolchain.sh

firmware: $(FW_BUILD)/softik_board.elf ## Compile the softik sketch for the Uno (build/firmware/softik_board.elf, .hex) and check its size

$(FW_BUILD)/softik_board.elf $(FW_BUILD)/softik_board.hex &: $(FW_SKETCH) firmware/tools/avr-sketch.sh
	@firmware/tools/avr-toolchain.sh
	firmware/tools/avr-sketch.sh $(FW_SKETCH) $(FW_BUILD)

firmware-sim: $(FW_BUILD)/softik_board_sim ## Build the simavr harness (build/firmware/softik_board_sim FIRMWARE.elf)

$(FW_BUILD)/softik_board_sim: $(FW_SIM_SRC)
	@firmware/tools/avr-toolchain.sh
	@mkdir -p $(@D)
	cc -O2 -Wall -o $@.tmp $< $$(pkg-config --cflags simavr simavrparts) -lsimavrparts -lsimavr -lelf -lpthread -lutil
	mv $@.tmp $@

firmware-test: firmware firmware-sim $(STAMP) ## Run the host driver against the sketch in simavr
	$(PY) -m pytest -q tests/test_firmware_sim.py

# The C IK solver on the Uno (docs/runtime.md, "On a microcontroller"): the finger data's
# 46-region tree (make finger's model), exported with --c beside a copy of the example sketch.
IK_BUILD := build/ik_example
IK_SKETCH := firmware/ik_example/ik_example.ino

.PHONY: firmware-ik

firmware-ik: $(IK_BUILD)/ik_example.elf ## Compile the IK example sketch with the finger bundle's C solver for the Uno (avr-size)
	avr-size $<

$(IK_BUILD)/ik_example.elf $(IK_BUILD)/ik_example.hex &: $(IK_SKETCH) models/finger.model.npz firmware/tools/avr-sketch.sh $(STAMP)
	@firmware/tools/avr-toolchain.sh
	@mkdir -p $(IK_BUILD)
	cp $(IK_SKETCH) $(IK_BUILD)/
	$(SOFTIK) export --model models/finger.model.npz --out $(IK_BUILD)/finger46.npz --c $(IK_BUILD)
	firmware/tools/avr-sketch.sh $(IK_BUILD)/ik_example.ino $(IK_BUILD)
