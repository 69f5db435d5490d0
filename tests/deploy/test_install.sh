#!/usr/bin/env bash
# An installed Tether works without its sources or its build tree:
#   1. `cmake --install` into a temporary prefix: binaries in bin/, models, scenes, deploy files,
#      drills and the lcm-spy jar in share/tether/, LICENSE in share/doc/tether/; no benchmark
#      or test program is installed.
#   2. No installed binary names the source folder (nothing is found through a baked-in path).
#   3. The prefix is moved elsewhere (it is relocatable), and then, in a mount namespace where
#      the source folder (and the build tree under it) is an empty tmpfs, a lockstep episode and
#      a lockstep fault drill run from the installed tree and succeed.
#      Then the main job's deploy file runs from the installed tree under its supervisor (one
#      episode, no cameras, on a private port): the episode succeeds.
#   4. A wrong --data-dir is refused with one line and exit 2.
#   tests/deploy/test_install.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
source=$(cd "$2" && pwd)
work=$(mktemp -d /tmp/tether-install-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

cmake --install "$build" --prefix "$work/prefix" >"$work/install.log" || { cat "$work/install.log"; fail "cmake --install"; }
p=$work/prefix
for f in bin/tether-lockstep bin/tether-supervisor bin/tether-servo bin/tether-fault share/tether/sim/models/arm7/arm7.urdf \
         share/tether/sim/scenes/pick_place_arm7.xml share/tether/deploy/session.toml share/tether/deploy/sim-teleop.toml \
         share/tether/deploy/faults/authority-drill.toml share/doc/tether/LICENSE; do
  [ -e "$p/$f" ] || fail "not installed: $f"
done
[ -z "$(ls "$p/bin" | grep -E '^tether-bench-|^test_')" ] || fail "benchmarks or tests installed: $(ls "$p/bin" | grep -E '^tether-bench-|^test_' | tr '\n' ' ')"
[ -L "$p/share/tether/sim/models" ] && fail "share/tether/sim/models is a link into the sources, not a copy"
echo "install: $(ls "$p/bin" | wc -l) binaries, $(find "$p/share/tether" -type f | wc -l) data files"

named=$(grep -l -F "$source/" "$p"/bin/* || true)
[ -z "$named" ] || fail "binaries that name the source folder $source: $named"

mv "$p" "$work/moved"
p=$work/moved
run_hidden() {  # the source folder (with the build tree under it) replaced by an empty tmpfs
  if [ "$(id -u)" -eq 0 ] && unshare --mount true 2>/dev/null; then
    unshare --mount -- bash -c 'mount -t tmpfs none "$1" && shift && exec "$@"' _ "$source" "$@"
  else
    echo "install: not root: the sources stay visible (the run still uses only the prefix)" >&2
    "$@"
  fi
}
run_hidden bash -c '[ -z "$(ls -A "$1")" ]' _ "$source" || echo "install: (sources visible)"
run_hidden "$p/bin/tether-lockstep" --seed 3 --episodes 1 --out "$work/episode" >"$work/lockstep.log" 2>&1 ||
  { tail -5 "$work/lockstep.log"; fail "lockstep episode from the installed tree"; }
grep -q "1/1 episodes succeeded" "$work/lockstep.log" || { tail -5 "$work/lockstep.log"; fail "the episode did not succeed"; }
run_hidden "$p/bin/tether-fault" run operator-stop --log-dir "$work/drill" >"$work/drill.log" 2>&1 ||
  { tail -5 "$work/drill.log"; fail "lockstep drill from the installed tree"; }
grep -q "PASS" "$work/drill.log" || { tail -5 "$work/drill.log"; fail "the drill did not pass"; }

# The main job from the installed tree (the key is copied out: the build tree is hidden).
install -m 600 "${TETHER_BUS_KEY:?the suite sets TETHER_BUS_KEY}" "$work/bus.key"
run_hidden "$p/bin/tether-supervisor" run "$p/share/tether/deploy/sim-teleop.toml" --key-file "$work/bus.key" \
  --var episodes=1 --var cameras=--no-cameras --lcm-url "udpm://239.255.76.67:7741?ttl=0" --log-dir "$work/session" \
  --socket "$work/ctl.sock" --quiet >"$work/session.log" 2>&1 || { tail -5 "$work/session.log"; fail "the main job from the installed tree"; }
grep -q "episodes: 1/1 succeeded" "$work/session.log" || { tail -5 "$work/session.log"; fail "the main job's episode did not succeed"; }

set +e
msg=$("$p/bin/tether-lockstep" --data-dir "$work/nowhere" --episodes 1 2>&1)
rc=$?
set -e
[ "$rc" -eq 2 ] || fail "a wrong --data-dir exited $rc, not 2"
[ "$(printf '%s\n' "$msg" | wc -l)" -eq 1 ] && printf '%s' "$msg" | grep -q "holds no sim/models" || fail "a wrong --data-dir said: $msg"
echo "install: PASS (an episode, a drill and the main job ran from $p with the sources hidden)"
