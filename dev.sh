#!/usr/bin/env bash
# hop_monitor developer entry point. Sets itself up from nothing (Python 3.11 + pip):
#   ./dev.sh demo [ARGS]   live node on synthetic telemetry, margins echoed
#   ./dev.sh test [ARGS]   the whole test suite (pytest ARGS)
#   ./dev.sh bench NAME    a benchmark from bench/
#   ./dev.sh run CMD...    any command inside the project venv
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
venv="${HOP_VENV:-$here/.venv}"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3

# DDS discovery never leaves this machine; each process gets its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 20 + $$ % 70 ))}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export MPLBACKEND=Agg
# ament_python installs executables in lib/<package> (setup.cfg script_dir)
export PATH="$venv/lib/hop_monitor:$venv/bin:$PATH"

setup() {
  local stamp="$venv/.hop_monitor_stamp"
  local want
  want="$(cat requirements/*.txt setup.py setup.cfg package.xml | sha256sum | cut -d' ' -f1)"
  if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then return; fi
  echo "[dev.sh] setting up $venv (first run takes a few minutes)" >&2
  [[ -x "$venv/bin/python" ]] || "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip >/dev/null
  "$venv/bin/python" -m pip install -q -c requirements/constraints.txt -r requirements/dev.txt
  "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
  echo "$want" > "$stamp"
}

cmd="${1:-help}"; shift || true
case "$cmd" in
  demo)  setup; exec hop-monitor demo "$@" ;;
  test)  setup; exec "$venv/bin/python" -m pytest "$@" ;;
  bench) setup; name="${1:?usage: ./dev.sh bench NAME}"; shift; exec "$venv/bin/python" "bench/${name%.py}.py" "$@" ;;
  run)   setup; exec "$@" ;;
  setup) setup ;;
  *) sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; [[ "$cmd" == help ]] ;;
esac
