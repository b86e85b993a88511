# omnimpc: `make demo` and `make test` do all the set-up on a fresh machine
# (Python >= 3.11, a C compiler and CMake are all they need; `make test` also
# installs the ARM cross compiler and QEMU with apt-get when missing, firmware/firmware.mk).

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
# The test/bench environment (every extra) and the demo's (the controller, the figures, MPC-LMI)
STAMP      := $(VENV)/.omnimpc-installed
DEMO_STAMP := $(VENV)/.omnimpc-demo
# Every install goes through the versions `make test` last passed with (pyproject.toml keeps
# ranges for users); PIP_CONSTRAINT also reaches pip's isolated build of the C extension.
# `make lock` refreshes the file.
CONSTRAINTS ?= constraints.txt
PIP := PIP_CONSTRAINT=$(abspath $(CONSTRAINTS)) $(PY) -m pip
LOCK_VENV := build/lock-venv
CORE_BUILD := build/core
# the C tests again under AddressSanitizer + UndefinedBehaviorSanitizer
ASAN_BUILD := build/core-asan
SAN_FLAGS  := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
SAN_ENV    := ASAN_OPTIONS=abort_on_error=1:strict_string_checks=1 \
              UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# frames per class for `make fuzz`; `make test` runs a short fuzz of FUZZ_SHORT
