#!/usr/bin/env bash
# The README's test command: installs what is missing, builds with
# -Wall -Wextra -Werror, runs the fast test suite (ctest label "fast").
# QMAP_SLOW_TESTS=1 also runs the tests tagged [slow].
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${QMAP_BUILD_DIR:-$root/build}"

bash "$root/docker/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DQMAP_WERROR=ON >/dev/null
cmake --build "$build" -j"$(nproc)"
labels="fast"
[ "${QMAP_SLOW_TESTS:-0}" = "1" ] && labels="fast|slow"
ctest --test-dir "$build" -L "$labels" --output-on-failure -j"$(nproc)"
