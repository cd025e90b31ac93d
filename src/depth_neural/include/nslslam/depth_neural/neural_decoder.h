#pragma once
// The neural structured-light decoder behind the DepthDecoder interface, and the factory of every
// decoder (this is the one module that links both SGM and LibTorch).

#include <memory>
#include <string>

#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"

namespace nsl::neural {

// The weights file `options.weights` names, or the shipped one (models/neural_sl.pt of the
// source tree the binary was built from) when it is empty.
std::string ResolveWeightsPath(const depth::NeuralOptions& options);

// Loads the weights on construction (throws nsl::Error naming the file). Decode runs the network
// at options.scale under torch::InferenceMode, upsamples the disparity to the input's size,
// reports sigmoid(confidence) and invalidates pixels below min_confidence or outside the depth
// range.
std::unique_ptr<depth::DepthDecoder> CreateNeuralDecoder(const depth::NeuralOptions& options,
                                                         int threads);

}  // namespace nsl::neural

namespace nsl::depth {

// "sgm" | "neural"; anything else throws naming the decoder.
std::unique_ptr<DepthDecoder> CreateDepthDecoder(const std::string& name,
                                                 const DepthOptions& options, ThreadPool& pool);

}  // namespace nsl::depth
