#!/usr/bin/env bash
# ThreadSanitizer check of nslslam's concurrent code: the thread pool, the asynchronous mapper,
# the backend's thread, and the pipeline with tracking, mapping and the backend's feedback running
# concurrently. Builds into build-tsan/.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DNSL_TSAN=ON >/dev/null
cmake --build build-tsan --parallel "$(nproc)" --target test_core test_gsmap test_pipeline test_backend
ctest --test-dir build-tsan --output-on-failure --parallel "$(nproc)" --timeout 900 \
  -R '^(ThreadPool|Mapper|FrameQueue)\.|^PipelineTest\.(QueuedKeyframes|TrackingAgainstTheAsyncMapper|BackendFeedback|DecodingAhead)|^ThreadedAndNot/BackendRun\.|^Backend\.(AFailure|ALoop)'
