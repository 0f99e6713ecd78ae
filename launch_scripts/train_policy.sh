#!/usr/bin/env bash
# Trains a policy with the recipe models/policy.onnx was made by (docs/training.md, "The recipe
# and its stages"; the shipped model came from six resumed pieces, and this one command has not
# yet reproduced its figures: docs/status.md), in two runs of params/train.yaml:
#   1. host   iterations 0..HOST_ITERATIONS with pd's loop on the host and 0-2 ms of delay
#             (params/ with hardware.yaml driver_pd false): the gait and its balance;
#   2. drivers the actor of 1. fine-tuned to train.yaml's `iterations` with the loop in the
#             drivers and train.yaml's delay (params/ as it is), a fresh critic trained alone
#             for CRITIC_WARMUP iterations first; train.yaml's stages go on counting from 1.'s
#             last iteration (the large command changes come in there).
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
HOST_ITERATIONS=1200
HOST_LATENCY="[0, 2]"   # ticks: robot.yaml's gains are stable to 2 ms with the loop on the host
CRITIC_WARMUP=20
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

# Run 1's params: the same files with the loop on the host and its delay range.
host_params="$out/host/params"
mkdir -p "$host_params"
cp "$params"/*.yaml "$host_params/"
cp "$config" "$host_params/train.yaml"
sed -i -E 's/^(      driver_pd: )true/\1false/' "$host_params/hardware.yaml"
sed -i -E "s/^(      actuation_latency_ticks: )\[[0-9, ]+\]/\1$HOST_LATENCY/" "$host_params/train.yaml"
grep -q '^      driver_pd: false' "$host_params/hardware.yaml" || { echo "train_policy: no driver_pd key in $params/hardware.yaml" >&2; exit 1; }
grep -qF "actuation_latency_ticks: $HOST_LATENCY" "$host_params/train.yaml" || { echo "train_policy: no actuation_latency_ticks in $params/train.yaml" >&2; exit 1; }

started=$(date +%s)
resume=()
[[ -f "$out/host/checkpoint/iteration" ]] && resume=(--resume "$out/host/checkpoint")
if [[ ! -f "$out/host/checkpoint/iteration" || "$(cat "$out/host/checkpoint/iteration")" -lt "$HOST_ITERATIONS" ]]; then
    target/release/l04-train --config "$host_params/train.yaml" --params-dir "$host_params" --out "$out/host" \
        --iterations "$HOST_ITERATIONS" "${resume[@]}"
fi

if [[ -f "$out/checkpoint/iteration" ]]; then
    target/release/l04-train --config "$config" --params-dir "$params" --out "$out" --resume "$out/checkpoint"
else
    target/release/l04-train --config "$config" --params-dir "$params" --out "$out" \
        --init-actor "$out/host/policy.onnx" --at-iteration "$HOST_ITERATIONS" --critic-warmup "$CRITIC_WARMUP"
fi
echo "done in $(( $(date +%s) - started )) s: $out/policy.onnx (check it: target/release/l04-train --benchmark $out/policy.onnx --params-dir $params)"
