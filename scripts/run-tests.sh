#!/usr/bin/env bash
# Sets up whatever is missing, then builds and passes the whole test suite:
#   1. build-check/  every target (library, CLI, tests, benchmarks) with -Wall -Wextra -Wpedantic
#                    -Werror on hamilton's own code, under AddressSanitizer + UndefinedBehaviorSanitizer,
#                    then every test (unit, property, Monte Carlo, CLI, installed-package consumer);
#   2. build-fuzz/   the libFuzzer targets of every reader (clang; warnings are already errors in
#                    stage 1, so clang's own extra warnings do not fail this stage), each fuzzed
#                    for a bounded time.
# Any failure stops the script with a non-zero exit. HAMILTON_FUZZ_SECONDS (default 30) bounds
# each fuzz target.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
jobs="$(nproc)"
# Let ccache share objects between checkouts of the repository in different directories.
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1

echo "== build with warnings as errors, under ASan + UBSan ==" >&2
cmake -S "$root" -B "$root/build-check" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DHAMILTON_WERROR=ON -DHAMILTON_SANITIZE=ON
cmake --build "$root/build-check" -j "$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir "$root/build-check" --output-on-failure -j "$jobs"

echo "== fuzz the readers (libFuzzer, clang, ASan + UBSan) ==" >&2
cmake -S "$root" -B "$root/build-fuzz" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DHAMILTON_FUZZ=ON -DHAMILTON_WERROR=OFF \
      -DHAMILTON_FUZZ_SECONDS="${HAMILTON_FUZZ_SECONDS:-30}"
cmake --build "$root/build-fuzz" -j "$jobs"
ctest --test-dir "$root/build-fuzz" --output-on-failure -j "$jobs"
