#include "nslslam/depth_neural/network.h"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/depth_neural/depth_anything.h"
#include "nslslam/depth_neural/tensors.h"

namespace nsl::neural {

namespace F = torch::nn::functional;
using torch::indexing::Slice;
using torch::nn::Conv2d;
using torch::nn::Conv2dOptions;
using torch::nn::Sequential;

void NetOptions::Validate() const {
  Require(feature_channels >= 4 && feature_channels <= 512,
          "feature_channels must be in [4, 512], got ", feature_channels);
  Require(context_channels >= 4 && context_channels <= 512,
          "context_channels must be in [4, 512], got ", context_channels);
  Require(hidden >= 4 && hidden <= 512, "hidden must be in [4, 512], got ", hidden);
  Require(downsample == 2 || downsample == 3, "downsample must be 2 or 3, got ", downsample);
  Require(gru_levels >= 1 && gru_levels <= 3, "gru_levels must be 1, 2 or 3, got ", gru_levels);
  Require(corr_levels >= 1 && corr_levels <= 4, "corr_levels must be in [1, 4], got ", corr_levels);
  Require(corr_radius >= 1 && corr_radius <= 8, "corr_radius must be in [1, 8], got ", corr_radius);
  Require(iterations >= 1 && iterations <= 64, "iterations must be in [1, 64], got ", iterations);
  Require(prior_width >= 2 && prior_width <= 128, "prior_width must be in [2, 128], got ",
          prior_width);
  Require(std::isfinite(input_scale) && input_scale > 0 && input_scale <= 1,
          "input_scale must be in (0, 1], got ", input_scale);
}

std::string NetOptions::ToText() const {
  std::ostringstream s;
  s << "downsample=" << downsample << "\nfeature_channels=" << feature_channels
    << "\ncontext_channels=" << context_channels << "\nhidden=" << hidden
    << "\ngru_levels=" << gru_levels << "\ncorr_levels=" << corr_levels
    << "\ncorr_radius=" << corr_radius << "\niterations=" << iterations
    << "\nprior_width=" << prior_width << "\nprior=" << ToName(prior)
    << "\nprior_net=" << ToName(prior_net) << "\ninput_scale=" << input_scale << "\n";
  return s.str();
}

namespace {

// The whole of `value` as a T, or an error naming the key.
template <typename T>
T ParseWhole(const std::string& key, const std::string& value, const char* what) {
  T out{};
  const char* end = value.data() + value.size();
  const auto r = std::from_chars(value.data(), end, out);
  Require(!value.empty() && r.ec == std::errc() && r.ptr == end, "architecture key ", key,
          " is not ", what, ": '", value, "'");
  return out;
}

}  // namespace

NetOptions NetOptions::FromText(const std::string& text) {
  NetOptions o;
  std::map<std::string, int*> ints = {{"downsample", &o.downsample},
                                      {"feature_channels", &o.feature_channels},
                                      {"context_channels", &o.context_channels},
                                      {"hidden", &o.hidden},
                                      {"gru_levels", &o.gru_levels},
                                      {"corr_levels", &o.corr_levels},
                                      {"corr_radius", &o.corr_radius},
                                      {"iterations", &o.iterations},
                                      {"prior_width", &o.prior_width}};
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    Require(eq != std::string::npos, "architecture line '", line, "' is not key=value");
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "prior") {
      o.prior = ParseNameOrFail<PriorUse>(value, "prior");
      continue;
    }
    if (key == "prior_net") {
      o.prior_net = ParseNameOrFail<PriorNet>(value, "prior_net");
      continue;
    }
    if (key == "input_scale") {
      o.input_scale = ParseWhole<double>(key, value, "a number");
      continue;
    }
    auto it = ints.find(key);
    Require(it != ints.end(), "unknown architecture key '", key, "'");
    *it->second = ParseWhole<int>(key, value, "an integer");
  }
  o.Validate();
  return o;
}

torch::Tensor LocalContrast(const torch::Tensor& image, int window) {
  const int64_t pad = window / 2;
  auto pool = [&](const torch::Tensor& t) {
    return F::avg_pool2d(F::pad(t, F::PadFuncOptions({pad, pad, pad, pad}).mode(torch::kReplicate)),
                         F::AvgPool2dFuncOptions(window).stride(1));
  };
  const torch::Tensor mean = pool(image);
  const torch::Tensor var = (pool(image * image) - mean * mean).clamp_min(0);
  // The floor keeps flat, dark regions (no dots) from being amplified into noise.
  return (image - mean) / torch::sqrt(var + 1e-4);
}

