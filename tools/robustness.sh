#!/usr/bin/env bash
# The committed policy on randomised physics: each of 8 commands for 20 s on N seeded draws of
# train.yaml's randomisation at LEVEL (friction, masses, COM, latency, motor strength, IMU
# noise and bias, maybe a push), in the training env (l04-train --eval --randomize). Prints
# the falls and the mean speeds per command. docs/training.md, "On randomised physics".
#
#   tools/robustness.sh [MODEL] [PARAMS_DIR] [LEVEL] [N] [CONFIG]
#   (default models/policy.onnx, params, 1, 16, params/train.yaml: its `randomization`)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/eval_setup.sh"
model="${1:-models/policy.onnx}"
params="${2:-params}"
level="${3:-1}"
n="${4:-16}"
config="${5:-params/train.yaml}"
jobs=()
for c in "${cmds[@]}"; do
    for s in $(seq 1 "$n"); do jobs+=("$c|$s"); done
done
printf '%s\n' "${jobs[@]}" | xargs -P "$(nproc)" -I{} bash -c '
    IFS="|" read -r c s <<<"{}"
    r=$("$0" --params-dir "$1" --config "$4" --eval "$2" --command "$c" --randomize "$3" --seed "$s" | tail -1)
    echo "$c|$r"' "$bin" "$params" "$model" "$level" "$config" |
    awk -F'|' '{ k = $1; n[k]++; if ($2 ~ /fell/) f[k]++
                 match($2, /mean vx [-0-9.]+/); vx[k] += substr($2, RSTART + 8, RLENGTH - 8)
                 match($2, /wz [-0-9.]+ rad/); wz[k] += substr($2, RSTART + 3, RLENGTH - 7) }
        END { for (k in n) printf "  %-12s falls %2d/%d   mean vx %6.3f m/s   mean wz %6.3f rad/s\n", k, f[k], n[k], vx[k] / n[k], wz[k] / n[k] }' | sort
