find_package(nlohmann_json 3 REQUIRED)
file(GLOB PIPELINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(pipeline
  SOURCES ${PIPELINE_SOURCES}
  PUBLIC_DEPS nslslam::core nslslam::io nslslam::tracking nslslam::recon nslslam::eval
              nslslam::depth nslslam::depth_neural nslslam::gsmap nslslam::backend nlohmann_json::nlohmann_json)