namespace {

Conv2d Conv(int in, int out, int k, int stride = 1) {
  return Conv2d(Conv2dOptions(in, out, k).stride(stride).padding(k / 2));
}

// relu(x + conv(relu(conv(x))))
class ResBlockImpl : public torch::nn::Module {
 public:
  explicit ResBlockImpl(int c)
      : a_(register_module("a", Conv(c, c, 3))), b_(register_module("b", Conv(c, c, 3))) {}
  torch::Tensor forward(const torch::Tensor& x) {
    return torch::relu(x + b_->forward(torch::relu(a_->forward(x))));
  }

 private:
  Conv2d a_, b_;
};
TORCH_MODULE(ResBlock);

// conv (strided) + relu + residual block
class DownImpl : public torch::nn::Module {
 public:
  DownImpl(int in, int out, int k, int stride)
      : conv_(register_module("conv", Conv(in, out, k, stride))),
        res_(register_module("res", ResBlock(out))) {}
  torch::Tensor forward(const torch::Tensor& x) {
    return res_->forward(torch::relu(conv_->forward(x)));
  }

 private:
  Conv2d conv_;
  ResBlock res_;
};
TORCH_MODULE(Down);

torch::Tensor ResizeTo(const torch::Tensor& x, const torch::Tensor& like) {
  return ResizeBilinear(x, like.size(2), like.size(3));
}

torch::Tensor Normalized(const torch::Tensor& x) {
  return F::instance_norm(x, F::InstanceNormFuncOptions());
}

torch::Tensor Pool2x(const torch::Tensor& x) {
  return F::avg_pool2d(x, F::AvgPool2dFuncOptions(3).stride(2).padding(1));
}

}  // namespace

CorrelationPyramid::CorrelationPyramid(const torch::Tensor& left, const torch::Tensor& right,
                                       int levels, int radius)
    : b_(left.size(0)), h_(left.size(2)), w_(left.size(3)), levels_(levels), radius_(radius) {
  Require(left.sizes() == right.sizes(), "correlation: feature maps of different sizes");
  Require(w_ >> (levels - 1) >= 2, "correlation: ", w_, " feature columns are too few for ", levels,
          " levels");
  const double scale = 1.0 / std::sqrt(static_cast<double>(left.size(1)));
  // [B,H,W,C] x [B,H,C,W'] -> [B,H,W,W']
  torch::Tensor corr =
      torch::matmul(left.permute({0, 2, 3, 1}), right.permute({0, 2, 1, 3})) * scale;
  corr = corr.reshape({b_ * h_ * w_, 1, 1, w_});
  volumes_.push_back(corr);
  for (int l = 1; l < levels; ++l) {
    corr = F::avg_pool2d(corr, F::AvgPool2dFuncOptions({1, 2}).stride({1, 2}));
    volumes_.push_back(corr);
  }
}

torch::Tensor CorrelationPyramid::Lookup(const torch::Tensor& disparity) const {
  const auto opts = disparity.options();
  const torch::Tensor x = torch::arange(w_, opts).view({1, 1, 1, w_});
  const torch::Tensor target = (x - disparity).reshape({b_ * h_ * w_, 1, 1, 1});  // [N,1,1,1]
  const torch::Tensor offsets = torch::arange(-radius_, radius_ + 1, opts).view({1, 1, -1, 1});
  std::vector<torch::Tensor> out;
  for (int l = 0; l < levels_; ++l) {
    const int64_t wl = volumes_[l].size(3);
    const torch::Tensor pos = target / static_cast<double>(1 << l) + offsets;  // [N,1,2r+1,1]
    // grid_sample's normalised coordinates with align_corners: -1 = column 0, 1 = column wl-1.
    const torch::Tensor gx = pos * (2.0 / static_cast<double>(wl - 1)) - 1.0;
    const torch::Tensor grid = torch::cat({gx, torch::zeros_like(gx)}, 3);  // [N,1,2r+1,2]
    torch::Tensor s = F::grid_sample(volumes_[l], grid,
                                     F::GridSampleFuncOptions()
                                         .mode(torch::kBilinear)
                                         .padding_mode(torch::kZeros)
                                         .align_corners(true));  // [N,1,1,2r+1]
    out.push_back(s.view({b_, h_, w_, 2 * radius_ + 1}).permute({0, 3, 1, 2}));
  }
  return torch::cat(out, 1).contiguous();
}

