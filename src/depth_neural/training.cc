#include "nslslam/depth_neural/training.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/depth_neural/depth_anything.h"
#include "nslslam/depth_neural/network.h"
#include "nslslam/depth_neural/tensors.h"
#include "nslslam/io/sequence.h"

namespace fs = std::filesystem;

namespace nsl::neural {

namespace F = torch::nn::functional;
using torch::indexing::Slice;

void TrainOptions::Validate() const {
  Require(!data.empty(), "data: no training sequences given");
  Require(!out.empty(), "out: no run folder given");
  WithPrefix("net", [&] { net.Validate(); });
  Require(steps >= 1, "steps must be positive, got ", steps);
  Require(batch >= 1 && batch <= 64, "batch must be in [1, 64], got ", batch);
  Require(crop_width >= 128 && crop_width % NetOptions::kMultiple == 0,
          "crop_width must be a multiple of ", NetOptions::kMultiple, " and at least 128, got ",
          crop_width);
  Require(crop_height >= 64 && crop_height % NetOptions::kMultiple == 0,
          "crop_height must be a multiple of ", NetOptions::kMultiple, " and at least 64, got ",
          crop_height);
  Require(std::isfinite(scale) && scale > 0 && scale <= 1, "scale must be in (0, 1], got ", scale);
  Require(std::isfinite(learning_rate) && learning_rate > 0, "learning_rate must be positive, got ",
          learning_rate);
  Require(std::isfinite(weight_decay) && weight_decay >= 0,
          "weight_decay must be non-negative, got ", weight_decay);
  Require(std::isfinite(gamma) && gamma > 0 && gamma <= 1, "gamma must be in (0, 1], got ", gamma);
  Require(std::isfinite(confidence_weight) && confidence_weight >= 0,
          "confidence_weight must be non-negative, got ", confidence_weight);
  Require(frame_stride >= 1, "frame_stride must be positive, got ", frame_stride);
  Require(max_frames_per_sequence >= 0, "max_frames_per_sequence must be non-negative, got ",
          max_frames_per_sequence);
  Require(validation_frames >= 1, "validation_frames must be positive, got ", validation_frames);
  Require(log_every >= 1, "log_every must be positive, got ", log_every);
  Require(checkpoint_every >= 1, "checkpoint_every must be positive, got ", checkpoint_every);
  Require(validate_every >= 1, "validate_every must be positive, got ", validate_every);
  Require(std::isfinite(max_seconds) && max_seconds >= 0, "max_seconds must be non-negative, got ",
          max_seconds);
  Require(threads >= 1 && threads <= 256, "threads must be in [1, 256], got ", threads);
}

namespace {

// One training frame at the training scale: images as grey levels, the true disparity (0 where
// there is no ground truth) and the geometry that turns it into depth.
struct Sample {
  torch::Tensor left, right;       // [1,h,w] uint8
  torch::Tensor disparity;         // [1,h,w] float
  depth::StereoGeometry geometry;  // at the training scale
  bool stereo = false;             // right is IR-right (else the pattern)
};

torch::Tensor ToU8(const torch::Tensor& t) {
  return (t * 255.0).round().clamp(0, 255).to(torch::kUInt8).squeeze(0);
}

std::vector<std::string> SequenceFolders(const std::vector<std::string>& roots) {
  std::vector<std::string> out;
  for (const std::string& root : roots) {
    Require(fs::is_directory(root), root, ": no such folder");
    if (fs::exists(fs::path(root) / "sequence.yaml")) {
      out.push_back(root);
      continue;
    }
    std::vector<std::string> found;
    for (const auto& e : fs::directory_iterator(root))
      if (e.is_directory() && fs::exists(e.path() / "sequence.yaml"))
        found.push_back(e.path().string());
    Require(!found.empty(), root, ": neither a sequence (sequence.yaml) nor a folder of sequences");
    std::sort(found.begin(), found.end());
    out.insert(out.end(), found.begin(), found.end());
  }
  return out;
}

// Frames `stride` apart (at most `max_frames`, 0 = all), or `count` frames spread evenly.
std::vector<Sample> LoadSamples(const std::vector<std::string>& roots, double scale, int stride,
                                int max_frames, int count) {
  const std::vector<std::string> folders = SequenceFolders(roots);
  std::vector<Sample> out;
  for (size_t s = 0; s < folders.size(); ++s) {
    const std::string& dir = folders[s];
    const io::Sequence seq = io::OpenSequence(dir, io::SequenceOptions{});
    Require(seq.rig.has_ir() && seq.has(io::kIrLeft), dir, ": training needs IR images");
    Require(seq.has(io::kDepthGt), dir, ": training needs depth ground truth (depth_gt/)");
    const SE3& t = seq.rig.rgb_from_ir_left;
    Require((t.Rotation() - Mat3::Identity()).norm() < 1e-9 && t.Translation().norm() < 1e-9 &&
                seq.rig.rgb == seq.rig.ir_left,
            dir, ": training needs the depth ground truth in IR-left (the RGB camera is IR-left)");
    const depth::StereoGeometry g = depth::RectifiedGeometry(seq.rig);
    const bool stereo = seq.rig.mode == SlMode::kStereo;
    torch::Tensor pattern;
    if (!stereo) {
      Require(!seq.pattern.empty(), dir, ": projector-mode sequence without pattern.png");
      pattern = ToU8(ScaleImage(ToTensor(seq.pattern), scale));
    }
    std::vector<int> frames;
    if (count > 0) {
      // Validation: `count` frames over all sequences.
      const int per = std::max(1, count / static_cast<int>(folders.size()));
      for (int k = 0; k < per; ++k) frames.push_back(k * seq.size() / per);
    } else {
      for (int i = 0; i < seq.size(); i += stride) frames.push_back(i);
      if (max_frames > 0 && static_cast<int>(frames.size()) > max_frames)
        frames.resize(static_cast<size_t>(max_frames));
    }
    for (int i : frames) {
      const io::Frame f = seq.Load(i, io::kIrLeft | io::kDepthGt | (stereo ? io::kIrRight : 0u));
      Sample smp;
      smp.left = ToU8(ScaleImage(ToTensor(f.ir_left), scale));
      smp.right = stereo ? ToU8(ScaleImage(ToTensor(f.ir_right), scale)) : pattern;
      const torch::Tensor z = ToTensor(f.depth_gt);
      const torch::Tensor d =
          torch::where(z > 0, g.fx_b / z.clamp_min(1e-6) - g.cx_offset, torch::zeros_like(z));
      smp.disparity =
          ScaleDisparity(torch::where(d > 0, d, torch::zeros_like(d)), scale).squeeze(0);
      smp.geometry = {g.fx_b * scale, g.cx_offset * scale};
      smp.stereo = stereo;
      out.push_back(std::move(smp));
    }
  }
  return out;
}

struct Batch {
  torch::Tensor left, right, disparity;  // [B,1,h,w]
  torch::Tensor depth;                   // [B,1,h,w] m, 0 = none
};

torch::Tensor Photometric(const torch::Tensor& image, std::mt19937& rng) {
  std::uniform_real_distribution<double> gain(0.6, 1.4), gamma(0.8, 1.25), noise(0.0, 0.02);
  const torch::Tensor x = image.to(torch::kFloat32) / 255.0;
  const torch::Tensor y = gain(rng) * x.pow(gamma(rng)) + noise(rng) * torch::randn_like(x);
  return y.clamp(0, 1);
}

torch::Tensor DepthOf(const torch::Tensor& disparity, const depth::StereoGeometry& g) {
  return torch::where(disparity > 0, g.fx_b / (disparity + g.cx_offset).clamp_min(1e-3),
                      torch::zeros_like(disparity));
}

Batch MakeBatch(const std::vector<Sample>& samples, const TrainOptions& o, std::mt19937& rng) {
  std::vector<torch::Tensor> l, r, d, z;
  std::uniform_int_distribution<size_t> pick(0, samples.size() - 1);
  for (int b = 0; b < o.batch; ++b) {
    const Sample& s = samples[pick(rng)];
    const int64_t h = s.left.size(1), w = s.left.size(2);
    const int64_t cw = o.crop_width, ch = o.crop_height;  // TrainDepth refused smaller frames
    std::uniform_int_distribution<int64_t> x0(0, w - cw), y0(0, h - ch);
    const int64_t x = x0(rng), y = y0(rng);
    auto crop = [&](const torch::Tensor& t) {
      return t.index({Slice(), Slice(y, y + ch), Slice(x, x + cw)});
    };
    torch::Tensor left = Photometric(crop(s.left), rng);
    // The stored pattern is exact; a stereo pair's right image has its own exposure.
    torch::Tensor right =
        s.stereo ? Photometric(crop(s.right), rng) : crop(s.right).to(torch::kFloat32) / 255.0;
    torch::Tensor disp = crop(s.disparity);
    if (std::bernoulli_distribution(0.5)(rng)) {  // rows flip together: still rectified
      left = left.flip(1);
      right = right.flip(1);
      disp = disp.flip(1);
    }
    l.push_back(left);
    r.push_back(right);
    d.push_back(disp);
    z.push_back(DepthOf(disp, s.geometry));
  }
  Batch out;
  out.left = torch::stack(l).contiguous();
  out.right = torch::stack(r).contiguous();
  out.disparity = torch::stack(d).contiguous();
  out.depth = torch::stack(z).contiguous();
  return out;
}

torch::Tensor MaskedMean(const torch::Tensor& value, const torch::Tensor& mask) {
  return (value * mask).sum() / mask.sum().clamp_min(1.0);
}

torch::Tensor PriorLoss(const torch::Tensor& log_depth, const torch::Tensor& depth) {
  const torch::Tensor z =
      F::interpolate(depth, F::InterpolateFuncOptions()
                                .size(std::vector<int64_t>{log_depth.size(2), log_depth.size(3)})
                                .mode(torch::kNearest));
  const torch::Tensor valid = (z > 0).to(torch::kFloat32);
  return MaskedMean((log_depth - torch::log(z.clamp_min(1e-3))).abs(), valid);
}

struct Losses {
  torch::Tensor total;
  double disparity = 0, confidence = 0;
};

// The pixels with ground truth whose match lies inside the crop: a left pixel x matches the right
// image at x - d, and a crop cuts both images at the same columns, so the first d columns of the
// crop see their match cut off (at full resolution up to a third of a 320-px crop near the camera).
torch::Tensor MatchablePixels(const torch::Tensor& disparity) {
  const torch::Tensor x = torch::arange(disparity.size(3), disparity.options()).view({1, 1, 1, -1});
  return (disparity > 0).logical_and(x - disparity >= 0).to(torch::kFloat32);
}

Losses DecoderLoss(const NetOutput& out, const Batch& batch, const TrainOptions& o) {
  const torch::Tensor valid = MatchablePixels(batch.disparity);
  const size_t n = out.disparities.size();
  torch::Tensor loss = torch::zeros({}, batch.disparity.options());
  for (size_t i = 0; i < n; ++i) {
    const double w = std::pow(o.gamma, static_cast<double>(n - 1 - i));
    loss = loss + w * MaskedMean((out.disparities[i] - batch.disparity).abs(), valid);
  }
  const torch::Tensor target =
      ((out.disparities.back().detach() - batch.disparity).abs() < 1.0).to(torch::kFloat32);
  const torch::Tensor conf = F::binary_cross_entropy_with_logits(
      out.confidence_logit, target,
      F::BinaryCrossEntropyWithLogitsFuncOptions().weight(valid).reduction(torch::kSum));
  const torch::Tensor conf_loss = conf / valid.sum().clamp_min(1.0);
  Losses l;
  l.disparity = loss.item<double>();
  l.confidence = conf_loss.item<double>();
  l.total = loss + o.confidence_weight * conf_loss;
  return l;
}

ValidationScore Validate(StereoNet& net, const std::vector<Sample>& samples, TrainStage stage) {
  torch::NoGradGuard no_grad;
  net->eval();
  double epe = 0, bad = 0, sq = 0, abs_err = 0, kept = 0, gt = 0, log_l1 = 0;
  for (const Sample& s : samples) {
    const int64_t h = s.left.size(1), w = s.left.size(2);
    const torch::Tensor left =
        PadToMultiple(s.left.unsqueeze(0).to(torch::kFloat32) / 255.0, NetOptions::kMultiple);
    const torch::Tensor right =
        PadToMultiple(s.right.unsqueeze(0).to(torch::kFloat32) / 255.0, NetOptions::kMultiple);
    const torch::Tensor d_true = s.disparity.unsqueeze(0);
    const torch::Tensor z_true = DepthOf(d_true, s.geometry);
    if (stage == TrainStage::kPrior) {
      const PriorOutput p = net->prior().forward(left);
      const int64_t h4 = (h + 3) / 4, w4 = (w + 3) / 4;
      log_l1 += PriorLoss(p.log_depth.index({Slice(), Slice(), Slice(0, h4), Slice(0, w4)}), z_true)
                    .item<double>();
      continue;
    }
    const NetOutput out = net->forward(left, right, 0, false);
    const torch::Tensor d =
        out.disparities.back().index({Slice(), Slice(), Slice(0, h), Slice(0, w)});
    const torch::Tensor c =
        torch::sigmoid(out.confidence_logit.index({Slice(), Slice(), Slice(0, h), Slice(0, w)}));
    const torch::Tensor valid = d_true > 0;
    const torch::Tensor err = (d - d_true).abs();
    gt += valid.sum().item<double>();
    epe += err.masked_select(valid).sum().item<double>();
    bad += (err > 1.0).logical_and(valid).sum().item<double>();
    // As the decoder keeps them with its defaults (a disparity near 0 is a depth of kilometres,
    // which would make the RMSE meaningless).
    const torch::Tensor keep =
        valid.logical_and(KeptPixels(d, c, s.geometry, depth::NeuralOptions{}));
    const torch::Tensor dz = (DepthOf(d, s.geometry) - z_true).masked_select(keep);
    sq += (dz * dz).sum().item<double>();
    abs_err += dz.abs().sum().item<double>();
    kept += keep.sum().item<double>();
  }
  net->train();
  ValidationScore v;
  if (stage == TrainStage::kPrior) {
    v.log_depth_l1 = log_l1 / std::max<size_t>(1, samples.size());
    return v;
  }
  v.epe = epe / std::max(1.0, gt);
  v.bad1 = bad / std::max(1.0, gt);
  v.depth_rmse = std::sqrt(sq / std::max(1.0, kept));
  v.depth_mae = abs_err / std::max(1.0, kept);
  v.valid = kept / std::max(1.0, gt);
  return v;
}

nlohmann::json ToJson(const ValidationScore& v, TrainStage stage) {
  if (stage == TrainStage::kPrior) return {{"log_depth_l1", v.log_depth_l1}};
  return {{"epe_px", v.epe},
          {"bad1", v.bad1},
          {"depth_rmse_m", v.depth_rmse},
          {"depth_mae_m", v.depth_mae},
          {"valid", v.valid}};
}

void CopyPrior(StereoNet& from, StereoNet& to) {
  torch::NoGradGuard no_grad;
  auto src = from->prior().named_parameters(true);
  auto dst = to->prior().named_parameters(true);
  for (const auto& p : dst) {
    const torch::Tensor* s = src.find(p.key());
    Require(s != nullptr && s->sizes() == p.value().sizes(), "prior parameter ", p.key(),
            " missing or of another size");
    p.value().copy_(*s);
  }
}

// A new run's network: its prior trained (the prior stage), copied from the prior stage's weights
// or loaded from Depth Anything V2's (the decoder stage), or none.
StereoNet NewNetwork(const TrainOptions& o) {
  NetOptions arch = o.net;
  arch.input_scale = o.scale;
  if (o.stage == TrainStage::kPrior) {
    Require(arch.prior != PriorUse::kNone, "net.prior: the prior stage needs a prior");
    Require(arch.prior_net == PriorNet::kSmall,
            "net.prior_net: Depth Anything V2 comes trained; start with --stage decoder");
    return StereoNet(arch);
  }
  if (arch.prior == PriorUse::kNone) return StereoNet(arch);
  Require(!o.prior_weights.empty(), "prior_weights: the decoder stage with prior ",
          ToName(arch.prior), " needs a trained prior (train-depth --stage prior first)");
  if (arch.prior_net == PriorNet::kDepthAnythingV2) {
    StereoNet net(arch);
    LoadDepthAnythingWeights(dynamic_cast<DepthAnythingV2Impl&>(net->prior()), o.prior_weights);
    return net;
  }
  LoadedWeights p = LoadWeights(o.prior_weights);
  Require(p.net->has_prior(), o.prior_weights, ": has no prior");
  arch.prior_width = p.net->options().prior_width;
  StereoNet net(arch);
  CopyPrior(p.net, net);
  return net;
}

// Linear warm-up over 5 % of the steps (at most 200), then linear decay to 5 %.
double LearningRate(const TrainOptions& o, int64_t step) {
  const double warm = std::min(200.0, 0.05 * o.steps);
  const double s = static_cast<double>(step);
  if (s < warm) return o.learning_rate * (0.1 + 0.9 * s / warm);
  const double t = (s - warm) / std::max(1.0, o.steps - warm);
  return o.learning_rate * std::max(0.05, 1.0 - 0.95 * t);
}

void SetLearningRate(torch::optim::AdamW& opt, double lr) {
  for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
}

}  // namespace

TrainResult TrainDepth(const TrainOptions& options, const std::function<bool()>& stop) {
  options.Validate();
  const TrainOptions& o = options;
  torch::set_num_threads(o.threads);
  fs::create_directories(o.out);
  const std::string checkpoint = (fs::path(o.out) / "checkpoint.pt").string();
  const std::string optimizer_file = (fs::path(o.out) / "optimizer.pt").string();
  const std::string log_file = (fs::path(o.out) / "train_log.jsonl").string();

  StereoNet net{nullptr};
  int64_t step = 0;
  const bool resume = fs::exists(checkpoint);
  if (resume) {
    LoadedWeights w = LoadWeights(checkpoint);
    net = w.net;
    step = w.step;
    Require(std::abs(net->options().input_scale - o.scale) < 1e-9, "scale: ", checkpoint,
            " was trained at scale ", net->options().input_scale, "; resume it with --scale ",
            net->options().input_scale);
    log::Info("train-depth: resuming ", checkpoint, " at step ", step);
  } else {
    torch::manual_seed(static_cast<uint64_t>(o.seed));
    net = NewNetwork(o);
  }
  net->train();

  const Stopwatch load_time;
  const std::vector<Sample> train =
      LoadSamples(o.data, o.scale, o.frame_stride, o.max_frames_per_sequence, 0);
  Require(!train.empty(), "data: no training frames found");
  std::vector<Sample> val;
  if (!o.validation.empty()) val = LoadSamples(o.validation, o.scale, 1, 0, o.validation_frames);
  for (const Sample& s : train)
    Require(s.left.size(1) >= o.crop_height && s.left.size(2) >= o.crop_width,
            "crop_width/crop_height: the frames at scale ", o.scale, " are ", s.left.size(2), "x",
            s.left.size(1), ", smaller than the crop");
  log::Info("train-depth: ", train.size(), " training and ", val.size(), " validation frames (",
            load_time.Ms() / 1000.0, " s)");

  std::vector<torch::Tensor> params =
      o.stage == TrainStage::kPrior ? net->prior().parameters() : net->DecoderParameters();
  torch::optim::AdamW opt(params,
                          torch::optim::AdamWOptions(o.learning_rate).weight_decay(o.weight_decay));
  if (resume && fs::exists(optimizer_file)) {
    try {
      torch::load(opt, optimizer_file);
    } catch (const c10::Error& e) {
      Fail(optimizer_file, ": cannot read the optimizer state (", e.what_without_backtrace(), ")");
    }
  } else if (resume) {
    log::Warn("train-depth: ", optimizer_file, " is missing; the optimizer starts afresh");
  }

  auto save = [&] {
    const std::string tmp = optimizer_file + ".tmp";
    try {
      torch::save(opt, tmp);
    } catch (const c10::Error& e) {
      Fail(optimizer_file, ": cannot write (", e.what_without_backtrace(), ")");
    }
    std::error_code ec;
    fs::rename(tmp, optimizer_file, ec);
    Require(!ec, optimizer_file, ": cannot write (", ec.message(), ")");
    SaveWeights(net, step, checkpoint);
  };
  std::ofstream log_out(log_file, std::ios::app);
  Require(log_out.good(), log_file, ": cannot write");
  auto log_line = [&](const nlohmann::json& j) { log_out << j.dump() << "\n" << std::flush; };
  log_line({{"event", resume ? "resume" : "start"},
            {"step", step},
            {"stage", ToName(o.stage)},
            {"architecture", net->options().ToText()},
            {"train_frames", train.size()},
            {"validation_frames", val.size()},
            {"steps", o.steps},
            {"batch", o.batch},
            {"crop", std::to_string(o.crop_width) + "x" + std::to_string(o.crop_height)},
            {"scale", o.scale},
            {"learning_rate", o.learning_rate}});

  // Batches differ between a run and its resumption: the generator is seeded by the step.
  std::mt19937 rng(static_cast<uint32_t>(o.seed * 7919 + step));
  torch::manual_seed(static_cast<uint64_t>(o.seed * 104729 + step));
  TrainResult result;
  result.samples = static_cast<int>(train.size());
  const Stopwatch wall;
  double interval_loss = 0, interval_conf = 0;
  int interval_n = 0;
  bool first_interval = true;
  Stopwatch interval_time;
  while (step < o.steps) {
    const Batch batch = MakeBatch(train, o, rng);
    SetLearningRate(opt, LearningRate(o, step));
    opt.zero_grad();
    torch::Tensor loss;
    if (o.stage == TrainStage::kPrior) {
      loss = PriorLoss(net->prior().forward(batch.left).log_depth, batch.depth);
    } else {
      const Losses l = DecoderLoss(net->forward(batch.left, batch.right), batch, o);
      loss = l.total;
      interval_conf += l.confidence;
    }
    const double value = loss.item<double>();
    Require(std::isfinite(value), "train-depth: the loss became ", value, " at step ", step,
            " (lower learning_rate)");
    loss.backward();
    torch::nn::utils::clip_grad_norm_(params, 1.0);
    opt.step();
    ++step;
    interval_loss += value;
    ++interval_n;
    result.last_loss = value;
    if (step % o.log_every == 0 || step == o.steps) {
      const double mean = interval_loss / interval_n;
      if (first_interval) result.first_loss = mean;
      first_interval = false;
      nlohmann::json j = {{"step", step},
                          {"loss", mean},
                          {"lr", LearningRate(o, step - 1)},
                          {"s_per_step", interval_time.Ms() / 1000.0 / interval_n}};
      if (o.stage == TrainStage::kDecoder) j["confidence_loss"] = interval_conf / interval_n;
      log_line(j);
      log::Info("train-depth: step ", step, "/", o.steps, " loss ", mean);
      interval_loss = interval_conf = 0;
      interval_n = 0;
      interval_time = Stopwatch();
    }
    const bool out_of_time = o.max_seconds > 0 && wall.Ms() / 1000.0 >= o.max_seconds;
    const bool stopped = stop && stop();
    if (!val.empty() && (step % o.validate_every == 0 || step == o.steps)) {
      result.validation = Validate(net, val, o.stage);
      result.has_validation = true;
      nlohmann::json j = {{"event", "validation"}, {"step", step}};
      j.update(ToJson(result.validation, o.stage));
      log_line(j);
    }
    if (step % o.checkpoint_every == 0 || step == o.steps || out_of_time || stopped) save();
    if (out_of_time || stopped) break;
  }
  if (step >= o.steps) {
    SaveWeights(net, step, (fs::path(o.out) / "weights.pt").string());
    result.finished = true;
    log_line({{"event", "finished"}, {"step", step}});
  }
  result.step = step;
  result.seconds = wall.Ms() / 1000.0;
  return result;
}

}  // namespace nsl::neural
