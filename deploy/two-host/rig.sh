#!/usr/bin/env bash
# The two-host rig (issue 23): three network namespaces and a time namespace per host.
#
#   <name>-op  [veth-op 10.231.0.1] ---- [lk-op 10.231.0.2]  <name>-link  [lk-rb 10.231.1.2] ---- [veth-rb 10.231.1.1]  <name>-robot
#
# The operator's and the robot's namespaces each route multicast (224.0.0.0/4) out of their veth;
# LCM sends with ttl=1. The kernel does not route multicast, so the only path between the hosts is
# tether-link in the middle namespace, which forwards every datagram through its impairments
# (tools/two_host/README.md). Each host's processes run under tether-timens with that host's
# CLOCK_MONOTONIC offset, so the hosts disagree about time by a known amount. Only
# namespace-local addresses exist: nothing reaches the machine's network.
#
#   rig.sh up   NAME PORT DIR [IMPAIRMENT]   build the namespaces, start tether-link (control socket DIR/link.sock)
#   rig.sh exec NAME operator|robot CMD...   run CMD on that host: its namespace, its clock, TETHER_HOST, TETHER_LCM_URL
#   rig.sh link NAME DIR COMMAND...          send one impairment command to the link ("both down", "to_robot loss=0.05")
#   rig.sh down NAME DIR                     stop every process in the namespaces and delete them (idempotent)
# Offsets: TETHER_OPERATOR_CLOCK_OFFSET (default 1000.3725 s), TETHER_ROBOT_CLOCK_OFFSET (default 0).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
build=${TETHER_BUILD_DIR:-$here/../../build}
op_offset=${TETHER_OPERATOR_CLOCK_OFFSET:-1000.3725}
robot_offset=${TETHER_ROBOT_CLOCK_OFFSET:-0}
group=239.255.76.67

die() { echo "two-host: $*" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] || die "needs root (network and time namespaces)"

cmd=${1:-}; shift || true
case "$cmd" in
  up)
    name=$1 port=$2 dir=$3 impair=${4:-}
    mkdir -p "$dir"
    "$0" down "$name" "$dir" 2>/dev/null || true
    for ns in op link robot; do ip netns add "$name-$ns"; ip -n "$name-$ns" link set lo up; done
    ip link add veth-op netns "$name-op" type veth peer name lk-op netns "$name-link"
    ip link add veth-rb netns "$name-robot" type veth peer name lk-rb netns "$name-link"
    ip -n "$name-op" addr add 10.231.0.1/24 dev veth-op
    ip -n "$name-link" addr add 10.231.0.2/24 dev lk-op
    ip -n "$name-robot" addr add 10.231.1.1/24 dev veth-rb
    ip -n "$name-link" addr add 10.231.1.2/24 dev lk-rb
    for pair in op:veth-op link:lk-op link:lk-rb robot:veth-rb; do
      ip -n "$name-${pair%%:*}" link set "${pair#*:}" up multicast on
    done
    ip -n "$name-op" route add 224.0.0.0/4 dev veth-op
    ip -n "$name-robot" route add 224.0.0.0/4 dev veth-rb
    # No default route anywhere: a packet for any other address has nowhere to go.
    ip netns exec "$name-link" "$build/bin/tether-link" --operator-if lk-op --robot-if lk-rb --group "$group" \
      --port "$port" --control "$dir/link.sock" --json "$dir/link.json" ${impair:+--impair "$impair"} \
      >"$dir/link.log" 2>&1 &
    echo $! >"$dir/link.pid"
    for _ in $(seq 50); do [ -S "$dir/link.sock" ] && break; sleep 0.1; done
    [ -S "$dir/link.sock" ] || die "tether-link did not start: $(cat "$dir/link.log")"
    echo "udpm://$group:$port?ttl=1" >"$dir/lcm-url"
    ;;
  exec)
    name=$1 host=$2; shift 2
    case "$host" in
      operator) ns=$name-op offset=$op_offset ;;
      robot) ns=$name-robot offset=$robot_offset ;;
      *) die "host '$host': operator or robot" ;;
    esac
    url=${TETHER_RIG_LCM_URL:?set TETHER_RIG_LCM_URL (rig.sh up wrote it to DIR/lcm-url)}
    exec ip netns exec "$ns" env TETHER_HOST="$host" TETHER_LCM_URL="$url" \
      "$build/bin/tether-timens" --monotonic "$offset" -- "$@"
    ;;
  link)
    name=$1 dir=$2; shift 2
    exec "$build/bin/tether-link" --control "$dir/link.sock" --send "$*"
    ;;
  down)
    name=$1 dir=${2:-}
    if [ -n "$dir" ] && [ -f "$dir/link.pid" ]; then
      kill -TERM "$(cat "$dir/link.pid")" 2>/dev/null || true
      for _ in $(seq 20); do kill -0 "$(cat "$dir/link.pid")" 2>/dev/null || break; sleep 0.1; done
      rm -f "$dir/link.pid"
    fi
    for ns in op link robot; do
      ip netns pids "$name-$ns" 2>/dev/null | xargs -r kill -TERM 2>/dev/null || true
    done
    sleep 0.3
    for ns in op link robot; do
      ip netns pids "$name-$ns" 2>/dev/null | xargs -r kill -KILL 2>/dev/null || true
      ip netns del "$name-$ns" 2>/dev/null || true
    done
    ;;
  *) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 2 ;;
esac
