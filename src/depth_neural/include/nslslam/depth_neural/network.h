#pragma once
// The neural structured-light decoder's network (RAFT-Stereo's scheme, sized for a 2-core CPU):
//
//   left, right (IR-right, or the pattern as the projector's rectified view), [B,1,H,W] in [0,1]
//   -> local contrast normalisation -> shared backbone (1/2^downsample) -> matching features
//   -> all-pairs 1D correlation along each row, pooled into a pyramid (corr_levels, x2 each)
//   -> ConvGRUs at 1/2^downsample and coarser whose initial state and gate biases come from the
//      left image's backbone features (the context), concatenated with the frozen monocular
//      prior's features resized to each GRU scale
//   -> per iteration: look the correlation up around the current disparity (radius corr_radius
//      on every level), update the GRUs, add a disparity residual
//   -> convex upsampling x2^downsample of every iteration's disparity, and a confidence.
//
// Disparity d is in pixels of the network's input: IR-left pixel x matches right pixel x - d.
// The monocular prior (PriorUse) is a small network trained first on IR-left -> depth and frozen
// while the decoder trains; kPostHoc instead refines the final disparity with it (NSL's way),
// kNone leaves it out. Only this module sees LibTorch.

#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

#include "nslslam/depth_neural/net_options.h"

namespace nsl::neural {

// Local contrast normalisation: (x - mean) / sqrt(var + eps) over a box window, which makes the
// dots comparable between the scene's IR and the stored pattern whatever the ambient light.
torch::Tensor LocalContrast(const torch::Tensor& image, int window = 9);

// The all-pairs correlation pyramid and its lookup. Volume level 0: <fl(y, x), fr(y, x')> /
// sqrt(C) for every x' of the row; level l averages 2^l neighbouring x'.
class CorrelationPyramid {
 public:
  CorrelationPyramid(const torch::Tensor& left, const torch::Tensor& right, int levels, int radius);
  // disparity [B,1,H,W] (px of the features): the linearly interpolated correlation at x' = (x - d)
  // / 2^l + k, k = -radius..radius, on every level, [B, levels * (2 radius + 1), H, W]; zero
  // outside.
  torch::Tensor Lookup(const torch::Tensor& disparity) const;
  int channels() const { return levels_ * (2 * radius_ + 1); }

 private:
  std::vector<torch::Tensor> volumes_;  // [B*H*W, 1, 1, W_l]
  int64_t b_ = 0, h_ = 0, w_ = 0;
  int levels_ = 0, radius_ = 0;
};

// The naive twin of CorrelationPyramid (loops, double accumulation) for the tests.
torch::Tensor NaiveCorrelationLookup(const torch::Tensor& left, const torch::Tensor& right,
                                     const torch::Tensor& disparity, int levels, int radius);

// Convex upsampling (RAFT): each fine pixel is a softmax-weighted mix of the 3x3 coarse
// neighbours; mask [B, 9 f^2, H, W], disparity [B,1,H,W] -> [B,1,fH,fW], multiplied by f.
torch::Tensor ConvexUpsample(const torch::Tensor& disparity, const torch::Tensor& mask, int f);

struct PriorOutput {
  std::vector<torch::Tensor> features;  // 1/4, 1/8, 1/16, 1/32
  torch::Tensor log_depth;              // [B,1,H/4,W/4], log metres
};

// A monocular prior: IR-left [B,1,H,W] in [0,1] (H, W multiples of 32) -> features at 1/4, 1/8,
// 1/16 and 1/32 of the input (any sizes near those: the decoder resizes them to its scales) and a
// log depth at 1/4 (relative for a prior trained on relative depth). Frozen while the decoder
// trains.
class PriorNetImpl : public torch::nn::Module {
 public:
  virtual PriorOutput forward(const torch::Tensor& ir) = 0;
  // The channels of the four feature maps.
  virtual std::vector<int> channels() const = 0;
};

// The project's own prior: a small U-Net, IR-left -> log depth at 1/4 and its decoder's features.
class MonoPriorImpl : public PriorNetImpl {
 public:
  explicit MonoPriorImpl(int width);
  PriorOutput forward(const torch::Tensor& ir) override;
  std::vector<int> channels() const override { return Channels(width_); }
  // The feature channels at 1/4 .. 1/32 of a prior of this width.
  static std::vector<int> Channels(int width) {
    return {2 * width, 4 * width, 6 * width, 6 * width};
  }

 private:
  int width_;
  torch::nn::Sequential e2_{nullptr}, e4_{nullptr}, e8_{nullptr}, e16_{nullptr}, e32_{nullptr};
  torch::nn::Sequential d16_{nullptr}, d8_{nullptr}, d4_{nullptr};
  torch::nn::Conv2d head_{nullptr};
};
TORCH_MODULE(MonoPrior);

struct NetOutput {
  // Every iteration's disparity at the input's resolution (the last is the prediction; with
  // kPostHoc one more, the refined one, follows).
  std::vector<torch::Tensor> disparities;
  torch::Tensor confidence_logit;  // [B,1,H,W]: logit of P(|d - d_true| < 1 px)
  torch::Tensor prior_log_depth;   // the prior's log depth at 1/4 (undefined without a prior)
};

class StereoNetImpl;

class StereoNetImpl : public torch::nn::Module {
 public:
  explicit StereoNetImpl(const NetOptions& options);
  // left, right [B,1,H,W] in [0,1], H and W multiples of NetOptions::kMultiple. iterations 0 =
  // options().iterations; all_iterations false upsamples the last iteration only (inference).
  NetOutput forward(const torch::Tensor& left, const torch::Tensor& right, int iterations = 0,
                    bool all_iterations = true);
  const NetOptions& options() const { return options_; }
  PriorNetImpl& prior() { return *prior_; }
  bool has_prior() const { return options_.prior != PriorUse::kNone; }
  // The parameters of everything but the prior (what the decoder stage trains).
  std::vector<torch::Tensor> DecoderParameters();

 private:
  struct Gru {
    torch::nn::Conv2d zr{nullptr}, q{nullptr};
  };
  torch::Tensor GruStep(Gru& g, const torch::Tensor& h, const torch::Tensor& cz,
                        const torch::Tensor& cr, const torch::Tensor& cq, const torch::Tensor& x);

  NetOptions options_;
  std::shared_ptr<PriorNetImpl> prior_;
  torch::nn::Sequential fnet_{nullptr};           // the shared backbone, both images
  torch::nn::Conv2d fnet_out_{nullptr};           // backbone -> matching features
  std::vector<torch::nn::Sequential> cnet_;       // left backbone -> coarser context levels
  std::vector<torch::nn::Conv2d> context_heads_;  // -> h0, cz, cr, cq per level
  std::vector<Gru> grus_;
  torch::nn::Conv2d convc1_{nullptr}, convc2_{nullptr}, convd1_{nullptr}, convd2_{nullptr},
      convm_{nullptr};
  torch::nn::Sequential disp_head_{nullptr}, mask_head_{nullptr}, conf_head_{nullptr};
  torch::nn::Sequential posthoc_{nullptr};  // kPostHoc only
};
TORCH_MODULE(StereoNet);

// Weights files: the architecture (NetOptions::ToText), the training step reached, and every
// parameter. Throws nsl::Error naming the file when it cannot be read, or has no architecture.
void SaveWeights(StereoNet& net, int64_t step, const std::string& path);
struct LoadedWeights {
  StereoNet net{nullptr};
  int64_t step = 0;
};
LoadedWeights LoadWeights(const std::string& path);

}  // namespace nsl::neural
