file(GLOB GSMAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(gsmap
  SOURCES ${GSMAP_SOURCES}
  PUBLIC_DEPS nslslam::core nslslam::io)
# The rasterizer's vector kernels must round exactly like its scalar definition (tests compare
# them bit for bit): no fused multiply-adds where -march allows them.
target_compile_options(nsl_gsmap PRIVATE -ffp-contract=off)
