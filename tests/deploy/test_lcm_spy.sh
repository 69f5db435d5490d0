#!/usr/bin/env bash
# deploy/lcm-spy loads Tether's types: under Xvfb, with a Tether publisher running on a private
# bus, lcm-spy must report exactly as many LCM types as lcmtypes/tether/ defines (without our jar
# it finds none), and show its window. Leaves a screenshot in $BUILD/test-artifacts/lcm-spy.png.
# The bus is sealed: lcm-spy watches the mirror tether-spy-tap fills with the opened messages,
# which must carry the inner types (no tether.sealed_t envelope), while the wire carries envelopes.
#   test_lcm_spy.sh <source dir> <build dir>
set -uo pipefail
src=$1 build=$2
skip() { echo "SKIP: $*"; exit 77; }
command -v Xvfb >/dev/null || skip "Xvfb not installed (deploy/setup.sh installs xvfb)"
command -v java >/dev/null || skip "no JDK (deploy/setup.sh installs default-jdk)"
[ -f "$build/lcmtypes/tether_lcmtypes.jar" ] || skip "types jar not built (no JDK at configure time)"

expected=$(ls "$src"/lcmtypes/tether/*.lcm | wc -l)
port=$(( 21000 + ($$ % 19000) ))
url="udpm://239.255.76.67:$port?ttl=0"
display=$(( 100 + ($$ % 800) ))
work=$(mktemp -d)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT

Xvfb ":$display" -screen 0 1280x800x24 -nolisten tcp >"$work/xvfb.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do [ -S "/tmp/.X11-unix/X$display" ] && break; sleep 0.1; done
[ -S "/tmp/.X11-unix/X$display" ] || { echo "FAIL: Xvfb did not start"; cat "$work/xvfb.log"; exit 1; }

"$build/tests/tether-test-pingpong" --role ping --lcm-url "$url" --count 1000000 --period-us 20000 &
pids+=($!)

wait_for() {  # file pattern seconds
  for _ in $(seq $(( $3 * 10 ))); do grep -q "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  return 1
}

DISPLAY=":$display" "$src/deploy/lcm-spy" --lcm-url="$url" >"$work/spy.log" 2>&1 &
spy=$!
pids+=($spy)
if ! wait_for "$work/spy.log" "Found [0-9]* LCM types" 30; then
  echo "FAIL: lcm-spy did not report its types"; cat "$work/spy.log"; exit 1
fi
found=$(sed -n 's/.*Found \([0-9]*\) LCM types.*/\1/p' "$work/spy.log" | head -1)
echo "lcm-spy: Found $found LCM types (expected $expected)"
[ "$found" = "$expected" ] || { echo "FAIL: lcm-spy found $found types, lcmtypes/tether has $expected"; cat "$work/spy.log"; exit 1; }

# The window is up (and stays up while traffic flows).
ok=no
for _ in $(seq 100); do
  if DISPLAY=":$display" xwininfo -root -tree 2>/dev/null | grep -qi "LCM Spy"; then ok=yes; break; fi
  sleep 0.1
done
[ "$ok" = yes ] || { echo "FAIL: no lcm-spy window"; cat "$work/spy.log"; exit 1; }
sleep 2
kill -0 "$spy" 2>/dev/null || { echo "FAIL: lcm-spy exited"; cat "$work/spy.log"; exit 1; }
mkdir -p "$build/test-artifacts"
DISPLAY=":$display" import -window root "$build/test-artifacts/lcm-spy.png" 2>/dev/null || true

# What lcm-spy sees (the mirror, control port + 1) is opened; the wire is sealed.
sealed_fp=$(awk '$1 == "tether.sealed_t" {print substr($2, 3)}' "$src/lcmtypes/fingerprints.lock")
timeout -s INT 3 lcm-logger -f --lcm-url="udpm://239.255.76.67:$((port + 1))?ttl=0" "$work/mirror.lcmlog" >/dev/null 2>&1
timeout -s INT 3 lcm-logger -f --lcm-url="$url" "$work/wire.lcmlog" >/dev/null 2>&1
hexof() { od -An -v -tx1 "$1" | tr -d ' \n'; }
mirror_hex=$(hexof "$work/mirror.lcmlog") wire_hex=$(hexof "$work/wire.lcmlog")
hb=$(printf 'TETHER_HEARTBEAT' | od -An -v -tx1 | tr -d ' \n')
case "$mirror_hex" in *"$hb"*) ;; *) echo "FAIL: no TETHER_HEARTBEAT on the mirror (tether-spy-tap did not open the bus)"; cat "$work/spy.log"; exit 1 ;; esac
case "$mirror_hex" in *"$sealed_fp"*) echo "FAIL: the mirror carries sealed envelopes"; exit 1 ;; esac
case "$wire_hex" in *"$sealed_fp"*) ;; *) echo "FAIL: the wire carries no sealed_t envelope"; exit 1 ;; esac
echo "lcm-spy: the mirror carries opened messages, the wire sealed_t envelopes"

# Control: the stock classpath (no Tether jar) finds no types, so the count above came from ours.
DISPLAY=":$display" timeout 15 java -Djava.net.preferIPv4Stack=true -cp /usr/share/java/lcm.jar:/usr/share/java/jchart2d.jar \
  lcm.spy.Spy --lcm-url="udpm://239.255.76.67:$((port + 1))?ttl=0" >"$work/stock.log" 2>&1 &
stock=$!
pids+=($stock)
wait_for "$work/stock.log" "Found [0-9]* LCM types" 15
stock_found=$(sed -n 's/.*Found \([0-9]*\) LCM types.*/\1/p' "$work/stock.log" | head -1)
[ "$stock_found" = "0" ] || { echo "FAIL: stock lcm-spy found '${stock_found}' types, expected 0"; exit 1; }
echo "PASS: lcm-spy loaded $found Tether types (stock classpath: 0)"
