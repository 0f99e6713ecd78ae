#!/usr/bin/env bash
# One-time (idempotent) set-up of a fresh machine: the MuJoCo 3.17.0 library from the
# PyPI wheel (no other download site), unpacked into third_party/mujoco/lib.
# Uses only pip and the Rust toolchain already on the machine.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MUJOCO_VERSION=3.17.0
lib_dir="$root/third_party/mujoco/lib"
lib="$lib_dir/libmujoco.so.$MUJOCO_VERSION"

if [[ ! -f "$lib" ]]; then
    echo "setup: fetching libmujoco $MUJOCO_VERSION from the PyPI wheel" >&2
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"' EXIT
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
        --implementation cp --python-version 3.12 --platform manylinux_2_28_x86_64 \
        --dest "$tmp" "mujoco==$MUJOCO_VERSION"
    mkdir -p "$lib_dir"
    python3 - "$tmp" "$lib_dir" "$MUJOCO_VERSION" <<'PY'
import glob, sys, zipfile
tmp, out, ver = sys.argv[1:]
(whl,) = glob.glob(f"{tmp}/mujoco-{ver}-*.whl")
with zipfile.ZipFile(whl) as z:
    with z.open(f"mujoco/libmujoco.so.{ver}") as src, open(f"{out}/libmujoco.so.{ver}", "wb") as dst:
        dst.write(src.read())
PY
fi
ln -sfn "libmujoco.so.$MUJOCO_VERSION" "$lib_dir/libmujoco.so"
echo "setup: MuJoCo $MUJOCO_VERSION ready in $lib_dir" >&2
