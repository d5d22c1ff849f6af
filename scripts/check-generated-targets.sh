#!/usr/bin/env bash
# check-generated-targets.sh: the generated filter crates on real Cortex-M targets.
#
# What it does, in order (any failure stops it with a non-zero exit):
#   1. builds `navsynth` (release) and generates the tactical filter crate for cortex-m7,
#      cortex-m3 and cortex-m0 with `navsynth generate`;
#   2. builds each for its Rust target (thumbv7em-none-eabihf, thumbv7m-none-eabi,
#      thumbv6m-none-eabi) in release with RUSTFLAGS=-Dwarnings, and runs
#      `cargo clippy --release --target ... -- -D warnings` on it;
#   3. builds examples/no-panic-check for thumbv7em-none-eabihf in release: the cortex-m7
#      filter linked into a no_std binary whose panic handler calls an undefined symbol, so it
#      links only if no panic path survives; then builds that crate's `panic-canary` control
#      (same trap, one deliberate bounds check) and requires it to FAIL to link on that symbol,
#      so the proof cannot pass vacuously; and checks that every filter entry point is in the
#      linked image;
#   4. measures flash with llvm-size / llvm-nm and prints a table: the .text of the filter's own
#      functions, of the libm functions it pulls in, the whole image, and the RAM of x + P
#      (computed from N_STATES, N_COV and Real in the generated source, cross-checked against
#      the generated README).
#
# The filter's own .text comes from `llvm-nm --size-sort -S`: on the linked no-panic binary for
# cortex-m7 (symbols under `no_panic_check::filter::` and the `nav_runtime::packed::` kernels the
# compact form instantiates, after LTO), and on the release rlib of the
# generated crate for cortex-m3 / cortex-m0 (every function of the crate's object code, no LTO).
# "whole image" is .vector_table + .text + .rodata + .data of the linked binary (cortex-m7 only;
# the rlib has no image, shown as "-"). Budgets: 128 KiB for cortex-m7, 48 KiB for cortex-m0
# (from issue 4). They are reported as MET or MISSED; a miss does not fail the script (the
# point is to report the real figures; the Cortex-M target profiles use the compact form,
# which meets them).
#
# Time: about 2 minutes on 2 cores with the compact form. Every target uses
# models/tactical.ron as it is (8 landmark slots, 45 states); NAVSYNTH_SMALL_SLOTS=k builds
# cortex-m3 and cortex-m0 from a copy with k landmark slots instead (written to the work dir).
#
# Needs: rustup targets thumbv6m-none-eabi thumbv7m-none-eabi thumbv7em-none-eabihf and the
# llvm-tools component (.ci/run installs them). Honours CARGO_TARGET_DIR (default: target/);
# generated crates go to $CARGO_TARGET_DIR/generated-targets/.
#
# Usage: scripts/check-generated-targets.sh
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
target_dir=${CARGO_TARGET_DIR:-$root/target}
export CARGO_TARGET_DIR=$target_dir
work=$target_dir/generated-targets
small_slots=${NAVSYNTH_SMALL_SLOTS:-8}
host=$(rustc -vV | sed -n 's/^host: //p')
tools=$(rustc --print sysroot)/lib/rustlib/$host/bin
llvm_size=$tools/llvm-size
llvm_nm=$tools/llvm-nm
for tool in "$llvm_size" "$llvm_nm"; do
    if [ ! -x "$tool" ]; then
        echo "missing $tool: run 'rustup component add llvm-tools'" >&2
        exit 1
    fi
done

# Prints a stage banner and remembers when it started.
stage_start=0
stage() {
    if [ "$stage_start" -ne 0 ]; then
        echo "   (took $(($(date +%s) - stage_start)) s)"
    fi
    stage_start=$(date +%s)
    echo "-- $*"
}
script_start=$(date +%s)

stage "build navsynth (release)"
cargo build --release -p navsynth --quiet
navsynth=$target_dir/release/navsynth

mkdir -p "$work"

# The small-slot variant of the tactical model for cortex-m3 / cortex-m0: the same file with
# the landmark block repeated $small_slots times; its includes resolve against a copy of blocks/.
small_model=models/tactical.ron
if [ "$small_slots" != 8 ]; then
    variant_dir=$work/models-tactical-${small_slots}slots
    rm -rf "$variant_dir"
    mkdir -p "$variant_dir"
    cp -r models/blocks "$variant_dir/blocks"
    small_model=$variant_dir/tactical.ron
    sed -e "s/Include(file: \"blocks\/landmarks.ron\", repeat: 8)/Include(file: \"blocks\/landmarks.ron\", repeat: $small_slots)/" \
        -e "s/8 optical landmark slots (45 states)/$small_slots optical landmark slots ($((21 + 3 * small_slots)) states)/" \
        models/tactical.ron >"$small_model"
    if ! grep -q "repeat: $small_slots)" "$small_model"; then
        echo "could not make the ${small_slots}-slot variant: models/tactical.ron no longer has 'repeat: 8'" >&2
        exit 1
    fi
