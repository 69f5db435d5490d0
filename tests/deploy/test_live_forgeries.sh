#!/usr/bin/env bash
# The forgery drills live: deploy/drill.toml under tether-supervisor on a private port (sealed
# with the suite's key), then tether-fault --live with forged-command-next (a copied command
# with the servo's next seq, plain LCM) and a 20,000 msg/s flood of wrong-key commands from a
# process of its own (`tether-fault flood`, beside the bad-mac-flood-live scenario: the lockstep
# drill's rate, counted in full live since the direct transport, see docs/safety.md),
# then a recording of those drills (tether-logger's own files) replayed onto the same live bus
# with lcm-logplayer during the logplayer-replay scenario. Passes only if every scenario passes
# (no forged command applied, judged from the follower's own states; the loop ACTIVE through
# the flood; every replayed message refused) and the supervisor stops clean. The bus key is
# rotated during the first drill and the old id retired during the replay, without stopping
# anything: every service must report the reload and the drills must still pass.
#   tests/deploy/test_live_forgeries.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
url="udpm://239.255.76.67:$port?ttl=0"
dir=$(mktemp -d /tmp/tether-live-forgeries.XXXXXX)
export TETHER_BUS_KEY=$dir/bus.key  # this test's own key file: it rotates it
"$build/bin/tether-keys" generate "$TETHER_BUS_KEY" >/dev/null
"$build/bin/tether-supervisor" run "$src/deploy/drill.toml" --build-dir "$build" --lcm-url "$url" \
  --key-file "$TETHER_BUS_KEY" --log-dir "$dir/logs" --socket "$dir/ctl.sock" --quiet >"$dir/supervisor.out" 2>&1 &
sup=$!
failed=0
source "$src/tests/deploy/live_drill.sh"
run() { live_drill "live forgeries" "$1" "$2"; }  # scenario file, name
( sleep 3; "$build/bin/tether-keys" rotate "$TETHER_BUS_KEY" >/dev/null ) &
rotation=$!
run "$src/deploy/faults/forged-command-next.toml" forged-command-next
wait $rotation
# The flood from a process of its own, 2.5 s into a scenario that only watches.
( sleep 3.5; "$build/bin/tether-fault" flood --lcm-url "$url" --rate 20000 --seconds 1 --seal wrong_key ) &
flooder=$!
run "$src/tests/deploy/bad-mac-flood-live.toml" bad-mac-flood-live
wait $flooder
for svc in follower-sim authority mapper servo device-sim logger; do
  if ! grep -q "bus keys reloaded: sealing with key id 2" "$dir/logs/$svc.log" 2>/dev/null; then
    echo "live forgeries: $svc did not pick up the rotated key" >&2
    failed=1
  fi
done
echo "live forgeries: key rotated to id 2 while the loop ran"
# The recording so far (the two drills' episodes), replayed from 2 s into the next scenario.
recording=$(find "$dir/logs" -name "*.lcmlog" -size +100k -printf "%s %p\n" 2>/dev/null | sort -n | tail -1 | cut -d" " -f2)
if [ -z "$recording" ]; then
  echo "live forgeries: tether-logger recorded nothing in $dir/logs" >&2
  failed=1
else
  ( sleep 3; timeout -s INT 3 lcm-logplayer --lcm-url="$url" "$recording" >/dev/null 2>&1 ) &
  player=$!
  ( sleep 1; "$build/bin/tether-keys" retire "$TETHER_BUS_KEY" 1 >/dev/null ) &
  retirement=$!
  run "$src/tests/deploy/logplayer-replay.toml" logplayer-replay
  wait $player $retirement
fi
kill -INT $sup
wait $sup
stopped=$?
if [ $failed -ne 0 ] || [ $stopped -ne 0 ]; then
  echo "live forgeries: failed=$failed, supervisor exit $stopped; logs in $dir" >&2
  exit 1
fi
rm -rf "$dir"
echo "live forgeries: PASS"
