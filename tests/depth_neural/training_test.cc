// Training on a synthesised sequence (a few steps of a tiny network) and the trained weights
// behind the DepthDecoder interface.
#include "nslslam/depth_neural/training.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "nslslam/core/error.h"
#include "nslslam/depth_neural/network.h"
#include "nslslam/depth_neural/neural_decoder.h"
#include "nslslam/depth_neural/tensors.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::neural {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

// One small projector-mode sequence per test binary (synthesis is the slow part).
const std::string& SmallSequence() {
  static TempDir dir;
  static const std::string path = [] {
    synth::SynthOptions o;
    o.preset = "room0";
    o.seed = 101;
    o.frames = 6;
    o.width = 256;
    o.height = 128;
    ThreadPool pool(2);
    synth::Synthesize(o, dir / "seq", pool);
    return dir / "seq";
  }();
  return path;
}

TrainOptions TinyTraining(const std::string& out) {
  TrainOptions o;
  o.data = {SmallSequence()};
  o.validation = {SmallSequence()};
  o.validation_frames = 2;
  o.out = out;
  o.net.feature_channels = 8;
  o.net.context_channels = 8;
  o.net.hidden = 8;
  o.net.gru_levels = 2;
  o.net.corr_levels = 2;
  o.net.corr_radius = 3;
  o.net.iterations = 3;
  o.net.prior_width = 4;
  o.net.prior = PriorUse::kNone;
  o.scale = 0.5;  // 128x64 frames
  o.crop_width = 128;
  o.crop_height = 64;
  o.batch = 2;
  o.frame_stride = 1;
  o.learning_rate = 2e-3;
  o.log_every = 10;
  o.checkpoint_every = 10;
  o.validate_every = 1000;
  o.threads = 2;
  return o;
}

TEST(TrainDepth, TheLossFallsAndARunResumesFromItsCheckpoint) {
  TempDir dir;
  TrainOptions o = TinyTraining(dir / "run");
  o.steps = 60;
  o.max_seconds = 1e-9;  // stops after the first step, with a checkpoint
  TrainResult first = TrainDepth(o);
  EXPECT_EQ(first.step, 1);
  EXPECT_FALSE(first.finished);
  EXPECT_TRUE(fs::exists(dir / "run/checkpoint.pt"));
  EXPECT_TRUE(fs::exists(dir / "run/optimizer.pt"));
  EXPECT_FALSE(fs::exists(dir / "run/weights.pt"));
  o.max_seconds = 0;
  const TrainResult rest = TrainDepth(o);
  EXPECT_EQ(rest.step, 60);
  EXPECT_TRUE(rest.finished);
  EXPECT_TRUE(rest.has_validation);
  EXPECT_TRUE(fs::exists(dir / "run/weights.pt"));
  // The last step's loss against the mean of the first ten.
  EXPECT_LT(rest.last_loss, 0.8 * rest.first_loss)
      << "first " << rest.first_loss << ", last " << rest.last_loss;
  const std::string log = test::ReadText(dir / "run/train_log.jsonl");
  EXPECT_NE(log.find("\"event\":\"start\""), std::string::npos);
  EXPECT_NE(log.find("\"event\":\"resume\""), std::string::npos);
  EXPECT_NE(log.find("\"event\":\"finished\""), std::string::npos);
  EXPECT_NE(log.find("\"epe_px\""), std::string::npos);
  const LoadedWeights w = LoadWeights(dir / "run/weights.pt");
  EXPECT_EQ(w.step, 60);
  EXPECT_EQ(w.net->options().input_scale, 0.5);  // what the decoder runs at by default
  // A resumption at another scale would train on other images: refused, naming the scale.
  o.steps = 70;
  o.scale = 1.0;
  try {
    TrainDepth(o);
    ADD_FAILURE() << "a resumption at another scale was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("resume it with --scale 0.5"), std::string::npos)
        << e.what();
  }
}

