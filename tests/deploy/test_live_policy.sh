#!/usr/bin/env bash
# tether-policy as a process: deploy/evaluate.toml under tether-supervisor on a private port, with
# the ONNX fixture as the checkpoint (random weights: it will not succeed, and need not). Passes
# when the recorded episode shows the policy armed through the ACK of tether-episode --ack and
# led: frames with authority ACTIVE and the clutch engaged, from a device named "policy".
#   tests/deploy/test_live_policy.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
url="udpm://239.255.76.67:$port?ttl=0"
dir=$(mktemp -d /tmp/tether-live-policy.XXXXXX)
"$build/bin/tether-supervisor" run "$src/deploy/evaluate.toml" --build-dir "$build" --lcm-url "$url" \
  --log-dir "$dir/logs" --quiet --var checkpoint="$src/tests/fixtures/policy" --var episodes=1 \
  --var episode_timeout_s=6 >"$dir/supervisor.out" 2>&1
log=$(ls "$dir"/logs/episodes/*/ep*.lcmlog 2>/dev/null | head -1)
[ -n "$log" ] || { echo "no episode recorded; logs in $dir" >&2; tail -20 "$dir/supervisor.out" >&2; exit 1; }
engaged=$("$build/bin/tether-dataset" --card "$src/deploy/policy/pick-place-bc.toml" --dump "$log" | awk -F, 'NR > 1 && $2 == 1' | wc -l)
acks=$(grep -c "ACK 1/3 sent" "$dir/logs/episodes.log" 2>/dev/null || echo 0)
if [ "$engaged" -lt 40 ] || [ "$acks" -lt 1 ]; then
  echo "live policy: $engaged engaged frames (want >= 40, 2 s at 20 Hz), $acks grant ACKs; logs in $dir" >&2
  tail -20 "$dir/supervisor.out" >&2
  exit 1
fi
rm -rf "$dir"
echo "live policy: PASS ($engaged engaged frames after the ACK)"
