#pragma once
// Depth Anything V2 (ViT-S) as the decoder's monocular prior, loaded from a weights file the user
// supplies (nothing is downloaded). The network is DINOv2's ViT (patch 14, LayerScale, no
// register tokens) and the DPT head of Depth Anything V2; its parameters carry the names of the
// official checkpoint (`pretrained.blocks.0.attn.qkv.weight`, `depth_head.scratch.refinenet1...`),
// so the file is that checkpoint's state dict saved as a dict of float tensors:
//
//   python3 -c "import torch; sd = torch.load('depth_anything_v2_vits.pth', map_location='cpu');
//               torch.save({k: v.float() for k, v in sd.items()}, 'dav2_vits.pt')"
//
// (docs/neural_decoder.md). The prior's features for the decoder are the DPT head's four fused
// paths (64 channels each, at 8x, 4x, 2x and 1x the patch grid), its log depth the negative log of
// the head's relative inverse depth.

#include <torch/torch.h>

#include <string>
#include <vector>

#include "nslslam/depth_neural/network.h"

namespace nsl::neural {

// The ViT and head sizes; the defaults are ViT-S. Smaller ones exist for the tests, which write
// random weights of the same layout.
struct DepthAnythingOptions {
  int embed_dim = 384;
  int depth = 12;
  int heads = 6;
  int mlp_ratio = 4;
  int pos_grid = 37;                        // the pretrained position embedding's side (518 / 14)
  std::vector<int> layers = {2, 5, 8, 11};  // blocks whose tokens the head reads
  int features = 64;
  std::vector<int> out_channels = {48, 96, 192, 384};
  // The image is resized to about this many pixels on its longer side (a multiple of 14).
  int input_long_side = 518;

  void Validate() const;
};

class DepthAnythingV2Impl : public PriorNetImpl {
 public:
  explicit DepthAnythingV2Impl(const DepthAnythingOptions& options = {});
  PriorOutput forward(const torch::Tensor& ir) override;
  std::vector<int> channels() const override;
  const DepthAnythingOptions& options() const { return options_; }
  // The ViT's tokens after each of options().layers, normalised ([B, patches, embed_dim]), and
  // the patch grid; for the tests.
  std::vector<torch::Tensor> Tokens(const torch::Tensor& rgb, int64_t* grid_h, int64_t* grid_w);

 private:
  DepthAnythingOptions options_;
};

// Copies every parameter from `path` (a dict of tensors by official name, as torch.save writes
// it) into `net`. Throws nsl::Error naming the file and the first missing or misshapen key.
void LoadDepthAnythingWeights(DepthAnythingV2Impl& net, const std::string& path);

// Writes `net`'s parameters in that format (the tests' random weights, and a round trip).
void SaveDepthAnythingWeights(DepthAnythingV2Impl& net, const std::string& path);

// Single-head-at-a-time attention with explicit loops over heads (double), the naive twin of the
// ViT block's attention for the tests: x [B,N,C], qkv and proj as Linear weights and biases.
torch::Tensor NaiveAttention(const torch::Tensor& x, const torch::Tensor& qkv_w,
                             const torch::Tensor& qkv_b, const torch::Tensor& proj_w,
                             const torch::Tensor& proj_b, int heads);
// The ViT's attention as the network computes it (batched matmuls), on the same arguments.
torch::Tensor Attention(const torch::Tensor& x, const torch::Tensor& qkv_w,
                        const torch::Tensor& qkv_b, const torch::Tensor& proj_w,
                        const torch::Tensor& proj_b, int heads);

}  // namespace nsl::neural
