#!/usr/bin/env bash
# profile-firmware.sh: where the firmware's instructions go, function by function.
#
# Runs a firmware ELF (by default the Cortex-M7 build of scripts/measure-firmware.sh) in QEMU
# with one instruction per translation block (`-singlestep -d exec,nochain`, as
# ../shared/docs/embedded.md describes), streams QEMU's trace through a FIFO into a counter
# (nothing is written to disk: a full replay is about 90 million lines), and prints the
# functions (from llvm-nm, demangled) that executed the most instructions, with their share.
# The trace is exact but slow (about 0.5 M instructions per second here), so the run stops
# after $PROFILE_SECONDS (default 120) of wall time: the table then covers the first part of
# the replay (start-up, the stack painting included, and some 100-200 of its 300 cycles).
#
# Usage: scripts/profile-firmware.sh [ELF] [QEMU cpu] [QEMU machine]
#        (defaults: $CARGO_TARGET_DIR/firmware/cortex-m7/.../navsynth-firmware, cortex-m7,
#        mps2-an500; build it first with scripts/measure-firmware.sh --build)
# Needs: qemu-system-arm, python3, llvm-tools (rustup component add llvm-tools).
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
target_dir=${CARGO_TARGET_DIR:-$root/target}
elf=${1:-$target_dir/firmware/cortex-m7/thumbv7em-none-eabihf/release/navsynth-firmware}
cpu=${2:-cortex-m7}
machine=${3:-mps2-an500}
seconds=${PROFILE_SECONDS:-120}
top=${PROFILE_TOP:-40}

if [ ! -f "$elf" ]; then
    echo "no firmware at $elf: run scripts/measure-firmware.sh --build first" >&2
    exit 1
fi
host=$(rustc -vV | sed -n 's/^host: //p')
llvm_nm=$(rustc --print sysroot)/lib/rustlib/$host/bin/llvm-nm
for tool in "$llvm_nm" "$(command -v qemu-system-arm || true)" "$(command -v python3 || true)"; do
    if [ ! -x "$tool" ]; then
        echo "missing ${tool:-qemu-system-arm or python3}: rustup component add llvm-tools / apt-get install qemu-system-arm python3" >&2
        exit 1
    fi
done

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkfifo "$work/trace"
"$llvm_nm" -S --demangle "$elf" >"$work/symbols"

# The counter: one trace line per executed instruction; "[cpu/pc/flags...]" carries the pc.
python3 - "$work/symbols" "$work/trace" "$top" >"$work/table" <<'EOF' &
import bisect, collections, re, sys

symbols, trace, top = sys.argv[1], sys.argv[2], int(sys.argv[3])
functions = []
for line in open(symbols):
    parts = line.split(None, 3)
    if len(parts) == 4 and parts[2] in "tTwW":
        functions.append((int(parts[0], 16) & ~1, int(parts[1], 16), parts[3].strip()))
functions.sort()
starts = [f[0] for f in functions]
per_pc = collections.Counter()
pc_field = re.compile(rb"\[[0-9a-f]+/([0-9a-f]+)/")
with open(trace, "rb") as lines:
    for line in lines:
        m = pc_field.search(line)
        if m:
            per_pc[int(m.group(1), 16)] += 1
per_function = collections.Counter()
for pc, n in per_pc.items():
    i = bisect.bisect_right(starts, pc) - 1
    inside = i >= 0 and pc < functions[i][0] + functions[i][1]
    # One row per instance (generic functions have several): the name without its hash, at
    # its address.
    if inside:
        name = re.sub(r"::h[0-9a-f]{16}$", "", functions[i][2]) + f" @{functions[i][0]:#x}"
    else:
        name = "(outside any symbol)"
    per_function[name] += n
total = sum(per_function.values())
print(f"instructions traced: {total}")
print("| instructions | share | function |")
print("|---:|---:|---|")
for name, n in per_function.most_common(top):
    print(f"| {n} | {100 * n / max(total, 1):.2f} % | `{name[:140]}` |")
EOF
counter=$!

echo "-- tracing $elf on $machine ($cpu) for ${seconds} s" >&2
timeout "$seconds" qemu-system-arm -cpu "$cpu" -machine "$machine" -nographic \
    -semihosting-config enable=on,target=native -singlestep -d exec,nochain \
    -D "$work/trace" -kernel "$elf" >"$work/qemu.out" 2>&1 || true
wait "$counter"
cat "$work/table"
