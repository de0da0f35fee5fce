#!/usr/bin/env bash
# Check that the three packages build, run and test as a ROS developer uses them: a colcon
# workspace, `colcon build` (isolated install, the default), the executables `ros2 run`
# starts, `colcon test`. Runs on a fresh machine with Python 3.10-3.12, cmake and a C/C++
# compiler; docs/colcon.md describes what it does.
#
#   1. a venv of its own (never the project's .venv: two builds of pifdi_msgs must not be
#      visible at once) with the ROS 2 Jazzy wheels (requirements-test.txt), the rosidl
#      build wheels (src/pifdi_msgs/pyproject.toml, [build-system] requires) and
#      colcon-common-extensions; the venv is the ROS prefix (AMENT_PREFIX_PATH);
#   2. for each layout, (a) the whole repository under ws/src/ and (b) only the three
#      package folders under ws/src/: colcon build; from another working directory, with
#      install/setup.bash sourced, the installed pifdi-case1 and pifdi-fault-isolator, and
#      a probe that the packages find their config in install/<pkg>/share/<pkg>/config;
#      then colcon test and colcon test-result, which must count more than zero tests, all
#      passed, none skipped;
#   3. (a) again with colcon build --merge-install and with --symlink-install (skipped
#      with --no-symlink).
# Prints a summary; exits non-zero when any step fails.
#
#   --no-symlink      skip the --merge-install and --symlink-install builds
#   --keep            keep the work directory (printed at the end)
#   WORK=/path        work directory (default: a new temporary one)
#   COLCON_VENV=/path use (and create when missing) this venv instead of WORK/venv
#   PYTHON=...        interpreter that creates the venv (default: python3)
set -uo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
symlink=1
keep=0
for a in "$@"; do
  case "$a" in
    --no-symlink) symlink=0 ;;
    --keep) keep=1 ;;
    -h|--help) sed -n '2,/^set -uo/p' "${BASH_SOURCE[0]}" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "check_colcon: unknown argument $a" >&2; exit 2 ;;
  esac
done
py="${PYTHON:-python3}"
work="${WORK:-$(mktemp -d "${TMPDIR:-/tmp}/pifdi-colcon.XXXXXX")}"
mkdir -p "$work"
work="$(cd "$work" && pwd)"
venv="${COLCON_VENV:-$work/venv}"
elsewhere="$work/elsewhere"          # the working directory the executables run from
mkdir -p "$elsewhere"

say() { printf '[check_colcon] %s\n' "$*" >&2; }
summary=()
failures=0
record() {  # record STATUS TEXT
  summary+=("$1  $2")
  if [ "$1" != "ok" ]; then failures=$((failures + 1)); fi
}
finish() {
  echo
  echo "== check_colcon summary"
  for line in "${summary[@]}"; do echo "  $line"; done
  if [ "$keep" = 1 ] || [ -n "${WORK:-}" ]; then
    echo "  (work directory kept: $work)"
  else
    rm -rf "$work"
  fi
  if [ "$failures" -ne 0 ]; then
    echo "check_colcon: FAILED ($failures failed step(s))"
    exit 1
  fi
  echo "check_colcon: all passed"
  exit 0
}

# A clean environment: nothing of another ROS prefix or venv may leak in (the ROS wheels'
# bootstrapper keeps an inherited LD_LIBRARY_PATH when its guard variable is set).
unset AMENT_PREFIX_PATH CMAKE_PREFIX_PATH COLCON_PREFIX_PATH PYTHONPATH LD_LIBRARY_PATH \
  _ROS_WHEELS_BOOTSTRAP_COMPLETE VIRTUAL_ENV PYTHONHOME PIFDI_CONFIG_DIR PIFDI_SIM_CONFIG_DIR \
  ROS_DISTRO ROS_VERSION ROS_PYTHON_VERSION
export PATH="$venv/bin:$PATH"
export MPLBACKEND=Agg
# keep DDS traffic of the tests on this machine, in a domain of its own
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 110 ))}"

