#!/usr/bin/env bash
# The clock exchange between two real hosts of the rig (deploy/two-host/rig.sh): the operator's
# CLOCK_MONOTONIC is the robot's + 1000.3725 s, the link adds 5 ms +- 2 ms each way. Every valid
# estimate's uncertainty must contain the true offset, over >= 1000 exchanges; the error figure
# itself is the benchmark's (tools/bench/two_host_clock.py), not this test's.
#   tests/deploy/test_two_host_clock.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root (namespaces)"; exit 77; }
rig=$src/deploy/two-host/rig.sh
name=tc$port
dir=$build/test-artifacts/two-host-clock
rm -rf "$dir"; mkdir -p "$dir"
export TETHER_BUILD_DIR=$build
trap '"$rig" down "$name" "$dir"' EXIT
"$rig" up "$name" "$port" "$dir" "delay_ms=5 jitter_ms=2" || exit 1
export TETHER_RIG_LCM_URL=$(cat "$dir/lcm-url")
"$rig" exec "$name" robot "$build/bin/tether-clock" --role reference --record "$dir/estimates.jsonl" 2>"$dir/reference.log" &
"$rig" exec "$name" operator "$build/bin/tether-clock" --role responder 2>"$dir/responder.log" &
seconds=${TETHER_TWO_HOST_SECONDS:-24}
for ((i = 0; i < seconds; i += 4)); do sleep 4; echo "two-host clock: ${i}+4 / $seconds s, $(wc -l <"$dir/estimates.jsonl" 2>/dev/null || echo 0) lines recorded"; done
"$rig" down "$name" "$dir"
trap - EXIT
python3 - "$dir/estimates.jsonl" "$dir/link.json" <<'PY'
import json, sys
truth = 1000.3725e6  # us: the operator's time namespace offset minus the robot's (0)
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
valid = [r for r in rows if "exchange" not in r and r["valid"] and r["remote_host"] == "operator"]
link = json.load(open(sys.argv[2]))
if not valid:
    print("FAIL: no valid estimate of the operator's clock (%d rows)" % len(rows)); sys.exit(1)
exchanges = max(r["exchanges"] for r in valid)
outside = [r for r in valid if abs(r["offset_us"] - truth) > r["uncertainty_us"]]
worst = max(abs(r["offset_us"] - truth) for r in valid)
print("two-host clock: %d valid estimates, up to %d exchanges in the window, worst error %.1f us, uncertainty %.0f-%.0f us, "
      "link to_robot %d in / %d out" % (len(valid), exchanges, worst, min(r["uncertainty_us"] for r in valid),
      max(r["uncertainty_us"] for r in valid), link["to_robot"]["in"], link["to_robot"]["out"]))
if outside:
    r = outside[0]
    print("FAIL: %d estimates whose uncertainty misses the truth, e.g. offset %.1f us from it, +- %.1f" %
          (len(outside), r["offset_us"] - truth, r["uncertainty_us"])); sys.exit(1)
if exchanges < 1000:
    print("FAIL: only %d exchanges in the window (>= 1000 needed)" % exchanges); sys.exit(1)
if link["to_robot"]["in"] < 1000:
    print("FAIL: the link forwarded too little (%s)" % link["to_robot"]); sys.exit(1)
print("two-host clock: PASS")
PY
