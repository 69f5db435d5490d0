#!/usr/bin/env bash
# The browser test's npm packages (tests/webxr/package.json: Meta's IWER, which emulates a
# headset in the page, and playwright-core, which drives Debian's Chromium), installed from the
# npm registry at the versions package-lock.json pins, into BUILD/webxr-test/node_modules. For
# the tests only: nothing shipped needs npm. Idempotent; skipped (with a line) without node >= 20.
#   deploy/setup-browser-tests.sh BUILD_DIR
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${1:?usage: deploy/setup-browser-tests.sh BUILD_DIR}
dest=$build/webxr-test
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "setup-browser-tests: no node/npm: the WebXR browser test will be skipped"
  exit 0
fi
major=$(node -p 'process.versions.node.split(".")[0]')
if [ "$major" -lt 20 ]; then
  echo "setup-browser-tests: node $(node --version) is older than 20 (playwright-core needs 20): the WebXR browser test will be skipped"
  exit 0
fi
mkdir -p "$dest"
if cmp -s "$root/tests/webxr/package-lock.json" "$dest/package-lock.json" && [ -d "$dest/node_modules/iwer" ]; then
  echo "setup-browser-tests: npm packages present ($dest)"
  exit 0
fi
cp "$root/tests/webxr/package.json" "$root/tests/webxr/package-lock.json" "$dest/"
(cd "$dest" && npm ci --no-audit --no-fund --loglevel=error)
echo "setup-browser-tests: installed $(ls "$dest/node_modules" | tr '\n' ' ')"