fi

# profile rust-target model
targets=(
    "cortex-m7 thumbv7em-none-eabihf models/tactical.ron"
    "cortex-m3 thumbv7m-none-eabi $small_model"
    "cortex-m0 thumbv6m-none-eabi $small_model"
)

# RAM of x + P in bytes, from the generated source: (N_STATES + N_COV) * size_of(Real).
ram_of() {
    local lib=$1 n ncov real bytes
    n=$(sed -n 's/^pub const N_STATES: usize = \([0-9]*\);/\1/p' "$lib")
    ncov=$(sed -n 's/^pub const N_COV: usize = \([0-9]*\);/\1/p' "$lib")
    real=$(sed -n 's/^pub type Real = \(f[0-9]*\);/\1/p' "$lib")
    case $real in f32) bytes=4 ;; f64) bytes=8 ;; *) echo "unknown Real '$real' in $lib" >&2; return 1 ;; esac
    # Compact filters also hold HELD_DOWNDATES gain vectors, their inverse variances and a
    # count (a 4-byte usize on these 32-bit targets).
    held=$(sed -n 's/^pub const HELD_DOWNDATES: usize = \([0-9]*\);/\1/p' "$lib")
    grouped=$(sed -n 's/^pub const N_GROUPED: usize = \([0-9]*\);/\1/p' "$lib")
    if [ -n "$held" ]; then
        # + the block of grouped updates: columns, W, gain vectors, 1/s, state step, indices,
        # count, flag; + the scratch block of 8 columns (nav_runtime::packed's SHARED_COLUMNS);
        # + the sine and cosine memos (u64 angle, two values, a flag: padded to 8).
        local g=${grouped:-0} memos memo
        memos=$(grep -c ': nav_runtime::math::SinCosMemo<Real>,' "$lib" || true)
        memo=$(((8 + 2 * bytes + 1 + 7) / 8 * 8))
        echo $(((n + ncov + held * n + held + g * n + 2 * g * g + 2 * g + 8 * n) * bytes + 4 + 2 * g + 4 + 1 + memos * memo))
    else
        echo $(((n + ncov) * bytes))
    fi
}

# Sum of the sizes of the text symbols (t/T/W) whose demangled name matches a pattern.
text_of() {
    local file=$1 pattern=$2
    "$llvm_nm" -C --size-sort -S --radix=d "$file" 2>/dev/null |
        awk -v pat="$pattern" '$3 ~ /^[tTwW]$/ && $0 ~ pat { s += $2 } END { print s + 0 }'
}

declare -A filter_text libm_text image ram states
for entry in "${targets[@]}"; do
    read -r profile rust_target model <<<"$entry"
    dir=$work/tactical-$profile
    stage "$profile: generate from $model"
    "$navsynth" generate --model "$model" --target "$profile" --out "$dir" >/dev/null
    lib=$dir/src/lib.rs
    ram[$profile]=$(ram_of "$lib")
    states[$profile]=$(sed -n 's/^pub const N_STATES: usize = \([0-9]*\);/\1/p' "$lib")
    # Cross-check the generator's own RAM figure.
    readme_ram=$(sed -n 's/.*RAM of the filter state: \([0-9]*\) bytes.*/\1/p' "$dir/README.md")
    if [ "$readme_ram" != "${ram[$profile]}" ]; then
        echo "$profile: README says RAM ${readme_ram:-?} bytes, the source gives ${ram[$profile]}" >&2
        exit 1
    fi

    stage "$profile: cargo build --release --target $rust_target (RUSTFLAGS=-Dwarnings)"
    RUSTFLAGS=-Dwarnings cargo build --release --target "$rust_target" \
        --manifest-path "$dir/Cargo.toml" --quiet

    stage "$profile: cargo clippy --release --target $rust_target -- -D warnings"
    RUSTFLAGS=-Dwarnings cargo clippy --release --target "$rust_target" \
        --manifest-path "$dir/Cargo.toml" --quiet -- -D warnings

    crate=$(sed -n 's/^name = "\(.*\)"/\1/p' "$dir/Cargo.toml" | head -n 1 | tr - _)
    rlib=$target_dir/$rust_target/release/lib$crate.rlib
    # Every function in the crate's object code (its mangled names carry the crate name).
    filter_text[$profile]=$(text_of "$rlib" "$crate::")
    libm_text[$profile]="-"
    image[$profile]="-"
