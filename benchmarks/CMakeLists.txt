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
nsl_add_benchmark(bench_gsmap SOURCES bench_gsmap.cc DEPS nslslam::gsmap)

# SGM vs OpenCV's StereoSGBM (the peer; only benchmarks and tools link calib3d).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc calib3d)
nsl_add_benchmark(bench_sgm SOURCES bench_sgm.cc
  DEPS nslslam::depth nslslam::io nslslam::synth opencv_core opencv_calib3d)
target_include_directories(bench_sgm SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
add_executable(sgm_peer sgm_peer.cc)
target_link_libraries(sgm_peer PRIVATE nslslam::depth nslslam::io opencv_core opencv_calib3d)
target_include_directories(sgm_peer SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
nsl_target_defaults(sgm_peer)
# Fixed-work SGM decodes for callgrind instruction counts (no Google Benchmark loop).
add_executable(sgm_profile sgm_profile.cc)
target_link_libraries(sgm_profile PRIVATE nslslam::depth nslslam::io nslslam::synth)
nsl_target_defaults(sgm_profile)

nsl_add_benchmark(bench_backend SOURCES bench_backend.cc DEPS nslslam::backend)
nsl_add_benchmark(bench_recon SOURCES bench_recon.cc DEPS nslslam::recon)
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

# The map's rendered depth against ground truth, per depth rule (a whole-run analysis tool).
find_package(nlohmann_json 3 REQUIRED)
add_executable(map_depth map_depth.cc)
target_link_libraries(map_depth PRIVATE nslslam::pipeline nslslam::gsmap nslslam::depth
  nslslam::io nlohmann_json::nlohmann_json)
nsl_target_defaults(map_depth)

# The Gaussian map alone at ground-truth poses (settings compared without tracking).
add_executable(map_offline map_offline.cc)
target_link_libraries(map_offline PRIVATE nslslam::pipeline nslslam::gsmap nslslam::depth
  nslslam::io nlohmann_json::nlohmann_json)
nsl_target_defaults(map_offline)

nsl_add_benchmark(bench_neural SOURCES bench_neural.cc DEPS nslslam::depth_neural ${TORCH_LIBRARIES})
target_compile_options(bench_neural PRIVATE -Wno-array-bounds)
