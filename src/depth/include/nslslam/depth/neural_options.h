#pragma once
// Inference options of the neural structured-light decoder (module depth_neural). They are plain
// data so that the config knows them in every build; the network's own sizes live in its weights
// file (depth_neural/network.h), chosen when it was trained.

#include <string>

namespace nsl::depth {

struct NeuralOptions {
  // Weights written by `nslslam train-depth`; "" = the weights shipped with nslslam
  // (models/neural_sl.pt).
  std::string weights;
  // The network runs on the IR images scaled by this (848x480 -> 424x240 at 0.5); the disparity
  // is scaled back to the input's pixels. 0 = the scale the weights were trained at.
  double scale = 0;
  // GRU update iterations; 0 = the number the weights were trained with.
  int iterations = 0;
  // Pixels whose predicted confidence (the probability that the disparity is within 1 px of the
  // truth at the network's scale) is below this are invalid (0); 0 keeps every pixel.
  double min_confidence = 0.5;
  // Depth range kept (m), as SGM's search range.
  double min_depth = 0.2;
  double max_depth = 10.0;
  // Pixels whose 3x3 neighbourhood spans more disparity than this (px, at the IR image's scale)
  // are invalid: the network blends foreground and background across a depth edge, which puts
  // points in the air between them. 0 keeps them.
  double edge_step = 2.0;
  // LibTorch's intra-op threads; 0 = the run's thread count.
  int threads = 0;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("weights", weights, "weights file of train-depth; empty = the weights shipped with nslslam");
    v("scale", scale, "the network runs on the IR images scaled by this (0, 1]; 0 = as trained");
    v("iterations", iterations, "GRU iterations; 0 = as trained");
    v("min_confidence", min_confidence,
      "pixels with a lower predicted confidence are invalid [0, 1); 0 = keep all");
    v("min_depth", min_depth, "nearest depth kept (m)");
    v("max_depth", max_depth, "farthest depth kept (m)");
    v("edge_step", edge_step,
      "pixels whose 3x3 neighbourhood spans more disparity (px) are invalid; 0 = keep");
    v("threads", threads, "LibTorch threads; 0 = --threads");
  }
};

}  // namespace nsl::depth
