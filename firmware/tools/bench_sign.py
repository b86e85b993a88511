"""Instructions per sign and per verify on the emulated Cortex-M boards (docs/protocol.md sec. 8).

    python3 firmware/tools/bench_sign.py --board mps2-an386 --kernel build/firmware/bench/....elf

Runs firmware/bench/bench_sign.c under QEMU with ``-icount shift=0`` (each
guest instruction advances virtual time by 1 ns; SysTick counts that virtual
time at the 25 MHz core clock), reads its lines "name counts iterations" from
UART0, converts SysTick counts to instructions with the calibration loop the
program runs (200 000 instructions: 100 000 x subs + bne), and prints one
JSON object.  These are instruction counts; cycles on real silicon are more
(flash wait states, load and branch penalties) and are not measured here.
Standard library only.
"""

import argparse
import json
import subprocess
import sys
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--board", required=True, choices=["mps2-an386", "mps2-an500"])
    ap.add_argument("--kernel", required=True)
    ap.add_argument("--qemu", default="qemu-system-arm")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    cmd = [args.qemu, "-M", args.board, "-icount", "shift=0", "-display", "none",
           "-monitor", "none", "-serial", "stdio", "-kernel", args.kernel]
    q = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                         stdin=subprocess.DEVNULL, text=True)
    rows, end = {}, time.monotonic() + 60
    try:
        for line in q.stdout:
            line = line.strip()
            if line == "bench_sign done" or time.monotonic() > end:
                break
            parts = line.split()
            if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
                rows[parts[0]] = (int(parts[1]), int(parts[2]))
    finally:
        q.terminate()
        q.wait(10)
    if "calib_2e5_insn" not in rows:
        sys.stderr.write("bench_sign: no calibration line from the board\n")
        return 1
    per_count = 200000.0 / rows["calib_2e5_insn"][0]  # instructions per SysTick count
    res = {"board": args.board, "instructions_per_systick_count": round(per_count, 2)}
    for name, (counts, iters) in rows.items():
        if name in ("calib_2e5_insn", "verified", "delivered", "delivered_unsigned"):
            continue
        res[f"{name}_insn"] = round(counts * per_count / iters)
    res["all_verified"] = rows.get("verified", (0, 1))[0] == rows.get("verified", (0, 1))[1]
    res["all_delivered"] = (rows.get("delivered", (0, 1))[0] == rows.get("delivered", (0, 1))[1]
                            and rows.get("delivered_unsigned", (0, 1))[0]
                            == rows.get("delivered_unsigned", (0, 1))[1])
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0 if res["all_verified"] and res["all_delivered"] else 1


if __name__ == "__main__":
    sys.exit(main())
