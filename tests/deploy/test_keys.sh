#!/usr/bin/env bash
# The bus key as a user meets it: tether-keys writes mode 0600 and rotates/retires by id; a
# service and the supervisor refuse, with one line and exit 2, a key file that is missing,
# readable by others or malformed, before anything runs.
#   tests/deploy/test_keys.sh BUILD_DIR
set -uo pipefail
build=$1
dir=$(mktemp -d /tmp/tether-keys-test.XXXXXX)
trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
keys=$build/bin/tether-keys
key=$dir/conf/bus.key
"$keys" generate "$key" | grep -q "wrote key id 1" || fail "generate"
[ "$(stat -c %a "$key")" = 600 ] || fail "mode $(stat -c %a "$key"), not 600"
[ "$(stat -c %a "$dir/conf")" = 700 ] || fail "its folder is not 0700"
"$keys" generate "$key" >/dev/null 2>&1 && fail "generate overwrote an existing key"
"$keys" generate --if-missing "$key" >/dev/null || fail "--if-missing on an existing key"
"$keys" rotate "$key" | grep -q "added key id 2" || fail "rotate"
"$keys" show "$key" | grep -q "key id 2 .*(sealing)" || fail "show: id 2 is not the sealing key"
"$keys" show "$key" | grep -qiE "[0-9a-f]{64}" && fail "show printed a key"
"$keys" retire "$key" 2 >/dev/null 2>&1 && fail "retired the key in use"
"$keys" retire "$key" 1 | grep -q "retired key id 1" || fail "retire"
[ "$(stat -c %a "$key")" = 600 ] || fail "rotate/retire changed the mode"

expect_refused() {  # what, expected text, command...
  local what=$1 text=$2
  shift 2
  out=$("$@" 2>&1)
  rc=$?
  [ $rc -eq 2 ] || fail "$what: exit $rc, expected 2 ($out)"
  [ "$(printf '%s\n' "$out" | grep -c .)" -eq 1 ] || fail "$what: not one line: $out"
  printf '%s' "$out" | grep -q "$text" || fail "$what: '$out' does not say '$text'"
  echo "refused ($what): $out"
}
url="udpm://239.255.76.67:7729?ttl=0"
chmod 644 "$key"
expect_refused "servo, readable key" "chmod 600" env TETHER_BUS_KEY="$key" "$build/bin/tether-servo" --lcm-url "$url"
expect_refused "supervisor, readable key" "chmod 600" "$build/bin/tether-supervisor" run \
  "$(dirname "$0")/../../deploy/drill.toml" --build-dir "$build" --lcm-url "$url" --key-file "$key" --log-dir "$dir/logs" \
  --socket "$dir/ctl.sock" --quiet
chmod 600 "$key"
expect_refused "follower, missing key" "tether-keys generate" env TETHER_BUS_KEY="$dir/none.key" \
  "$build/bin/tether-follower-sim" --lcm-url "$url" --no-cameras
printf '1 not-a-key\n' > "$dir/bad.key"
chmod 600 "$dir/bad.key"
expect_refused "authority, malformed key" "bad.key:1" env TETHER_BUS_KEY="$dir/bad.key" \
  "$build/bin/tether-authority" --lcm-url "$url"
[ -d "$dir/logs" ] && [ -n "$(ls -A "$dir/logs" 2>/dev/null)" ] && fail "the supervisor started something before refusing"
echo "keys: PASS"
