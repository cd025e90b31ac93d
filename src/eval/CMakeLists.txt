file(GLOB EVAL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
nsl_add_module(eval
  SOURCES ${EVAL_SOURCES}
  PUBLIC_DEPS nslslam::core)
# The KD-tree's exact nearest-neighbour pruning assumes distances and bounds are rounded alike:
# never fuse multiply-adds in this module (matters with NSL_NATIVE on FMA-capable CPUs).
target_compile_options(nsl_eval PRIVATE -ffp-contract=off)
