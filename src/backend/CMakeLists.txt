# The backend: bundle adjustment and pose graphs. The only target that sees Ceres.
find_package(Ceres 2.0 REQUIRED)
file(GLOB BACKEND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(backend
  SOURCES ${BACKEND_SOURCES}
  PUBLIC_DEPS nslslam::core nslslam::tracking
  PRIVATE_DEPS Ceres::ceres)
