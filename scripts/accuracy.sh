#!/usr/bin/env bash
# The accuracy benchmark in one command: sets up what is missing, builds hamilton in Release, runs
# the Monte Carlo over the built-in scenarios and writes docs/accuracy.md.
#   scripts/accuracy.sh [--runs N] [--scenarios a,b,...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
cmake -S "$root" -B "$root/build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DHAMILTON_BUILD_TESTS=OFF >/dev/null
cmake --build "$root/build" --target hamilton_accuracy -j "$(nproc)"
cd "$root"
"$root/build/bin/hamilton_accuracy" --out docs/accuracy.md --command "scripts/accuracy.sh $*" "$@"
