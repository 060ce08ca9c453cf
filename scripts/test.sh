#!/usr/bin/env bash
# Set up the environment (first run) and run the whole test suite.
# Usage: scripts/test.sh [pytest args...]
#   scripts/test.sh -m "not rig"   the unit tier alone, over every core (pytest-xdist; give
#                                  -n N for N processes, -n 0 for one)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/scripts/bootstrap.sh"
# shellcheck source=env.sh
. "$here/scripts/env.sh"
cd "$here"
# The unit tier starts no ROS process, so its tests run side by side; the rig tier runs in
# one process (its tests time 100 Hz loops, and the run's domain guard is one).
unit=0 workers=0 prev=""
for arg in "$@"; do
  case "$arg" in
    -n|-n*|--numprocesses*|-pno:xdist) workers=1 ;;
  esac
  [ "$prev" = "-p" ] && [ "$arg" = "no:xdist" ] && workers=1
  [ "$prev" = "-m" ] && [ "$(echo "$arg" | tr -s ' ')" = "not rig" ] && unit=1
  [ "$(echo "$arg" | tr -s ' ')" = "-m=not rig" ] && unit=1
  prev="$arg"
done
if [ "$unit" = 1 ] && [ "$workers" = 0 ]; then
  set -- -n auto "$@"
fi
exec python -m pytest -q "$@"
