find_package(nlohmann_json 3 REQUIRED)
# The one module that sees LibTorch: the neural decoder, its training, and the factory of all
# decoders (SGM included), so that nothing else needs LibTorch's headers.
nsl_add_module(depth_neural
  SOURCES network.cc depth_anything.cc tensors.cc neural_decoder.cc training.cc
  PUBLIC_DEPS nslslam::depth nslslam::core
  PRIVATE_DEPS nslslam::io nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
target_compile_definitions(nsl_depth_neural PRIVATE NSL_MODEL_DIR="${PROJECT_SOURCE_DIR}/models")
# GCC 12 reports array bounds inside LibTorch's inlined intrusive_ptr (LibTorch builds itself
# with -Wno-array-bounds for the same reason).
target_compile_options(nsl_depth_neural PRIVATE -Wno-array-bounds)