done

stage "no-panic proof: examples/no-panic-check for thumbv7em-none-eabihf (release)"
proof=examples/no-panic-check
RUSTFLAGS=-Dwarnings cargo build --release --target thumbv7em-none-eabihf \
    --manifest-path "$proof/Cargo.toml" --bin no-panic-check --quiet
elf=$target_dir/thumbv7em-none-eabihf/release/no-panic-check
echo "   linked: no panic path survives in the cortex-m7 filter"

stage "no-panic control: panic-canary must fail to link"
canary_log=$work/panic-canary.log
if cargo build --release --target thumbv7em-none-eabihf --manifest-path "$proof/Cargo.toml" \
    --features canary --bin panic-canary --quiet >"$canary_log" 2>&1; then
    echo "panic-canary linked although it has a panic path: the no-panic trap proves nothing" >&2
    exit 1
fi
if ! grep -q "undefined symbol: navsynth_no_panic_check_failed_a_panic_path_survived" "$canary_log"; then
    echo "panic-canary failed for another reason than the trap; see $canary_log" >&2
    exit 1
fi
echo "   failed to link on the trap symbol, as it must"

# Every entry point must be in the image (else the proof covered less than it claims).
# A compact filter's per-slot methods are one-line wrappers that LTO inlines into the slot
# dispatchers; the function they share must be there instead.
symbols=$("$llvm_nm" -C "$elf")
per_slot="update_landmark_1 update_landmark_8"
if grep -q "fn update_landmark_rolled" "$work/tactical-cortex-m7/src/lib.rs"; then
    per_slot="update_landmark_rolled init_landmark_map_building_rolled"
fi
for f in predict update_pseudorange update_pseudorange_innovation update_pseudorange_rate \
    update_pseudorange_rate_innovation update_landmark init_landmark_map_building \
    init_landmark_map_based drop_landmark $per_slot; do
    if ! grep -q "no_panic_check::filter::Filter::$f::" <<<"$symbols"; then
        echo "no-panic-check: Filter::$f is not in the linked image" >&2
        exit 1
    fi
done
# The filter's own code: its methods plus the nav_runtime::packed kernels they instantiate.
filter_text[cortex-m7]=$(text_of "$elf" "no_panic_check::filter::|nav_runtime::packed::")
libm_text[cortex-m7]=$(text_of "$elf" "libm::")
image[cortex-m7]=$("$llvm_size" -A "$elf" |
    awk '$1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" || $1 == ".data" { s += $2 } END { print s + 0 }')
stage "done"

kib() { if [ "$1" = "-" ]; then echo "-"; else awk -v b="$1" 'BEGIN { printf "%.1f KiB", b / 1024 }'; fi; }
verdict() {
    local bytes=$1 budget_kib=$2
    if [ "$budget_kib" = "-" ]; then echo "-"; elif [ "$bytes" -le $((budget_kib * 1024)) ]; then
        echo "MET (<= $budget_kib KiB)"
    else echo "MISSED (> $budget_kib KiB)"; fi
}
echo
echo "Flash and RAM of the generated tactical filter (release; filter .text = its own functions)"
printf '%-10s %-22s %6s %14s %12s %14s %10s  %s\n' target rust-target states "filter .text" "libm .text" "whole image" "RAM filter" "flash budget"
for entry in "${targets[@]}"; do
    read -r profile rust_target _ <<<"$entry"
    case $profile in cortex-m7) budget=128 ;; cortex-m0) budget=48 ;; *) budget=- ;; esac
    printf '%-10s %-22s %6s %14s %12s %14s %10s  %s\n' "$profile" "$rust_target" "${states[$profile]}" \
        "$(kib "${filter_text[$profile]}")" "$(kib "${libm_text[$profile]}")" "$(kib "${image[$profile]}")" \
        "${ram[$profile]} B" "$(verdict "${filter_text[$profile]}" "$budget")"
done
echo "(cortex-m7: 8 landmark slots, measured in the LTO-linked no-panic binary; cortex-m3/m0: $small_slots slots, measured in the rlib without LTO)"
echo "total $(($(date +%s) - script_start)) s"
