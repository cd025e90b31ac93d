find_package(OpenCV 4 REQUIRED COMPONENTS core features2d)
file(GLOB TRACKING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(tracking
  SOURCES ${TRACKING_SOURCES}
  PUBLIC_DEPS nslslam::core
  PRIVATE_DEPS opencv_core opencv_features2d)
target_include_directories(nsl_tracking SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# The voxel index promises results identical to the brute-force reference: same rounding in both.
target_compile_options(nsl_tracking PRIVATE -ffp-contract=off)
