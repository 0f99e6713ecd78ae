#!/usr/bin/env bash
# Soak: the whole suite in real time for a long run (default 30 min), walking a command that
# changes every 20 s, recorded. Reports each node's memory growth, missed real-time ticks, the
# state -> command latency, whether the robot stayed up, and the bag's size and loss.
# A measurement, not a CI test (it takes as long as it runs); figures go to docs/status.md.
#
#   tools/soak.sh [--minutes M] [--lockstep] [--composed] [--zenoh]
#     --minutes M   length of the run in sim time (default 30)
#     --lockstep    each tick waits for the controllers (no deadline can be missed): for a
#                   machine that cannot run the suite and the recorder in real time (on
#                   2 cores the recorded suite misses a third of its ticks and falls, docs/status.md)
#     --composed    bridge, gait and pd in one process (the chain), as on the robot
#     --zenoh       over Zenoh instead of DDS
# Output: $L04_LOG_DIR (default log/soak-DATE): sim.log, rss.csv, the bag, report.txt.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
minutes=30 sim_args=() pacing=--realtime
while [[ $# -gt 0 ]]; do
    case "$1" in
        --minutes) minutes="$2"; shift 2 ;;
        --lockstep) pacing=--lockstep; shift ;;
        --composed) sim_args+=(--composed); shift ;;
        --zenoh) sim_args+=(--zenoh); shift ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
seconds=$((minutes * 60))
export L04_LOG_DIR="${L04_LOG_DIR:-$root/log/soak-$(date +%Y%m%d-%H%M%S)}"
mkdir -p "$L04_LOG_DIR"
bin="$root/target/release"
# Commands inside cmd_vel's limits, each held 20 s: walking, turning, stopping, backward.
commands=("0.15 0 0" "0.3 0 0" "0 0 0" "0 0 0.3" "0.3 0 -0.3" "0 0 -0.3" "-0.15 0 0" "0.3 0 0.3" "0 0 0")

"$root/launch_scripts/sim.sh" "$pacing" --record --seconds "$seconds" "${sim_args[@]}" >"$L04_LOG_DIR/sim.log" 2>&1 &
sim_pid=$!
stop() { kill -TERM "$sim_pid" 2>/dev/null || true; kill -TERM "${steer_pid:-}" 2>/dev/null || true; }
trap stop EXIT
trap 'exit 130' INT TERM

# The nodes' resident memory every 10 s (sim.sh builds first: wait for fake_hw to appear).
until pgrep -f "$bin/fake_hw" >/dev/null || ! kill -0 "$sim_pid" 2>/dev/null; do sleep 1; done
nodes=(fake_hw bridge gait pd chain policy recorder)
echo "t_s,$(IFS=,; echo "${nodes[*]}")" >"$L04_LOG_DIR/rss.csv"
started=$(date +%s) steer_pid="" k=0
while kill -0 "$sim_pid" 2>/dev/null; do
    now=$(($(date +%s) - started))
    if ((now >= 20 * k)); then
        [[ -n $steer_pid ]] && kill -TERM "$steer_pid" 2>/dev/null || true
        read -r vx vy wz <<<"${commands[k % ${#commands[@]}]}"
        "$bin/l04" cmd-vel "$vx" "$vy" "$wz" >>"$L04_LOG_DIR/cmd_vel.log" 2>&1 &
        steer_pid=$!
        k=$((k + 1))
    fi
    row="$now"
    for n in "${nodes[@]}"; do
        pid=$(pgrep -f "^$bin/$n( |$)" | head -1 || true)
        kb=""
        [[ -n $pid ]] && kb=$(awk '/^VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
        row+=",$kb"
    done
    echo "$row" >>"$L04_LOG_DIR/rss.csv"
    sleep 10
done
wait "$sim_pid" && status=0 || status=$?
kill -TERM "$steer_pid" 2>/dev/null || true
sleep 4 # the recorder closes its bag when sim.sh stops the nodes

{
    echo "soak: $minutes sim min (${pacing#--}) in $(($(date +%s) - started)) s wall, sim.sh exit $status, ${sim_args[*]:-separate nodes over DDS}"
    # Memory: from the first sample after a minute (start-up and discovery) to the last.
    awk -F, -v warm="$((seconds > 120 ? 60 : 0))" -v names="$(IFS=,; echo "${nodes[*]}")" '
        NR == 1 { next }
        { if (!base && $1 >= warm) { base = 1; for (i = 2; i <= NF; i++) first[i] = $i; t0 = $1 }
          if (base) { for (i = 2; i <= NF; i++) if ($i != "") last[i] = $i; t1 = $1 } }
        END { count = split(names, n, ","); h = (t1 - t0) / 3600
              for (i = 2; i <= count + 1; i++) if (first[i] != "" && last[i] != "")
                  printf "rss %-9s %7.1f MB -> %7.1f MB (%+.2f MB over %.0f s, %+.2f MB/h)\n", n[i-1], first[i]/1024, last[i]/1024, (last[i]-first[i])/1024, t1 - t0, (h > 0 ? (last[i]-first[i])/1024/h : 0) }
    ' "$L04_LOG_DIR/rss.csv"
    echo "fake_hw summary (latency = state published -> its command received):"
    cat "$L04_LOG_DIR/fake_hw-summary.json" 2>/dev/null || echo "  none: fake_hw did not finish (see sim.log)"
    echo
    echo "mode changes (l04 watch):"; grep -E "mode -> " "$L04_LOG_DIR/sim.log" | head -20 || true
    grep -iE "fall|fault|damping" "$L04_LOG_DIR"/pd.log "$L04_LOG_DIR"/chain.log 2>/dev/null | head -5 || true
    echo "bag: $(du -sh "$L04_LOG_DIR/bag" 2>/dev/null | cut -f1)"
    "$bin/l04" bag info "$L04_LOG_DIR/bag" 2>&1 || true
} | tee "$L04_LOG_DIR/report.txt"
