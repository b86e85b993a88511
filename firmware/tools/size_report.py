"""Sizes, worst stack depth and C-library use of the firmware images.

    python3 firmware/tools/size_report.py build/firmware/mps2-*/omnimpc-robot-*.elf

For each ELF: text/data/bss (arm-none-eabi-size; the 8 KiB .stack section is
reported apart), the worst stack depth through the call graph, and the
archive members the linker took from newlib, libm and libgcc (the map file),
with a check that nothing of malloc, free, sbrk or the printf family is there.

Stack depth: per function, GCC's -fstack-usage number (.su files) for the
firmware's own code, and for library code the prologue's pushes and sp
decrements read from the disassembly; calls (bl, and b to another function's
entry: a tail call, counted as a call) from the disassembly.  Roots: the
reset path (main), the UART RX and SysTick interrupts; an interrupt costs its
exception frame (104 bytes with the FPU's lazy-stacking space, ARMv7-M ARM
B1.5.7); SysTick may preempt the UART handler, which may preempt main, so
the worst case is the sum of the three.  Standard library only.
"""

import glob
import re
import subprocess
import sys
from pathlib import Path

FORBIDDEN = re.compile(r"^(malloc|free|calloc|realloc|_malloc_r|_free_r|_sbrk|_sbrk_r|sbrk|"
                       r"printf|sprintf|snprintf|vprintf|vfprintf|_vfprintf_r|puts|fputs|"
                       r"_printf_i|iprintf|_svfprintf_r)$")
FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
CALL = re.compile(r"\s(bl|blx|b|b\.w|b\.n)\s+[0-9a-f]+ <([^>+]+)>")
PUSH = re.compile(r"\s(push|stmdb\s+sp!,|push\.w)\s*\{([^}]*)\}")
VPUSH = re.compile(r"\svpush\s*\{([^}]*)\}")
SUBSP = re.compile(r"\ssub(?:\.w|w)?\s+sp,\s*(?:sp,\s*)?#(\d+)")
INDIRECT = re.compile(r"\sblx\s+r\d+")
EXC_FRAME = 104


def regs(text):
    n = 0
    for part in text.split(","):
        part = part.strip()
        m = re.match(r"([a-z]+)(\d+)-[a-z]+(\d+)", part)
        n += int(m.group(3)) - int(m.group(2)) + 1 if m else (1 if part else 0)
    return n


