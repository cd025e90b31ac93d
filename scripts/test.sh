#!/usr/bin/env bash
# Installs dependencies, builds and runs the whole test suite (the README's test command).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test
scripts/build.sh
ctest --test-dir build --output-on-failure --parallel "$(nproc)" --timeout 900
# ThreadSanitizer build of the concurrent code (thread pool, mapper, tracking + mapping).
[ "${NSL_SKIP_TSAN:-0}" = 1 ] || scripts/tsan.sh
