#!/usr/bin/env bash
# The impostor drills live: deploy/drill.toml under tether-supervisor on a private port, then
# tether-fault --live with the copied-lease, replay-onto-bus and constant-delay scenarios one
# after the other against the same running loop (each starts with an episode reset, so REVOKED).
# Passes only if every scenario passes (including "no position applied by the follower while
# REVOKED", judged from the follower's own state stream) and the supervisor stops clean.
#   tests/deploy/test_live_impostors.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
url="udpm://239.255.76.67:$port?ttl=0"
dir=$(mktemp -d /tmp/tether-live-impostors.XXXXXX)
"$build/bin/tether-supervisor" run "$src/deploy/drill.toml" --build-dir "$build" --lcm-url "$url" \
  --log-dir "$dir/logs" --socket "$dir/ctl.sock" --quiet >"$dir/supervisor.out" 2>&1 &
sup=$!
failed=0
source "$src/tests/deploy/live_drill.sh"
for scenario in forged-lease replay-onto-bus relay-constant-delay; do
  live_drill "live impostors" "$src/deploy/faults/$scenario.toml" "$scenario"
done
kill -INT $sup
wait $sup
stopped=$?
if [ $failed -ne 0 ] || [ $stopped -ne 0 ]; then
  echo "live impostors: failed=$failed, supervisor exit $stopped; logs in $dir" >&2
  exit 1
fi
rm -rf "$dir"
echo "live impostors: PASS"
