#!/usr/bin/env bash
# The main job: set-up on a fresh machine, build, then the whole node suite on the simulated
# L04 — fake_hw (MuJoCo), bridge, gait, pd and the policy (models/policy.onnx) — as separate
# processes over DDS (loopback only unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET). pd brings
# the robot from damping to stand, then walk: the policy steps in place and answers /cmd_vel
# (--cmd sends one; or `ros2 topic pub -r 10 /cmd_vel ...`, `l04 cmd-vel`). What the
# committed policy walks, measured: docs/status.md.
# `l04 watch` prints what it does. Ctrl-C or SIGTERM stops every node.
#
#   launch_scripts/sim.sh [--seconds S] [--cmd "VX VY WZ" | --cmd none] [--stand]
#                         [--realtime] [--hanging] [--composed | --in-process | --shm] [--zenoh] [--record]
#                         [--viewer]
#     --seconds S  sim seconds to run (default 20; 0 = until Ctrl-C)
#     --cmd "..."  a velocity command "VX VY WZ" sent on /cmd_vel at 10 Hz from the start
#                  (default none: zero, stepping in place)
#     --stand      stand only, do not walk
#     --realtime   1 kHz on the wall clock (default: lockstep, each tick waits for the
#                  controllers, so a stall of a loaded machine cannot trip a watchdog)
#     --hanging    fixed base in the air (bring-up rig)
#     --composed   bridge, gait and pd in one process (chain), the robot's low-latency mode
#     --in-process the composed chain inside fake_hw, calling the simulator in its own thread
#                  (`fake_hw --chain`: the in-process hardware interface, no DDS hop to the
#                  drivers; the /hw/* topics carry copies for observers)
#     --shm        the composed chain and fake_hw as two processes on the shared-memory
#                  hardware link (`chain --hardware shm`, `fake_hw --link shm`: how a driver
#                  process plugs in; docs/hardware.md)
#     --zenoh      over Zenoh instead of DDS (as RMW_IMPLEMENTATION=rmw_zenoh_cpp does):
#                  `l04 router` first, every node's session connects to it (params/zenoh.yaml)
#     --record     record every topic into a rosbag2 bag, $L04_LOG_DIR/bag (params/recorder.yaml;
#                  fake_hw waits for the recorder before tick 0): `l04 bag info|play DIR`
#     --viewer     MuJoCo's viewer window on this desktop (builds fake_hw with its `viewer`
#                  feature: winit + OpenGL; the first build takes minutes)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
seconds=20 pacing=lockstep fixed_base=false startup=walk chain=separate cmd=none record=0
build_features=() fake_hw_viewer=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --seconds) seconds="$2"; shift 2 ;;
        --realtime) pacing=realtime; shift ;;
        --lockstep) pacing=lockstep; shift ;;
        --hanging) fixed_base=true; shift ;;
        --walk) startup=walk; shift ;;
        --stand) startup=stand; shift ;;
        --cmd) cmd="$2"; shift 2 ;;
        --composed) chain=composed; shift ;;
        --in-process) chain=in-process; shift ;;
        --shm) chain=shm; shift ;;
        --record) record=1; shift ;;
        --zenoh) export RMW_IMPLEMENTATION=rmw_zenoh_cpp; shift ;;
        --viewer) build_features=(--features l04_fake_hw/viewer); fake_hw_viewer=(--viewer); shift ;;
        -h|--help) sed -n '2,32p' "$0"; exit 0 ;;
        *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
source "$root/launch_scripts/nodes.sh"

"$root/launch_scripts/setup.sh"
cargo build --release --locked --quiet --workspace --bins "${build_features[@]}"
bin="$root/target/release"
params="$root/params"
require_files "$params"/{robot,gait,hardware,fake_hw,bridge,gait_node,pd}.yaml "$root/models/l04.xml"
"$bin/l04" check-params
"$bin/l04" gen-model --check

export L04_LOG_DIR="${L04_LOG_DIR:-$root/log/sim-$(date +%Y%m%d-%H%M%S)}"
mkdir -p "$L04_LOG_DIR"
trap stop_nodes EXIT
trap 'exit 130' INT TERM
summary="$L04_LOG_DIR/fake_hw-summary.json"
start_zenoh_router "$bin/l04" "$params"
# Lockstep: each node waits for its inputs, and each waits less than the node that waits for
# it (policy 0.25 s < gait 0.5 s < pd 1 s < fake_hw 2 s), so a stall of a loaded machine slows
# the sim down instead of changing what it does. Real time: below a tick.
input_wait=0.0005 policy_input_wait=0.0005 action_wait=0.0009 lockstep_timeout=1.0
[[ $pacing == lockstep ]] && input_wait=1.0 policy_input_wait=0.25 action_wait=0.5 lockstep_timeout=2.0
if [[ $chain == in-process && $record == 1 && $pacing == lockstep ]]; then
    echo "note: in lockstep the in-process sim can outrun the recorder on a loaded machine (samples lost); add --realtime to record everything (docs/deploy.md)" >&2
