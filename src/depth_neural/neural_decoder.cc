#include "nslslam/depth_neural/neural_decoder.h"

#include <algorithm>
#include <filesystem>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/depth_neural/network.h"
#include "nslslam/depth_neural/tensors.h"

namespace nsl::neural {

using torch::indexing::Slice;

std::string ResolveWeightsPath(const depth::NeuralOptions& options) {
  if (!options.weights.empty()) return options.weights;
  const std::filesystem::path source = std::filesystem::path(NSL_MODEL_DIR) / "neural_sl.pt";
  return source.string();
}

namespace {

class NeuralDecoder : public depth::DepthDecoder {
 public:
  NeuralDecoder(const depth::NeuralOptions& options, int threads) : options_(options) {
    options_.Validate();
    const std::string path = ResolveWeightsPath(options_);
    LoadedWeights w = LoadWeights(path);
    net_ = w.net;
    net_->eval();
    scale_ = options_.scale > 0 ? options_.scale : net_->options().input_scale;
    // LibTorch's intra-op pool is the process's; the decoder owns the only LibTorch work.
    torch::set_num_threads(std::max(1, options_.threads > 0 ? options_.threads : threads));
    log::Info("neural decoder: ", path, " (step ", w.step, ", prior ",
              ToName(net_->options().prior), ", ", net_->options().iterations, " iterations)");
  }
  std::string name() const override { return "neural"; }

  depth::DecodeResult Decode(const depth::DecoderInput& input) override {
    depth::DecodeResult r;
    Decode(input, &r);
    return r;
  }

  void Decode(const depth::DecoderInput& input, depth::DecodeResult* result) override {
    const Stopwatch total;
    const depth::StereoGeometry geometry = depth::CheckDecoderInput(input);
    const int w = input.ir_left->width(), h = input.ir_left->height();
    torch::InferenceMode inference;
    const torch::Tensor left =
        PadToMultiple(ScaleImage(ToTensor(*input.ir_left), scale_), NetOptions::kMultiple);
    const torch::Tensor right =
        PadToMultiple(ScaleImage(ToTensor(*input.right), scale_), NetOptions::kMultiple);
    Require(left.size(2) >= 64 && left.size(3) >= 128, "depth.neural: the IR image (", w, "x", h,
            ") at scale ", scale_, " is too small for the network (128x64 at least)");
    const NetOutput out = net_->forward(left, right, options_.iterations, false);
    const int64_t sh = ScaledSide(h, scale_), sw = ScaledSide(w, scale_);
    const torch::Tensor crop =
        out.disparities.back().index({Slice(), Slice(), Slice(0, sh), Slice(0, sw)});
    const torch::Tensor conf =
        torch::sigmoid(out.confidence_logit).index({Slice(), Slice(), Slice(0, sh), Slice(0, sw)});
    torch::Tensor disparity = ResizeBilinear(crop, h, w) / scale_;
    const torch::Tensor confidence = ResizeBilinear(conf, h, w);
    const torch::Tensor keep = KeptPixels(disparity, confidence, geometry, options_);
    disparity = torch::where(keep, disparity, torch::zeros_like(disparity));
    FromTensor(disparity, &result->disparity);
    FromTensor(torch::where(keep, confidence, torch::zeros_like(confidence)), &result->confidence);
    depth::DisparityToDepth(result->disparity, geometry, &result->depth);
    depth::RegisterDepthToRgb(result->depth, *input.rig, &result->depth_rgb);
    result->ms = total.Ms();
  }

 private:
  depth::NeuralOptions options_;
  StereoNet net_{nullptr};
  double scale_ = 1.0;
};

}  // namespace

std::unique_ptr<depth::DepthDecoder> CreateNeuralDecoder(const depth::NeuralOptions& options,
                                                         int threads) {
  return std::make_unique<NeuralDecoder>(options, threads);
}

}  // namespace nsl::neural

namespace nsl::depth {

std::unique_ptr<DepthDecoder> CreateDepthDecoder(const std::string& name,
                                                 const DepthOptions& options, ThreadPool& pool) {
  if (name == "sgm") return CreateSgmDecoder(options, pool);
  if (name == "neural") {
    try {
      return neural::CreateNeuralDecoder(options.neural, pool.size());
    } catch (const Error& e) {
      Fail("depth.neural: ", e.what());
    }
  }
  Fail("unknown depth decoder '", name, "' (available: sgm, neural)");
}

}  // namespace nsl::depth