FUZZ_FRAMES ?= 1000000
FUZZ_SHORT  := 20000
C_SOURCES := $(wildcard core/src/*.c core/include/omnimpc/*.h core/tests/*.c src/omnimpc/*.c \
               sim/src/*.c sim/include/omnimpc_sim/*.h firmware/sim/omc_plant.[ch])
# The editable install maps the package's files as they were at install time: a Python
# file added or removed re-runs the install (the list changes only when the set does).
PY_FILES_LIST := build/.py-files
_ := $(shell mkdir -p build && find src -name '*.py' | sort > $(PY_FILES_LIST).new && \
       { cmp -s $(PY_FILES_LIST).new $(PY_FILES_LIST) || mv $(PY_FILES_LIST).new $(PY_FILES_LIST); }; \
       rm -f $(PY_FILES_LIST).new)

.PHONY: all demo test test-slow test-c test-c-asan fuzz-short cortex-m test-py test-py-restricted \
        test-readme lint bench bench-link fuzz clean lock

include firmware/firmware.mk

all: $(STAMP)

# The environment: venv + omnimpc (editable: Python edits take effect at
# once; a change to the C sources re-runs this rule and rebuilds the extension).
INSTALL_DEPS := pyproject.toml CMakeLists.txt core/CMakeLists.txt $(C_SOURCES) $(PY_FILES_LIST) \
                $(CONSTRAINTS)

$(STAMP): $(INSTALL_DEPS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install -e ".[test]"
	touch $@ $(DEMO_STAMP)

# `make demo` installs what it runs: [test] is a superset, so a test environment serves too
$(DEMO_STAMP): $(INSTALL_DEPS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install -e ".[lmi]"
	touch $@

demo: $(DEMO_STAMP)
	$(VENV)/bin/omnimpc reproduce all --out results/

# test-readme (every README block, executed) joins `make test` once it has passed whole here:
# its sweep block's --scheduler line was fixed at the end of the session that added it.
test: test-c test-c-asan fuzz-short cortex-m export-check lint test-py test-py-restricted \
      firmware-test firmware-qemu

# Refresh constraints.txt: the newest versions pyproject.toml allows, in a scratch venv; the
# whole `make test` runs on them before the file is replaced (a failure keeps the old one).
lock:
	rm -rf $(LOCK_VENV) && mkdir -p build
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --upgrade pip scikit-build-core
	$(LOCK_VENV)/bin/python -m pip install -e ".[test]"
	{ sed -n '1,/^[^#]/{/^#/p}' constraints.txt; \
	  $(LOCK_VENV)/bin/python -m pip freeze --all --exclude-editable | grep -v '^#' | sort -f; \
	} > build/constraints.new
	$(MAKE) VENV=$(LOCK_VENV) CONSTRAINTS=build/constraints.new test
	mv build/constraints.new constraints.txt
	@echo "constraints.txt refreshed and tested; review with git diff constraints.txt, then commit"

test-c: $(STAMP)
	cmake -S core -B $(CORE_BUILD) -DCMAKE_BUILD_TYPE=Release -DOMNIMPC_BUILD_TESTS=ON
	cmake --build $(CORE_BUILD) -j2
	ctest --test-dir $(CORE_BUILD) --output-on-failure

# Debug info, -O1: the sanitizers' reports name lines; no Python needed.
test-c-asan:
	cmake -S core -B $(ASAN_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DOMNIMPC_BUILD_TESTS=ON \
	  -DOMNIMPC_BUILD_BENCH=OFF "-DCMAKE_C_FLAGS=$(SAN_FLAGS) -O1" \
	  "-DCMAKE_EXE_LINKER_FLAGS=$(SAN_FLAGS)"
	cmake --build $(ASAN_BUILD) -j2
	$(SAN_ENV) ctest --test-dir $(ASAN_BUILD) --output-on-failure

# The core must stay firmware C: compile every core/src file for a Cortex-M4
# (no OS, no libc beyond math/string); the toolchain comes from firmware-toolchain.
cortex-m: firmware-toolchain
	mkdir -p build/cortex-m && for f in core/src/*.c; do \
	  $(ARM_CC) -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -std=c99 -O2 \
	    -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion \
	    -Icore/include -c $$f -o build/cortex-m/$$(basename $$f .c).o || exit 1; \
	done
	# the fast closed loop (sim/) is firmware C too: no heap, no I/O, libm only
	$(ARM_CC) -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -std=c99 -O2 \
	  -ffp-contract=off -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion \
	  -Wno-sign-conversion -Icore/include -Isim/include -Ifirmware/sim \
	  -c sim/src/loop.c -o build/cortex-m/loop.o
	! $(ARM_CC:gcc=nm) -u build/cortex-m/loop.o | grep -Ew 'malloc|calloc|realloc|free|printf|fprintf|puts|fopen|fwrite'

fuzz-short: build/fuzz_link
	$(SAN_ENV) ./build/fuzz_link $(FUZZ_SHORT)

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests firmware/tools $(wildcard benchmarks)

test-py: $(STAMP)
	$(PY) -m pytest -q -m "not slow" --ignore=tests/test_readme.py

# the slow tests: the identification robot family (tests/test_identify_family.py)
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow --ignore=tests/test_readme.py

# Every command block of README.md, executed (tests/test_readme.py): after the firmware
# targets, whose host images the README's firmware blocks start.
test-readme: $(STAMP) $(FW_HOST) $(FW_HOST_ONB)
	$(PY) -m pytest -q tests/test_readme.py

# The numerically sensitive suites again on other kernels: numpy's SIMD dispatch restricted to
# its baseline and OpenBLAS forced to another core type (tests/restricted_cpu.py), so a result
# that holds only on this CPU's kernels fails here and not on a user's machine.
SENSITIVE_TESTS := tests/test_model.py tests/test_mpc.py tests/test_cascade.py \
                   tests/test_identify.py tests/test_experiments.py tests/test_closed_loop_mpc.py \
                   tests/test_restricted_cpu.py
test-py-restricted: $(STAMP)
	env $$($(PY) tests/restricted_cpu.py) $(PY) -m pytest -q -p no:cacheprovider -m "not slow" \
	  $(SENSITIVE_TESTS)

clean:
	rm -rf build $(VENV) results

bench: $(STAMP)
	cmake -S core -B $(CORE_BUILD) -DCMAKE_BUILD_TYPE=Release
	cmake --build $(CORE_BUILD) -j2 --target omnimpc_bench
	$(PY) benchmarks/bench.py --c-bench $(CORE_BUILD)/omnimpc_bench --json results/bench.json
	$(PY) benchmarks/step_call.py
	OPENBLAS_NUM_THREADS=1 $(PY) benchmarks/closed_loop.py --json results/closed_loop.json

# ns per frame to encode, sign and verify in C (docs/protocol.md section 8)
bench-link:
	mkdir -p build
	$(CC) -O2 -std=c99 -Wall -Wextra -Werror -pedantic -Icore/include core/bench/bench_link.c \
	  core/src/link.c core/src/sha256.c -lm -o build/bench_link
	./build/bench_link

# FUZZ_FRAMES (10^6) frames per class (random, detectable, arbitrary corruption; signed
# frames into a keyed decoder: forged, replayed, unsigned, corrupted) through the C
# decoder, under the sanitizers
build/fuzz_link: core/tests/fuzz_link.c core/tests/testkit.h core/src/link.c core/src/sha256.c \
                 core/include/omnimpc/link.h core/include/omnimpc/sha256.h
	mkdir -p build
	$(CC) -O2 -std=c99 -Wall -Wextra -Werror -pedantic $(SAN_FLAGS) \
	  -Icore/include core/tests/fuzz_link.c core/src/link.c core/src/sha256.c -lm -o $@

fuzz: build/fuzz_link
	$(SAN_ENV) ./build/fuzz_link $(FUZZ_FRAMES)
