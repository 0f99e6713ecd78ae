#!/usr/bin/env bash
# The test command (README, .ci/run): set-up on a fresh machine, then every test of the
# workspace — unit tests, MuJoCo sim tests, and the node suite as real processes over DDS,
# then every suite test whose middleware is not pinned again over Zenoh, then the offscreen
# renderer (the one step that uses apt: GL libraries).
# Uses pip and cargo, and apt for the renderer's GL libraries. One release build serves the tests and the node binaries.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# Each step's wall time, printed at the end (CI's budget is 40 min on a fresh 2-core machine).
timings=()
step_started=$SECONDS
step() {
    timings+=("$1 $((SECONDS - step_started)) s")
    step_started=$SECONDS
}
# Formatting first: it takes seconds and needs nothing built (rustfmt.toml; `cargo fmt` fixes it).
cargo fmt --all --check
"$root/launch_scripts/setup.sh"
"$root/launch_scripts/setup_ros2_peer.sh"
"$root/launch_scripts/setup_colcon.sh"
step set-up
# Lint and doc gates (their own check build: debug profile, no codegen).
cargo clippy --locked --workspace --all-targets -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --locked --workspace --no-deps
step lints
cargo build --release --locked --workspace --bins --tests
step build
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
# --no-fail-fast: one run reports every failing test binary, not just the first.
run_isolated cargo test --release --locked --offline --workspace --no-fail-fast "$@"
step tests
# The node suite again over Zenoh (RMW_IMPLEMENTATION=rmw_zenoh_cpp, a router per suite):
# the transport, not the robot's behaviour, is what this pass tests. Skipped here:
# - tests pinned to one middleware (the rclpy peer is DDS, the Zenoh peer always Zenoh; the
#   stop, policy-loss, steering and catch tests are DDS only: tests/suite.rs `Steered`; the
#   raw CDR writer is a DDS one);
# - the committed policy's walks but one (forward): what the policy does with a command does
#   not depend on how the command arrived, and each walk is ~35 s (CI's 40 min budget).
# Skipped when a test filter is given.
zenoh_skips=(
    a_real_ros2_peer a_plain_zenoh_peer malformed_cdr
    a_stand_while_stepping_in_place a_stand_while_walking_forward losing_the_policy
    the_committed_policy_survives_a_start a_push_while_standing
    the_committed_policy_turns the_committed_policy_walks_backward the_committed_policy_steps_in_place
)
if [[ $# -eq 0 ]]; then
    run_isolated env RMW_IMPLEMENTATION=rmw_zenoh_cpp cargo test --release --locked --offline --workspace --test suite -- \
        "${zenoh_skips[@]/#/--skip=}"
    step zenoh
fi
# Offscreen rendering (l04 render), a build option of its own: the GL libraries from apt,
# then the renderer's tests on real MuJoCo frames. Skipped when a test filter is given.
if [[ $# -eq 0 ]]; then
    "$root/launch_scripts/setup_render.sh"
    cargo build --release --locked -p l04_render --features render --bins --tests
    run_isolated cargo test --release --locked --offline -p l04_render --features render
    step render
fi
# The robot build (default members) needs neither MuJoCo nor Python: build it with the
# library hidden and every python on PATH shadowed by one that fails loudly. It is the
# workspace build's units (crates/l04_robot_features), so it compiles nothing new.
no_python="$(mktemp -d)"
for py in python python3 python3.11; do
    printf '#!/bin/sh\necho "robot build must not run $0" >&2\nexit 1\n' >"$no_python/$py"
    chmod +x "$no_python/$py"
done
robot_build="$(PATH="$no_python:$PATH" MUJOCO_DYNAMIC_LINK_DIR=/nonexistent cargo build --release --locked --message-format=json-render-diagnostics)"
recompiled="$(grep '"reason":"compiler-artifact"' <<<"$robot_build" | grep '"fresh":false' | grep -vc 'l04_robot_features' || true)"
if [[ $recompiled -gt 0 ]]; then
    echo "warning: the robot build recompiled $recompiled units the workspace build had: a dependency's features moved (crates/l04_robot_features/Cargo.toml)" >&2
fi
rm -rf "$no_python"
echo "robot build (no MuJoCo, no Python): ok"
step robot-build
printf 'step times: %s\n' "$(IFS=,; echo "${timings[*]}")"
