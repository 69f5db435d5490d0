#!/usr/bin/env bash
# The teleoperation session across two hosts as the one command a user runs
# (deploy/two-host/session): both supervisors and the episode job start, the scripted operator on
# its own host (1000.3725 s ahead, 5 ms +- 2 ms away) succeeds, everything stops cleanly, the
# rig is gone afterwards, and the recording is evidence: tether-audit finds nothing wrong but (on
# this machine, as on one host) a stall's gap, the operator's host measured well enough, and tether-latency reports the cross-host stages with their clock
# uncertainty and no sample left unmeasured.
#   tests/deploy/test_two_host_session.sh SOURCE_DIR BUILD_DIR PORT
set -uo pipefail
src=$1 build=$2 port=$3
[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root (namespaces)"; exit 77; }
name=ts$port
dir=$build/test-artifacts/two-host-session
rm -rf "$dir"; mkdir -p "$build/test-artifacts"
export TETHER_BUILD_DIR=$build
fail() { echo "two-host session: FAIL: $* (logs in $dir)"; exit 1; }
"$src/deploy/two-host/session" --episodes 1 --seed 3 --no-cameras --log-dir "$dir" --name "$name" --port "$port" \
  >"$dir.out" 2>&1
rc=$?
tail -n 25 "$dir.out"
# 0: every episode succeeded and no audit blocker; 1: a blocker (checked below: only a stall's gap).
[ $rc -eq 0 ] || [ $rc -eq 1 ] || fail "the session exited $rc"
grep -q "episodes: 1/1 succeeded" "$dir.out" || fail "the episode did not succeed"
for ns in op link robot; do
  ip netns list | grep -qw "$name-$ns" && fail "namespace $name-$ns left behind"
done
grep -q "supervisor: jobs finished with exit code 0" "$dir.out" || fail "the robot's supervisor did not end with its job"
python3 - "$dir" <<'PY' || exit 1
import json, sys
d = sys.argv[1]
audit = json.load(open(f"{d}/audit.json"))
eps = audit["episodes"]
assert len(eps) == 1, f"{len(eps)} episodes"
e = eps[0]
assert e["outcome"] == "success", e["outcome"]
# Retained, or kept out only for a gap on a stream: this shared 2-core machine stalls every
# process for 11-25 ms in about half the episodes, on one host as on two
# (tools/bench/two-host-session measures both in one run). Nothing else may keep it out.
others = [x for x in e["blockers"] if not x.startswith("gap:TETHER_")]
others += [x for x in e["exclusions"] if not x.startswith("gap TETHER_")]
assert not others, others
assert e["remote_hosts"] == ["operator"], e["remote_hosts"]
assert 0 < e["clock_uncertainty_ms"] < 10, e["clock_uncertainty_ms"]
lat = json.load(open(f"{d}/latency.json"))
for stage in ["acquire->mapped", "acquire->first command", "acquire->first state", "acquire->state"]:
    x = lat["cross_host"][stage]
    assert x["hosts"] == "operator->robot", x
    assert x["unmeasured"] == 0, (stage, x)
    assert x["samples"] == lat["stages"][stage]["all"]["count"] > 100, (stage, x)
    assert 0 < x["clock_uncertainty_max_us"] < 10000, (stage, x)
# The link adds 5 ms +- 2 ms: the device's samples reach the mapper no sooner than 3 ms after they
# were taken, which a reading of the raw stamps 1000 s apart could never show.
m = lat["stages"]["acquire->mapped"]["all"]["median_us"]
assert 3000 < m < 9000, m
print(f"two-host session: audit {'excluded it for ' + str(e['exclusions']) if e['excluded'] else 'retained it'}; acquire->mapped median {m / 1e3:.2f} ms "
      f"+- {lat['cross_host']['acquire->mapped']['clock_uncertainty_median_us'] / 1e3:.2f} ms")
PY
echo "two-host session: PASS"
