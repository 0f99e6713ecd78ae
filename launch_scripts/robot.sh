#!/usr/bin/env bash
# The node suite on the real L04, against the robot's motor/IMU driver (which publishes
# /hw/imu and /hw/motor_state and subscribes /hw/motor_command: docs/hardware.md). No
# fake_hw, no MuJoCo, no Python. Runs from the source tree or from an install prefix
# (launch_scripts/install.sh PREFIX; then PREFIX/share/l04/launch_scripts/robot.sh).
#
# Order: params check → bridge, gait, pd (pd in DAMPING) → `l04 preflight` (hardware topics
# at rate, IMU reads gravity, joints in range, policy contract, e-stop) → policy → watch.
# A failed pre-flight stops everything and exits 1. Stand and walk stay the operator's
# calls (`l04 mode stand`, or ros2 service call /l04/stand std_srvs/srv/Trigger).
# Ctrl-C or SIGTERM stops every node; the drivers' own watchdog then damps.
# RMW_IMPLEMENTATION=rmw_zenoh_cpp runs everything over Zenoh, with `l04 router` started first.
#
#   robot.sh [--composed] [--rt] [--without-policy] [--seconds S] [--no-build]
#     --composed        bridge+gait+pd in one process (chain), the low-latency mode
#     --rt              SCHED_FIFO, mlockall for the 1 kHz loops (params/robot_rt.yaml)
#     --without-policy  no policy node (hanging tests with the feedforward only)
#     --seconds S       stop after S seconds (default: until Ctrl-C)
#     --no-build        source tree only: do not run cargo build first
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
share="$(cd "$here/.." && pwd)"
composed=0 rt=0 with_policy=1 seconds=0 build=1
while [[ $# -gt 0 ]]; do
    case "$1" in
        --composed) composed=1; shift ;;
        --rt) rt=1; shift ;;
        --without-policy) with_policy=0; shift ;;
        --seconds) seconds="$2"; shift 2 ;;
        --no-build) build=0; shift ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
source "$here/nodes.sh"

# Installed: PREFIX/bin next to PREFIX/share/l04. Source tree: the robot build (default
# members only: no MuJoCo, no Python) in target/release.
if [[ -x "$share/../../bin/pd" ]]; then
    bin="$(cd "$share/../../bin" && pwd)"
else
    [[ $build == 1 ]] && (cd "$share" && cargo build --release --locked --quiet --bins)
    bin="$share/target/release"
fi
# Relative paths in params/ (the policy's model_file) are relative to here.
cd "$share"
params="$share/params"
require_files "$params"/{robot,gait,hardware,bridge,gait_node,pd,policy}.yaml
"$bin/l04" --params "$params" check-params

export L04_LOG_DIR="${L04_LOG_DIR:-$share/log/robot-$(date +%Y%m%d-%H%M%S)}"
mkdir -p "$L04_LOG_DIR"
trap stop_nodes EXIT
trap 'exit 130' INT TERM

# A node's params files: its own, then the real-time layer with --rt.
files() {
    local f
    for f in "$@"; do printf -- '--params-file\n%s\n' "$params/$f"; done
    [[ $rt == 1 ]] && printf -- '--params-file\n%s\n' "$params/robot_rt.yaml"
    return 0
}
start_zenoh_router "$bin/l04" "$params"
mapfile -t bridge_files < <(files bridge.yaml)
mapfile -t gait_files < <(files gait_node.yaml)
mapfile -t pd_files < <(files pd.yaml)
gait_policy=()
[[ $with_policy == 1 ]] && gait_policy=(-p expect_policy:=true)
if [[ $composed == 1 ]]; then
    mapfile -t chain_files < <(files bridge.yaml gait_node.yaml pd.yaml)
    chain_policy=()
    [[ $with_policy == 1 ]] && chain_policy=(-p gait.expect_policy:=true)
    start_node chain "$bin/chain" --params-dir "$params" --ros-args "${chain_files[@]}" -p pd.startup_mode:=damping -p pd.use_sim_time:=false "${chain_policy[@]}"
else
    start_node bridge "$bin/bridge" --params-dir "$params" --ros-args "${bridge_files[@]}"
    start_node gait "$bin/gait" --params-dir "$params" --ros-args "${gait_files[@]}" "${gait_policy[@]}"
    # Never anything but damping at start, whatever pd.yaml says: a restart must not walk.
    start_node pd "$bin/pd" --params-dir "$params" --ros-args "${pd_files[@]}" -p startup_mode:=damping -p use_sim_time:=false
fi

preflight=(--params "$params" preflight)
[[ $with_policy == 0 ]] && preflight+=(--without-policy)
sleep 0.5
# A node that could not start (a bad params file) says why in its log: show that, not a
# pre-flight that cannot find it.
check_nodes || exit 1
if ! "$bin/l04" "${preflight[@]}" | tee "$L04_LOG_DIR/preflight.log"; then
    echo "error: pre-flight failed (above, and $L04_LOG_DIR/preflight.log): nothing was enabled" >&2
    exit 1
fi
if [[ $with_policy == 1 ]]; then
    start_node policy "$bin/policy" --params-dir "$params"
fi
echo "pd is in DAMPING. Stand: $bin/l04 mode stand   Walk: $bin/l04 mode walk   E-stop: $bin/l04 mode estop"
"$bin/l04" watch &
L04_PIDS+=("$!")
L04_NAMES+=("watch")
started=$SECONDS
while check_nodes; do
    if [[ $seconds != 0 ]] && (( SECONDS - started >= ${seconds%.*} )); then
        exit 0
    fi
    sleep 0.5
done
exit 1
