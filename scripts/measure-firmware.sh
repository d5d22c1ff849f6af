#!/usr/bin/env bash
# measure-firmware.sh: instruction counts, flash, RAM and CPU share of the firmware example
# (examples/firmware) on emulated Cortex-M7, Cortex-M4 and Cortex-M0 code.
#
# What it does:
#   1. builds examples/firmware (release, fat LTO) for
#        cortex-m7  (thumbv7em-none-eabihf, -C target-cpu=cortex-m7: FPU with f64)  -> QEMU mps2-an500
#        cortex-m4f (thumbv7em-none-eabihf, -C target-cpu=cortex-m4: f32 FPU only)  -> QEMU mps2-an386
#        cortex-m0  (thumbv6m-none-eabi, soft float, opt-level "s") for the tactical model with k landmark
#                   slots, k in $M0_SLOTS (default "1 2 4 8")                       -> QEMU mps2-an385
#      (the thumbv6m code runs unchanged on the Cortex-M3 board: ARMv6-M is a subset of
#      ARMv7-M, so the counts are those of the Cortex-M0 code; QEMU's Cortex-M0 board, the
#      micro:bit, has 16 KiB of RAM and 256 KiB of flash, too small for the 315 KB log);
#   2. runs each in QEMU with `-icount shift=0` (the emulated clock advances 1 ns per
#      instruction; the firmware reads it through SysTick and calibrates the tick on a loop of
#      exactly 2,000,000 instructions, printed as `calibration`), replaying
#      examples/firmware/replay.navlog (300 cycles at 10 Hz);
#   3. reads the firmware's tallies (instructions of every filter call the navigator made, by
#      kind, accepted updates apart from gate rejections; of every 10 Hz cycle), and from the
#      ELF (llvm-size, llvm-nm): the filter's own code (`navsynth_firmware::filter::` and the
#      `nav_runtime::packed::` kernels it instantiates, after LTO), the whole image and the
#      image without the embedded log, static RAM (.data + .bss + .uninit), and the stack peak
#      the firmware measured by painting;
#   4. prints one table per target and the CPU share at 10 Hz of a 216 MHz Cortex-M7, a
#      168 MHz Cortex-M4 and a 48 MHz Cortex-M0, assuming 1 cycle per instruction (CPI 1.0;
#      stated in the table: QEMU has no cycle model).
#
# "filter cycle" = predict + 8 x (pseudorange + pseudorange rate) + 8 x landmark update, from
# the mean accepted-call counts (the target's definition: n = 8 landmarks, 8 satellites),
# + the closed loop's `settle_state` calls: once after the GNSS epoch (the largest, which adds
# the epoch's held state step to x) and once after each landmark update (the smallest);
# + the filter reads of every GNSS prediction at the current estimate: 16 predictions, each
# reading `horizontal_errors` and `clock_errors`, counted as 2 x the mean `horizontal_errors`
# read (the clock read takes 2 states of its 4);
# "navigator cycle" = everything between two filter predicts in the replay (10 IMU steps of
# the f64 INS, GNSS prediction and fault detection, landmark management, the filter calls,
# log decoding), mean over all 300 cycles and over the 30 that hold a GNSS epoch.
#
# Usage: scripts/measure-firmware.sh            # everything (first run: ~3 min of build per variant)
#        scripts/measure-firmware.sh --build    # only build cortex-m7 and cortex-m4f (what CI needs)
# Needs: qemu-system-arm, rustup targets thumbv6m-none-eabi thumbv7em-none-eabihf, llvm-tools.
# Honours CARGO_TARGET_DIR (default target/); builds go to $CARGO_TARGET_DIR/firmware/<variant>.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
target_dir=${CARGO_TARGET_DIR:-$root/target}
work=$target_dir/firmware
m0_slots=${M0_SLOTS:-1 2 4 8}
mkdir -p "$work"

