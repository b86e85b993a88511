# firmware.mk - the robot firmware (firmware/README in README.md "Bring-up"),
# included by the top-level Makefile.
#
#   make firmware                     host build: build/firmware/omnimpc-robot-host
#   make firmware-test                C unit tests + the host firmware end to end, unsigned and
#                                     signed (a test key build/firmware/e2e.key, made when missing),
#                                     and onboard (an exported controller, README "Onboard mode");
#                                     the watchdog under a PING flood (firmware/tools/flood.py)
#   make firmware BOARD=stm32f405 [KEY=FILE]   the STM32F405 image (.elf .bin .hex); make flash BOARD=...
#   make firmware-qemu [KEY=FILE]     cross build + end to end on mps2-an386, mps2-an500 and netduinoplus2,
#                                     unsigned (built -DFW_INSECURE: without it and without a
#                                     key an image does not build), and signed with the key FILE compiled into the
#                                     image (build/firmware/<board>-key/; default: e2e.key)
#   make firmware-qemu-run BOARD=B [KEY=FILE | ONBOARD=1]
#                                     the emulated board B, UART0 on a pty (path on stdout):
#                                     unsigned, keyed with FILE, or onboard (exported MPC-COMP)
#   make fw-e2e                       only the end-to-end checks of the two above (host, QEMU)
#   make test-stress [STRESS_RUNS=5]  fw-e2e STRESS_RUNS times while two busy processes load
#                                     both cores (firmware/tools/stress.py); all must pass
#   make firmware-size                text/data/bss, worst stack depth, what libc is linked
#   make firmware-bench               instructions per sign / verify on both boards (QEMU -icount)
#   make footprint                    every exported controller x solver on Cortex-M4F (float) /
#                                     M7 (double): flash, RAM, stack, instructions per step under
#                                     QEMU -icount over its closed loop (MPC-COMP-OF's budget)
#   make export-check                 exported MPC-COMP / -OF, both solvers: freestanding -Werror, nm -u

