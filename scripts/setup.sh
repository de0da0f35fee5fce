#!/usr/bin/env bash
# Set up (or update) the project's virtual environment: pinned dependencies, the ROS 2
# Jazzy wheels (the venv is the ROS prefix), the pifdi_msgs interface package (built
# only when its sources changed) and the two ament_python packages (editable).
# Idempotent; a fresh machine takes about 1.5 minutes.
#   VENV=/path   use another venv (default: <repo>/.venv)
#   PYTHON=...   interpreter that creates the venv (default: python3)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$repo/.venv}"
py="${PYTHON:-python3}"
say() { printf '[pifdi setup] %s\n' "$*" >&2; }

if [ ! -x "$venv/bin/python" ]; then
  say "creating $venv"
  "$py" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
fi
log="$venv/.pifdi_setup.log"
# pip's output goes to a log, shown only when a step fails
pip() { if ! "$venv/bin/python" -m pip "$@" >>"$log" 2>&1; then tail -n 40 "$log" >&2; say "pip failed (full log: $log)"; exit 1; fi; }
: > "$log"

say "installing pinned dependencies"
pip install -q -r "$repo/requirements-test.txt"

stamp="$venv/.pifdi_msgs.sha256"
want="$(cd "$repo/src/pifdi_msgs" && find . -type f ! -name '*.pyc' | sort | xargs sha256sum | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! "$venv/bin/python" -c "import pifdi_msgs.msg" 2>/dev/null; then
  say "building pifdi_msgs (rosidl, ~40 s)"
  pip install -q --force-reinstall --no-deps "$repo/src/pifdi_msgs"
  echo "$want" > "$stamp"
fi

say "installing pifdi_estimators and pifdi_sim (editable)"
pip install -q --no-deps -e "$repo/src/pifdi_estimators" -e "$repo/src/pifdi_sim"
"$venv/bin/python" -c "import pifdi_estimators, pifdi_sim, pifdi_msgs.msg, rclpy" 
say "ready: $venv"
