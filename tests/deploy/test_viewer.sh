#!/usr/bin/env bash
# tether-viewer under Xvfb, both ways it runs:
#   1. playing back the replay fixture's episode: the robot is drawn (MuJoCo's segmentation
#      render counts its pixels) and so is the status overlay (light text on the black sky);
#   2. live, under deploy/viewer.toml on a private port, driven by a synthetic input script as
#      a person would drive it: ACK, hold the clutch, drag, arrow key, let go. The follower's TCP
#      must have moved and authority must end in HOLD (clutch released), with the overlay drawn;
#   3. deploy/gamepad.toml with a recorded gamepad stream in place of a pad (no /dev/uinput
#      here): A, LB held, stick forward 1 s, LB let go, then the stream ends. The TCP must
#      have moved about 0.15 m and authority must end REVOKED (the pad was "unplugged").
#   tests/deploy/test_viewer.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
command -v xvfb-run >/dev/null || { echo "no xvfb-run (package xvfb)"; exit 77; }
dir=$(mktemp -d /tmp/tether-viewer.XXXXXX)
fail() { echo "viewer: $1; files in $dir" >&2; exit 1; }
overlay() { convert "$1" -crop 380x230+0+0 -colorspace Gray -format "%[fx:mean]" info:; }

xvfb-run -a -s "-screen 0 1280x1024x24" "$build/bin/tether-viewer" --log "$src/tests/fixtures/replay/replay-arm7.lcmlog" \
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
xvfb-run -a -s "-screen 0 1280x1024x24" "$build/bin/tether-supervisor" run "$src/deploy/viewer.toml" \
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
live_line=$line

/usr/bin/python3 - "$dir/pad.bin" <<'PY'
import struct, sys
ev = []
def e(t, ty, co, v): ev.append(struct.pack("qqHHi", 1000 + int(t), int(round((t - int(t)) * 1e6)), ty, co, v))
def f(t, ty, co, v): e(t, ty, co, v); e(t, 0, 0, 0)   # the event, then SYN_REPORT
EV_KEY, EV_ABS, BTN_SOUTH, BTN_TL, ABS_X, ABS_Y = 1, 3, 0x130, 0x136, 0, 1
e(0, 0, 0, 0)
f(2.5, EV_KEY, BTN_SOUTH, 1); f(2.6, EV_KEY, BTN_SOUTH, 0); f(3.0, EV_KEY, BTN_TL, 1)
for k in range(21): f(3.5 + 0.05 * k, EV_ABS, ABS_Y, -32700 if k % 2 else -32767)
f(4.5, EV_ABS, ABS_Y, 0); f(5.0, EV_KEY, BTN_TL, 0); f(6.0, EV_ABS, ABS_X, 10)
open(sys.argv[1], "wb").write(b"".join(ev))
PY
xvfb-run -a -s "-screen 0 1280x1024x24" "$build/bin/tether-supervisor" run "$src/deploy/gamepad.toml" \
  --build-dir "$build" --lcm-url "udpm://239.255.76.67:$port?ttl=0" --log-dir "$dir/pad-logs" --quiet \
  --var "evdev_source=--stream $dir/pad.bin" --var "viewer_args=--exit-after 7.5" >"$dir/pad.out" 2>&1 || fail "the gamepad run exited $?"
line=$(grep -h "tether-viewer:" "$dir/pad-logs/viewer.log")
moved=$(sed -n 's/.*tcp moved \([0-9.]*\) m.*/\1/p' <<<"$line")
state=$(sed -n 's/.*authority \([0-9]*\);.*/\1/p' <<<"$line")
awk -v m="${moved:-0}" 'BEGIN { exit !(m > 0.10 && m < 0.17) }' || fail "gamepad: the TCP moved ${moved:-?} m, not about 0.15 ($line)"
[ "$state" = "0" ] || fail "gamepad: authority is $state after the unplug, not REVOKED ($line)"
grep -q "unplugged" "$dir/pad-logs/device-evdev.log" || fail "gamepad: the end of the stream was not an unplug"
rm -rf "$dir"
echo "viewer: PASS (live: $live_line; gamepad: $line)"