FW_OUT    := build/firmware
FW_WARN   := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion
FW_INC    := -Ifirmware/include -Icore/include -Ifirmware/sim
FW_APP    := firmware/src/drive.c firmware/src/timebase.c firmware/src/robot.c firmware/src/app.c
FW_SIM    := firmware/sim/omc_plant.c firmware/sim/sim_robot.c
FW_LINK   := core/src/link.c core/src/sha256.c
FW_HDRS   := $(wildcard firmware/include/omnimpc_fw/*.h firmware/sim/*.h) core/include/omnimpc/link.h \
             firmware/boards/mps2/mps2_regs.h firmware/boards/armv7m_regs.h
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
FW_MPS2   := firmware/boards/mps2/startup.c firmware/boards/mps2/hal_mps2.c firmware/boards/link_key.c \
             firmware/boards/weak_entropy.c
FW_ELF     = $(FW_OUT)/$(1)/omnimpc-robot-$(1).elf
# STM32F405/407 (README "Bring-up"): the register-level HAL of firmware/boards/stm32f405/
FW_ST      := firmware/boards/stm32f405
FW_ST_SRC  := $(FW_ST)/startup_stm32f405.c $(FW_ST)/hal_stm32f405.c $(FW_ST)/stm32_periph.c \
              firmware/boards/link_key.c
FW_ST_HDRS := $(FW_ST)/stm32f405_regs.h $(FW_ST)/stm32_periph.h firmware/boards/armv7m_regs.h
FW_PKGS   := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
# signed link (docs/protocol.md sec. 8): the test key, and the images with a key in flash
FW_E2E_KEY := $(FW_OUT)/e2e.key
FW_QKEY    := $(or $(KEY),$(FW_E2E_KEY))
FW_KELF    = $(FW_OUT)/$(1)-key/omnimpc-robot-$(1).elf

.PHONY: firmware firmware-test firmware-qemu firmware-qemu-build firmware-qemu-run \
        firmware-toolchain firmware-size firmware-bench FW_FORCE footprint export-check \
        fw-e2e fw-e2e-host fw-e2e-qemu test-stress firmware-stm32 flash fw-e2e-netduinoplus2

firmware: $(if $(filter stm32f405,$(BOARD)),firmware-stm32,$(FW_HOST))

# Onboard mode (README "Onboard mode"): the same firmware with an exported controller
# run in its tick: -DFW_ONBOARD; the M4F in float.  The controller: MPC-COMP-OF of
# Table I (omnimpc run's default) with the active set, its robust sign for the
# firmware's encoder (fw_config_default, firmware/src/drive.c: 512 x 4 x 19 counts/rev).
FW_ONB_CTRL := MPC-COMP-OF
FW_ONB_CPR  := 38912
FW_ONB_DIR  := $(FW_OUT)/onboard
FW_ONB_SRC  := $(FW_ONB_DIR)/omnimpc_robot.c
FW_HOST_ONB := $(FW_OUT)/omnimpc-robot-host-onboard
FW_ELF_ONB   = $(FW_OUT)/$(1)/omnimpc-robot-$(1)-onboard.elf
ONB_mps2-an386 := -DOMC_FLOAT
ONB_mps2-an500 :=

$(FW_ONB_SRC): $(STAMP) core/src/boxqp.c core/src/mpc.c core/include/omnimpc/boxqp.h \
               core/include/omnimpc/mpc.h src/omnimpc/export.py src/omnimpc/design.py \
               src/omnimpc/controllers.py firmware/firmware.mk
	$(VENV)/bin/omnimpc export --controller $(FW_ONB_CTRL) --solver active_set \
	  --cpr $(FW_ONB_CPR) --out $(FW_ONB_DIR)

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
	$(FW_CC) $(FW_CFLAGS) -DFW_INSECURE -Ifirmware/tests firmware/tests/test_fw.c \
	  firmware/tests/fake_hal.c $(FW_APP) $(FW_LINK) -o $@ -lm

$(FW_OUT)/test_fw_onboard: firmware/tests/test_fw_onboard.c firmware/tests/fake_hal.c \
                           firmware/tests/fake_hal.h firmware/tests/onboard_stub/omnimpc_robot.h \
                           $(FW_APP) $(FW_LINK) $(FW_HDRS) core/tests/testkit.h
	@mkdir -p $(FW_OUT)
	$(FW_CC) $(FW_CFLAGS) -DFW_ONBOARD -DFW_INSECURE -Ifirmware/tests -Ifirmware/tests/onboard_stub \
	  firmware/tests/test_fw_onboard.c firmware/tests/fake_hal.c $(FW_APP) $(FW_LINK) -o $@ -lm

# The STM32F405's motor-side code against a register file in RAM (firmware/tests/test_stm32_regs.c):
# the peripheral base redirected, the IWDG's key writes logged.
$(FW_OUT)/test_stm32_regs: firmware/tests/test_stm32_regs.c $(FW_ST)/stm32_periph.c $(FW_ST_HDRS) \
                           firmware/src/drive.c $(FW_HDRS) core/tests/testkit.h
	@mkdir -p $(FW_OUT)
	$(FW_CC) $(FW_CFLAGS) -I$(FW_ST) -Icore/tests '-DSTM32_APB_BASE=((uintptr_t)stm32_regfile)' \
	  '-DSTM32_IWDG_KEY(k)=test_iwdg_key(k)' -include firmware/tests/test_stm32_regs.h \
	  firmware/tests/test_stm32_regs.c $(FW_ST)/stm32_periph.c firmware/src/drive.c -o $@ -lm

# A key for the tests only (mode 0600, omnimpc.link.keys); never replaced once made.
$(FW_E2E_KEY): | $(STAMP)
	@mkdir -p $(FW_OUT)
	$(PY) -c "import sys; from omnimpc.link.keys import generate_key_file as g; g(sys.argv[1])" $@

firmware-test: $(FW_OUT)/test_fw $(FW_OUT)/test_fw_onboard $(FW_HOST) $(FW_HOST_ONB) $(STAMP) \
               $(FW_E2E_KEY) $(FW_OUT)/test_stm32_regs
	./$(FW_OUT)/test_fw
	./$(FW_OUT)/test_stm32_regs
	./$(FW_OUT)/test_fw_onboard
	$(PY) -m pytest -q tests/test_firmware_key.py
	@$(MAKE) --no-print-directory fw-e2e-host

# The end-to-end checks (firmware/tools/e2e.py), judged in robot time: the host firmware
# unsigned, signed, onboard; the emulated boards unsigned, keyed, onboard.
fw-e2e: fw-e2e-host fw-e2e-qemu

# One target per check, so that `make -k` runs every one whatever fails.
.PHONY: fw-e2e-host-plain fw-e2e-host-key fw-e2e-host-onboard-key
fw-e2e-host: fw-e2e-host-plain fw-e2e-host-key fw-e2e-host-onboard-key

fw-e2e-host-plain: $(FW_HOST) $(STAMP)
	$(PY) firmware/tools/e2e.py --name host --out $(FW_OUT)/e2e-host.json -- ./$(FW_HOST) --port pty \
	  --insecure
fw-e2e-host-key: $(FW_HOST) $(STAMP) $(FW_E2E_KEY)
	$(PY) firmware/tools/e2e.py --name host-key --key $(FW_E2E_KEY) \
	  --out $(FW_OUT)/e2e-host-key.json -- ./$(FW_HOST) --port pty --key $(FW_E2E_KEY)
fw-e2e-host-onboard-key: $(FW_HOST_ONB) $(STAMP) $(FW_E2E_KEY)
	$(PY) firmware/tools/e2e.py --onboard --name host-onboard-key --key $(FW_E2E_KEY) \
	  --out $(FW_OUT)/e2e-host-onboard-key.json -- ./$(FW_HOST_ONB) --port pty --key $(FW_E2E_KEY)
	$(PY) firmware/tools/flood.py --key $(FW_E2E_KEY) --out $(FW_OUT)/flood-host-key.json \
	  -- ./$(FW_HOST) --port pty --tx-blocking --key $(FW_E2E_KEY)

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
	$(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS) -DFW_INSECURE $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) \
	  $(ARM_LDFLAGS) -Wl,-Map=$(FW_OUT)/$(1)/omnimpc-robot-$(1).map -o $$@ -lm
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_ELF_RULE,$(b))))

define FW_ELF_ONB_RULE
$(call FW_ELF_ONB,$(1)): $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) firmware/boards/mps2/mps2.ld \
                         $(FW_HDRS) $(FW_ONB_SRC)
	@mkdir -p $(FW_OUT)/$(1)/onboard
	cd $(FW_OUT)/$(1)/onboard && $(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS:-I%=-I$(CURDIR)/%) \
	  $(ONB_$(1)) -DFW_ONBOARD -DFW_INSECURE -I$(CURDIR)/$(FW_ONB_DIR) \
	  $(addprefix $(CURDIR)/,$(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) $(FW_ONB_SRC)) \
	  $(ARM_LDFLAGS:-T%=-T$(CURDIR)/%) -Wl,-Map=omnimpc-robot-$(1)-onboard.map -o $(CURDIR)/$$@ -lm
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_ELF_ONB_RULE,$(b))))

# The keyed images: the key as a generated header (firmware/tools/key_header.py,
# rewritten only when the key changes), the image and map file created mode 0600 (umask 077:
# never readable by others, not even until a chmod).
define FW_KELF_RULE
$(FW_OUT)/$(1)-key/fw_link_key.h: FW_FORCE | $(FW_QKEY)
	@python3 firmware/tools/key_header.py $(FW_QKEY) $$@
$(call FW_KELF,$(1)): $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) firmware/boards/mps2/mps2.ld \
                      $(FW_HDRS) $(FW_OUT)/$(1)-key/fw_link_key.h
	umask 077 && $(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS) -DFW_HAVE_LINK_KEY -I$(FW_OUT)/$(1)-key \
	  $(FW_APP) $(FW_SIM) $(FW_LINK) $(FW_MPS2) $(ARM_LDFLAGS) \
	  -Wl,-Map=$(FW_OUT)/$(1)-key/omnimpc-robot-$(1).map -o $$@ -lm
	chmod 600 $$@ $(FW_OUT)/$(1)-key/omnimpc-robot-$(1).map
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_KELF_RULE,$(b))))
FW_FORCE:

# The STM32F405 image: `make firmware BOARD=stm32f405 [KEY=FILE] [ONBOARD=1]` (without KEY:
# -DFW_INSECURE, an unauthenticated link), .elf .bin .hex; `make flash BOARD=stm32f405 [KEY=FILE] [FLASH_TOOL=openocd]`.
ST_CPU      := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ST_LDFLAGS  = -nostartfiles --specs=nano.specs -L$(FW_ST) -T$(FW_ST)/$(1).ld -Wl,--gc-sections
FW_ST_OUT   := $(FW_OUT)/stm32f405$(if $(ONBOARD),-onboard)$(if $(KEY),-key)
# ONBOARD=1: the exported controller (MPC-COMP, README "Onboard mode") in the tick, in float
FW_ST_ONB   := $(if $(ONBOARD),-DFW_ONBOARD -DOMC_FLOAT -I$(FW_ONB_DIR))
FW_ST_ELF   := $(FW_ST_OUT)/omnimpc-robot-stm32f405.elf
FLASH_TOOL  ?= st-flash
FLASH_PKG_st-flash := stlink-tools
FLASH_PKG_openocd  := openocd

$(FW_OUT)/stm32f405-key/fw_link_key.h: FW_FORCE | $(FW_QKEY)
	@mkdir -p $(@D)
	@python3 firmware/tools/key_header.py $(FW_QKEY) $@

$(FW_ST_ELF): $(FW_APP) $(FW_LINK) $(FW_ST_SRC) $(wildcard $(FW_ST)/*.ld) $(FW_HDRS) $(FW_ST_HDRS) \
              $(if $(KEY),$(FW_OUT)/stm32f405-key/fw_link_key.h) $(if $(ONBOARD),$(FW_ONB_SRC))
	@mkdir -p $(@D)
	umask 077 && $(ARM_CC) $(ST_CPU) $(ARM_CFLAGS) -I$(FW_ST) $(FW_ST_ONB) \
	  $(if $(KEY),-DFW_HAVE_LINK_KEY -I$(FW_OUT)/stm32f405-key,-DFW_INSECURE) \
	  $(FW_APP) $(FW_LINK) $(FW_ST_SRC) $(if $(ONBOARD),$(FW_ONB_SRC)) $(call ST_LDFLAGS,stm32f405) -Wl,-Map=$(@:.elf=.map) -o $@ -lm

# The same HAL on QEMU's netduinoplus2 (an STM32F405): the simulated robot for PWM, encoders and
# ADC (-DSTM32_SIM_ROBOT), USART1 on a pty; unsigned (-DFW_INSECURE) and keyed (FW_QKEY).
FW_NP2      = $(FW_OUT)/netduinoplus2$(1)/omnimpc-robot-netduinoplus2.elf
FW_NP2_SRC := $(FW_ST_SRC) firmware/boards/weak_entropy.c $(FW_SIM)
$(call FW_NP2,): $(FW_APP) $(FW_LINK) $(FW_NP2_SRC) $(wildcard $(FW_ST)/*.ld) $(FW_HDRS) $(FW_ST_HDRS)
	@mkdir -p $(@D)
	$(ARM_CC) $(ST_CPU) $(ARM_CFLAGS) -I$(FW_ST) -DSTM32_SIM_ROBOT -DFW_INSECURE $(FW_APP) $(FW_LINK) \
	  $(FW_NP2_SRC) $(call ST_LDFLAGS,netduinoplus2) -Wl,-Map=$(@:.elf=.map) -o $@ -lm
$(FW_OUT)/netduinoplus2-key/fw_link_key.h: FW_FORCE | $(FW_QKEY)
	@mkdir -p $(@D)
	@python3 firmware/tools/key_header.py $(FW_QKEY) $@
$(call FW_NP2,-key): $(FW_APP) $(FW_LINK) $(FW_NP2_SRC) $(wildcard $(FW_ST)/*.ld) $(FW_HDRS) $(FW_ST_HDRS) \
                     $(FW_OUT)/netduinoplus2-key/fw_link_key.h
	umask 077 && $(ARM_CC) $(ST_CPU) $(ARM_CFLAGS) -I$(FW_ST) -DSTM32_SIM_ROBOT -DFW_HAVE_LINK_KEY \
	  -I$(@D) $(FW_APP) $(FW_LINK) $(FW_NP2_SRC) $(call ST_LDFLAGS,netduinoplus2) -Wl,-Map=$(@:.elf=.map) -o $@ -lm

%.bin: %.elf
	umask 077 && arm-none-eabi-objcopy -O binary $< $@
%.hex: %.elf
	umask 077 && arm-none-eabi-objcopy -O ihex $< $@

firmware-stm32: firmware-toolchain
	@$(MAKE) --no-print-directory $(FW_ST_ELF:.elf=.bin) $(FW_ST_ELF:.elf=.hex) >&2
	python3 firmware/tools/size_report.py $(FW_ST_ELF)

# Flashing needs the board on an ST-LINK (README "Bring-up"); not run by any test.
flash: firmware-stm32
	@command -v $(FLASH_TOOL) >/dev/null || apt-get install -y $(FLASH_PKG_$(FLASH_TOOL)) >&2 \
	  || { apt-get update >&2 && apt-get install -y $(FLASH_PKG_$(FLASH_TOOL)) >&2; }
	$(if $(filter openocd,$(FLASH_TOOL)),openocd -f board/stm32f4discovery.cfg \
	  -c "program $(FW_ST_ELF) verify reset exit",st-flash --reset write $(FW_ST_ELF:.elf=.bin) 0x08000000)

firmware-qemu-build: firmware-toolchain $(if $(KEY),,$(FW_E2E_KEY))
	@$(MAKE) --no-print-directory $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)) $(call FW_KELF,$(b)) \
	  $(call FW_ELF_ONB,$(b))) $(call FW_NP2,) $(call FW_NP2,-key) >&2

# Everything but the pty path goes to stderr: the path is stdout's first line.  The image:
# KEY=FILE the keyed one (that key in flash), ONBOARD=1 the onboard one (exported MPC-COMP);
# by hand, any built image: python3 firmware/tools/qemu_run.py --board B --kernel ELF.
FW_RUN_ELF = $(if $(ONBOARD),$(call FW_ELF_ONB,$(BOARD)),$(if $(KEY),$(call FW_KELF,$(BOARD)),$(call FW_ELF,$(BOARD))))
firmware-qemu-run:
	@if [ -n "$(KEY)" ] && [ -n "$(ONBOARD)" ]; then \
	  echo "firmware-qemu-run: no keyed onboard QEMU image: KEY=FILE or ONBOARD=1 (a keyed" \
	       "onboard robot: $(FW_HOST_ONB) --port pty --key FILE)" >&2; exit 2; fi
	@if [ -n "$(KEY)" ] && [ ! -f "$(KEY)" ]; then \
	  echo "firmware-qemu-run: KEY=$(KEY): no such file (omnimpc keygen --out FILE makes one)" >&2; \
	  exit 2; fi
	@$(MAKE) --no-print-directory -s firmware-toolchain $(FW_RUN_ELF) >&2
	@echo "firmware-qemu-run: $(FW_RUN_ELF)" >&2
	@exec python3 firmware/tools/qemu_run.py --board $(BOARD) --kernel $(FW_RUN_ELF)

firmware-qemu: firmware-qemu-build $(STAMP)
	@$(MAKE) --no-print-directory fw-e2e-qemu
	python3 firmware/tools/size_report.py $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)) $(call FW_KELF,$(b))) \
	  $(call FW_NP2,) $(call FW_NP2,-key)

# The STM32F405 image on QEMU's netduinoplus2, unsigned and keyed.  Not part of `make test`
# yet: on a loaded machine it has completed the unsigned square once and never the signed one
# (QEMU's USART model stalls the emulated CPU while the PC does not read; README "Bring-up").
fw-e2e-netduinoplus2: firmware-qemu-build $(STAMP)
	$(PY) firmware/tools/e2e.py --name netduinoplus2 --out $(FW_OUT)/e2e-netduinoplus2.json \
	  -- python3 firmware/tools/qemu_run.py --board netduinoplus2 --kernel $(call FW_NP2,)
	$(PY) firmware/tools/e2e.py --name netduinoplus2-key --key $(FW_QKEY) \
	  --out $(FW_OUT)/e2e-netduinoplus2-key.json \
	  -- python3 firmware/tools/qemu_run.py --board netduinoplus2 --kernel $(call FW_NP2,-key)

# One target per check, so that `make -k` runs every one whatever fails.
FW_E2E_QEMU := $(foreach b,$(FW_BOARDS),fw-e2e-$(b) fw-e2e-$(b)-key fw-e2e-$(b)-onboard)
.PHONY: $(FW_E2E_QEMU)
fw-e2e-qemu: $(FW_E2E_QEMU)

define FW_E2E_QEMU_RULE
fw-e2e-$(1): firmware-qemu-build $(STAMP)
	$(PY) firmware/tools/e2e.py --name $(1) --out $(FW_OUT)/e2e-$(1).json \
	  -- python3 firmware/tools/qemu_run.py --board $(1) --kernel $(call FW_ELF,$(1))
fw-e2e-$(1)-key: firmware-qemu-build $(STAMP)
	$(PY) firmware/tools/e2e.py --name $(1)-key --key $(FW_QKEY) --out $(FW_OUT)/e2e-$(1)-key.json \
	  -- python3 firmware/tools/qemu_run.py --board $(1) --kernel $(call FW_KELF,$(1))
fw-e2e-$(1)-onboard: firmware-qemu-build $(STAMP)
	$(PY) firmware/tools/e2e.py --onboard --no-kill --name $(1)-onboard \
	  --out $(FW_OUT)/e2e-$(1)-onboard.json -- python3 firmware/tools/qemu_run.py \
	  --board $(1) --kernel $(call FW_ELF_ONB,$(1))
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_E2E_QEMU_RULE,$(b))))

# The end-to-end checks under load: two busy processes on both cores, STRESS_RUNS rounds.
STRESS_RUNS ?= 5
test-stress: firmware-qemu-build $(FW_HOST) $(FW_HOST_ONB) $(STAMP) $(FW_E2E_KEY)
	$(PY) firmware/tools/stress.py --runs $(STRESS_RUNS) --busy 2 --out $(FW_OUT)/stress \
	  --collect '$(FW_OUT)/e2e-*.json' -- $(MAKE) -k --no-print-directory fw-e2e

firmware-size: firmware-qemu-build
	python3 firmware/tools/size_report.py $(foreach b,$(FW_BOARDS),$(call FW_ELF,$(b)))

# Signing cost (docs/protocol.md sec. 8) in instructions, QEMU -icount (firmware/tools/bench_sign.py).
FW_BENCH = $(FW_OUT)/bench/bench_sign-$(1).elf
define FW_BENCH_RULE
$(call FW_BENCH,$(1)): firmware/bench/bench_sign.c firmware/boards/mps2/startup.c $(FW_LINK) \
                       firmware/boards/mps2/mps2.ld $(FW_HDRS)
	@mkdir -p $(FW_OUT)/bench
	$(ARM_CC) $(CPU_$(1)) $(ARM_CFLAGS) firmware/bench/bench_sign.c firmware/boards/mps2/startup.c \
	  $(FW_LINK) $(ARM_LDFLAGS) -o $$@
endef
$(foreach b,$(FW_BOARDS),$(eval $(call FW_BENCH_RULE,$(b))))

firmware-bench: firmware-toolchain
	@$(MAKE) --no-print-directory $(foreach b,$(FW_BOARDS),$(call FW_BENCH,$(b))) >&2
	$(foreach b,$(FW_BOARDS),python3 firmware/tools/bench_sign.py --board $(b) \
	  --kernel $(call FW_BENCH,$(b)) --out $(FW_OUT)/bench/bench-$(b).json &&) true

# The exported controller (omnimpc export) on the emulated boards: firmware/tools/footprint.py.
footprint: firmware-toolchain $(STAMP)
	$(PY) firmware/tools/footprint.py --out $(FW_OUT)/footprint

export-check: firmware-toolchain $(STAMP)
	$(PY) firmware/tools/footprint.py --check --out $(FW_OUT)/export-check
