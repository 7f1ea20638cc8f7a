#!/usr/bin/env bash
# Generates the simulated ATPPNet data set with `atppnet simulate` (KITTI layout, see
# weights/README.md, "Data"):
#
#   OUT/train/sequences/<seed>/   seeds 1000..1019, 150 scans each
#   OUT/test/sequences/<seed>/    seeds 9000..9004 (held out: never train on these)
#   OUT/splits.json               which seed is where, with its scenario
#
# Every fourth seed (seed % 4 == 3) is a highway drive, the others city drives. The
# output is a pure function of the seeds and the simulator version, so a rerun skips
# sequences that are already complete (the writer renames a sequence into place only
# when it is whole) and regenerating on another machine gives the same bytes.
#
# Usage: tools/make_sim_dataset.sh [OUT]          (default OUT: out/sim, git-ignored)
# Environment: FRAMES (150), TRAIN_SEEDS ("1000 ... 1019"), TEST_SEEDS ("9000 ... 9004";
#              set empty for none),
#              ATPPNET_BIN (default: builds target/release/atppnet), FORCE=1 (regenerate).
#              REALISM (ideal: the model the demo weights were trained on; real: the
#              calibrated sensor on uneven ground, `atppnet simulate --realism`).
# Size: about 2 MB per KITTI scan, so the default set is ~7.5 GB (6 GB train).
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/out/sim}"
frames="${FRAMES:-150}"
realism="${REALISM:-ideal}"
train_seeds="${TRAIN_SEEDS-$(seq -s ' ' 1000 1019)}"
test_seeds="${TEST_SEEDS-$(seq -s ' ' 9000 9004)}"

bin="${ATPPNET_BIN:-}"
if [[ -z "$bin" ]]; then
    cargo build --release --quiet --bin atppnet --manifest-path "$root/Cargo.toml"
    bin="$root/target/release/atppnet"
fi

scenario_for() {
    if (( $1 % 4 == 3 )); then echo highway; else echo city; fi
}

# generate SPLIT SEED
generate() {
    local split="$1" seed="$2" scenario dir
    scenario="$(scenario_for "$seed")"
    dir="$out/$split/sequences/$seed"
    if [[ -z "${FORCE:-}" && -f "$dir/sim.json" ]] \
        && grep -q "\"frames\": $frames," "$dir/sim.json" \
        && grep -q "\"scenario\": \"$scenario\"" "$dir/sim.json" \
        && grep -q "\"realism\": \"$realism\"" "$dir/sim.json"; then
        echo "$split/$seed: complete, skipped"
        return
    fi
    echo -n "$split/$seed ($scenario): "
    "$bin" simulate --out "$dir" --seed "$seed" --frames "$frames" --scenario "$scenario" \
        --realism "$realism" --force
}

mkdir -p "$out"
for s in $train_seeds; do generate train "$s"; done
for s in $test_seeds; do generate test "$s"; done

# splits.json: written last and atomically, so its presence means the set is complete.
{
    echo "{"
    echo "  \"frames\": $frames,"
    for split in train test; do
        seeds="$train_seeds"; [[ $split == test ]] && seeds="$test_seeds"
        echo "  \"$split\": ["
        first=1
        for s in $seeds; do
            [[ $first == 1 ]] || echo ","
            first=0
            echo -n "    {\"seed\": $s, \"scenario\": \"$(scenario_for "$s")\", \"path\": \"$split/sequences/$s\"}"
        done
        echo
        if [[ $split == train ]]; then echo "  ],"; else echo "  ]"; fi
    done
    echo "}"
} > "$out/.splits.json.tmp"
mv "$out/.splits.json.tmp" "$out/splits.json"
echo "data set ready in $out"
