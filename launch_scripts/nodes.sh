# Sourced by sim.sh and robot.sh: start the node processes, stop them all on exit.
# Every node logs to $L04_LOG_DIR/<node>.log (and the terminal shows `l04 watch`).

L04_PIDS=()
L04_NAMES=()
# The ROS 2 distro the suite speaks (ros2-client is built for Kilted); a sourced ROS setup wins.
export ROS_DISTRO="${ROS_DISTRO:-kilted}"

die() {
    echo "error: $*" >&2
    exit 1
}

# require_files FILE... : fail early, naming the first missing file.
require_files() {
    local f
    for f in "$@"; do
        [[ -e "$f" ]] || die "$f is missing"
    done
}

# start_node NAME BINARY ARGS... : background process, output to its log file.
start_node() {
    local name="$1" bin="$2"
    shift 2
    [[ -x "$bin" ]] || die "$bin is missing or not executable (build it: cargo build --release)"
    "$bin" "$@" >"$L04_LOG_DIR/$name.log" 2>&1 &
    L04_PIDS+=("$!")
    L04_NAMES+=("$name")
    echo "started $name (pid $!, log $L04_LOG_DIR/$name.log)"
}

# start_zenoh_router L04_BIN PARAMS_DIR: with RMW_IMPLEMENTATION=rmw_zenoh_cpp the nodes'
# sessions need the router (params/zenoh.yaml); started first, stopped last. Nothing on DDS.
start_zenoh_router() {
    [[ "${RMW_IMPLEMENTATION:-}" == rmw_zenoh_cpp ]] || return 0
    export L04_PARAMS_DIR="$2"
    start_node zenoh_router "$1" --params "$2" router
    sleep 0.3
    check_nodes || die "the Zenoh router did not start (see $L04_LOG_DIR/zenoh_router.log; is another router on its port?)"
}

# stop_nodes: SIGTERM everything we started, SIGKILL what is still there after 3 s.
stop_nodes() {
    local pid i
    trap - INT TERM EXIT
    for pid in "${L04_PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
    for i in $(seq 30); do
        local alive=0
        for pid in "${L04_PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
        [[ $alive == 0 ]] && break
        sleep 0.1
    done
    for pid in "${L04_PIDS[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    echo "all nodes stopped (logs in $L04_LOG_DIR)"
}

# check_nodes: fail if a node died (prints the end of its log).
check_nodes() {
    local i
    for i in "${!L04_PIDS[@]}"; do
        if ! kill -0 "${L04_PIDS[$i]}" 2>/dev/null; then
            echo "error: ${L04_NAMES[$i]} exited; the end of its log:" >&2
            tail -n 20 "$L04_LOG_DIR/${L04_NAMES[$i]}.log" >&2
            return 1
        fi
    done
}
