#!/usr/bin/env bash
# The simulated session as supervised processes: tether-supervisor runs deploy/sim-teleop.toml
# (seven services on one bus, recorded by tether-logger, then the episode job) and stops
# everything in reverse order when the episodes are done. This script only translates flags:
#   deploy/session.sh [--lcm-url URL] [--episodes N] [--seed S] [--robot arm7|arm6|FOLDER] [--no-cameras] [--log-dir DIR]
set -uo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
build=${TETHER_BUILD_DIR:-$here/../build}
url=${TETHER_LCM_URL:-udpm://239.255.76.67:7670?ttl=0}
args=() logdir=()
while [ $# -gt 0 ]; do
  case "$1" in
    --lcm-url) url=$2; shift ;;
    --episodes) args+=(--var "episodes=$2"); shift ;;
    --seed) args+=(--var "seed=$2"); shift ;;
    --robot) args+=(--var "robot=$2"); shift ;;
    --no-cameras) args+=(--var "cameras=--no-cameras") ;;
    --log-dir) logdir=(--log-dir "$2"); shift ;;
    -h|--help) sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "session: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
config=${TETHER_SESSION_CONFIG:-$here/session.toml}
. "$here/bus-key.sh"
exec "$build/bin/tether-supervisor" run "$here/sim-teleop.toml" --lcm-url "$url" --build-dir "$build" \
  --key-file "$TETHER_BUS_KEY" --var "config=$config" "${logdir[@]}" "${args[@]}"
