#!/usr/bin/env bash
# Configures and builds Tether into build/ (or $TETHER_BUILD_DIR) with two jobs.
#   deploy/build.sh [extra cmake -D options]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${TETHER_BUILD_DIR:-$root/build}
# ccache (CMakeLists.txt uses it when installed): paths relative to the checkout, so a fresh clone
# elsewhere (CI) hits the objects an earlier build of the same sources left.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$root} CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
echo "build: building in $build (2 jobs)"
cmake --build "$build" -j2
