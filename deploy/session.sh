#!/usr/bin/env bash
# Starts the teleoperation loop as separate processes on one bus (config deploy/session.toml),
# records it with tether-logger, runs episodes with tether-episode, and stops everything
# (SIGTERM; the servo commands HOLD on its way out).
#   deploy/session.sh [--lcm-url URL] [--episodes N] [--seed S] [--robot arm7|arm6] [--no-cameras] [--log-dir DIR]
# (The per-service process supervisor arrives with its own issue; this is a plain launcher.)
set -uo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
build=${TETHER_BUILD_DIR:-$here/../build}
url=${TETHER_LCM_URL:-udpm://239.255.76.67:7670?ttl=0}
episodes=3 seed=1 robot=arm7 cameras=() logdir=$(mktemp -d /tmp/tether-session.XXXXXX)
while [ $# -gt 0 ]; do
  case "$1" in
    --lcm-url) url=$2; shift ;;
    --episodes) episodes=$2; shift ;;
    --seed) seed=$2; shift ;;
    --robot) robot=$2; shift ;;
    --no-cameras) cameras=(--no-cameras) ;;
    --log-dir) logdir=$2; shift ;;
    -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "session: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
mkdir -p "$logdir"
pids=()
stop_all() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null; done
  wait 2>/dev/null
}
trap stop_all EXIT
config=${TETHER_SESSION_CONFIG:-$here/session.toml}
start() {  # name args...
  local name=$1; shift
  "$@" --lcm-url "$url" --config "$config" >"$logdir/$name.log" 2>&1 &
  pids+=($!)
  echo "session: started $name (pid $!), log $logdir/$name.log"
}
start logger "$build/services/logger/tether-logger" --out "$logdir/episodes"
start follower-sim "$build/services/follower_sim/tether-follower-sim" --robot "$robot" "${cameras[@]}"
start authority "$build/services/authority/tether-authority"
start mapper "$build/services/mapper/tether-mapper"
start servo "$build/services/servo/tether-servo" --robot "$robot"
start device-sim "$build/services/device_sim/tether-device-sim"
start feedback "$build/services/feedback/tether-feedback"
sleep 1
ok=0
for ((k = 0; k < episodes; k++)); do
  id=$(printf 'ep%06d' "$k")
  if "$build/tools/tether-episode" --lcm-url "$url" --seed $((seed + k)) --id "$id" --timeout 60 2>>"$logdir/episode.log"; then
    ok=$((ok + 1))
  fi
done
echo "session: $ok/$episodes episodes succeeded (process logs in $logdir, recorded episodes in $logdir/episodes)"
[ "$ok" -eq "$episodes" ]
