#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer (LeakSanitizer included) over the whole test
# suite, the nslslam processes that the app and depth tests start included. Builds into
# build-asan/. Extra arguments go to ctest (scripts/asan.sh -R '^Sgm\.'). Any report ends its
# process with exit status 86, which fails its test, and the script exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DNSL_ASAN=ON >/dev/null
cmake --build build-asan --parallel "$(nproc)"
# Exported rather than set per test, so that the nslslam processes the tests start inherit them.
# exitcode=86: the sanitizers' default, 1, is also nslslam's exit status for bad input, which
# the tests of failing commands expect. intercept_tls_get_addr=0: the __tls_get_addr interceptor
# of GCC 12's runtime takes a dynamic TLS block whose address is 16 modulo 4096 for one with a
# glibc 2.19 header (glibc >= 2.25 has none) and records the two words before it as the block's
# bounds; at exit LeakSanitizer scans that garbage range and dies ("Tracer caught signal 11",
# google/sanitizers#1322) after the test passed, in whichever run a shared library's block lands
# on that offset. Without the interceptor dynamic TLS is not scanned for pointers, which can only
# add leak reports, never hide one.
asan=detect_leaks=1:check_initialization_order=1:strict_init_order=1
asan+=:detect_stack_use_after_return=1:intercept_tls_get_addr=0:exitcode=86
export ASAN_OPTIONS=$asan
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:exitcode=86
ctest --test-dir build-asan --output-on-failure --parallel "$(nproc)" --timeout 900 "$@"
