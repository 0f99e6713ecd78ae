#!/usr/bin/env bash
# Switching between commands, as a user steering: for each ordered pair of 8 commands, walk
# the first for 5 s (+ 16 offsets over one 0.6 s gait cycle), then the second as long, in the
# training env on nominal physics (l04-train --eval --sequence). Prints the falls per pair.
# docs/training.md, "Changing commands". ~8 min on 2 cores.
#
#   tools/transitions.sh [MODEL] [PARAMS_DIR]      (default models/policy.onnx, params)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/eval_setup.sh"
model="${1:-models/policy.onnx}"
params="${2:-params}"
jobs=()
for a in "${cmds[@]}"; do
    for b in "${cmds[@]}"; do
        [[ "$a" == "$b" ]] && continue
        for i in $(seq 0 15); do jobs+=("$a|$b|$(awk -v i="$i" 'BEGIN { printf "%.4f", 5 + i * 0.0375 }')"); done
    done
done
printf '%s\n' "${jobs[@]}" | xargs -P "$(nproc)" -I{} bash -c '
    IFS="|" read -r a b t <<<"{}"
    r=$("$0" --params-dir "$1" --eval "$2" --sequence --command "$a" --command "$b" --seconds "$t" | tail -1)
    echo "$a|$b|$r"' "$bin" "$params" "$model" |
    awk -F'|' '{ n[$1 " -> " $2]++; if ($3 ~ /fell/) { f[$1 " -> " $2]++; total++ } all++ }
        END { printf "falls: %d of %d switches\n", total, all; for (k in f) printf "  %-26s %d/%d\n", k, f[k], n[k] }'