torch::Tensor NaiveCorrelationLookup(const torch::Tensor& left, const torch::Tensor& right,
                                     const torch::Tensor& disparity, int levels, int radius) {
  const auto fl = left.to(torch::kDouble).contiguous();
  const auto fr = right.to(torch::kDouble).contiguous();
  const auto d = disparity.to(torch::kDouble).contiguous();
  const int64_t B = fl.size(0), C = fl.size(1), H = fl.size(2), W = fl.size(3);
  const auto L = fl.accessor<double, 4>();
  const auto R = fr.accessor<double, 4>();
  const auto D = d.accessor<double, 4>();
  const int k = 2 * radius + 1;
  torch::Tensor out = torch::zeros({B, levels * k, H, W}, torch::kDouble);
  auto O = out.accessor<double, 4>();
  for (int64_t b = 0; b < B; ++b)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        std::vector<double> row(static_cast<size_t>(W));
        for (int64_t xr = 0; xr < W; ++xr) {
          double s = 0;
          for (int64_t c = 0; c < C; ++c) s += L[b][c][y][x] * R[b][c][y][xr];
          row[static_cast<size_t>(xr)] = s / std::sqrt(static_cast<double>(C));
        }
        for (int l = 0; l < levels; ++l) {
          // Level l: mean of 2^l neighbours (the trailing remainder dropped, as avg_pool does).
          const int64_t n = int64_t{1} << l, wl = W / n;
          std::vector<double> level(static_cast<size_t>(wl));
          for (int64_t i = 0; i < wl; ++i) {
            double s = 0;
            for (int64_t j = 0; j < n; ++j) s += row[static_cast<size_t>(i * n + j)];
            level[static_cast<size_t>(i)] = s / static_cast<double>(n);
          }
          for (int j = -radius; j <= radius; ++j) {
            const double p = (static_cast<double>(x) - D[b][0][y][x]) / static_cast<double>(n) + j;
            const double f = std::floor(p);
            const int64_t i0 = static_cast<int64_t>(f);
            const double t = p - f;
            auto at = [&](int64_t i) {
              return i >= 0 && i < wl ? level[static_cast<size_t>(i)] : 0.0;
            };
            O[b][l * k + j + radius][y][x] = (1 - t) * at(i0) + t * at(i0 + 1);
          }
        }
      }
  return out;
}

torch::Tensor ConvexUpsample(const torch::Tensor& disparity, const torch::Tensor& mask, int f) {
  const int64_t B = disparity.size(0), H = disparity.size(2), W = disparity.size(3);
  const torch::Tensor m = torch::softmax(mask.view({B, 1, 9, f, f, H, W}), 2);
  torch::Tensor up = F::unfold(disparity * static_cast<double>(f),
                               F::UnfoldFuncOptions({3, 3}).padding(1));  // [B, 9, H*W]
  up = up.view({B, 1, 9, 1, 1, H, W});
  const torch::Tensor out = (m * up).sum(2);  // [B,1,f,f,H,W]
  return out.permute({0, 1, 4, 2, 5, 3}).reshape({B, 1, f * H, f * W});
}

MonoPriorImpl::MonoPriorImpl(int width) : width_(width) {
  const int w = width;
  e2_ = register_module("e2", Sequential(Conv(1, w, 3, 2), torch::nn::ReLU()));
  e4_ = register_module("e4", Sequential(Down(w, 2 * w, 3, 2)));
  e8_ = register_module("e8", Sequential(Down(2 * w, 4 * w, 3, 2)));
  e16_ = register_module("e16", Sequential(Down(4 * w, 6 * w, 3, 2)));
  e32_ = register_module("e32", Sequential(Down(6 * w, 6 * w, 3, 2)));
  d16_ = register_module("d16", Sequential(Conv(12 * w, 6 * w, 3), torch::nn::ReLU()));
  d8_ = register_module("d8", Sequential(Conv(10 * w, 4 * w, 3), torch::nn::ReLU()));
  d4_ = register_module("d4", Sequential(Conv(6 * w, 2 * w, 3), torch::nn::ReLU()));
  head_ = register_module("head", Conv(2 * w, 1, 3));
}

