#include "nslslam/depth_neural/depth_anything.h"

#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/depth_neural/tensors.h"

namespace nsl::neural {

namespace F = torch::nn::functional;
namespace nn = torch::nn;
using torch::indexing::Slice;

void DepthAnythingOptions::Validate() const {
  Require(embed_dim >= 8 && heads >= 1 && embed_dim % heads == 0,
          "embed_dim must be a multiple of heads, got ", embed_dim, " and ", heads);
  Require(depth >= 1 && mlp_ratio >= 1 && pos_grid >= 1,
          "depth, mlp_ratio and pos_grid must be "
          "positive");
  Require(layers.size() == 4 && out_channels.size() == 4, "layers and out_channels need 4 entries");
  for (int l : layers)
    Require(l >= 0 && l < depth, "layer ", l, " is not a block of a ", depth, "-block ViT");
  Require(features >= 2 && input_long_side >= 14, "features and input_long_side too small");
}

torch::Tensor Attention(const torch::Tensor& x, const torch::Tensor& qkv_w,
                        const torch::Tensor& qkv_b, const torch::Tensor& proj_w,
                        const torch::Tensor& proj_b, int heads) {
  const int64_t B = x.size(0), N = x.size(1), C = x.size(2);
  const torch::Tensor qkv =
      F::linear(x, qkv_w, qkv_b).reshape({B, N, 3, heads, C / heads}).permute({2, 0, 3, 1, 4});
  const double scale = 1.0 / std::sqrt(static_cast<double>(C / heads));
  const torch::Tensor attn =
      torch::softmax(torch::matmul(qkv[0] * scale, qkv[1].transpose(-2, -1)), -1);
  const torch::Tensor out = torch::matmul(attn, qkv[2]).transpose(1, 2).reshape({B, N, C});
  return F::linear(out, proj_w, proj_b);
}

torch::Tensor NaiveAttention(const torch::Tensor& x, const torch::Tensor& qkv_w,
                             const torch::Tensor& qkv_b, const torch::Tensor& proj_w,
                             const torch::Tensor& proj_b, int heads) {
  const auto d = [](const torch::Tensor& t) { return t.to(torch::kDouble); };
  const int64_t B = x.size(0), N = x.size(1), C = x.size(2), hd = C / heads;
  const torch::Tensor X = d(x);
  torch::Tensor out = torch::zeros({B, N, C}, torch::kDouble);
  for (int64_t b = 0; b < B; ++b) {
    // Row-wise q, k, v of each head from the packed weight: q rows first, then k, then v.
    const torch::Tensor qkv = torch::matmul(X[b], d(qkv_w).t()) + d(qkv_b);  // [N, 3C]
    for (int h = 0; h < heads; ++h) {
      const torch::Tensor q = qkv.index({Slice(), Slice(h * hd, (h + 1) * hd)});
      const torch::Tensor k = qkv.index({Slice(), Slice(C + h * hd, C + (h + 1) * hd)});
      const torch::Tensor v = qkv.index({Slice(), Slice(2 * C + h * hd, 2 * C + (h + 1) * hd)});
      for (int64_t i = 0; i < N; ++i) {
        std::vector<double> w(static_cast<size_t>(N));
        double mx = -1e300, sum = 0;
        for (int64_t j = 0; j < N; ++j) {
          w[static_cast<size_t>(j)] =
              (q[i] * k[j]).sum().item<double>() / std::sqrt(static_cast<double>(hd));
          mx = std::max(mx, w[static_cast<size_t>(j)]);
        }
        for (double& e : w) sum += (e = std::exp(e - mx));
        torch::Tensor acc = torch::zeros({hd}, torch::kDouble);
        for (int64_t j = 0; j < N; ++j) acc += v[j] * (w[static_cast<size_t>(j)] / sum);
        out.index_put_({b, i, Slice(h * hd, (h + 1) * hd)}, acc);
      }
    }
  }
  return torch::matmul(out, d(proj_w).t()) + d(proj_b);
}

namespace {

// The modules carry the official checkpoint's names: named_parameters() is its state dict.

class LayerScaleImpl : public nn::Module {
 public:
  explicit LayerScaleImpl(int dim) : gamma(register_parameter("gamma", torch::ones({dim}))) {}
  torch::Tensor forward(const torch::Tensor& x) { return x * gamma; }
  torch::Tensor gamma;
};
TORCH_MODULE(LayerScale);

class MlpImpl : public nn::Module {
 public:
  MlpImpl(int dim, int hidden)
      : fc1(register_module("fc1", nn::Linear(dim, hidden))),
        fc2(register_module("fc2", nn::Linear(hidden, dim))) {}
  torch::Tensor forward(const torch::Tensor& x) { return fc2(F::gelu(fc1(x))); }
  nn::Linear fc1, fc2;
};
TORCH_MODULE(Mlp);

class AttentionBlockImpl : public nn::Module {
 public:
  AttentionBlockImpl(int dim, int heads)
      : qkv(register_module("qkv", nn::Linear(dim, 3 * dim))),
        proj(register_module("proj", nn::Linear(dim, dim))),
        heads_(heads) {}
  torch::Tensor forward(const torch::Tensor& x) {
    return Attention(x, qkv->weight, qkv->bias, proj->weight, proj->bias, heads_);
  }
  nn::Linear qkv, proj;

