#!/usr/bin/env bash
# count-flops.sh: the floating-point work of one 10 Hz cycle of each filter the host bench
# compares (tests/benches/filter_step.rs: the generated compact filter, the dense nalgebra EKF,
# the dense faer EKF; tactical.ron, 45 states, 8 landmark slots), counted by instruction.
#
# What it does:
#   1. builds the filter_step bench (release);
#   2. runs it in its loop mode (FILTER_STEP_LOOP=<filter>, FILTER_STEP_CYCLES cycles, each
#      from a copy of the same steady state) under callgrind with --dump-instr=yes, collecting
#      only inside the bench's `profiled_cycle` (one cycle), so the set-up (the compact
#      filter's warm-up cycles among it) and the copies are not counted;
#   3. classifies every executed instruction of the bench binary by its disassembly
#      (scripts/count_flops.py) and prints, per cycle: instructions, floating-point arithmetic
#      instructions, flops (a fused multiply-add is two) and the flops by vector width.
#
# Valgrind has no AVX-512: under it nalgebra's and faer's products take their AVX2 paths, so
# the widths differ from a native run, the flop counts do not (the same products either way).
# The rate a filter reaches natively is its flops divided by its time from the bench summary
# (`cargo bench -p navsynth-tests --bench filter_step -- none`); the CPU's peak rates for the
# instruction mixes involved are printed by `cargo bench -p navsynth-tests --bench fp_peak`.
#
# Usage: bash scripts/count-flops.sh [compact|nalgebra|faer ...]   (default: all three)
#        CYCLES=N (default 100) sets the cycles per filter.
set -euo pipefail
cd "$(dirname "$0")/.."
filters=("$@")
[ ${#filters[@]} -eq 0 ] && filters=(compact nalgebra faer)
cycles=${CYCLES:-100}

command -v valgrind >/dev/null || { echo "count-flops: needs valgrind (apt-get install valgrind)" >&2; exit 1; }
command -v objdump >/dev/null || { echo "count-flops: needs objdump (apt-get install binutils)" >&2; exit 1; }

bench=$(cargo bench -p navsynth-tests --bench filter_step --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "filter_step":
        print(m["executable"])')
[ -x "$bench" ] || { echo "count-flops: could not build the filter_step bench" >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for filter in "${filters[@]}"; do
    case $filter in
    compact | nalgebra | faer) ;;
    *) echo "count-flops: unknown filter '$filter' (compact, nalgebra or faer)" >&2; exit 2 ;;
    esac
    FILTER_STEP_LOOP=$filter FILTER_STEP_CYCLES=$cycles valgrind --tool=callgrind \
        --dump-instr=yes --collect-atstart=no --toggle-collect='*::profiled_cycle*' \
        --callgrind-out-file="$work/$filter.out" "$bench" >/dev/null 2>"$work/$filter.log" ||
        { cat "$work/$filter.log" >&2; exit 1; }
    python3 scripts/count_flops.py ${BY_FUNCTION:+--by-function} "$work/$filter.out" "$bench" "$cycles" "$filter"
done
