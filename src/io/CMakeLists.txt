find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
file(GLOB IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(io
  SOURCES ${IO_SOURCES}
  PUBLIC_DEPS nslslam::core
  PRIVATE_DEPS opencv_core opencv_imgcodecs opencv_imgproc yaml-cpp nlohmann_json::nlohmann_json)
target_include_directories(nsl_io SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
