#!/usr/bin/env bash
# The test command (README, .ci/run): set-up on a fresh machine, then every test of the
# workspace — unit tests, MuJoCo sim tests, and the node suite as real processes over DDS.
# Uses only pip and cargo. One release build serves the tests and the node binaries.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
"$root/launch_scripts/setup.sh"
"$root/launch_scripts/setup_ros2_peer.sh"
cargo build --release --locked --workspace --bins --tests
# Tests stay on this machine: a fresh network namespace with only `lo` where we may create
# one (root or user namespaces), else loopback-only participants in the default namespace.
run_isolated() {
    if unshare -n true 2>/dev/null; then
        unshare -n sh -c 'ip link set lo up && exec "$@"' sh "$@"
    elif unshare -rn true 2>/dev/null; then
        unshare -rn sh -c 'ip link set lo up && exec "$@"' sh "$@"
    else
        echo "note: no network namespace available; tests use loopback-only participants" >&2
        "$@"
    fi
}
run_isolated cargo test --release --locked --offline --workspace "$@"
# The robot build (default members) must not need MuJoCo: build it with the library hidden.
MUJOCO_DYNAMIC_LINK_DIR=/nonexistent cargo build --release --locked --quiet
echo "robot build (no MuJoCo): ok"
