file(GLOB GSMAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(gsmap
  SOURCES ${GSMAP_SOURCES}
  PUBLIC_DEPS nslslam::core nslslam::io)
# The rasterizer's vector kernels must round exactly like its scalar definition (tests compare
# them bit for bit): no fused multiply-adds where -march allows them.
target_compile_options(nsl_gsmap PRIVATE -ffp-contract=off)
# The eight-lane kernels are compiled with AVX2 flags (no FMA: see above) and only called after a
# run-time CPU check; the rest of the module stays at the x86-64 baseline (unless NSL_NATIVE).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set_source_files_properties(raster_kernels_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2")
endif()
