find_package(embree 3 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
file(GLOB SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(synth
  SOURCES ${SYNTH_SOURCES}
  PUBLIC_DEPS nslslam::core
  PRIVATE_DEPS nslslam::io embree opencv_core opencv_imgproc)
target_include_directories(nsl_synth SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
