#pragma once
// The neural decoder's architecture options and the prior's use (plain data, no LibTorch): what
// a weights file records and what `nslslam train-depth` chooses for a new run.

#include <string>
#include <utility>

#include "nslslam/core/enum_names.h"

namespace nsl::neural {

enum class PriorUse { kContext, kPostHoc, kNone };
// Which network the prior is: the project's own small U-Net (trained by train-depth --stage
// prior), or Depth Anything V2 ViT-S from the user's converted checkpoint (depth_anything.h).
enum class PriorNet { kSmall, kDepthAnythingV2 };

}  // namespace nsl::neural

template <>
struct nsl::EnumNames<nsl::neural::PriorUse> {
  static constexpr std::pair<neural::PriorUse, const char*> kNames[] = {
      {neural::PriorUse::kContext, "context"},
      {neural::PriorUse::kPostHoc, "posthoc"},
      {neural::PriorUse::kNone, "none"}};
};
template <>
struct nsl::EnumNames<nsl::neural::PriorNet> {
  static constexpr std::pair<neural::PriorNet, const char*> kNames[] = {
      {neural::PriorNet::kSmall, "small"},
      {neural::PriorNet::kDepthAnythingV2, "depth_anything_v2"}};
};

namespace nsl::neural {

// The architecture; written into every weights file and read back from it.
struct NetOptions {
  // Features, correlation and the finest GRU at 1/2^downsample (2: 1/4, 3: 1/8, as RAFT-Stereo's
  // real-time variant); convex upsampling by 2^downsample. 1/4 by default: at 1/8 the network
  // had not learnt to match random shifts of a dot pattern after 200 steps, at 1/4 it had
  // (NeuralNet.LearnsToMatchRandomShiftsOfADotPattern).
  int downsample = 2;
  int feature_channels = 64;  // matching features
  int context_channels = 48;  // context width at the coarser GRU levels
  int hidden = 48;            // GRU state channels at every level
  int gru_levels = 2;         // the finest level only, + 2x coarser, + 4x coarser
  int corr_levels = 4;
  int corr_radius = 4;
  int iterations = 7;    // GRU iterations when training, and at inference unless told otherwise
  int prior_width = 16;  // the prior's base width; its features: 2x, 4x, 6x, 6x it at 1/4..1/32
  PriorUse prior = PriorUse::kContext;
  PriorNet prior_net = PriorNet::kSmall;
  // The scale of the IR images the network was trained on (and is run on unless
  // depth.neural.scale says otherwise).
  double input_scale = 1.0;

  void Validate() const;
  // "key=value" lines, the form kept in a weights file.
  std::string ToText() const;
  static NetOptions FromText(const std::string& text);
  // The smallest input side the network accepts, and the multiple both sides must be.
  static constexpr int kMultiple = 32;
};

}  // namespace nsl::neural
