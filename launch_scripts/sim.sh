#!/usr/bin/env bash
# The main job: set-up on a fresh machine, then the L04 bring-up on the simulated robot:
# params check, model check, one gait period through the IK, and the MuJoCo model standing
# under PD for 10 s. (The DDS node suite takes this place once it exists.)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
"$root/launch_scripts/setup.sh"
cargo build --release --locked --quiet -p l04 -p l04_sim --bins
bin="$root/target/release"

echo "== params =="
"$bin/l04" check-params
"$bin/l04" gen-model --check
echo "== one gait period (40 Hz): feedforward foot targets and their IK joints =="
"$bin/l04" gait | cut -d, -f1-7,10,11,14,16 | column -t -s,
echo "== MuJoCo: stand under PD at the default pose =="
"$bin/l04-sim" stand --seconds "${L04_STAND_SECONDS:-10}"
