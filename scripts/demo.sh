#!/usr/bin/env bash
# Installs dependencies, builds and runs `nslslam demo` (the README's demo command).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
build/bin/nslslam demo --out "${1:-demo_out}"
