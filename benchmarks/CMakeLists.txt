# Micro-benchmarks (Google Benchmark). Whole-sequence benchmarks are scripts in this folder that
# drive build/bin/nslslam and write JSON; BENCHMARKS.md summarises both.
find_package(benchmark REQUIRED)

# nsl_add_benchmark(NAME SOURCES ... DEPS ...)
function(nsl_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  nsl_target_defaults(${name})
endfunction()

nsl_add_benchmark(bench_synth SOURCES bench_synth.cc DEPS nslslam::synth)

nsl_add_benchmark(bench_tracking SOURCES bench_tracking.cc DEPS nslslam::tracking)
target_include_directories(bench_tracking PRIVATE ${CMAKE_SOURCE_DIR}/tests)

# Optional: Open3D's GICP on the same clouds (Debian libopen3d-dev). Never a dependency of the
# libraries; skipped when Open3D is not installed.
find_package(Open3D QUIET)
if(Open3D_FOUND)
  nsl_add_benchmark(bench_open3d SOURCES bench_open3d.cc DEPS nslslam::tracking Open3D::Open3D)
  target_include_directories(bench_open3d PRIVATE ${CMAKE_SOURCE_DIR}/tests)
else()
  message(STATUS "Open3D not found: bench_open3d is not built")
endif()
