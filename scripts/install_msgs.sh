#!/usr/bin/env bash
# Build and install the pifdi_msgs interface package into the project venv
# (ROS 2 Jazzy from the PyPI wheels). Equivalent to the one command
#     .venv/bin/pip install ./src/pifdi_msgs
# plus a smoke test. Takes ~30-40 s (pip always rebuilds a local directory).
# Usage: scripts/install_msgs.sh [extra pip args, e.g. --no-cache-dir]
# VENV=/path/to/venv overrides the venv (default: <repo>/.venv).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$repo/.venv}"
"$venv/bin/pip" install "$@" "$repo/src/pifdi_msgs"
"$venv/bin/python" -c "import pifdi_msgs.msg as m; m.FaultStatus(); m.MotorCommands(); m.FaultTruth(); m.AirData(); print('pifdi_msgs OK')"
