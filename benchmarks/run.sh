#!/usr/bin/env bash
# The benchmark of issue 5: builds the C benchmark program and runs benchmarks/bench.py
# three times (to show run-to-run stability), writing results/bench-{1,2,3}.json.
set -euo pipefail
cd "$(dirname "$0")/.."
make all >/dev/null
cmake -S core -B build/core -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/core -j2 --target omnimpc_bench >/dev/null
mkdir -p results
for i in 1 2 3; do
  .venv/bin/python benchmarks/bench.py --c-bench build/core/omnimpc_bench --json "results/bench-$i.json"
done
