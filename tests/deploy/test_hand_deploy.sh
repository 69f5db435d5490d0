#!/usr/bin/env bash
# deploy/hand.toml as real processes on a private port: device-sim's tracked hand, the watchdog,
# tether-retarget and the logger, then the report job reads the recorded log. The report must
# show the hand tracked most of the time, the occluded index held, the lost hand held, no
# joint-limit violation and no self-collision; the retarget log must name each hold.
#   tests/deploy/test_hand_deploy.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
dir=$(mktemp -d /tmp/tether-hand.XXXXXX)
fail() { echo "hand deploy: $1; files in $dir" >&2; exit 1; }
"$build/bin/tether-supervisor" run "$src/deploy/hand.toml" --build-dir "$build" \
  --lcm-url "udpm://239.255.76.67:$port?ttl=0" --log-dir "$dir/logs" --quiet >"$dir/run.out" 2>&1 || fail "the run exited $?"
report="$dir/logs/report.log"
cat "$report"
holds=$(grep "^holds:" "$report") || fail "no report"
count() { sed -n "s/.* $1 \([0-9]*\).*/\1/p" <<<"$holds"; }
[ "$(count tracking)" -ge 800 ] || fail "tracked only $(count tracking) frames ($holds)"
[ "$(count fingers)" -ge 20 ] || fail "the occluded index was not held ($holds)"
[ "$(count lost)" -ge 20 ] || fail "the lost hand was not held ($holds)"
grep -q "joint-limit violations 0," "$report" || fail "joint-limit violations"
self=$(sed -n 's/.*nearest self distance \(-\?[0-9.]*\) mm.*/\1/p' "$report")
awk -v d="$self" 'BEGIN { exit !(d >= 0) }' || fail "self-collision (nearest $self mm)"
for line in "holding occluded fingers (index)" "holding: hand not tracked" "tracking"; do
  grep -qF "$line" "$dir/logs/retarget.log" || fail "the retarget log does not say '$line'"
done
rm -rf "$dir"
echo "hand deploy: ok"
