"""Start an emulated board with its UART0 on a pty; print the pty path on stdout's first line.

    python3 firmware/tools/qemu_run.py --board mps2-an386 --kernel build/firmware/....elf

QEMU announces the pty as "char device redirected to /dev/pts/N (label
serial0)"; this prints just "/dev/pts/N" (as ``omnimpc robot-sim --port pty``
prints its path), passes QEMU's other output to stderr, and runs until QEMU
exits or SIGINT / SIGTERM, which stop QEMU.  Standard library only.
"""

import argparse
import re
import select
import signal
import subprocess
import sys
import time

PTY = re.compile(r"char device redirected to (/dev/\S+)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--board", required=True, choices=["mps2-an386", "mps2-an500", "netduinoplus2"])
    ap.add_argument("--kernel", required=True)
    ap.add_argument("--qemu", default="qemu-system-arm")
    args = ap.parse_args()
    cmd = [args.qemu, "-M", args.board, "-display", "none", "-monitor", "none",
           "-serial", "pty", "-kernel", args.kernel]
    qemu = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def stop(signum, frame):
        if qemu.poll() is None:
            qemu.terminate()
            try:
                qemu.wait(10)
            except subprocess.TimeoutExpired:
                qemu.kill()
        sys.exit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    found = False
    end = time.monotonic() + 120  # a hang guard: QEMU under load may start slowly
    while not found and qemu.poll() is None and time.monotonic() < end:
        r, _, _ = select.select([qemu.stdout], [], [], 1.0)
        if not r:
            continue
        line = qemu.stdout.readline()
        m = PTY.search(line)
        if m:
            print(m.group(1), flush=True)
            found = True
        elif line:
            sys.stderr.write(line)
    if not found:
        sys.stderr.write("qemu_run: QEMU did not announce a pty\n")
        stop(signal.SIGTERM, None)
    sys.stderr.write(f"qemu_run: {args.board} running {args.kernel}, UART0 on {m.group(1)}\n")
    sys.stderr.flush()
    for line in qemu.stdout:
        sys.stderr.write(line)
    return qemu.wait()


if __name__ == "__main__":
    sys.exit(main())
