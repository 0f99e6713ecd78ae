#!/usr/bin/env bash
# Trains a policy with the recipe models/policy.onnx was made by (docs/training.md, "The recipe
# and its stages"; the shipped model came from six resumed pieces, and this one command has not
# yet reproduced its figures: docs/status.md), in two runs of params/train.yaml:
#   1. host    `l04-train --host-run`: train.yaml's host_run (its iterations and 0-2 ms of delay)
#              with pd's loop on the host (params/ with hardware.yaml driver_pd false): the gait
#              and its balance;
#   2. drivers the actor of 1. fine-tuned to train.yaml's `iterations` with the loop in the
#              drivers and train.yaml's delay (params/ as it is), a fresh critic trained alone
#              for host_run.critic_warmup iterations first; train.yaml's stages go on counting
#              from 1.'s last iteration (the large command changes come in there).
# Each run checkpoints every 25 iterations: run it again with the same OUT to resume.
#
#   launch_scripts/train_policy.sh [OUT] [PARAMS] [SEED]
#       OUT     run directory (default runs/default_policy; the policy: OUT/policy.onnx,
#               the first run in OUT/host)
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
mkdir -p "$out/host"
config="$out/train.yaml"
cp "$params/train.yaml" "$config"
if [[ -n "$seed" ]]; then
    sed -i -E "s/^(    seed: )[0-9]+/\1$seed/" "$config"
fi

# Run 1's params: the same files with the loop on the host.
host_params="$out/host/params"
mkdir -p "$host_params"
cp "$params"/*.yaml "$host_params/"
cp "$config" "$host_params/train.yaml"
sed -i -E 's/^(      driver_pd: )true/\1false/' "$host_params/hardware.yaml"

started=$(date +%s)
resume=()
[[ -f "$out/host/checkpoint/iteration" ]] && resume=(--resume "$out/host/checkpoint")
# Resumed at its last iteration, it only exports the checkpoint's actor again.
target/release/l04-train --host-run --config "$config" --params-dir "$host_params" --out "$out/host" "${resume[@]}"

if [[ -f "$out/checkpoint/iteration" ]]; then
    target/release/l04-train --config "$config" --params-dir "$params" --out "$out" --resume "$out/checkpoint"
else
    target/release/l04-train --config "$config" --params-dir "$params" --out "$out" \
        --init-actor "$out/host/policy.onnx"
fi
echo "done in $(( $(date +%s) - started )) s: $out/policy.onnx (check it: target/release/l04-train --benchmark $out/policy.onnx --params-dir $params)"
