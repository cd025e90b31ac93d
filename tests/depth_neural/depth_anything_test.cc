// The Depth Anything V2 prior: its attention against a naive twin, its weights file (random
// weights of a small ViT of the same layout, written by the test), and its place in the decoder.
#include "nslslam/depth_neural/depth_anything.h"

#include <gtest/gtest.h>

#include <fstream>

#include "nslslam/core/error.h"
#include "test_util.h"

namespace nsl::neural {
namespace {

using test::TempDir;

DepthAnythingOptions Small() {
  DepthAnythingOptions o;
  o.embed_dim = 32;
  o.depth = 4;
  o.heads = 2;
  o.mlp_ratio = 2;
  o.pos_grid = 4;
  o.layers = {0, 1, 2, 3};
  o.features = 8;
  o.out_channels = {4, 8, 16, 16};
  o.input_long_side = 56;
  return o;
}

TEST(DepthAnything, AttentionMatchesItsNaiveTwin) {
  torch::manual_seed(11);
  const torch::Tensor x = torch::randn({2, 5, 8});
  const torch::Tensor qkv_w = torch::randn({24, 8}) * 0.3, qkv_b = torch::randn({24});
  const torch::Tensor proj_w = torch::randn({8, 8}) * 0.3, proj_b = torch::randn({8});
  const torch::Tensor fast = Attention(x, qkv_w, qkv_b, proj_w, proj_b, 2);
  const torch::Tensor naive = NaiveAttention(x, qkv_w, qkv_b, proj_w, proj_b, 2);
  EXPECT_LT((fast.to(torch::kDouble) - naive).abs().max().item<double>(), 1e-5);
}

TEST(DepthAnything, WeightsRoundTripByOfficialNames) {
  TempDir dir;
  torch::manual_seed(12);
  DepthAnythingV2Impl a(Small());
  // The names are the official checkpoint's.
  const auto names = a.named_parameters(true);
  for (const char* key :
       {"pretrained.cls_token", "pretrained.pos_embed", "pretrained.patch_embed.proj.weight",
        "pretrained.blocks.3.attn.qkv.weight", "pretrained.blocks.0.ls2.gamma",
        "pretrained.norm.bias", "depth_head.projects.2.weight", "depth_head.resize_layers.0.weight",
        "depth_head.resize_layers.3.bias", "depth_head.scratch.layer4_rn.weight",
        "depth_head.scratch.refinenet1.resConfUnit2.conv1.weight",
        "depth_head.scratch.refinenet4.out_conv.weight",
        "depth_head.scratch.output_conv2.2.weight"})
    EXPECT_NE(names.find(key), nullptr) << key;
  EXPECT_EQ(names.find("depth_head.scratch.layer1_rn.bias"), nullptr);  // bias-free, as DPT's
  SaveDepthAnythingWeights(a, dir / "dav2.pt");

  torch::manual_seed(13);
  DepthAnythingV2Impl b(Small());
  LoadDepthAnythingWeights(b, dir / "dav2.pt");
  torch::NoGradGuard no_grad;
  const torch::Tensor ir = torch::rand({1, 1, 64, 128});
  const PriorOutput pa = a.forward(ir), pb = b.forward(ir);
  ASSERT_EQ(pa.features.size(), 4u);
  // 56 px on the long side: a 2 x 4 patch grid; the fused paths are at 8x, 4x, 2x and 1x it.
  EXPECT_EQ(pa.features[0].sizes(), (std::vector<int64_t>{1, 8, 16, 32}));
  EXPECT_EQ(pa.features[3].sizes(), (std::vector<int64_t>{1, 8, 2, 4}));
  EXPECT_EQ(pa.log_depth.sizes(), (std::vector<int64_t>{1, 1, 16, 32}));
  for (size_t i = 0; i < 4; ++i) EXPECT_TRUE(torch::equal(pa.features[i], pb.features[i])) << i;
  EXPECT_TRUE(torch::equal(pa.log_depth, pb.log_depth));
  EXPECT_TRUE(torch::isfinite(pa.log_depth).all().item<bool>());
}

TEST(DepthAnything, BadWeightsFilesNameTheFileAndTheKey) {
  TempDir dir;
  DepthAnythingV2Impl net(Small());
  c10::Dict<std::string, at::Tensor> dict;
  for (const auto& p : net.named_parameters(true))
    if (p.key() != "pretrained.norm.weight") dict.insert(p.key(), p.value().detach());
  auto write = [&](const std::string& name, const c10::IValue& v) {
    const std::vector<char> bytes = torch::pickle_save(v);
    std::ofstream(dir / name, std::ios::binary)
        .write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return dir / name;
  };
  auto expect_error = [&](const std::string& file, const std::string& needle) {
    try {
      LoadDepthAnythingWeights(net, file);
      ADD_FAILURE() << file << " was accepted";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind(file, 0), 0u) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error(write("missing.pt", dict), "no tensor 'pretrained.norm.weight'");
  dict.insert("pretrained.norm.weight", torch::ones({7}));
  expect_error(write("shape.pt", dict), "tensor 'pretrained.norm.weight' is [7]");
  expect_error(write("tensor.pt", torch::ones({3})), "not a dict of tensors");
  test::WriteText(dir / "junk.pt", "junk");
  expect_error(dir / "junk.pt", "cannot read");
  expect_error(dir / "absent.pt", "cannot open");
}

TEST(DepthAnything, IsADecoderPriorOfViTSSize) {
  NetOptions o;
  o.feature_channels = 8;
  o.hidden = 8;
  o.context_channels = 8;
  o.corr_levels = 2;
  o.iterations = 2;
  o.prior_net = PriorNet::kDepthAnythingV2;
  EXPECT_EQ(NetOptions::FromText(o.ToText()).prior_net, PriorNet::kDepthAnythingV2);
  StereoNet net(o);
  int64_t count = 0;
  for (const auto& p : net->prior().parameters()) count += p.numel();
  // ViT-S/14 (22.1 M) and the DPT head of Depth Anything V2 Small: 24.8 M in all.
  EXPECT_GT(count, 24'000'000);
  EXPECT_LT(count, 25'500'000);
  torch::NoGradGuard no_grad;
  const NetOutput out = net->forward(torch::rand({1, 1, 64, 128}), torch::rand({1, 1, 64, 128}));
  EXPECT_EQ(out.disparities.back().sizes(), (std::vector<int64_t>{1, 1, 64, 128}));
}

}  // namespace
}  // namespace nsl::neural