 private:
  int heads_;
};
TORCH_MODULE(AttentionBlock);

nn::LayerNorm Norm(int dim) { return nn::LayerNorm(nn::LayerNormOptions({dim}).eps(1e-6)); }

class BlockImpl : public nn::Module {
 public:
  BlockImpl(int dim, int heads, int mlp_ratio)
      : norm1(register_module("norm1", Norm(dim))),
        attn(register_module("attn", AttentionBlock(dim, heads))),
        ls1(register_module("ls1", LayerScale(dim))),
        norm2(register_module("norm2", Norm(dim))),
        mlp(register_module("mlp", Mlp(dim, dim * mlp_ratio))),
        ls2(register_module("ls2", LayerScale(dim))) {}
  torch::Tensor forward(torch::Tensor x) {
    x = x + ls1(attn(norm1(x)));
    return x + ls2(mlp(norm2(x)));
  }
  nn::LayerNorm norm1;
  AttentionBlock attn;
  LayerScale ls1;
  nn::LayerNorm norm2;
  Mlp mlp;
  LayerScale ls2;
};
TORCH_MODULE(Block);

class PatchEmbedImpl : public nn::Module {
 public:
  explicit PatchEmbedImpl(int dim)
      : proj(register_module("proj", nn::Conv2d(nn::Conv2dOptions(3, dim, 14).stride(14)))) {}
  nn::Conv2d proj;
};
TORCH_MODULE(PatchEmbed);

class VitImpl : public nn::Module {
 public:
  explicit VitImpl(const DepthAnythingOptions& o) : o_(o) {
    cls_token = register_parameter("cls_token", torch::zeros({1, 1, o.embed_dim}));
    pos_embed = register_parameter("pos_embed",
                                   torch::zeros({1, 1 + o.pos_grid * o.pos_grid, o.embed_dim}));
    mask_token = register_parameter("mask_token", torch::zeros({1, o.embed_dim}));
    patch_embed = register_module("patch_embed", PatchEmbed(o.embed_dim));
    blocks = register_module("blocks", nn::ModuleList());
    for (int i = 0; i < o.depth; ++i) blocks->push_back(Block(o.embed_dim, o.heads, o.mlp_ratio));
    norm = register_module("norm", Norm(o.embed_dim));
  }

  // DINOv2's interpolation of the pretrained grid to h x w patches: bicubic with the scale
  // (n + 0.1) / grid, which makes the output exactly n.
  torch::Tensor PositionFor(int64_t h, int64_t w) const {
    const int64_t m = o_.pos_grid;
    if (h == m && w == m) return pos_embed;
    const torch::Tensor cls = pos_embed.index({Slice(), Slice(0, 1)});
    torch::Tensor grid = pos_embed.index({Slice(), Slice(1, torch::indexing::None)})
                             .reshape({1, m, m, -1})
                             .permute({0, 3, 1, 2});
    grid = F::interpolate(grid, F::InterpolateFuncOptions()
                                    .scale_factor(std::vector<double>{
                                        (static_cast<double>(h) + 0.1) / static_cast<double>(m),
                                        (static_cast<double>(w) + 0.1) / static_cast<double>(m)})
                                    .mode(torch::kBicubic)
                                    .align_corners(false));
    Require(grid.size(2) == h && grid.size(3) == w, "depth anything: position grid ", grid.size(2),
            "x", grid.size(3), " for ", h, "x", w, " patches");
    return torch::cat({cls, grid.permute({0, 2, 3, 1}).reshape({1, h * w, -1})}, 1);
  }

  std::vector<torch::Tensor> forward(const torch::Tensor& rgb, int64_t* h, int64_t* w) {
    *h = rgb.size(2) / 14;
    *w = rgb.size(3) / 14;
    torch::Tensor x = patch_embed->proj(rgb).flatten(2).transpose(1, 2);
    x = torch::cat({cls_token.expand({x.size(0), -1, -1}), x}, 1) + PositionFor(*h, *w);
    std::vector<torch::Tensor> out;
    for (int i = 0; i < o_.depth; ++i) {
      x = blocks[static_cast<size_t>(i)]->as<BlockImpl>()->forward(x);
      if (std::find(o_.layers.begin(), o_.layers.end(), i) != o_.layers.end())
        out.push_back(norm(x).index({Slice(), Slice(1, torch::indexing::None)}));
    }
    return out;
  }