fi
# The recorder first, so that it has matched every publisher before they send.
fake_hw_wait=()
if [[ $record == 1 ]]; then
    start_node recorder "$bin/recorder" -o "$L04_LOG_DIR/bag"
    # Subscribers fake_hw waits for before tick 0: the recorder, and bridge (hw/*) / pd (/clock)
    # unless the chain runs inside fake_hw.
    n=2 clock=2
    [[ $chain == in-process ]] && n=1 clock=1
    [[ $chain == shm ]] && n=1
    for w in hw/motor_state=$n hw/imu=$n /clock=$clock sim/odom=1 sim/feet=1; do fake_hw_wait+=(--wait-for-subscribers "$w"); done
fi
# The policy runs when a model is there (the trained default lands with the training issue).
model="$root/models/policy.onnx"
gait_args=() policy_timeout=0.0
if [[ -f "$model" ]]; then
    start_node policy "$bin/policy" --ros-args -p "model_file:=$model" -p "input_wait_s:=$policy_input_wait"
    gait_args=(expect_policy:=true "action_wait_s:=$action_wait" "standby_model_file:=$model")
    policy_timeout=0.2
else
    echo "no $model: no policy node; the robot stands (walking needs the policy)"
    startup=stand
fi
pd_args=("startup_mode:=$startup" startup_delay_s:=0.2 use_sim_time:=true "input_wait_s:=$input_wait" "policy_timeout_s:=$policy_timeout")
# -p for each assignment, prefixed with the component's name in the composed chain.
params_of() {
    local prefix="$1" a
    shift
    for a in "$@"; do printf -- '-p\n%s%s\n' "$prefix" "$a"; done
}
fake_hw_args=("pacing:=$pacing" "fixed_base:=$fixed_base" "duration_s:=$seconds" "lockstep_timeout_s:=$lockstep_timeout")
# The shared-memory link's name is machine-wide: this run's own.
shm_link="l04_sim_$$" link_args=()
[[ $chain == shm ]] && link_args=(--link shm --shm-link "$shm_link")
case $chain in
    composed|shm)
        mapfile -t chain_params < <(params_of gait. "${gait_args[@]}"; params_of pd. "${pd_args[@]}")
        chain_hw=()
        [[ $chain == shm ]] && chain_hw=(--hardware shm --shm-link "$shm_link")
        start_node chain "$bin/chain" "${chain_hw[@]}" --ros-args "${chain_params[@]}"
        ;;
    separate)
        mapfile -t gait_params < <(params_of "" "${gait_args[@]}")
        mapfile -t pd_params < <(params_of "" "${pd_args[@]}")
        start_node bridge "$bin/bridge"
        start_node gait "$bin/gait" --ros-args "${gait_params[@]}"
        start_node pd "$bin/pd" --ros-args "${pd_params[@]}"
        ;;
esac
# Lockstep waits up to 2 s for each command: a stall of a loaded machine is not a missed
# deadline (a node that died is caught by check_nodes below).
if [[ $chain == in-process ]]; then
    mapfile -t hw_params < <(params_of fake_hw. "${fake_hw_args[@]}"; params_of gait. "${gait_args[@]}"; params_of pd. "${pd_args[@]}")
    start_node fake_hw "$bin/fake_hw" --chain --summary "$summary" "${fake_hw_wait[@]}" "${fake_hw_viewer[@]}" --ros-args "${hw_params[@]}"
else
    mapfile -t hw_params < <(params_of "" "${fake_hw_args[@]}")
    start_node fake_hw "$bin/fake_hw" "${link_args[@]}" --summary "$summary" "${fake_hw_wait[@]}" "${fake_hw_viewer[@]}" --ros-args "${hw_params[@]}"
fi
fake_hw_pid="${L04_PIDS[-1]}"

"$bin/l04" watch &
L04_PIDS+=("$!")
L04_NAMES+=("watch")
if [[ $startup == walk && $cmd != none ]]; then
    read -r vx vy wz <<<"$cmd"
    "$bin/l04" cmd-vel "$vx" "${vy:-0}" "${wz:-0}" >"$L04_LOG_DIR/cmd_vel.log" 2>&1 &
    L04_PIDS+=("$!")
    L04_NAMES+=("cmd_vel")
fi
# Until fake_hw finishes its run (or Ctrl-C), checking that no node died.
while kill -0 "$fake_hw_pid" 2>/dev/null; do
    check_nodes || exit 1
    sleep 0.5
done
wait "$fake_hw_pid" || die "fake_hw failed (see $L04_LOG_DIR/fake_hw.log)"
echo "== fake_hw summary =="
cat "$summary"
echo
[[ $record == 1 ]] && printf "recorded to %s (closed when the nodes stop): %s\n" "$L04_LOG_DIR/bag" "$bin/l04 bag info $L04_LOG_DIR/bag"
true
