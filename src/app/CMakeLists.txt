find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
file(GLOB APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(nslslam ${APP_SOURCES})
target_link_libraries(nslslam PRIVATE
  nslslam::core nslslam::io nslslam::eval nslslam::synth nslslam::recon nslslam::gsmap
  nslslam::depth nslslam::depth_neural nslslam::pipeline nslslam::tracking nslslam::report
  CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json)
nsl_target_defaults(nslslam)