# ------------------------------------------------------------------ 1. the venv
log="$work/pip.log"
pip() { "$venv/bin/python" -m pip "$@" >>"$log" 2>&1; }
setup_venv() {
  if [ ! -x "$venv/bin/python" ]; then
    say "creating the venv $venv"
    "$py" -m venv "$venv" || return 1
    pip install -q --upgrade pip || return 1
  fi
  say "installing the ROS 2 wheels, the rosidl build wheels and colcon (log: $log)"
  "$venv/bin/python" - "$repo/src/pifdi_msgs/pyproject.toml" >"$work/build-requirements.txt" <<'EOF' || return 1
import re, sys
text = open(sys.argv[1]).read()
try:
    import tomllib
    reqs = tomllib.loads(text)["build-system"]["requires"]
except ImportError:  # Python 3.10
    block = re.search(r"^\[build-system\]\s*requires\s*=\s*\[(.*?)^\]", text, re.S | re.M).group(1)
    reqs = re.findall(r'"([^"]+)"', block)
# scikit-build-core is pip's build backend only; colcon drives cmake itself
print("\n".join(r for r in reqs if not r.startswith("scikit-build-core")))
EOF
  pip install -q -r "$repo/requirements-test.txt" -r "$work/build-requirements.txt" \
    "colcon-common-extensions==0.3.0" "setuptools==68.1.2" || { tail -n 30 "$log" >&2; return 1; }
  # the venv must not hold a pifdi package of its own (e.g. a pip-installed pifdi_msgs)
  if ls "$venv"/share/ament_index/resource_index/packages/pifdi_* >/dev/null 2>&1; then
    say "the venv holds a pifdi package: $(ls "$venv"/share/ament_index/resource_index/packages/pifdi_*)"
    return 1
  fi
}
if setup_venv; then
  record ok "venv $("$venv/bin/python" --version 2>&1): ROS 2 wheels + $(grep -c . "$work/build-requirements.txt") rosidl build wheels + colcon $("$venv/bin/python" -m pip show colcon-core 2>/dev/null | sed -n 's/^Version: //p')"
else
  record FAIL "venv setup (see $log)"
  finish
fi
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"

# ------------------------------------------------------------------ 2. workspaces
copy_repo() {  # copy_repo DEST: the repository's files (tracked and untracked, not ignored)
  mkdir -p "$1"
  if git -C "$repo" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    (cd "$repo" && git ls-files -z --cached --others --exclude-standard |
       while IFS= read -r -d '' f; do [ -e "$f" ] || [ -L "$f" ] && printf '%s\0' "$f"; done |
       tar -cf - --null --no-recursion -T -) | tar -xf - -C "$1"
  else
    tar -C "$repo" -cf - --exclude=.git --exclude='.venv*' --exclude=build --exclude=install \
      --exclude=log --exclude=out --exclude='*.egg-info' --exclude=__pycache__ . | tar -xf - -C "$1"
  fi
}

# install/setup.bash needs bash and unset variables; source it in a subshell
in_ws() {  # in_ws WS CMD...: run CMD from $elsewhere with WS/install/setup.bash sourced
  local ws="$1"; shift
  (set +u; source "$ws/install/setup.bash" && cd "$elsewhere" && "$@")
}

probe_config() {  # probe_config WS MODE: the packages find their config where they should
  local ws="$1" mode="$2"
  in_ws "$ws" python - "$ws" "$mode" <<'EOF'
import sys
from pathlib import Path
ws, mode = Path(sys.argv[1]), sys.argv[2]
import pifdi_estimators.params as ep
import pifdi_sim.config_paths as sp
from pifdi_sim.experiments.scenario import resolve_scenario_path
est, sim, case1 = ep.config_dir(), sp.sim_config_dir(), resolve_scenario_path("case1")
print(f"pifdi_estimators config: {est}\npifdi_sim config: {sim}\nscenario case1: {case1}")
if mode == "symlink":   # the module resolves into the workspace's source folder
    want_est = ws / "src" / "pifdi" / "src" / "pifdi_estimators" / "config"
    want_sim = ws / "src" / "pifdi" / "src" / "pifdi_sim" / "config"
elif mode == "merged":  # the merged install's share directories
    want_est = ws / "install" / "share" / "pifdi_estimators" / "config"
    want_sim = ws / "install" / "share" / "pifdi_sim" / "config"
else:                   # the isolated install's share directories
    want_est = ws / "install" / "pifdi_estimators" / "share" / "pifdi_estimators" / "config"
    want_sim = ws / "install" / "pifdi_sim" / "share" / "pifdi_sim" / "config"
ok = est.resolve() == want_est.resolve() and sim.resolve() == want_sim.resolve()
ok = ok and case1.parent.resolve() == (want_sim / "scenarios").resolve()
for f in ("airframe.yaml", "fdi.yaml", "geometries.yaml", "presets/robust.yaml"):
    ok = ok and (want_est / f).is_file()
for f in ("sim.yaml", "scenarios/case1.yaml", "scenarios/case2.yaml"):
    ok = ok and (want_sim / f).is_file()
ok = ok and not (want_est / "scenarios").exists() and not (want_est / "sim.yaml").exists()
if not ok:
    sys.exit(f"expected {want_est} and {want_sim}")
EOF
}