PriorOutput MonoPriorImpl::forward(const torch::Tensor& ir) {
  const torch::Tensor x2 = e2_->forward(ir - 0.5);
  const torch::Tensor x4 = e4_->forward(x2);
  const torch::Tensor x8 = e8_->forward(x4);
  const torch::Tensor x16 = e16_->forward(x8);
  const torch::Tensor x32 = e32_->forward(x16);
  const torch::Tensor y16 = d16_->forward(torch::cat({ResizeTo(x32, x16), x16}, 1));
  const torch::Tensor y8 = d8_->forward(torch::cat({ResizeTo(y16, x8), x8}, 1));
  const torch::Tensor y4 = d4_->forward(torch::cat({ResizeTo(y8, x4), x4}, 1));
  PriorOutput out;
  out.features = {y4, y8, y16, x32};
  // Indoor scenes sit around 1-3 m: the head predicts log depth around log(2).
  out.log_depth = head_->forward(y4) + std::log(2.0);
  return out;
}

StereoNetImpl::StereoNetImpl(const NetOptions& options) : options_(options) {
  options_.Validate();
  const NetOptions& o = options_;
  const int h = o.hidden;
  if (o.prior != PriorUse::kNone) {
    if (o.prior_net == PriorNet::kDepthAnythingV2) {
      prior_ = register_module<PriorNetImpl>("prior", std::make_shared<DepthAnythingV2Impl>());
    } else {
      prior_ =
          register_module<PriorNetImpl>("prior", std::make_shared<MonoPriorImpl>(o.prior_width));
    }
  }
  // Backbone: 1/2, 1/4 (and 1/8); its left half is also the finest level's context.
  const std::vector<int> backbone = {32, 48, 64};
  Sequential fnet(Down(1, backbone[0], 5, 2), Down(backbone[0], backbone[1], 3, 2));
  if (o.downsample == 3) fnet->push_back(Down(backbone[1], backbone[2], 3, 2));
  fnet_ = register_module("fnet", fnet);
  const int top = backbone[static_cast<size_t>(o.downsample - 1)];
  fnet_out_ = register_module("fnet_out", Conv(top, o.feature_channels, 1));
  const std::vector<int> prior_ch =
      prior_ ? prior_->channels() : MonoPriorImpl::Channels(o.prior_width);
  for (int l = 0; l < o.gru_levels; ++l) {
    const std::string n = std::to_string(l);
    const int width = l == 0 ? top : o.context_channels;
    if (l > 0) {
      const int in = l == 1 ? top : o.context_channels;
      cnet_.push_back(register_module("cnet" + n, Sequential(Down(in, width, 3, 2))));
    }
    // The prior's features at this level's scale: 1/4 is its first.
    const int prior_in =
        o.prior == PriorUse::kContext ? prior_ch[static_cast<size_t>(o.downsample - 2 + l)] : 0;
    context_heads_.push_back(register_module("context_head" + n, Conv(width + prior_in, 4 * h, 3)));
  }
  const int corr_ch = o.corr_levels * (2 * o.corr_radius + 1);
  convc1_ = register_module("convc1", Conv(corr_ch, 64, 1));
  convc2_ = register_module("convc2", Conv(64, 48, 3));
  convd1_ = register_module("convd1", Conv(1, 16, 7));
  convd2_ = register_module("convd2", Conv(16, 16, 3));
  const int motion = 48;
  convm_ = register_module("convm", Conv(48 + 16, motion - 1, 3));
  for (int l = 0; l < o.gru_levels; ++l) {
    // Inputs: level 0 the motion features and the coarser state; level l > 0 the finer state
    // pooled and the coarser state.
    int in = l == 0 ? motion : h;
    if (l + 1 < o.gru_levels) in += h;
    Gru g;
    g.zr = register_module("gru" + std::to_string(l) + "_zr", Conv(h + in, 2 * h, 3));
    g.q = register_module("gru" + std::to_string(l) + "_q", Conv(h + in, h, 3));
    grus_.push_back(g);
  }
  disp_head_ =
      register_module("disp_head", Sequential(Conv(h, 64, 3), torch::nn::ReLU(), Conv(64, 1, 3)));
  const int f = 1 << o.downsample;
  mask_head_ = register_module(
      "mask_head", Sequential(Conv(h, 128, 3), torch::nn::ReLU(), Conv(128, 9 * f * f, 1)));
  conf_head_ =
      register_module("conf_head", Sequential(Conv(h, 32, 3), torch::nn::ReLU(), Conv(32, 1, 1)));
  if (o.prior == PriorUse::kPostHoc) {
    // disparity, prior log depth and the prior's 1/4 features -> a disparity residual
    posthoc_ = register_module(
        "posthoc",
        Sequential(Conv(2 + prior_ch[static_cast<size_t>(o.downsample - 2)], 48, 3),
                   torch::nn::ReLU(), Conv(48, 48, 3), torch::nn::ReLU(), Conv(48, 1, 3)));
  }
}

