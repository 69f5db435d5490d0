#!/usr/bin/env bash
# The authority drill across two hosts (deploy/two-host): the robot's half of the loop under one
# supervisor in the rig's robot namespace, the device, status line and clock responder under
# another in the operator's, 1000.3725 s apart in CLOCK_MONOTONIC, joined only by tether-link
# (5 ms +- 2 ms each way). tether-fault runs on the robot's host; it plays the shipped authority
# drill, then the two-host scenarios of deploy/two-host/faults (partition, a slow lossy link), and
# with the operator's host restarted without its clock responder, no-clock; and with the
# operator's host on a clock that steps 250 ms under its running supervisor, clock-step.
# Passes only if every scenario passes and both supervisors stop clean; the rig is torn down
# whatever happens.
#   tests/deploy/test_two_host_drill.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root (namespaces)"; exit 77; }
rig=$src/deploy/two-host/rig.sh
name=td$port
dir=$build/test-artifacts/two-host-drill
rm -rf "$dir"; mkdir -p "$dir"
export TETHER_BUILD_DIR=$build
cleanup() {
  [ -n "${robot_sup:-}" ] && kill -INT "$robot_sup" 2>/dev/null
  [ -n "${op_sup:-}" ] && kill -INT "$op_sup" 2>/dev/null
  wait 2>/dev/null
  "$rig" down "$name" "$dir"
}
trap cleanup EXIT
"$rig" up "$name" "$port" "$dir" "delay_ms=5 jitter_ms=2" || exit 1
export TETHER_RIG_LCM_URL=$(cat "$dir/lcm-url") TETHER_LINK_CONTROL=$dir/link.sock
url=$TETHER_RIG_LCM_URL
"$rig" exec "$name" robot "$build/bin/tether-supervisor" run "$src/deploy/two-host/robot-drill.toml" --build-dir "$build" \
  --lcm-url "$url" --log-dir "$dir/robot" --socket "$dir/robot.sock" --quiet >"$dir/robot-supervisor.out" 2>&1 &
robot_sup=$!
failed=0
# One scenario, run by tether-fault on the robot's host against the operator supervisor's socket.
scenario() {  # FILE SOCKET
  local n
  n=$(basename "$1" .toml)
  echo "two-host drill: $n"
  "$rig" exec "$name" robot "$build/bin/tether-fault" run "$1" --live --socket "$2" --lcm-url "$url" \
    --json "$dir/$n.json" >"$dir/$n.out" 2>"$dir/$n.err"
  local rc=$?
  tail -1 "$dir/$n.out"
  if [ $rc -ne 0 ] || ! grep -q '"pass": true' "$dir/$n.json"; then
    failed=1
    grep -E "FAIL" "$dir/$n.out" | head -10
  fi
}
# Another operator's host: its supervisor under FILE, in the background (op_sup).
operator_host() {  # NAME FILE [ARGS...]
  local n=$1 file=$2
  shift 2
  "$rig" exec "$name" operator "$build/bin/tether-supervisor" run "$file" --build-dir "$build" --lcm-url "$url" \
    --log-dir "$dir/$n" --socket "$dir/$n.sock" --quiet "$@" >"$dir/$n-supervisor.out" 2>&1 &
  op_sup=$!
}
operator_host operator "$src/deploy/two-host/operator-drill.toml"
# The drill restarts device-sim, which the operator's supervisor runs: tether-fault talks to that one.
for f in "$src/deploy/faults/authority-drill.toml" "$src/deploy/two-host/faults/partition.toml" \
  "$src/deploy/two-host/faults/delay-loss.toml"; do
  scenario "$f" "$dir/operator.sock"
done
kill -INT "$op_sup"; wait "$op_sup"; op_rc=$?
# An operator's host that never answers the clock exchange: its device straight onto TETHER_DEVICE.
operator_host operator-no-clock "$src/deploy/two-host/operator-no-clock.toml"
sleep 3  # the robot's clock estimate of the old operator host goes stale (2 s) first
scenario "$src/deploy/two-host/faults/no-clock.toml" "$dir/operator-no-clock.sock"
kill -INT "$op_sup"; wait "$op_sup"; op2_rc=$?
# The operator's host's clock steps under its running supervisor: its responder and device read
# their offset from a file when they start, and the file moves 250 ms before tether-fault restarts them.
clock_file=$dir/operator-clock
echo "${TETHER_OPERATOR_CLOCK_OFFSET:-1000.3725}" >"$clock_file"
operator_host operator-clock-step "$src/deploy/two-host/operator-clock-step.toml" --var "clock_file=$clock_file"
sleep 3  # the old responder's estimate goes stale, the new one is measured
python3 -c "import sys; print(float(sys.argv[1]) + 0.25)" "${TETHER_OPERATOR_CLOCK_OFFSET:-1000.3725}" >"$clock_file"
scenario "$src/deploy/two-host/faults/clock-step.toml" "$dir/operator-clock-step.sock"
kill -INT "$op_sup"; wait "$op_sup"; op3_rc=$?
[ $op3_rc -eq 0 ] || { echo "the clock-step operator supervisor exited $op3_rc"; failed=1; }
kill -INT "$robot_sup"; wait "$robot_sup"; robot_rc=$?
robot_sup= op_sup=
[ $op2_rc -eq 0 ] || { echo "the no-clock operator supervisor exited $op2_rc"; failed=1; }
[ $robot_rc -eq 0 ] && [ $op_rc -eq 0 ] || { echo "supervisors exited $robot_rc (robot), $op_rc (operator)"; failed=1; }
if [ $failed -ne 0 ]; then
  echo "two-host drill: FAIL (logs in $dir)"
  exit 1
fi
echo "two-host drill: PASS"
