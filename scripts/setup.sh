#!/usr/bin/env bash
# Installs every Debian 12 package nslslam needs to build, run the demo and benchmark;
# `scripts/setup.sh --test` adds what only the test suite needs (scripts/test.sh passes it).
# Idempotent: packages already present are skipped without touching the network.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git python3
  libeigen3-dev
  libopencv-dev
  libyaml-cpp-dev
  nlohmann-json3-dev
  libcli11-dev
  libspdlog-dev libfmt-dev
  libtbb-dev
  libnanoflann-dev
  libembree-dev
  libceres-dev
  libtorch-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)
# The test suite loads report.html in a headless browser (tests/report/chromium_check.sh); the
# demo and the build do not need one.
TEST_PACKAGES=(chromium)
for arg in "$@"; do
  case $arg in
    --test) PACKAGES+=("${TEST_PACKAGES[@]}") ;;
    *) echo "setup: unknown argument $arg (usage: scripts/setup.sh [--test])" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  exit 0
fi
echo "setup: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
