#!/usr/bin/env bash
# Inference latency: the Rust evaluator against onnxruntime on the same files, in one run.
# Models: the issue's 47-256-256-8 and 48-512-256-128-12 ELU MLPs (tools/export_policy.py).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv/onnx"
[[ -x "$venv/bin/python" ]] || { python3 -m venv "$venv"; "$venv/bin/pip" install --quiet onnx onnxruntime numpy; }
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
"$venv/bin/python" "$root/tools/export_policy.py" mlp --layers 47,256,256,8 --activation elu --seed 0 --out "$dir/elu_47-256-256-8.onnx"
"$venv/bin/python" "$root/tools/export_policy.py" mlp --layers 48,512,256,128,12 --activation elu --seed 0 --out "$dir/elu_48-512-256-128-12.onnx"
"$venv/bin/python" "$root/tools/export_policy.py" mlp --layers 48,512,256,128,12 --activation elu --seed 0 --normalise --matmul --out "$dir/elu_norm_matmul_48-512-256-128-12.onnx"
(cd "$root" && L04_POLICY_MODELS="$dir" cargo bench --quiet -p l04_policy --bench inference)
"$venv/bin/python" "$root/tools/bench_policy.py" "$dir"
