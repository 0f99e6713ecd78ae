#!/usr/bin/env bash
# Trains the suite's default policy the way models/policy.onnx was made: five stages, each
# resuming the last one's checkpoint with one change of params/train.yaml (docs/training.md,
# "Training with the stride"). params/train.yaml holds the last stage; the earlier stages
# are it with the values below. 55 min on 2 cores left alone (run r1, docs/training.md).
# Not bit-identical to the committed file: its stages restarted Adam's moments at each resume
# (checkpoints now keep them), the first two ran before a refactor of the log-density's
# rounding, and gait.yaml's yaw ratchet did not exist yet. The committed file is f5
# re-stamped for the ratchet (`l04 policy restamp`); this script trains with it on, and its
# run r1 turned less well than f5 + ratchet.
#
#   launch_scripts/train_policy.sh [OUT] [PARAMS]   (default runs/default_policy and params;
#                                                    policy: OUT/5/policy.onnx)
# PARAMS is a copy of params/ to train with other robot, gait or training values.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out="${1:-runs/default_policy}"
params="${2:-params}"
# The whole workspace, as setup.sh builds it: `-p l04_train` alone unifies other features and
# rebuilds a dozen dependencies.
cargo build --release --locked --workspace --bins
mkdir -p "$out"
# stage: iterations to reach, linear sigma, velocity average (s), zero-command share
stages=("600 0.05 0.0 0.2" "725 0.01 0.0 0.2" "875 0.01 0.6 0.2" "1000 0.005 0.6 0.4" "1025 0.005 0.6 0.5")
previous=""
for k in "${!stages[@]}"; do
    read -r iterations sigma average zero <<<"${stages[$k]}"
    stage="$out/$((k + 1))"
    config="$out/train_stage$((k + 1)).yaml"
    sed -E -e "s/(linear_velocity: \{weight: [0-9.]+, sigma: )[0-9.]+/\1$sigma/" \
           -e "s/(velocity_average_s: )[0-9.]+/\1$average/" \
           -e "s/(zero_fraction: )[0-9.]+/\1$zero/" "$params/train.yaml" >"$config"
    resume=()
    [[ -n "$previous" ]] && resume=(--resume "$previous/checkpoint")
    echo "== stage $((k + 1)): to iteration $iterations, sigma $sigma, average ${average} s, zero $zero"
    target/release/l04-train --config "$config" --params-dir "$params" --out "$stage" \
        --iterations "$iterations" "${resume[@]}"
    previous="$stage"
done
echo "done: $out/5/policy.onnx (evaluate: target/release/l04-train --eval $out/5/policy.onnx --params-dir $params)"
