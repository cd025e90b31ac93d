file(GLOB GSMAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(gsmap
  SOURCES ${GSMAP_SOURCES}
  PUBLIC_DEPS nslslam::core nslslam::io)
