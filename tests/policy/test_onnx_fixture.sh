#!/usr/bin/env bash
# Regenerates the ONNX fixture with Debian's python3-torch into a temporary folder and checks
# that PyTorch's recorded outputs match the committed ones (the script and the fixture agree).
set -euo pipefail
src="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
/usr/bin/python3 "$src/tests/fixtures/policy/make_onnx_fixture.py" "$tmp" > /dev/null
/usr/bin/python3 - "$src/tests/fixtures/policy/expected.json" "$tmp/expected.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
worst = max(abs(x - y) for ra, rb in zip(a["outputs"], b["outputs"]) for x, y in zip(ra, rb))
same_inputs = a["inputs"] == b["inputs"]
print(f"fixture outputs differ by at most {worst:.2e}; inputs identical: {same_inputs}")
sys.exit(0 if worst < 1e-6 and same_inputs else 1)
PY
