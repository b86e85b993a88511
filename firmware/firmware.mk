# firmware.mk - the robot firmware (firmware/README in README.md "Bring-up"),
# included by the top-level Makefile.
#
#   make firmware                     host build: build/firmware/omnimpc-robot-host
#   make firmware-test                C unit tests + the host firmware end to end (and onboard)
#   make firmware-qemu                cross build + end to end on mps2-an386 and mps2-an500
#   make firmware-qemu-run BOARD=B    the emulated board B, UART0 on a pty (path on stdout)
#   make firmware-size                text/data/bss, worst stack depth, what libc is linked
#   make footprint                    the exported controller on Cortex-M4F (float) / M7 (double):
#                                     flash, RAM, stack, instructions per step under QEMU -icount
#   make export-check                 the exported controller: freestanding -Werror, nm -u

FW_OUT    := build/firmware
FW_WARN   := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion
FW_INC    := -Ifirmware/include -Icore/include -Ifirmware/sim
FW_APP    := firmware/src/drive.c firmware/src/timebase.c firmware/src/robot.c firmware/src/app.c
FW_SIM    := firmware/sim/omc_plant.c firmware/sim/sim_robot.c
FW_LINK   := core/src/link.c core/src/sha256.c
FW_HDRS   := $(wildcard firmware/include/omnimpc_fw/*.h firmware/sim/*.h) core/include/omnimpc/link.h
FW_HOST   := $(FW_OUT)/omnimpc-robot-host
FW_CC     ?= cc
# -ffp-contract=off: no fused multiply-adds, the plant's arithmetic is CPython's
FW_CFLAGS := $(FW_WARN) -O2 -ffp-contract=off $(FW_INC)

BOARD     ?= mps2-an386
FW_BOARDS := mps2-an386 mps2-an500
ARM_CC    := arm-none-eabi-gcc
CPU_mps2-an386 := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CPU_mps2-an500 := -mcpu=cortex-m7 -mthumb -mfloat-abi=hard -mfpu=fpv5-d16
ARM_CFLAGS = $(FW_WARN) -O2 -g -ffp-contract=off -ffunction-sections -fdata-sections \
             -fstack-usage $(FW_INC)
ARM_LDFLAGS := -nostartfiles --specs=nano.specs -Tfirmware/boards/mps2/mps2.ld -Wl,--gc-sections
FW_MPS2   := firmware/boards/mps2/startup.c firmware/boards/mps2/hal_mps2.c
FW_ELF     = $(FW_OUT)/$(1)/omnimpc-robot-$(1).elf
FW_PKGS   := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm

.PHONY: firmware firmware-test firmware-qemu firmware-qemu-build firmware-qemu-run \
        firmware-toolchain firmware-size footprint export-check

firmware: $(FW_HOST)

# Onboard mode (README "Onboard mode"): the same firmware with an exported controller
# (omnimpc export, MPC-COMP of Table I) run in its tick: -DFW_ONBOARD; the M4F in float.
FW_ONB_DIR  := $(FW_OUT)/onboard
FW_ONB_SRC  := $(FW_ONB_DIR)/omnimpc_robot.c
FW_HOST_ONB := $(FW_OUT)/omnimpc-robot-host-onboard
FW_ELF_ONB   = $(FW_OUT)/$(1)/omnimpc-robot-$(1)-onboard.elf
ONB_mps2-an386 := -DOMC_FLOAT
ONB_mps2-an500 :=

$(FW_ONB_SRC): $(STAMP) core/src/boxqp.c core/src/mpc.c core/include/omnimpc/boxqp.h \
               core/include/omnimpc/mpc.h src/omnimpc/export.py src/omnimpc/design.py
	$(VENV)/bin/omnimpc export --controller MPC-COMP --out $(FW_ONB_DIR)

$(FW_HOST_ONB): $(FW_APP) $(FW_SIM) $(FW_LINK) firmware/boards/host/hal_host.c $(FW_HDRS) \
                $(FW_ONB_SRC)
	$(FW_CC) $(FW_CFLAGS) -DFW_ONBOARD -I$(FW_ONB_DIR) $(FW_APP) $(FW_SIM) $(FW_LINK) \
	  firmware/boards/host/hal_host.c $(FW_ONB_SRC) -o $@ -lm

$(FW_HOST): $(FW_APP) $(FW_SIM) $(FW_LINK) firmware/boards/host/hal_host.c $(FW_HDRS)
	@mkdir -p $(FW_OUT)
	$(FW_CC) $(FW_CFLAGS) $(FW_APP) $(FW_SIM) $(FW_LINK) firmware/boards/host/hal_host.c -o $@ -lm

$(FW_OUT)/test_fw: firmware/tests/test_fw.c firmware/tests/fake_hal.c firmware/tests/fake_hal.h \
                   $(FW_APP) $(FW_LINK) $(FW_HDRS) core/tests/testkit.h
	@mkdir -p $(FW_OUT)
	$(FW_CC) $(FW_CFLAGS) -Ifirmware/tests firmware/tests/test_fw.c firmware/tests/fake_hal.c \
	  $(FW_APP) $(FW_LINK) -o $@ -lm

$(FW_OUT)/test_fw_onboard: firmware/tests/test_fw_onboard.c firmware/tests/fake_hal.c \
                           firmware/tests/fake_hal.h firmware/tests/onboard_stub/omnimpc_robot.h \
                           $(FW_APP) $(FW_LINK) $(FW_HDRS) core/tests/testkit.h
	@mkdir -p $(FW_OUT)
	$(FW_CC) $(FW_CFLAGS) -DFW_ONBOARD -Ifirmware/tests -Ifirmware/tests/onboard_stub \
	  firmware/tests/test_fw_onboard.c firmware/tests/fake_hal.c $(FW_APP) $(FW_LINK) -o $@ -lm

firmware-test: $(FW_OUT)/test_fw $(FW_OUT)/test_fw_onboard $(FW_HOST) $(FW_HOST_ONB) $(STAMP)
	./$(FW_OUT)/test_fw
	./$(FW_OUT)/test_fw_onboard
	$(PY) firmware/tools/e2e.py --name host --out $(FW_OUT)/e2e-host.json -- ./$(FW_HOST) --port pty
	$(PY) firmware/tools/e2e.py --onboard --name host-onboard --out $(FW_OUT)/e2e-host-onboard.json \
	  -- ./$(FW_HOST_ONB) --port pty

# The cross toolchain and QEMU from Debian's packages, installed when missing.
firmware-toolchain:
	@if ! command -v $(ARM_CC) >/dev/null || ! command -v qemu-system-arm >/dev/null \
	    || ! $(ARM_CC) --specs=nano.specs -print-file-name=libc_nano.a | grep -q /; then \
	  echo "installing $(FW_PKGS)" >&2; \
	  apt-get install -y $(FW_PKGS) >&2 || { apt-get update >&2 && apt-get install -y $(FW_PKGS) >&2; }; \
	fi

define FW_ELF_RULE
$(call FW_ELF,$(1)): $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) firmware/boards/mps2/mps2.ld $(FW_HDRS)
	@mkdir -p $(FW_OUT)/$(1)
	$(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS) $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) \
	  $(ARM_LDFLAGS) -Wl,-Map=$(FW_OUT)/$(1)/omnimpc-robot-$(1).map -o $$@ -lm
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_ELF_RULE,$(b))))

define FW_ELF_ONB_RULE
$(call FW_ELF_ONB,$(1)): $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) firmware/boards/mps2/mps2.ld \
                         $(FW_HDRS) $(FW_ONB_SRC)
	@mkdir -p $(FW_OUT)/$(1)/onboard
	cd $(FW_OUT)/$(1)/onboard && $(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS:-I%=-I$(CURDIR)/%) \
	  $(ONB_$(1)) -DFW_ONBOARD -I$(CURDIR)/$(FW_ONB_DIR) \
	  $(addprefix $(CURDIR)/,$(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) $(FW_ONB_SRC)) \
	  $(ARM_LDFLAGS:-T%=-T$(CURDIR)/%) -Wl,-Map=omnimpc-robot-$(1)-onboard.map -o $(CURDIR)/$$@ -lm
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_ELF_ONB_RULE,$(b))))

firmware-qemu-build: firmware-toolchain
	@$(MAKE) --no-print-directory $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)) \
	  $(call FW_ELF_ONB,$(b))) >&2

# Everything but the pty path goes to stderr: the path is stdout's first line.
firmware-qemu-run:
	@$(MAKE) --no-print-directory -s firmware-toolchain $(call FW_ELF,$(BOARD)) >&2
	@exec python3 firmware/tools/qemu_run.py --board $(BOARD) --kernel $(call FW_ELF,$(BOARD))

firmware-qemu: firmware-qemu-build $(STAMP)
	$(foreach b,$(FW_BOARDS),$(PY) firmware/tools/e2e.py --name $(b) --out $(FW_OUT)/e2e-$(b).json \
	  -- python3 firmware/tools/qemu_run.py --board $(b) --kernel $(call FW_ELF,$(b)) &&) true
	$(PY) firmware/tools/e2e.py --onboard --no-kill --name mps2-an386-onboard \
	  --out $(FW_OUT)/e2e-mps2-an386-onboard.json -- python3 firmware/tools/qemu_run.py \
	  --board mps2-an386 --kernel $(call FW_ELF_ONB,mps2-an386)
	python3 firmware/tools/size_report.py $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)))

firmware-size: firmware-qemu-build
	python3 firmware/tools/size_report.py $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)))

# The exported controller (omnimpc export) on the emulated boards: firmware/tools/footprint.py.
footprint: firmware-toolchain $(STAMP)
	$(PY) firmware/tools/footprint.py --out $(FW_OUT)/footprint

export-check: firmware-toolchain $(STAMP)
	$(PY) firmware/tools/footprint.py --check --out $(FW_OUT)/export-check
