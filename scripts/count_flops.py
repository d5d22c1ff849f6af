#!/usr/bin/env python3
"""Counts the floating-point work a callgrind profile executed, by instruction.

Usage: count_flops.py [--by-function] [--baseline CALLGRIND_OUT CYCLES] CALLGRIND_OUT BINARY
                      CYCLES LABEL

CALLGRIND_OUT must come from `valgrind --tool=callgrind --dump-instr=yes` (with collection
toggled to the function of interest); BINARY is the profiled executable (disassembled with
`objdump` to classify each executed instruction); CYCLES divides the totals. Prints one line:
instructions, floating-point arithmetic instructions and flops per cycle, and the flops by
vector width (and with --by-function, the functions that do most of them). With --baseline,
the baseline profile (the same program with fewer cycles) is subtracted first and the counts
are per extra cycle: work outside the cycles, such as set-up calls of a collected function,
cancels.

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
    r"^v?(?P<op>add|sub|mul|div|sqrt|addsub|hadd|hsub"
    r"|fmadd\d{3}|fmsub\d{3}|fnmadd\d{3}|fnmsub\d{3}|fmaddsub\d{3}|fmsubadd\d{3})"
    r"(?P<ty>pd|ps|sd|ss)$"
)

# Instructions on floating-point registers that are not arithmetic (moves, compares, logic,
# shuffles, conversions, min/max): not flops. An executed mnemonic ending in pd/ps/sd/ss that
# is neither this nor ARITH is reported, so that the count never misses arithmetic silently.
NOT_ARITH = re.compile(
    r"^v?(mov|cmp|ucomi|comi|and|or|xor|unpck|shuf|perm|blend|broadcast|cvt|min|max|insert"
    r"|extract|round|test|maskmov|gather|scatter|expand|compress|fixupimm|getexp|getmant|range"
    r"|reduce|fpclass)"
)


def classify(binary):
    """Maps each instruction address of `binary` to (flops, width) for arithmetic, to its
    mnemonic for an unclassified one on floating-point registers, else to None."""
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
            # Integer vector instructions start with p (vpmaxsd, ...): not floating point.
            unknown = (
                re.search(r"(pd|ps|sd|ss)$", mnemonic)
                and not NOT_ARITH.match(mnemonic)
                and not re.match(r"^v?p", mnemonic)
            )
            table[addr] = mnemonic if unknown else None
            continue
        ty = a.group("ty")
        if ty in ("sd", "ss"):
            width, lanes = "scalar", 1
        else:
            bits = 512 if "%zmm" in operands else 256 if "%ymm" in operands else 128
            width = f"{bits}-bit"
            lanes = bits // (64 if ty == "pd" else 32)
        fused = a.group("op").startswith(("fmadd", "fmsub", "fnmadd", "fnmsub"))
        # A {%k} mask may disable lanes; every lane is counted (none runs in these profiles).
        table[addr] = (lanes * (2 if fused else 1), width)
    return table


def decode(spec, known):
    """The name a callgrind spec gives: `(id) name` defines `id`, `(id)` refers back to it (name
    compression), a plain name is itself."""
    m = re.match(r"\((\d+)\)\s*(.*)", spec)
    if not m:
        return spec
    if m.group(2):
        known[m.group(1)] = m.group(2)
    return known.get(m.group(1), m.group(2))


def executed(path, main_object):
    """Yields (in main object, address, count, function) for every self cost line of a
    callgrind file."""
    positions = None
    ir = None
    in_main = False
    skip_next = False
    last_instr = 0
    objects = {}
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
            if line.startswith("events:"):
                events = line.split()[1:]
                if "Ir" not in events:
                    sys.exit(f"{path}: no Ir event")
                # Counts follow the positions, one per event; trailing zeros are left out.
                ir = len(positions) + events.index("Ir")
                continue
            if line.startswith("ob="):
                in_main = decode(line[3:], objects).endswith(main_object)
                continue
            if line.startswith("fn="):
                function = decode(line[3:], functions)
                continue
            if line.startswith(("cfn=", "cob=")):
                # A call's callee: only its name's definition matters here (later lines may
                # refer to it by id).
                decode(line[4:], functions if line.startswith("cfn=") else objects)
                continue
            if line.startswith(("cfi=", "cfl=")):
                continue
            if line.startswith("calls="):
                skip_next = True
                continue
            if not line or not (line[0] in "+-*" or line.startswith("0x")):
                continue
            if ir is None:
                sys.exit(f"{path}: cost lines before an events: line")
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
            count = int(fields[ir]) if len(fields) > ir else 0
            yield in_main, instr, count, function


def totals(path, table, main_object, label):
    """Sums a callgrind file: a Counter of "instructions", "arithmetic", "flops", ("width", w)
    and ("function", name, w) (flops by vector width, and by function and width), and
    ("unclassified", mnemonic) (executions of floating-point instructions not classified)."""
    total = Counter()
    for in_main, addr, count, function in executed(path, main_object):
        total["instructions"] += count
        kind = table.get(addr) if in_main else None
        if isinstance(kind, str):
            total[("unclassified", kind)] += count
            kind = None
        if kind:
            total["arithmetic"] += count
            total["flops"] += kind[0] * count
            total[("width", kind[1])] += kind[0] * count
            total[("function", function, kind[1])] += kind[0] * count
    if total["instructions"] == 0:
        sys.exit(f"{label}: callgrind collected nothing (is the collected function inlined?)")
    return total


def main():
    args = sys.argv[1:]
    verbose = "--by-function" in args
    args = [a for a in args if a != "--by-function"]
    baseline = None
    if "--baseline" in args:
        at = args.index("--baseline")
        try:
            baseline = (args[at + 1], int(args[at + 2]))
        except (IndexError, ValueError):
            sys.exit(__doc__)
        del args[at : at + 3]
    if len(args) != 4:
        sys.exit(__doc__)
    path, binary, cycles, label = args[0], args[1], int(args[2]), args[3]
    if cycles < 1:
        sys.exit("CYCLES must be at least 1")
    table = classify(binary)
    main_object = binary.rsplit("/", 1)[-1]
    total = totals(path, table, main_object, label)
    if baseline:
        # What the extra cycles cost: calls outside them (set-up) cancel.
        total.subtract(totals(baseline[0], table, main_object, label))
        cycles -= baseline[1]
        if cycles < 1:
            sys.exit("the baseline must have fewer cycles")
    for key, count in total.items():
        if key[0] == "unclassified" and count:
            print(
                f"{label}: unclassified {key[1]} executed {count / cycles:,.0f} times a cycle: "
                "not counted as flops",
                file=sys.stderr,
            )
    widths = ", ".join(
        f"{w} {total[('width', w)] / cycles:,.0f}"
        for w in ("scalar", "128-bit", "256-bit", "512-bit")
        if total[("width", w)]
    )
    if verbose:
        functions = [(k, n) for k, n in total.items() if k[0] == "function" and n]
        for (_, function, width), n in sorted(functions, key=lambda kn: -kn[1])[:25]:
            print(f"    {n / cycles:>9,.0f} {width:<8} {function[:110]}")
    print(
        f"{label:<9} per cycle: {total['instructions'] / cycles:>10,.0f} instructions, "
        f"{total['arithmetic'] / cycles:>9,.0f} FP arithmetic, {total['flops'] / cycles:>10,.0f} "
        f"flops ({widths})"
    )


if __name__ == "__main__":
    main()