std::vector<torch::Tensor> StereoNetImpl::DecoderParameters() {
  std::vector<torch::Tensor> out;
  for (const auto& p : named_parameters(true))
    if (p.key().rfind("prior.", 0) != 0) out.push_back(p.value());
  return out;
}

torch::Tensor StereoNetImpl::GruStep(Gru& g, const torch::Tensor& h, const torch::Tensor& cz,
                                     const torch::Tensor& cr, const torch::Tensor& cq,
                                     const torch::Tensor& x) {
  const torch::Tensor hx = torch::cat({h, x}, 1);
  const auto zr = g.zr->forward(hx).chunk(2, 1);
  const torch::Tensor z = torch::sigmoid(zr[0] + cz);
  const torch::Tensor r = torch::sigmoid(zr[1] + cr);
  const torch::Tensor q = torch::tanh(g.q->forward(torch::cat({r * h, x}, 1)) + cq);
  return (1 - z) * h + z * q;
}

NetOutput StereoNetImpl::forward(const torch::Tensor& left, const torch::Tensor& right,
                                 int iterations, bool all_iterations) {
  const NetOptions& o = options_;
  Require(left.dim() == 4 && left.sizes() == right.sizes() && left.size(1) == 1,
          "stereo net: left and right must both be [B,1,H,W]");
  Require(left.size(2) % NetOptions::kMultiple == 0 && left.size(3) % NetOptions::kMultiple == 0,
          "stereo net: image sides must be multiples of ", NetOptions::kMultiple, ", got ",
          left.size(3), "x", left.size(2));
  const int iters = iterations > 0 ? iterations : o.iterations;
  NetOutput out;

  PriorOutput prior;
  if (o.prior != PriorUse::kNone) {
    // Frozen: no gradient reaches the prior from the decoder's losses.
    torch::NoGradGuard no_grad;
    prior = prior_->forward(left);
    out.prior_log_depth = prior.log_depth;
  }

  const torch::Tensor lcn_left = LocalContrast(left), lcn_right = LocalContrast(right);
  // Every map that feeds a gate, the correlation or the context is instance-normalised (RAFT's
  // encoders normalise too): without it the activations grew until the GRU's tanh and sigmoids
  // saturated, no gradient passed the GRU, and the network output one disparity for every input.
  const torch::Tensor trunk = Normalized(fnet_->forward(torch::cat({lcn_left, lcn_right}, 0)));
  const auto features = Normalized(fnet_out_->forward(trunk)).chunk(2, 0);
  const CorrelationPyramid corr(features[0], features[1], o.corr_levels, o.corr_radius);

  const int h = o.hidden;
  std::vector<torch::Tensor> state, cz, cr, cq;
  torch::Tensor c = trunk.chunk(2, 0)[0];
  for (int l = 0; l < o.gru_levels; ++l) {
    if (l > 0) c = Normalized(cnet_[static_cast<size_t>(l - 1)]->forward(c));
    torch::Tensor in = c;
    if (o.prior == PriorUse::kContext) {
      const torch::Tensor p = prior.features[static_cast<size_t>(o.downsample - 2 + l)];
      in = torch::cat({c, Normalized(ResizeTo(p, c))}, 1);
    }
    const auto parts = context_heads_[static_cast<size_t>(l)]->forward(in).split(h, 1);
    state.push_back(torch::tanh(parts[0]));
    cz.push_back(parts[1]);
    cr.push_back(parts[2]);
    cq.push_back(parts[3]);
  }

  const auto& f0 = features[0];
  torch::Tensor disp = torch::zeros({f0.size(0), 1, f0.size(2), f0.size(3)}, f0.options());
  torch::Tensor last_state;
  auto upsample = [&](const torch::Tensor& d, const torch::Tensor& s) {
    return ConvexUpsample(d, 0.25 * mask_head_->forward(s), 1 << o.downsample);
  };
  for (int it = 0; it < iters; ++it) {
    // Coarse to fine, as RAFT-Stereo: each level sees the finer state pooled and the coarser
    // state upsampled.
    for (int l = o.gru_levels - 1; l >= 1; --l) {
      std::vector<torch::Tensor> x = {Pool2x(state[static_cast<size_t>(l - 1)])};
      if (l + 1 < o.gru_levels)
        x.push_back(ResizeTo(state[static_cast<size_t>(l + 1)], state[static_cast<size_t>(l)]));
      const size_t i = static_cast<size_t>(l);
      state[i] = GruStep(grus_[i], state[i], cz[i], cr[i], cq[i], torch::cat(x, 1));
    }
    // RAFT detaches the disparity before the lookup: the residuals, not the path, are learnt.
    disp = disp.detach();
    const torch::Tensor corr_features = corr.Lookup(disp);
    const torch::Tensor cf = torch::relu(convc2_(torch::relu(convc1_(corr_features))));
    const torch::Tensor df = torch::relu(convd2_(torch::relu(convd1_(disp))));
    const torch::Tensor motion =
        torch::cat({torch::relu(convm_(torch::cat({cf, df}, 1))), disp}, 1);
    std::vector<torch::Tensor> x = {motion};
    if (o.gru_levels > 1) x.push_back(ResizeTo(state[1], state[0]));
    state[0] = GruStep(grus_[0], state[0], cz[0], cr[0], cq[0], torch::cat(x, 1));
    disp = disp + disp_head_->forward(state[0]);
    if (all_iterations || it + 1 == iters) out.disparities.push_back(upsample(disp, state[0]));
  }
  last_state = state[0];
  if (o.prior == PriorUse::kPostHoc) {
    const torch::Tensor in = torch::cat(
        {disp, ResizeTo(prior.log_depth, disp),
         Normalized(ResizeTo(prior.features[static_cast<size_t>(o.downsample - 2)], disp))},
        1);
    out.disparities.push_back(upsample(disp + posthoc_->forward(in), last_state));
  }
  out.confidence_logit =
      ResizeBilinear(conf_head_->forward(last_state), left.size(2), left.size(3));
  return out;
}

