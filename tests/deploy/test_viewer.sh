#!/usr/bin/env bash
# tether-viewer under Xvfb, both ways it runs:
#   1. playing back the replay fixture's episode: the robot is drawn (MuJoCo's segmentation
#      render counts its pixels) and so is the status overlay (light text on the black sky);
#   2. live, under deploy/viewer.toml on a private port, driven by a synthetic input script as
#      a person would drive it: ACK, hold the clutch, drag, arrow key, let go. The follower's TCP
#      must have moved and authority must end in HOLD (clutch released), with the overlay drawn.
#   tests/deploy/test_viewer.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
command -v xvfb-run >/dev/null || { echo "no xvfb-run (package xvfb)"; exit 77; }
dir=$(mktemp -d /tmp/tether-viewer.XXXXXX)
fail() { echo "viewer: $1; files in $dir" >&2; exit 1; }
overlay() { convert "$1" -crop 380x230+0+0 -colorspace Gray -format "%[fx:mean]" info:; }

xvfb-run -a -s "-screen 0 1280x1024x24" "$build/tools/tether-viewer" --log "$src/tests/fixtures/replay/replay-arm7.lcmlog" \
  --exit-after 3 --screenshot "$dir/playback.png" >"$dir/playback.out" 2>&1 || fail "playback exited $?: $(tail -2 "$dir/playback.out")"
line=$(grep "tether-viewer:" "$dir/playback.out")
pixels=$(sed -n 's/.*robot pixels \([0-9]*\).*/\1/p' <<<"$line")
[ "${pixels:-0}" -ge 5000 ] || fail "playback: the robot is not drawn ($line)"
awk -v m="$(overlay "$dir/playback.png")" 'BEGIN { exit !(m > 0.03) }' || fail "playback: no status overlay"

cat >"$dir/drive.txt" <<'SCRIPT'
2.0 press ack
3.0 down clutch
3.5 drag 20 0
3.7 drag 20 0
3.9 drag 20 0
4.1 down forward
4.8 up forward
5.5 up clutch
SCRIPT
xvfb-run -a -s "-screen 0 1280x1024x24" "$build/services/supervisor/tether-supervisor" run "$src/deploy/viewer.toml" \
  --build-dir "$build" --lcm-url "udpm://239.255.76.67:$port?ttl=0" --log-dir "$dir/logs" --quiet \
  --var "viewer_args=--script $dir/drive.txt --exit-after 7 --screenshot $dir/live.png" >"$dir/live.out" 2>&1 \
  || fail "the live run exited $?"
line=$(grep -h "tether-viewer:" "$dir/logs/viewer.log")
moved=$(sed -n 's/.*tcp moved \([0-9.]*\) m.*/\1/p' <<<"$line")
state=$(sed -n 's/.*authority \([0-9]*\);.*/\1/p' <<<"$line")
pixels=$(sed -n 's/.*robot pixels \([0-9]*\).*/\1/p' <<<"$line")
awk -v m="${moved:-0}" 'BEGIN { exit !(m > 0.05) }' || fail "live: the TCP did not follow the drag ($line)"
[ "$state" = "1" ] || fail "live: authority is $state at the end, not HOLD ($line)"
[ "${pixels:-0}" -ge 5000 ] || fail "live: the robot is not drawn ($line)"
awk -v m="$(overlay "$dir/live.png")" 'BEGIN { exit !(m > 0.03) }' || fail "live: no status overlay"
mkdir -p "$build/test-artifacts" && cp "$dir/live.png" "$build/test-artifacts/viewer-live.png"
rm -rf "$dir"
echo "viewer: PASS (live: $line)"