test_counts() {  # test_counts WS: "pkg: N tests, F failed, E errors, S skipped" per package
  "$venv/bin/python" - "$1" <<'EOF'
import sys, xml.etree.ElementTree as ET
from pathlib import Path
ws = Path(sys.argv[1])
total = bad = 0
for pkg in ("pifdi_estimators", "pifdi_sim"):
    x = ws / "build" / pkg / "pytest.xml"
    if not x.is_file():
        print(f"{pkg}: no pytest results")
        bad += 1
        continue
    root = ET.parse(x).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    n = sum(int(s.get("tests", 0)) for s in suites)
    f = sum(int(s.get("failures", 0)) for s in suites)
    e = sum(int(s.get("errors", 0)) for s in suites)
    s_ = sum(int(s.get("skipped", 0)) for s in suites)
    total += n; bad += f + e + s_
    print(f"{pkg}: {n} tests, {f} failed, {e} errors, {s_} skipped")
sys.exit(0 if total > 0 and bad == 0 else 1)
EOF
}

check_layout() {  # check_layout ID NAME WS MODE(isolated|merged|symlink)
  local id="$1" name="$2" ws="$3" mode="$4" blog="$work/$1-build.log"
  local flags=() tflags=() prefix_est="install/pifdi_estimators" prefix_sim="install/pifdi_sim"
  local installed='pifdi_estimators|pifdi_sim|pifdi_msgs'
  [ "$mode" = symlink ] && flags=(--symlink-install)
  if [ "$mode" = merged ]; then
    flags=(--merge-install); tflags=(--merge-install)
    prefix_est=install prefix_sim=install installed='bin|include|lib|share'
  fi
  say "[$name] colcon build ${flags[*]} in $ws"
  if ! (cd "$ws" && colcon build "${flags[@]}" \
          --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=ON) >"$blog" 2>&1; then
    tail -n 40 "$blog" >&2
    record FAIL "[$name] colcon build ${flags[*]} (log: $blog)"
    return
  fi
  record ok "[$name] colcon build ${flags[*]}: $(grep -c '^Finished <<<' "$blog") packages"
  # nothing but the workspace's own folders, no data taken from outside the packages
  local stray
  stray="$(cd "$ws" && ls -A | grep -vxE 'src|build|install|log' | tr '\n' ' ')"
  stray+="$(cd "$ws/install" && ls -A | grep -vxE "$installed"'|COLCON_IGNORE|\.colcon_install_layout|(local_)?setup\.[a-z0-9]+|_local_setup_util_[a-z0-9]+\.py' | tr '\n' ' ')"
  if [ -n "$stray" ]; then record FAIL "[$name] stray files in the workspace: $stray"; fi

  local lib_sim="$ws/$prefix_sim/lib/pifdi_sim" lib_est="$ws/$prefix_est/lib/pifdi_estimators"
  local out="$work/$id-run.log"
  if probe_config "$ws" "$mode" >"$out" 2>&1; then
    record ok "[$name] config found: $(sed -n 's/^pifdi_estimators config: //p' "$out" | sed "s|^$work/||"), $(sed -n 's/^pifdi_sim config: //p' "$out" | sed "s|^$work/||")"
  else
    cat "$out" >&2; record FAIL "[$name] config lookup (log: $out)"
  fi
  if in_ws "$ws" "$lib_sim/pifdi-case1" --no-figures --quiet --duration 12 >"$out" 2>&1 &&
     grep -q "simulated 12.0 s" "$out" && grep -q "isolated motor" "$out"; then
    record ok "[$name] from cwd $elsewhere: $prefix_sim/lib/pifdi_sim/pifdi-case1 --no-figures --quiet --duration 12 ($(grep -E '^\| (detection latency|isolated motor)' "$out" | cut -d'|' -f2-3 | tr -s ' ' | sed 's/^ //; s/ | /: /; s/ *$//' | paste -sd',' | sed 's/,/, /g'))"
  else
    tail -n 20 "$out" >&2; record FAIL "[$name] pifdi-case1 (log: $out)"
  fi
  if in_ws "$ws" "$lib_est/pifdi-fault-isolator" --help >"$out" 2>&1 && grep -q "publishes  /fault_status" "$out"; then
    record ok "[$name] from cwd $elsewhere: $prefix_est/lib/pifdi_estimators/pifdi-fault-isolator --help"
  else
    tail -n 20 "$out" >&2; record FAIL "[$name] pifdi-fault-isolator --help (log: $out)"
  fi
  # an installed preset, the way a ROS user passes it (--params-file from share/)
  local robust="$ws/$prefix_est/share/pifdi_estimators/config/presets/robust.yaml"
  if in_ws "$ws" "$lib_est/pifdi-fault-isolator" --help --ros-args --params-file "$robust" >"$out" 2>&1 &&
     grep -q "threshold_mode = 'airspeed_schedule'" "$out"; then
    record ok "[$name] pifdi-fault-isolator --help --ros-args --params-file <share>/config/presets/robust.yaml"
  else
    tail -n 20 "$out" >&2; record FAIL "[$name] pifdi-fault-isolator with the installed robust preset (log: $out)"
  fi

  say "[$name] colcon test"
  local tlog="$work/$id-test.log"
  (cd "$ws" && colcon test "${tflags[@]}" &&
     colcon test-result --verbose) >"$tlog" 2>&1
  local rc=$?
  local counts
  counts="$(test_counts "$ws")"
  local crc=$?
  local summ
  summ="$(grep -E '^Summary:' "$tlog" | tail -n 1)"
  if [ "$rc" -eq 0 ] && [ "$crc" -eq 0 ]; then
    record ok "[$name] colcon test: ${summ:-no summary}; $(echo "$counts" | paste -sd';' | sed 's/;/; /g')"
  else
    tail -n 40 "$tlog" >&2
    record FAIL "[$name] colcon test (exit $rc): ${summ:-no summary}; $(echo "$counts" | paste -sd';' | sed 's/;/; /g') (log: $tlog)"
  fi
}

say "work directory: $work"
ws_a="$work/ws_a"
copy_repo "$ws_a/src/pifdi"
check_layout a "a: repository in src/" "$ws_a" isolated

ws_b="$work/ws_b"
mkdir -p "$ws_b/src"
cp -a "$ws_a/src/pifdi/src/pifdi_estimators" "$ws_a/src/pifdi/src/pifdi_sim" "$ws_a/src/pifdi/src/pifdi_msgs" "$ws_b/src/"
# the package folders stand alone: no symlink in them points outside
outside="$(cd "$ws_b/src" && find . -type l | while read -r l; do
  t="$(readlink -f "$l")"; case "$t" in "$ws_b/src/"*) ;; *) echo "$l";; esac; done)"
if [ -n "$outside" ]; then record FAIL "[b] symlinks out of the package folders: $outside"; fi
check_layout b "b: package folders in src/" "$ws_b" isolated

if [ "$symlink" = 1 ]; then
  ws_c="$work/ws_c"
  copy_repo "$ws_c/src/pifdi"
  check_layout c "a, --merge-install" "$ws_c" merged
  ws_d="$work/ws_d"
  copy_repo "$ws_d/src/pifdi"
  check_layout d "a, --symlink-install" "$ws_d" symlink
fi
finish