# build <variant dir> <profile feature> <rust target> <target-cpu> [model]
build() {
    local variant=$1 profile=$2 rust_target=$3 cpu=$4 model=${5:-}
    echo "-- build $variant ($profile, $rust_target, target-cpu=$cpu${model:+, $model})" >&2
    (
        cd examples/firmware
        # NAVSYNTH_MODEL only when given: the default builds must be the test's, bit for bit
        # (build.rs reruns when that variable changes).
        # The Cortex-M0 builds optimise for size (opt-level "s"): flash is what that part
        # lacks, and it costs about 3 % of speed there against a third of the filter's flash
        # at opt-level 3 (20.1 vs 63.6 KiB with 8 slots).
        local opt=
        if [ "$profile" = cortex-m0 ]; then opt=s; fi
        env CARGO_TARGET_DIR="$work/$variant" RUSTFLAGS="-C target-cpu=$cpu" \
            ${opt:+CARGO_PROFILE_RELEASE_OPT_LEVEL=$opt} \
            ${model:+NAVSYNTH_MODEL="$model"} \
            cargo build --release --quiet --target "$rust_target" --features "$profile"
    ) || {
        # Said here: the caller reads this function's output, and a failed build must not
        # leave it measuring the previous build's binary.
        echo "the $variant firmware did not build (cargo's errors above)" >&2
        return 1
    }
    echo "$work/$variant/$rust_target/release/navsynth-firmware"
}

# The same two builds as tests/firmware_qemu.rs (same directories, flags and model).
m7_elf=$(build cortex-m7 cortex-m7 thumbv7em-none-eabihf cortex-m7)
m4_elf=$(build cortex-m4f cortex-m4f thumbv7em-none-eabihf cortex-m4)
if [ "${1:-}" = "--build" ]; then
    exit 0
fi

host=$(rustc -vV | sed -n 's/^host: //p')
tools=$(rustc --print sysroot)/lib/rustlib/$host/bin
llvm_size=$tools/llvm-size
llvm_nm=$tools/llvm-nm
for tool in "$llvm_size" "$llvm_nm" "$(command -v qemu-system-arm || true)"; do
    if [ ! -x "$tool" ]; then
        echo "missing ${tool:-qemu-system-arm}: rustup component add llvm-tools / apt-get install qemu-system-arm" >&2
        exit 1
    fi
done

# The tactical model with k landmark slots (as scripts/check-generated-targets.sh makes it).
model_with_slots() {
    local k=$1 dir=$work/models-tactical-${1}slots
    rm -rf "$dir"
    mkdir -p "$dir"
    cp -r models/blocks "$dir/blocks"
    sed -e "s/Include(file: \"blocks\/landmarks.ron\", repeat: 8)/Include(file: \"blocks\/landmarks.ron\", repeat: $k)/" \
        models/tactical.ron >"$dir/tactical.ron"
    grep -q "repeat: $k)" "$dir/tactical.ron" || {
        echo "models/tactical.ron no longer has 'repeat: 8'" >&2
        exit 1
    }
    echo "$dir/tactical.ron"
}

text_of() { # sum of text symbol sizes whose demangled name matches a pattern
    "$llvm_nm" -C --size-sort -S --radix=d "$1" | awk -v pat="$2" '$3 ~ /^[tTwW]$/ && $0 ~ pat { s += $2 } END { print s + 0 }'
}
section_sum() { # sum of the named sections' sizes
    "$llvm_size" -A "$1" | awk -v names="$2" 'BEGIN { n = split(names, a, " "); for (i = 1; i <= n; i++) want[a[i]] = 1 } ($1 in want) { s += $2 } END { print s + 0 }'
}
field() { # field <output> <line prefix> <key>: the value of key=value on the first line starting with prefix
    awk -v p="$2" -v k="$3" 'index($0, p) == 1 { for (i = 1; i <= NF; i++) { split($i, kv, "="); if (kv[1] == k) { print kv[2]; exit } } }' <<<"$1"
}

