#!/usr/bin/env bash
# The authority drill live: deploy/drill.toml under tether-supervisor on a private port, then
# tether-fault --live against it. Passes only if the drill passes and the supervisor stops clean.
#   tests/deploy/test_live_drill.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
url="udpm://239.255.76.67:$port?ttl=0"
dir=$(mktemp -d /tmp/tether-live-drill.XXXXXX)
"$build/bin/tether-supervisor" run "$src/deploy/drill.toml" --build-dir "$build" --lcm-url "$url" \
  --log-dir "$dir/logs" --socket "$dir/ctl.sock" --quiet >"$dir/supervisor.out" 2>&1 &
sup=$!
"$build/bin/tether-fault" run "$src/deploy/faults/authority-drill.toml" --live --socket "$dir/ctl.sock" --lcm-url "$url" \
  --json "$dir/report.json" 2>"$dir/fault.err"
drill=$?
kill -INT $sup
wait $sup
stopped=$?
if [ $drill -ne 0 ] || [ $stopped -ne 0 ]; then
  echo "live drill: exit $drill, supervisor exit $stopped; logs in $dir" >&2
  tail -20 "$dir/fault.err" >&2
  exit 1
fi
grep -q '"pass": true' "$dir/report.json" || { echo "report says FAIL" >&2; exit 1; }
# Every injected fault is in the session's recorded log: 9 injections and 4 clears.
faults=$("$build/bin/tether-latency" "$dir/logs/episodes" --json 2>/dev/null |
  python3 -c 'import json, sys; print(json.load(sys.stdin)["channels"].get("TETHER_FAULT", {}).get("events", 0))')
[ "$faults" = 13 ] || { echo "expected 13 TETHER_FAULT events in the recorded log, found $faults; logs in $dir" >&2; exit 1; }
rm -rf "$dir"
echo "live drill: PASS"