  torch::Tensor cls_token, pos_embed, mask_token;
  PatchEmbed patch_embed{nullptr};
  nn::ModuleList blocks{nullptr};
  nn::LayerNorm norm{nullptr};

 private:
  DepthAnythingOptions o_;
};
TORCH_MODULE(Vit);

nn::Conv2d Conv(int in, int out, int k, bool bias = true, int stride = 1) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, k).stride(stride).padding(k / 2).bias(bias));
}

class ResidualConvUnitImpl : public nn::Module {
 public:
  explicit ResidualConvUnitImpl(int c)
      : conv1(register_module("conv1", Conv(c, c, 3))),
        conv2(register_module("conv2", Conv(c, c, 3))) {}
  torch::Tensor forward(const torch::Tensor& x) {
    return conv2(torch::relu(conv1(torch::relu(x)))) + x;
  }
  nn::Conv2d conv1, conv2;
};
TORCH_MODULE(ResidualConvUnit);

class FusionImpl : public nn::Module {
 public:
  explicit FusionImpl(int c)
      : out_conv(register_module("out_conv", Conv(c, c, 1))),
        resConfUnit1(register_module("resConfUnit1", ResidualConvUnit(c))),
        resConfUnit2(register_module("resConfUnit2", ResidualConvUnit(c))) {}
  // size empty: twice the input.
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& skip,
                        std::vector<int64_t> size = {}) {
    if (skip.defined()) x = x + resConfUnit1(skip);
    x = resConfUnit2(x);
    if (size.empty()) size = {2 * x.size(2), 2 * x.size(3)};
    x = F::interpolate(
        x, F::InterpolateFuncOptions().size(size).mode(torch::kBilinear).align_corners(true));
    return out_conv(x);
  }
  nn::Conv2d out_conv;
  ResidualConvUnit resConfUnit1, resConfUnit2;
};
TORCH_MODULE(Fusion);

class ScratchImpl : public nn::Module {
 public:
  explicit ScratchImpl(const DepthAnythingOptions& o) {
    const int f = o.features;
    for (int i = 0; i < 4; ++i) {
      rn.push_back(register_module("layer" + std::to_string(i + 1) + "_rn",
                                   Conv(o.out_channels[static_cast<size_t>(i)], f, 3, false)));
      fusion.push_back(register_module("refinenet" + std::to_string(i + 1), Fusion(f)));
    }
    output_conv1 = register_module("output_conv1", Conv(f, 32, 3));
    output_conv2 = register_module(
        "output_conv2",
        nn::Sequential(Conv(32, 32, 3), nn::ReLU(), Conv(32, 1, 1), nn::ReLU(), nn::Identity()));
  }
  std::vector<nn::Conv2d> rn;
  std::vector<Fusion> fusion;
  nn::Conv2d output_conv1{nullptr};
  nn::Sequential output_conv2{nullptr};
};
TORCH_MODULE(Scratch);

class DptHeadImpl : public nn::Module {
 public:
  explicit DptHeadImpl(const DepthAnythingOptions& o) {
    projects = register_module("projects", nn::ModuleList());
    for (int c : o.out_channels) projects->push_back(Conv(o.embed_dim, c, 1));
    const auto& c = o.out_channels;
    resize_layers = register_module("resize_layers", nn::ModuleList());
    resize_layers->push_back(
        nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c[0], c[0], 4).stride(4)));
    resize_layers->push_back(
        nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c[1], c[1], 2).stride(2)));
    resize_layers->push_back(nn::Identity());
    resize_layers->push_back(Conv(c[3], c[3], 3, true, 2));
    scratch = register_module("scratch", Scratch(o));
  }

  // The four fused paths (fine to coarse) and the relative inverse depth at the input's size.
  std::vector<torch::Tensor> forward(const std::vector<torch::Tensor>& tokens, int64_t h, int64_t w,
                                     torch::Tensor* inverse_depth) {
    std::vector<torch::Tensor> layer;
    for (size_t i = 0; i < 4; ++i) {
      torch::Tensor x = tokens[i].permute({0, 2, 1}).reshape({tokens[i].size(0), -1, h, w});
      x = projects[i]->as<nn::Conv2dImpl>()->forward(x);
      if (i == 0 || i == 1) {
        x = resize_layers[i]->as<nn::ConvTranspose2dImpl>()->forward(x);
      } else if (i == 3) {
        x = resize_layers[i]->as<nn::Conv2dImpl>()->forward(x);
      }
      layer.push_back(scratch->rn[i](x));
    }
    auto size = [](const torch::Tensor& t) { return std::vector<int64_t>{t.size(2), t.size(3)}; };
    const torch::Tensor p4 = scratch->fusion[3]->forward(layer[3], torch::Tensor(), size(layer[2]));
    const torch::Tensor p3 = scratch->fusion[2]->forward(p4, layer[2], size(layer[1]));
    const torch::Tensor p2 = scratch->fusion[1]->forward(p3, layer[1], size(layer[0]));
    const torch::Tensor p1 = scratch->fusion[0]->forward(p2, layer[0]);
    torch::Tensor out = scratch->output_conv1(p1);
    out = F::interpolate(out, F::InterpolateFuncOptions()
                                  .size(std::vector<int64_t>{h * 14, w * 14})
                                  .mode(torch::kBilinear)
                                  .align_corners(true));
    *inverse_depth = scratch->output_conv2->forward(out);
    return {p1, p2, p3, p4};
  }

  nn::ModuleList projects{nullptr}, resize_layers{nullptr};
  Scratch scratch{nullptr};
};
TORCH_MODULE(DptHead);

}  // namespace

