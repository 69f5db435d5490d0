#!/usr/bin/env bash
# Configures and builds Tether into build/ (or $TETHER_BUILD_DIR) with two jobs.
#   deploy/build.sh [extra cmake -D options]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${TETHER_BUILD_DIR:-$root/build}
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
echo "build: building in $build (2 jobs)"
cmake --build "$build" -j2
