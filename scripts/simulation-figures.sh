#!/usr/bin/env bash
# Reproduces every simulation figure of the README (section "Simulation"): the Table 1 batch,
# the consistency batches, the fault scenarios, the map modes, and the committed plots in
# docs/plots/. About 10 minutes on 2 cores. Summaries go to out/figures/*.txt.
#   bash scripts/simulation-figures.sh            # everything
#   bash scripts/simulation-figures.sh plots      # only regenerate docs/plots/
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p navsynth
sim() { target/release/navsynth simulate "$@"; }
if [[ -n "${CARGO_TARGET_DIR:-}" ]]; then sim() { "$CARGO_TARGET_DIR/release/navsynth" simulate "$@"; }; fi
out=out/figures
mkdir -p "$out" docs/plots

# README plots: one tactical run of the demo flight, and the ANEES of the tactical
# consistency batch with GNSS.
sim --model models/tactical.ron --scenario scenarios/tactical-demo.ron --out "$out/demo" > "$out/demo.txt"
sim --model models/tactical.ron --scenario scenarios/consistency-gnss.ron --runs 50 --settle 60 \
    --out "$out/consistency-tactical-gnss" > "$out/consistency-tactical-gnss.txt"
for p in track error nees error_vs_distance sparsity_f sparsity_h sparsity_p; do
    cp "$out/demo/$p.png" docs/plots/demo-$p.png
done
cp "$out/consistency-tactical-gnss/anees.png" docs/plots/consistency-tactical-gnss-anees.png
sim --model models/tactical.ron --scenario scenarios/map-based.ron --out "$out/map-based-run" > "$out/map-based-run.txt"
cp "$out/map-based-run/error_vs_distance.png" docs/plots/map-based-error_vs_distance.png
[[ "${1:-}" == plots ]] && exit 0

# The source's Table 1 (100 km, GNSS for alignment then denied, map building), 20 runs each,
# with the exact terrain model and with a 1 m terrain-model error.
for c in navigation tactical mems; do
    sim --model models/$c.ron --scenario scenarios/table1.ron --runs 20 > "$out/table1-$c.txt"
    sim --model models/$c.ron --scenario scenarios/table1-terrain-error.ron --runs 20 \
        > "$out/table1-terrain-error-$c.txt"
done
# Consistency: ANEES over 50 runs per class, with GNSS and without.
for c in navigation tactical mems; do
    for s in gnss denied; do
        sim --model models/$c.ron --scenario scenarios/consistency-$s.ron --runs 50 --settle 60 \
            > "$out/consistency-$c-$s.txt"
    done
done
# Faults (tactical, 20 runs each) and the map modes.
for f in spoof-step spoof-ramp jamming camera-blackout moving-landmarks; do
    sim --model models/tactical.ron --scenario scenarios/faults/$f.ron --runs 20 --settle 60 \
        > "$out/fault-$f.txt"
done
for m in map-based combined; do
    sim --model models/tactical.ron --scenario scenarios/$m.ron --runs 20 > "$out/$m.txt"
done
echo "summaries in $out/"
