#!/usr/bin/env bash
# Set up the project (scripts/setup.sh) and run the paper's Case 1 through the ROS 2 node
# graph (simulator, wind EKF, DOB and fault isolator as separate processes over DDS on a
# private localhost domain, lockstep pacing), printing the results table beside the
# paper's figures and writing out/case1/*.png and out/case1/case1.json.
# The nodes run in the ROS namespace /pifdi (/pifdi/imu, /pifdi/fault_status; --namespace NS
# to change it). Extra arguments go to pifdi-orchestrator (see --help); for the in-process run use
# `.venv/bin/pifdi-case1`.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$repo/.venv}"
bash "$repo/scripts/setup.sh"
cd "$repo"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export MPLBACKEND=Agg
mkdir -p out/case1
exec "$venv/bin/pifdi-orchestrator" --figures out/case1 --json out/case1/case1.json "$@"