TEST(TrainDepth, TheDecoderStageKeepsThePriorFrozen) {
  TempDir dir;
  TrainOptions p = TinyTraining(dir / "prior");
  p.stage = TrainStage::kPrior;
  p.net.prior = PriorUse::kContext;
  p.steps = 5;
  ASSERT_TRUE(TrainDepth(p).finished);
  TrainOptions d = TinyTraining(dir / "decoder");
  d.net.prior = PriorUse::kContext;
  d.steps = 5;
  d.prior_weights = dir / "prior/weights.pt";
  ASSERT_TRUE(TrainDepth(d).finished);
  LoadedWeights a = LoadWeights(dir / "prior/weights.pt");
  LoadedWeights b = LoadWeights(dir / "decoder/weights.pt");
  auto pa = a.net->prior().named_parameters(true);
  auto pb = b.net->prior().named_parameters(true);
  ASSERT_GT(pa.size(), 0u);
  for (const auto& q : pa) EXPECT_TRUE(torch::equal(q.value(), pb[q.key()])) << q.key();
  // Without a trained prior the decoder stage refuses to start.
  TrainOptions none = TinyTraining(dir / "none");
  none.net.prior = PriorUse::kContext;
  EXPECT_THROW(TrainDepth(none), Error);
}

TEST(TrainDepth, BadOptionsNameTheField) {
  TrainOptions o = TinyTraining("/tmp/unused");
  o.crop_width = 100;
  try {
    o.Validate();
    ADD_FAILURE() << "crop_width 100 was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("crop_width"), std::string::npos);
  }
  o = TinyTraining("/tmp/unused");
  o.data = {"/nonexistent/data"};
  try {
    TrainDepth(o);
    ADD_FAILURE() << "missing data was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/data"), std::string::npos);
  }
}

TEST(NeuralDecoder, DecodesThroughTheDepthDecoderInterface) {
  TempDir dir;
  TrainOptions o = TinyTraining(dir / "run");
  o.steps = 2;
  ASSERT_TRUE(TrainDepth(o).finished);
  const io::Sequence seq = io::OpenSequence(SmallSequence(), io::SequenceOptions{});
  const io::Frame f = seq.Load(0, io::kIrLeft | io::kDepthGt);
  depth::DepthOptions options;
  options.neural.weights = dir / "run/weights.pt";
  options.neural.min_confidence = 0.0;  // an untrained network's confidence means nothing
  ThreadPool pool(2);
  const auto decoder = depth::CreateDepthDecoder("neural", options, pool);
  EXPECT_EQ(decoder->name(), "neural");
  depth::DecoderInput in;
  in.rig = &seq.rig;
  in.ir_left = &f.ir_left;
  in.right = &seq.pattern;
  const depth::DecodeResult r = decoder->Decode(in);
  ASSERT_EQ(r.disparity.width(), 256);
  ASSERT_EQ(r.depth_rgb.height(), 128);
  const depth::StereoGeometry g = depth::RectifiedGeometry(seq.rig);
  for (size_t i = 0; i < r.disparity.size(); i += 97) {
    const float d = r.disparity.data()[i], z = r.depth.data()[i], c = r.confidence.data()[i];
    EXPECT_GE(c, 0.0f);
    EXPECT_LE(c, 1.0f);
    if (d == 0) {
      EXPECT_EQ(z, 0.0f);
    } else {
      EXPECT_NEAR(z, g.Depth(d), 1e-4 * z);
      EXPECT_GE(z, options.neural.min_depth);
      EXPECT_LE(z, options.neural.max_depth);
    }
  }
  // The same input decodes to the same output, and a confidence threshold only removes pixels.
  EXPECT_TRUE(std::equal(r.disparity.pixels().begin(), r.disparity.pixels().end(),
                         decoder->Decode(in).disparity.pixels().begin()));
  options.neural.min_confidence = 0.5;
  const auto strict = depth::CreateDepthDecoder("neural", options, pool)->Decode(in);
  for (size_t i = 0; i < r.disparity.size(); ++i) {
    if (strict.disparity.data()[i] != 0) {
      EXPECT_EQ(strict.disparity.data()[i], r.disparity.data()[i]);
    }
  }
  // Wrong sizes are refused like SGM's.
  ImageU8 small(128, 64, 0);
  in.right = &small;
  EXPECT_THROW(decoder->Decode(in), Error);
}

}  // namespace
}  // namespace nsl::neural
