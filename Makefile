# omnimpc: `make demo` and `make test` do all the set-up on a fresh machine
# (Python >= 3.11, a C compiler and CMake are all they need).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.omnimpc-installed
CORE_BUILD := build/core
C_SOURCES := $(wildcard core/src/*.c core/include/omnimpc/*.h core/tests/*.c src/omnimpc/*.c)

.PHONY: all demo test test-c test-py lint bench bench-link fuzz clean

all: $(STAMP)

# The environment: venv + omnimpc (editable: Python edits take effect at
# once; a change to the C sources re-runs this rule and rebuilds the extension).
$(STAMP): pyproject.toml CMakeLists.txt core/CMakeLists.txt $(C_SOURCES)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -e ".[test]"
	touch $@

demo: $(STAMP)
	$(VENV)/bin/omnimpc reproduce all --out results/

test: test-c lint test-py

test-c: $(STAMP)
	cmake -S core -B $(CORE_BUILD) -DCMAKE_BUILD_TYPE=Release -DOMNIMPC_BUILD_TESTS=ON
	cmake --build $(CORE_BUILD) -j2
	ctest --test-dir $(CORE_BUILD) --output-on-failure

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests $(wildcard benchmarks)

test-py: $(STAMP)
	$(PY) -m pytest -q

clean:
	rm -rf build $(VENV) results

bench: $(STAMP)
	cmake -S core -B $(CORE_BUILD) -DCMAKE_BUILD_TYPE=Release
	cmake --build $(CORE_BUILD) -j2 --target omnimpc_bench
	$(VENV)/bin/omnimpc bench --c-bench $(CORE_BUILD)/omnimpc_bench --json results/bench.json

# ns per frame to encode, sign and verify in C (docs/protocol.md section 8)
bench-link:
	mkdir -p build
	$(CC) -O2 -std=c99 -Wall -Wextra -Werror -pedantic -Icore/include core/bench/bench_link.c \
	  core/src/link.c core/src/sha256.c -lm -o build/bench_link
	./build/bench_link

# 10^6 frames per class (random, detectable, arbitrary corruption; signed frames into a keyed
# decoder: forged, replayed, unsigned, corrupted) through the C decoder
fuzz:
	mkdir -p build
	$(CC) -O2 -std=c99 -Wall -Wextra -Werror -pedantic -fsanitize=address,undefined \
	  -Icore/include core/tests/fuzz_link.c core/src/link.c core/src/sha256.c -lm -o build/fuzz_link
	./build/fuzz_link 1000000
