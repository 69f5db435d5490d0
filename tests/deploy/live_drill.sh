# Sourced by the live drill tests (test_live_forgeries.sh, test_live_impostors.sh): runs one
# scenario with tether-fault --live against the supervisor already running on $url with its
# control socket in $dir. Needs build, url, dir and failed set; sets failed=1 when the scenario
# does not pass, printing its table and the end of its stderr; prints its counter lines when it does.
#   live_drill LABEL SCENARIO_FILE NAME
live_drill() {
  local label=$1 file=$2 name=$3
  echo "$label: $name ..."
  if ! "$build/bin/tether-fault" run "$file" --live --socket "$dir/ctl.sock" --lcm-url "$url" \
       --json "$dir/$name.json" >"$dir/$name.out" 2>"$dir/$name.err" ||
     ! grep -q '"pass": true' "$dir/$name.json"; then
    echo "$label: $name FAILED" >&2
    cat "$dir/$name.out" >&2
    tail -5 "$dir/$name.err" >&2
    failed=1
  else
    grep -E "counter|forged command|final" "$dir/$name.out" | sed 's/^/  /'
  fi
}