void SaveWeights(StereoNet& net, int64_t step, const std::string& path) {
  const std::string tmp = path + ".tmp";
  try {
    torch::serialize::OutputArchive archive;
    archive.write("nslslam_architecture", c10::IValue(net->options().ToText()));
    archive.write("nslslam_step", c10::IValue(step));
    net->save(archive);
    archive.save_to(tmp);
  } catch (const c10::Error& e) {
    Fail(path, ": cannot write the weights (", e.what_without_backtrace(), ")");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  Require(!ec, path, ": cannot write the weights (", ec.message(), ")");
}

LoadedWeights LoadWeights(const std::string& path) {
  Require(std::filesystem::is_regular_file(path), path, ": no such weights file");
  LoadedWeights out;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    c10::IValue arch, step;
    Require(archive.try_read("nslslam_architecture", arch) && arch.isString(), path,
            ": not an nslslam weights file (no architecture)");
    NetOptions o;
    WithPrefix(path + ": architecture", [&] { o = NetOptions::FromText(arch.toStringRef()); });
    if (archive.try_read("nslslam_step", step) && step.isInt()) out.step = step.toInt();
    out.net = StereoNet(o);
    out.net->load(archive);
  } catch (const c10::Error& e) {
    Fail(path, ": cannot read the weights (", e.what_without_backtrace(), ")");
  }
  return out;
}

}  // namespace nsl::neural
