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
# Valgrind has no AVX-512: under it nalgebra's and faer's products take their AVX2 paths.
# The counts are of those paths; natively they differ slightly. By its source, nalgebra's
# AVX-512 kernel multiplies instead of a multiply-add in its beta = 0 epilogue: 1,125,395
# flops a cycle instead of 1,134,611, -0.8%. faer's native AVX-512 count was not checked.
# The rate a filter reaches natively is its flops divided by its time from the bench summary
# (`cargo bench -p navsynth-tests --bench filter_step -- none`); the CPU's peak rates for the
# instruction mixes involved are printed by `cargo bench -p navsynth-tests --bench fp_peak`.
#
# Usage: bash scripts/count-flops.sh [compact|nalgebra|faer ...]   (default: all three)
#   CYCLES=N          cycles per filter (default 100; faer's first cycle adds about 330k
#                     one-time instructions, so its instruction count per cycle falls with N)
#   BY_FUNCTION=1     also list the functions that do most of the flops (by their own code)
#   COLLECT=PATTERN   collect inside the functions matching PATTERN instead of the whole
#                     cycle (callgrind's --toggle-collect, e.g.
#                     '*tactical_host_compact::Filter::predict'). Such a function may also
#                     run in the set-up (the compact filter's warm-up cycles), so the loop
#                     runs twice, CYCLES and 2 x CYCLES cycles, and the counts are those of
#                     the difference, per cycle
set -euo pipefail
cd "$(dirname "$0")/.."
filters=("$@")
[ ${#filters[@]} -eq 0 ] && filters=(compact nalgebra faer)
cycles=${CYCLES:-100}
collect=${COLLECT:-'*::profiled_cycle*'}

for filter in "${filters[@]}"; do
    case $filter in
    compact | nalgebra | faer) ;;
    *) echo "count-flops: unknown filter '$filter' (compact, nalgebra or faer)" >&2; exit 2 ;;
    esac
done
case $cycles in
'' | *[!0-9]* | 0) echo "count-flops: CYCLES=$cycles: expected a number of cycles, at least 1" >&2; exit 2 ;;
esac
cycles=$((10#$cycles)) # decimal, whatever its leading zeros
by_function=
case ${BY_FUNCTION:-0} in
1) by_function=--by-function ;;
0) ;;
*) echo "count-flops: BY_FUNCTION=$BY_FUNCTION: expected 1 or 0" >&2; exit 2 ;;
esac
for tool in valgrind objdump python3; do
    command -v $tool >/dev/null || { echo "count-flops: needs $tool (apt-get install ${tool/objdump/binutils})" >&2; exit 1; }
done

# The artifacts' JSON goes to stdout; cargo's progress and rustc's errors, rendered, to stderr.
if ! json=$(cargo bench -p navsynth-tests --bench filter_step --no-run \
    --message-format=json-render-diagnostics); then
    echo "count-flops: could not build the filter_step bench (cargo's errors above)" >&2
    exit 1
fi
bench=$(python3 -c 'import json,sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "filter_step":
        print(m["executable"])' <<<"$json")
[ -x "$bench" ] || { echo "count-flops: cargo built no filter_step bench executable" >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# profile FILTER CYCLES OUT: the loop of CYCLES cycles of FILTER under callgrind, into OUT.
profile() {
    FILTER_STEP_LOOP=$1 FILTER_STEP_CYCLES=$2 valgrind --tool=callgrind \
        --dump-instr=yes --collect-atstart=no --toggle-collect="$collect" \
        --callgrind-out-file="$3" "$bench" >/dev/null 2>"$3.log" ||
        { cat "$3.log" >&2; exit 1; }
}
for filter in "${filters[@]}"; do
    if [ -z "${COLLECT:-}" ]; then
        profile "$filter" "$cycles" "$work/$filter.out"
        python3 scripts/count_flops.py $by_function "$work/$filter.out" "$bench" "$cycles" "$filter"
    else
        profile "$filter" "$cycles" "$work/$filter.base.out"
        profile "$filter" $((2 * cycles)) "$work/$filter.out"
        python3 scripts/count_flops.py $by_function --baseline "$work/$filter.base.out" "$cycles" \
            "$work/$filter.out" "$bench" $((2 * cycles)) "$filter"
    fi
done
