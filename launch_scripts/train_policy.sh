#!/usr/bin/env bash
# Trains the suite's default policy the way models/policy.onnx was made: one run of
# params/train.yaml, whose `stages:` hold the recipe's later settings (docs/training.md).
# Checkpoints every 25 iterations: run it again with the same OUT to resume after a stop.
#
#   launch_scripts/train_policy.sh [OUT] [PARAMS] [SEED]
#       OUT     run directory (default runs/default_policy; the policy: OUT/policy.onnx)
#       PARAMS  a copy of params/ to train with other robot, gait or training values
#       SEED    another seed than train.yaml's (the recipe's second-seed check)
# Then: target/release/l04-train --benchmark OUT/policy.onnx (the targets, docs/training.md).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out="${1:-runs/default_policy}"
params="${2:-params}"
seed="${3:-}"
"$root/launch_scripts/setup.sh"
# The whole workspace, as setup.sh builds it: `-p l04_train` alone unifies other features and
# rebuilds a dozen dependencies.
cargo build --release --locked --workspace --bins
mkdir -p "$out"
config="$params/train.yaml"
if [[ -n "$seed" ]]; then
    config="$out/train.yaml"
    sed -E "s/^(    seed: )[0-9]+/\1$seed/" "$params/train.yaml" >"$config"
fi
resume=()
[[ -f "$out/checkpoint/iteration" ]] && resume=(--resume "$out/checkpoint")
started=$(date +%s)
target/release/l04-train --config "$config" --params-dir "$params" --out "$out" "${resume[@]}"
echo "done in $(( $(date +%s) - started )) s: $out/policy.onnx (check it: target/release/l04-train --benchmark $out/policy.onnx --params-dir $params)"
