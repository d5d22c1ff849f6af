#!/usr/bin/env python3
"""Counts the floating-point work a callgrind profile executed, by instruction.

Usage: count_flops.py [--by-function] CALLGRIND_OUT BINARY CYCLES LABEL

CALLGRIND_OUT must come from `valgrind --tool=callgrind --dump-instr=yes` (with collection
toggled to the function of interest); BINARY is the profiled executable (disassembled with
`objdump` to classify each executed instruction); CYCLES divides the totals. Prints one line:
instructions, floating-point arithmetic instructions and flops per cycle, and the flops by
vector width (and with --by-function, the functions that do most of them).

A flop is one add, subtract, multiply, divide or square root of one lane; a fused multiply-add
is two. Lanes come from the register width (xmm 128, ymm 256, zmm 512 bits) and the element
type (pd/sd: f64, ps/ss: f32). Comparisons, min/max, moves, shuffles and conversions are not
flops. Instructions of other objects (libc's memcpy, ...) are counted as instructions only.
"""

import re
import subprocess
import sys
from collections import Counter

ARITH = re.compile(
    r"^v?(?P<op>add|sub|mul|div|sqrt|fmadd\d{3}|fmsub\d{3}|fnmadd\d{3}|fnmsub\d{3})"
    r"(?P<ty>pd|ps|sd|ss)$"
)


def classify(binary):
    """Maps each instruction address of `binary` to (flops, width) for arithmetic, else None."""
    out = subprocess.run(
        ["objdump", "-d", "--no-show-raw-insn", binary],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    table = {}
    line_re = re.compile(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$")
    for line in out.splitlines():
        m = line_re.match(line)
        if not m:
            continue
        addr, mnemonic, operands = int(m.group(1), 16), m.group(2), m.group(3)
        a = ARITH.match(mnemonic)
        if not a:
            table[addr] = None
            continue
        ty = a.group("ty")
        if ty in ("sd", "ss"):
            width, lanes = "scalar", 1
        else:
            bits = 512 if "%zmm" in operands else 256 if "%ymm" in operands else 128
            width = f"{bits}-bit"
            lanes = bits // (64 if ty == "pd" else 32)
        fused = a.group("op").startswith(("fmadd", "fmsub", "fnmadd", "fnmsub"))
        table[addr] = (lanes * (2 if fused else 1), width)
    return table


def executed(path, main_object):
    """Yields (in main object, address, count, function) for every self cost line of a callgrind file."""
    positions = None
    current_object = None
    in_main = False
    skip_next = False
    last_instr = 0
    names = {}
    functions = {}
    function = "?"
    with open(path) as f:
        for raw in f:
            line = raw.rstrip("\n")
            if line.startswith("positions:"):
                positions = line.split()[1:]
                if positions[0] != "instr":
                    sys.exit(f"{path}: no instruction positions (run with --dump-instr=yes)")
                continue
            if line.startswith("ob="):
                spec = line[3:]
                m = re.match(r"\((\d+)\)\s*(.*)", spec)
                if m:
                    if m.group(2):
                        names[m.group(1)] = m.group(2)
                    current_object = names.get(m.group(1), m.group(2))
                else:
                    current_object = spec
                in_main = current_object is not None and current_object.endswith(main_object)
                continue
            if line.startswith("fn="):
                m = re.match(r"\((\d+)\)\s*(.*)", line[3:])
                if m:
                    if m.group(2):
                        functions[m.group(1)] = m.group(2)
                    function = functions.get(m.group(1), m.group(2))
                else:
                    function = line[3:]
                continue
            if line.startswith(("cfn=", "cfi=", "cfl=", "cob=")):
                # Name the callee of the next call line: remember compressed names too.
                m = re.match(r"\((\d+)\)\s*(.+)", line[4:])
                if m and line.startswith("cfn="):
                    functions[m.group(1)] = m.group(2)
                elif m and line.startswith("cob="):
                    names[m.group(1)] = m.group(2)
                continue
            if line.startswith("calls="):
                skip_next = True
                continue
            if not line or not (line[0] in "+-*" or line.startswith("0x")):
                continue
            fields = line.split()
            token = fields[0]
            if token == "*":
                instr = last_instr
            elif token[0] in "+-":
                instr = last_instr + int(token, 0)
            else:
                instr = int(token, 16)
            last_instr = instr
            if skip_next:
                # The inclusive cost of a call: its callee's own lines count it.
                skip_next = False
                continue
            count = int(fields[-1]) if len(fields) > len(positions) else 0
            yield in_main, instr, count, function


def main():
    args = sys.argv[1:]
    verbose = "--by-function" in args
    args = [a for a in args if a != "--by-function"]
    if len(args) != 4:
        sys.exit(__doc__)
    path, binary, cycles, label = args[0], args[1], int(args[2]), args[3]
    if cycles < 1:
        sys.exit("CYCLES must be at least 1")
    table = classify(binary)
    instructions = arithmetic = flops = 0
    by_width = Counter()
    main_object = binary.rsplit("/", 1)[-1]
    by_function = Counter()
    for in_main, addr, count, function in executed(path, main_object):
        instructions += count
        kind = table.get(addr) if in_main else None
        if kind:
            arithmetic += count
            flops += kind[0] * count
            by_width[kind[1]] += kind[0] * count
            by_function[(function, kind[1])] += kind[0] * count
    if instructions == 0:
        sys.exit(f"{label}: callgrind collected nothing (is the cycle function inlined?)")
    widths = ", ".join(
        f"{w} {by_width[w] / cycles:,.0f}"
        for w in ("scalar", "128-bit", "256-bit", "512-bit")
        if by_width[w]
    )
    if verbose:
        for (function, width), n in by_function.most_common(25):
            print(f"    {n / cycles:>9,.0f} {width:<8} {function[:110]}")
    print(
        f"{label:<9} per cycle: {instructions / cycles:>10,.0f} instructions, "
        f"{arithmetic / cycles:>9,.0f} FP arithmetic, {flops / cycles:>10,.0f} flops "
        f"({widths})"
    )


if __name__ == "__main__":
    main()