log_bytes=$(stat -c %s examples/firmware/replay.navlog)
rows=()
# measure <label> <elf> <qemu cpu> <machine> <MHz>
measure() {
    local label=$1 elf=$2 cpu=$3 machine=$4 mhz=$5 out
    echo "-- run $label on $machine" >&2
    out=$(timeout 900 qemu-system-arm -cpu "$cpu" -machine "$machine" -nographic -icount shift=0 \
        -semihosting-config enable=on,target=native -kernel "$elf")
    grep -q "^result ok" <<<"$out" || { echo "$out" >&2; echo "$label: the firmware failed" >&2; exit 1; }
    [ "$(field "$out" calibration per_tick)" = 40 ] && [ "$(field "$out" calibration ticks)" = 50000 ] || {
        echo "$label: calibration is not 2,000,000 instructions = 50,000 ticks of 40: $(grep calibration <<<"$out")" >&2
        exit 1
    }
    local states slots predict pr prr lm init cyc cycmax gcyc gcycmax stack
    states=$(field "$out" navsynth-firmware states)
    slots=$(field "$out" navsynth-firmware slots)
    predict=$(field "$out" "insn predict " mean)
    pr=$(field "$out" "insn pseudorange " mean)
    prr=$(field "$out" "insn pseudorange_rate " mean)
    lm=$(field "$out" "insn landmark " mean)
    init=$(field "$out" "insn landmark_init " mean)
    local settle_max settle_min
    settle_max=$(field "$out" "insn settle " max)
    settle_min=$(field "$out" "insn settle " min)
    local reads
    reads=$(field "$out" "insn estimate_read " mean)
    cyc=$(field "$out" "insn cycle " mean)
    cycmax=$(field "$out" "insn cycle " max)
    gcyc=$(field "$out" "insn cycle_with_gnss " mean)
    gcycmax=$(field "$out" "insn cycle_with_gnss " max)
    stack=$(field "$out" stack peak_bytes)
    local filter_cycle=$((predict + 8 * (pr + prr) + slots * lm + settle_max + slots * settle_min + 16 * 2 * reads))
    local filter_text image static
    filter_text=$(text_of "$elf" "navsynth_firmware::filter::|nav_runtime::packed::")
    image=$(section_sum "$elf" ".vector_table .text .rodata .data")
    static=$(section_sum "$elf" ".data .bss .uninit")
    share() { awk -v i="$1" -v mhz="$mhz" 'BEGIN { printf "%.2f %%", 100 * i * 10 / (mhz * 1e6) }'; }
    rows+=("$label|$states|$slots|$predict|$pr|$prr|$lm|$init|$filter_cycle ($(share "$filter_cycle"))|$cyc / $cycmax ($(share "$cyc"))|$gcyc / $gcycmax ($(share "$gcyc"))|$filter_text|$image|$((image - log_bytes))|$static + $stack|$mhz")
    echo "$out" >"$work/$label.out"
}

measure cortex-m7 "$m7_elf" cortex-m7 mps2-an500 216
measure cortex-m4f "$m4_elf" cortex-m4 mps2-an386 168
for k in $m0_slots; do
    model=$(model_with_slots "$k")
    elf=$(build "cortex-m0-${k}slots" cortex-m0 thumbv6m-none-eabi cortex-m0 "$model")
    measure "cortex-m0-${k}slots" "$elf" cortex-m3 mps2-an385 48
done

echo
echo "Firmware figures (instructions counted exactly by QEMU -icount; CPU share at 10 Hz assumes CPI 1.0)"
echo "| target | states | slots | predict | pseudorange | pr. rate | landmark | landmark init | filter cycle (CPU) | navigator cycle mean / max (CPU) | cycle with GNSS mean / max (CPU) | filter .text B | image B | image w/o log B | RAM static + stack peak B | MHz |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
for r in "${rows[@]}"; do echo "| ${r//|/ | } |"; done
echo "(log $log_bytes B embedded in .rodata; raw QEMU outputs in $work/<target>.out)"
