# Sourced by tools/transitions.sh and tools/robustness.sh: the repository root as working
# directory, the evaluator ($bin, built if missing; L04_TRAIN overrides) and the 8 commands
# a user steers with (forward; ±0.4, ±0.6 rad/s in place; zero; forward with ±0.4 rad/s).
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bin="${L04_TRAIN:-target/release/l04-train}"
# The whole workspace, as setup.sh builds it: `-p l04_train` alone rebuilds dependencies with
# other features.
[[ -x "$bin" ]] || cargo build --release --locked --workspace --bins
cmds=("0.3 0 0" "0 0 0.4" "0 0 -0.4" "0 0 0.6" "0 0 -0.6" "0 0 0" "0.3 0 0.4" "0.3 0 -0.4")
