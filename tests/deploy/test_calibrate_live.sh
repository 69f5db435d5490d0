#!/usr/bin/env bash
# tether-calibrate as a process: deploy/calibrate-live.toml under tether-supervisor on a private
# port, with the rehearsal sped up (shorter moves and holds) and two runs: initial, then after a
# device-sim restart that tether-calibrate asks the supervisor for. Passes when the record is
# written with the truth, the mapper adopted it, and the known-axis step test passed.
#   tests/deploy/test_calibrate_live.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
url="udpm://239.255.76.67:$port?ttl=0"
dir=$(mktemp -d /tmp/tether-calibrate-live.XXXXXX)
sed -e 's/^repeats = .*/repeats = ["initial", "restart"]/' \
    -e 's/^convention = "correct".*/convention = "correct"\nmove_s = 0.4\nhold_s = 0.7/' \
    "$src/deploy/calibrate.toml" >"$dir/calibrate.toml"
"$build/bin/tether-supervisor" run "$src/deploy/calibrate-live.toml" --build-dir "$build" --lcm-url "$url" \
  --log-dir "$dir/logs" --quiet --var config="$dir/calibrate.toml" --var out="$dir/out" >"$dir/supervisor.out" 2>&1
rc=$?
fail() {
  echo "live calibration: $1; logs in $dir" >&2
  tail -20 "$dir/logs/calibrate.log" >&2
  exit 1
}
[ $rc -eq 0 ] || fail "the supervisor exited $rc"
grep -q "device restart seen" "$dir/logs/calibrate.log" || fail "no device restart was seen"
grep -q "calibration epoch 1 (rehearsal, scripted_vr_right) in use" "$dir/logs/mapper.log" || fail "the mapper did not adopt epoch 1"
/usr/bin/python3 - "$dir/out" <<'PY' || fail "the record or the step test is wrong"
import json, math, sys
out = sys.argv[1]
rec = json.load(open(out + "/record.json"))
rep = json.load(open(out + "/report.json"))
p = rec["base_from_device"]["position_m"]
q = rec["base_from_device"]["orientation_wxyz"]
# The scripted stance: yaw +90 degrees, origin (0.45, 0, -0.85).
dp = math.dist(p, [0.45, 0.0, -0.85])
dq = 2 * math.degrees(math.acos(min(1.0, abs(q[0] * 0.7071068 + q[3] * 0.7071068))))
ok = rec["epoch"] == 1 and rec["method"] == "rehearsal" and dp < 0.001 and dq < 0.1 and rep["step_test"]["known_axis_ok"]
print(f"record epoch {rec['epoch']}: {dp*1e3:.2f} mm, {dq:.3f} deg from the truth; known-axis {rep['step_test']['known_axis_ok']}")
sys.exit(0 if ok else 1)
PY
rm -rf "$dir"
echo "live calibration: PASS"