def analyse(elf):
    out = {}
    size = subprocess.run(["arm-none-eabi-size", "-A", elf], capture_output=True, text=True,
                          check=True).stdout
    sec = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", size, re.M)}
    out["text"], out["data"], out["bss"] = sec.get(".text", 0) + sec.get(".ARM.exidx", 0), \
        sec.get(".data", 0), sec.get(".bss", 0)
    out["stack_reserved"] = sec.get(".stack", 0)
    su = {}
    for f in glob.glob(str(Path(elf).parent / "*.su")):
        for line in Path(f).read_text().splitlines():
            loc, n, _ = line.split("\t")
            su[loc.rsplit(":", 1)[-1]] = int(n)
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", elf],
                         capture_output=True, text=True, check=True).stdout
    frames, calls, indirect, cur = {}, {}, set(), None
    for line in dis.splitlines():
        m = FUNC.match(line)
        if m:
            cur = m.group(2)
            frames[cur], calls[cur] = 0, set()
            continue
        if cur is None:
            continue
        if (p := PUSH.search(line)):
            frames[cur] += 4 * regs(p.group(2))
        elif (p := VPUSH.search(line)):
            frames[cur] += 8 * regs(p.group(1))
        elif (p := SUBSP.search(line)):
            frames[cur] += int(p.group(1))
        if (c := CALL.search(line)) and c.group(2) != cur:
            calls[cur].add(c.group(2))
        if INDIRECT.search(line):
            indirect.add(cur)
    calls = {f: {c for c in cs if c in frames} for f, cs in calls.items()}
    frame = {f: su.get(f, frames[f]) for f in frames}
    memo = {}
    sim = {f for f in frames if f.startswith(("sim_robot_", "omc_plant_"))}

    def depth(f, seen=(), prune=False):
        if f in seen:
            raise SystemExit(f"recursion through {f}")
        if (f, prune) not in memo:
            best, via = 0, []
            for c in calls.get(f, ()):
                if prune and c in sim:
                    continue
                d, p = depth(c, seen + (f,), prune)
                if d > best:
                    best, via = d, p
            memo[f, prune] = (frame.get(f, 0) + best, [f, *via])
        return memo[f, prune]

    # the UART's receive interrupt: mps2's CMSDK UART0, or the STM32F405's USART1
    uarts = ("UART0RX_Handler", "USART1_IRQHandler")
    uart = next((f for f in uarts if f in frame), uarts[0])
    roots = {"main": "Reset_Handler", "uart_isr": uart, "tick_isr": "SysTick_Handler"}
    for key, fn in roots.items():
        d, p = depth(fn)
        out[f"stack_{key}"] = d
        out[f"stack_{key}_path"] = " > ".join(p)
        out[f"stack_{key}_nosim"] = depth(fn, prune=True)[0]
    out["stack_worst_nosim"] = (out["stack_main_nosim"] + EXC_FRAME + out["stack_uart_isr_nosim"]
                                + EXC_FRAME + out["stack_tick_isr_nosim"])
    out["stack_worst"] = (out["stack_main"] + EXC_FRAME + out["stack_uart_isr"] + EXC_FRAME
                          + out["stack_tick_isr"])
    out["indirect_calls_in"] = sorted(indirect)
    mapfile = Path(elf).with_suffix(".map")
    members = sorted(set(re.findall(r"(lib[a-z_]+\.a)\(([^)]+)\)", mapfile.read_text())))
    out["library_members"] = [f"{a}({o})" for a, o in members]
    nm = subprocess.run(["arm-none-eabi-nm", elf], capture_output=True, text=True,
                        check=True).stdout
    syms = [ln.split()[-1] for ln in nm.splitlines()]
    out["forbidden_symbols"] = [s for s in syms if FORBIDDEN.match(s)]
    out["libc_symbols"] = sorted(s for s in syms if s in {
        "memcpy", "memmove", "memset", "__errno", "_impure_ptr", "exp", "pow", "sin", "cos",
        "floor", "nearbyint", "fabs", "copysign", "sqrt", "__ieee754_exp", "__ieee754_pow"})
    return out


def main():
    bad = 0
    for elf in sys.argv[1:]:
        r = analyse(elf)
        print(f"{elf}:")
        print(f"  text {r['text']}  data {r['data']}  bss {r['bss']}  (+ stack reserved "
              f"{r['stack_reserved']}); flash {r['text'] + r['data']}, RAM {r['data'] + r['bss']}"
              f" + stack")
        print(f"  stack: main {r['stack_main']}, UART ISR {r['stack_uart_isr']}, tick ISR "
              f"{r['stack_tick_isr']}; worst nested {r['stack_worst']} bytes "
              f"(of {r['stack_reserved']})")
        print(f"  without the simulated robot (what a real board runs): main "
              f"{r['stack_main_nosim']}, UART ISR {r['stack_uart_isr_nosim']}, tick ISR "
              f"{r['stack_tick_isr_nosim']}; worst nested {r['stack_worst_nosim']} bytes")
        print(f"    main path: {r['stack_main_path']}")
        print(f"    tick path: {r['stack_tick_isr_path']}")
        if r["indirect_calls_in"]:
            print(f"    indirect calls (not followed) in: {', '.join(r['indirect_calls_in'])}")
        print(f"  from the C library: {' '.join(r['library_members'])}")
        print(f"  libc/libm symbols: {' '.join(r['libc_symbols'])}")
        print(f"  malloc/free/sbrk/printf: {r['forbidden_symbols'] or 'none'}")
        bad += bool(r["forbidden_symbols"]) or r["stack_worst"] > r["stack_reserved"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
