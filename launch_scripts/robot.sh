#!/usr/bin/env bash
# The node suite on the real L04: bridge, gait and pd against the robot's motor/IMU driver
# (which publishes /hw/imu and /hw/motor_state and subscribes /hw/motor_command, see
# params/hardware.yaml). No fake_hw, no MuJoCo. pd starts in DAMPING: stand and walk are
# the operator's calls (`l04 mode stand`, or ros2 service call /l04/stand std_srvs/srv/Trigger).
# Ctrl-C or SIGTERM stops every node; the drivers' own watchdog then damps.
#
#   launch_scripts/robot.sh [--no-build]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
build=1
while [[ $# -gt 0 ]]; do
    case "$1" in
        --no-build) build=0; shift ;;
        -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
        *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
source "$root/launch_scripts/nodes.sh"

# The robot build: default members only, no MuJoCo, no Python.
[[ $build == 1 ]] && cargo build --release --locked --quiet --bins
bin="$root/target/release"
params="$root/params"
require_files "$params"/{robot,gait,hardware,bridge,gait_node,pd}.yaml
"$bin/l04" check-params

export L04_LOG_DIR="${L04_LOG_DIR:-$root/log/robot-$(date +%Y%m%d-%H%M%S)}"
mkdir -p "$L04_LOG_DIR"
trap stop_nodes EXIT
trap 'exit 130' INT TERM
start_node bridge "$bin/bridge"
start_node gait "$bin/gait"
start_node pd "$bin/pd" --ros-args -p startup_mode:=damping -p use_sim_time:=false
echo "pd is in DAMPING. Stand: $bin/l04 mode stand   Walk: $bin/l04 mode walk   E-stop: $bin/l04 mode estop"
"$bin/l04" watch &
L04_PIDS+=("$!")
L04_NAMES+=("watch")
while check_nodes; do
    sleep 0.5
done
exit 1