DepthAnythingV2Impl::DepthAnythingV2Impl(const DepthAnythingOptions& options) : options_(options) {
  options_.Validate();
  register_module("pretrained", Vit(options_));
  register_module("depth_head", DptHead(options_));
}

std::vector<int> DepthAnythingV2Impl::channels() const {
  return std::vector<int>(4, options_.features);
}

std::vector<torch::Tensor> DepthAnythingV2Impl::Tokens(const torch::Tensor& rgb, int64_t* grid_h,
                                                       int64_t* grid_w) {
  return named_children()["pretrained"]->as<VitImpl>()->forward(rgb, grid_h, grid_w);
}

PriorOutput DepthAnythingV2Impl::forward(const torch::Tensor& ir) {
  // Grey IR as the RGB the network was trained on, ImageNet-normalised, at a multiple of 14.
  const int64_t H = ir.size(2), W = ir.size(3);
  const double s =
      static_cast<double>(options_.input_long_side) / static_cast<double>(std::max(H, W));
  const int64_t h = std::max<int64_t>(1, std::llround(static_cast<double>(H) * s / 14.0)) * 14;
  const int64_t w = std::max<int64_t>(1, std::llround(static_cast<double>(W) * s / 14.0)) * 14;
  const torch::Tensor mean = torch::tensor({0.485, 0.456, 0.406}, ir.options()).view({1, 3, 1, 1});
  const torch::Tensor std = torch::tensor({0.229, 0.224, 0.225}, ir.options()).view({1, 3, 1, 1});
  const torch::Tensor rgb = ResizeBilinear((ir.expand({-1, 3, -1, -1}) - mean) / std, h, w);
  int64_t gh = 0, gw = 0;
  const std::vector<torch::Tensor> tokens = Tokens(rgb, &gh, &gw);
  torch::Tensor inverse;
  PriorOutput out;
  out.features =
      named_children()["depth_head"]->as<DptHeadImpl>()->forward(tokens, gh, gw, &inverse);
  out.log_depth = -torch::log(ResizeBilinear(inverse, H / 4, W / 4).clamp_min(1e-3));
  return out;
}

void LoadDepthAnythingWeights(DepthAnythingV2Impl& net, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  Require(in.good(), path, ": cannot open the Depth Anything V2 weights");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  std::map<std::string, torch::Tensor> file;
  try {
    const c10::IValue value = torch::pickle_load(bytes);
    Require(value.isGenericDict(), path, ": not a dict of tensors (torch.save of a state dict)");
    for (const auto& e : value.toGenericDict()) {
      if (e.key().isString() && e.value().isTensor())
        file[e.key().toStringRef()] = e.value().toTensor();
    }
  } catch (const c10::Error& e) {
    Fail(path, ": cannot read the Depth Anything V2 weights (", e.what_without_backtrace(), ")");
  }
  torch::NoGradGuard no_grad;
  for (auto& p : net.named_parameters(true)) {
    auto it = file.find(p.key());
    Require(it != file.end(), path, ": has no tensor '", p.key(),
            "' (a Depth Anything V2 state dict of this size is expected)");
    Require(it->second.sizes() == p.value().sizes(), path, ": tensor '", p.key(), "' is ",
            it->second.sizes(), ", the network needs ", p.value().sizes());
    p.value().copy_(it->second.to(torch::kFloat32));
  }
}

void SaveDepthAnythingWeights(DepthAnythingV2Impl& net, const std::string& path) {
  c10::Dict<std::string, at::Tensor> dict;
  for (const auto& p : net.named_parameters(true)) dict.insert(p.key(), p.value().detach());
  const std::vector<char> bytes = torch::pickle_save(c10::IValue(dict));
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  Require(out.good(), path, ": cannot write");
}

}  // namespace nsl::neural
