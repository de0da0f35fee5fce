#!/usr/bin/env bash
# Set up the project (scripts/setup.sh) and run the whole test suite: both tiers, the fast
# one (core and unit tests) and the full one (tests marked `full` in test/conftest.py: node
# graph over DDS, Monte Carlo, bag replay, slow runs).
#   --fast   run only the fast tier, as a plain `pytest` does (under 2 minutes)
# Other arguments go to pytest, e.g. scripts/test.sh -k case1 -x, or scripts/test.sh -m full
# for the full tier only (a later -m replaces the tier selection).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$repo/.venv}"
tier=(-m "")                       # both tiers (pytest.ini deselects the full one by default)
args=()
for a in "$@"; do
  if [ "$a" = "--fast" ]; then tier=(); else args+=("$a"); fi
done
bash "$repo/scripts/setup.sh"
cd "$repo"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export MPLBACKEND=Agg
exec "$venv/bin/python" -m pytest "${tier[@]}" "${args[@]}"
