#!/usr/bin/env bash
# The test command (README, .ci/run): set-up on a fresh machine, then every test of the
# workspace, MuJoCo sim tests included. Uses only pip and cargo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
"$root/launch_scripts/setup.sh"
# One shared target dir for the whole workspace; tests are quick in the dev profile.
cargo test --workspace --locked "$@"
# The robot build (default members) must not need MuJoCo: build it with the library hidden.
MUJOCO_DYNAMIC_LINK_DIR=/nonexistent cargo build --locked --quiet
echo "robot build (no MuJoCo): ok"
