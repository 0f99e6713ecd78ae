#!/usr/bin/env bash
# Builds the robot profile in release (no MuJoCo, no Python) and installs it under PREFIX:
#   PREFIX/bin/{bridge,gait,pd,chain,policy,gateway,recorder,l04}
#   PREFIX/share/l04/{params,models,launch_scripts}   robot.sh runs from there
#   PREFIX/share/l04/systemd/*.{service,target}        paths filled in; see docs/deploy.md
# Re-running updates the binaries and scripts; params/ already installed are kept unless
# --overwrite-params (the robot's calibrated hardware.yaml lives there).
#
#   launch_scripts/install.sh PREFIX [--user USER] [--overwrite-params] [--no-build]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
prefix="" user="${SUDO_USER:-$(id -un)}" overwrite=0 build=1
while [[ $# -gt 0 ]]; do
    case "$1" in
        --user) user="$2"; shift 2 ;;
        --overwrite-params) overwrite=1; shift ;;
        --no-build) build=0; shift ;;
        -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
        -*) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
        *) [[ -z $prefix ]] || { echo "one PREFIX only" >&2; exit 2; }; prefix="$1"; shift ;;
    esac
done
[[ -n $prefix ]] || { echo "usage: install.sh PREFIX (see --help)" >&2; exit 2; }
mkdir -p "$prefix"
prefix="$(cd "$prefix" && pwd)"
bins=(bridge gait pd chain policy gateway recorder l04)

cd "$root"
# Default members only: the robot profile (fake_hw, l04_sim and the tests are not in it).
[[ $build == 1 ]] && cargo build --release --locked --bins
share="$prefix/share/l04"
mkdir -p "$prefix/bin" "$share/models" "$share/launch_scripts" "$share/systemd"
for b in "${bins[@]}"; do
    [[ -x target/release/$b ]] || { echo "error: target/release/$b is missing (build first)" >&2; exit 1; }
    install -m 0755 "target/release/$b" "$prefix/bin/$b"
done
if [[ -d $share/params && $overwrite == 0 ]]; then
    # Keep the robot's own files; add any new file this version brings.
    for f in params/*.yaml; do
        [[ -e $share/params/$(basename "$f") ]] || install -m 0644 "$f" "$share/params/"
    done
    echo "kept $share/params (use --overwrite-params to replace it)"
else
    mkdir -p "$share/params"
    install -m 0644 params/*.yaml "$share/params/"
fi
# The default policy when there is one (it lands with the training issue), and the MJCF
# for tools that look at the model.
for f in models/*.onnx models/l04.xml; do
    [[ -e $f ]] && install -m 0644 "$f" "$share/models/"
done
install -m 0755 launch_scripts/robot.sh launch_scripts/nodes.sh "$share/launch_scripts/"
for unit in launch_scripts/systemd/*; do
    sed -e "s|@PREFIX@|$prefix|g" -e "s|@SHARE@|$share|g" -e "s|@USER@|$user|g" "$unit" >"$share/systemd/$(basename "$unit")"
done
echo "installed to $prefix: ${bins[*]}; run $share/launch_scripts/robot.sh, or the systemd units in $share/systemd (docs/deploy.md)"
