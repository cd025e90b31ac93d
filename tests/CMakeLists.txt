find_package(GTest REQUIRED)
include(GoogleTest)

#nsl_add_test(NAME SOURCES... DEPS...) : one GoogleTest executable per module.
function(nsl_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    NSL_SHARED_DIR="${CMAKE_SOURCE_DIR}/../shared"
    NSL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    NSL_BINARY="${CMAKE_BINARY_DIR}/bin/nslslam")
  nsl_target_defaults(${name})
  set(env "")
  if(NSL_TSAN)
#Third - party suppressions only(see tsan.supp); any report in our code fails the test.
    set(env "TSAN_OPTIONS=halt_on_error=1 suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tsan.supp")
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900 ENVIRONMENT "${env}")
endfunction()

file(GLOB CORE_TESTS CONFIGURE_DEPENDS core/*_test.cc)
nsl_add_test(test_core SOURCES ${CORE_TESTS} DEPS nslslam::core)

file(GLOB IO_TESTS CONFIGURE_DEPENDS io/*_test.cc)
if(IO_TESTS)
  nsl_add_test(test_io SOURCES ${IO_TESTS} DEPS nslslam::io)
endif()

file(GLOB EVAL_TESTS CONFIGURE_DEPENDS eval/*_test.cc)
if(EVAL_TESTS)
  nsl_add_test(test_eval SOURCES ${EVAL_TESTS} DEPS nslslam::eval nslslam::io)
endif()

file(GLOB SYNTH_TESTS CONFIGURE_DEPENDS synth/*_test.cc)
nsl_add_test(test_synth SOURCES ${SYNTH_TESTS} DEPS nslslam::synth nslslam::io)

file(GLOB RECON_TESTS CONFIGURE_DEPENDS recon/*_test.cc)
nsl_add_test(test_recon SOURCES ${RECON_TESTS} DEPS nslslam::recon)

find_package(nlohmann_json 3 REQUIRED)
nsl_add_test(test_app SOURCES app/cli_test.cc app/run_test.cc app/ablate_test.cc DEPS nslslam::core nslslam::io
  nlohmann_json::nlohmann_json)
add_dependencies(test_app nslslam)

file(GLOB GSMAP_TESTS CONFIGURE_DEPENDS gsmap/*_test.cc)
nsl_add_test(test_gsmap SOURCES ${GSMAP_TESTS} DEPS nslslam::gsmap nslslam::synth nslslam::io)
# The naive rasterizer reference rounds like the library's kernels (see src/gsmap).
target_compile_options(test_gsmap PRIVATE -ffp-contract=off)

file(GLOB DEPTH_TESTS CONFIGURE_DEPENDS depth/*_test.cc)
nsl_add_test(test_depth SOURCES ${DEPTH_TESTS} DEPS nslslam::depth nslslam::depth_neural nslslam::io
  nslslam::synth nslslam::eval)

# The neural decoder's own tests see its LibTorch network (tiny networks, a few steps).
file(GLOB DEPTH_NEURAL_TESTS CONFIGURE_DEPENDS depth_neural/*_test.cc)
nsl_add_test(test_depth_neural SOURCES ${DEPTH_NEURAL_TESTS} DEPS nslslam::depth_neural
  nslslam::synth nslslam::io nslslam::eval ${TORCH_LIBRARIES})
target_compile_options(test_depth_neural PRIVATE -Wno-array-bounds)

file(GLOB TRACKING_TESTS CONFIGURE_DEPENDS tracking/*_test.cc)
nsl_add_test(test_tracking SOURCES ${TRACKING_TESTS} DEPS nslslam::tracking)
# The brute-force references use the inline SquaredDistanceF, which must round as in the library.
target_compile_options(test_tracking PRIVATE -ffp-contract=off)

nsl_add_test(test_report SOURCES report/html_report_test.cc DEPS nslslam::report
  nlohmann_json::nlohmann_json)

# report.html in a headless Chromium (tests/report/chromium_check.sh): loads without console
# errors, its script reports every part built, and a screenshot shows the plots. Skipped (77)
# only where no chromium is installed; scripts/setup.sh installs it for the test suite.
add_test(NAME report_chromium
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/report/chromium_check.sh $<TARGET_FILE:nslslam>
          ${CMAKE_CURRENT_SOURCE_DIR}/report/png_check.py)
set_tests_properties(report_chromium PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

nsl_add_test(test_pipeline SOURCES pipeline/pipeline_test.cc pipeline/feedback_test.cc
  pipeline/frame_queue_test.cc DEPS nslslam::pipeline nslslam::synth)

file(GLOB BACKEND_TESTS CONFIGURE_DEPENDS backend/*_test.cc)
nsl_add_test(test_backend SOURCES ${BACKEND_TESTS} DEPS nslslam::backend nslslam::tracking)
# The factor tests check the Ceres cost functions themselves (private to the module).
find_package(Ceres 2.0 REQUIRED)
target_link_libraries(test_backend PRIVATE Ceres::ceres)
target_include_directories(test_backend PRIVATE ${CMAKE_SOURCE_DIR}/src/backend)
