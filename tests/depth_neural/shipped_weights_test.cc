// The weights the project ships (models/neural_sl.pt) on a frame no training run saw: depth close
// to the ground truth, and the same disparities as when the weights were committed.
//
// The saved output is tests/depth_neural/data/shipped_room0_seed0.png: the decoded disparity of
// every 4th pixel and row, in 1/256 px (0 = invalid). After committing new weights, rewrite it
// with NSL_WRITE_SAVED_OUTPUT=1 build/tests/test_depth_neural --gtest_filter='ShippedWeights.*'
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/depth_neural/neural_decoder.h"
#include "nslslam/eval/depth_metrics.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::neural {
namespace {

constexpr int kStep = 4;          // saved-output subsampling
constexpr double kUnits = 256.0;  // saved-output disparity units per pixel

std::string SavedOutputPath() {
  return test::SourceDir() + "/tests/depth_neural/data/shipped_room0_seed0.png";
}

ImageU16 Subsample(const ImageF32& disparity) {
  ImageU16 out(disparity.width() / kStep, disparity.height() / kStep, 0);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      const double d = disparity(x * kStep, y * kStep);
      out(x, y) = static_cast<uint16_t>(std::clamp(std::lround(d * kUnits), 0L, 65535L));
    }
  }
  return out;
}

TEST(ShippedWeights, DecodeAHeldOutFrameAsWhenTheyWereCommitted) {
  // Training data starts at seed 1000; the benchmarks' seed 0 is held out.
  test::TempDir dir;
  synth::SynthOptions so;
  so.preset = "room0";
  so.seed = 0;
  so.frames = 1;
  ThreadPool pool(2);
  synth::Synthesize(so, dir / "seq", pool);
  const io::Sequence seq = io::OpenSequence(dir / "seq", io::SequenceOptions{});
  const io::Frame f = seq.Load(0, io::kIrLeft | io::kDepthGt);

  // Default options: `--decoder neural` with no other set-up loads the shipped weights.
  const auto decoder = depth::CreateDepthDecoder("neural", depth::DepthOptions{}, pool);
  depth::DecoderInput in;
  in.rig = &seq.rig;
  in.ir_left = &f.ir_left;
  in.right = &seq.pattern;
  const depth::DecodeResult r = decoder->Decode(in);
  ASSERT_EQ(r.depth.width(), f.depth_gt.width());
  ASSERT_EQ(r.depth.height(), f.depth_gt.height());

  const eval::DepthMetrics m = eval::ComputeDepthMetrics(f.depth_gt, r.depth);
  ASSERT_GT(m.gt_count, static_cast<int64_t>(r.depth.size() / 2));
  ASSERT_TRUE(m.measured());
  RecordProperty("valid_fraction", std::to_string(m.valid_fraction));
  RecordProperty("median_abs_error_m", std::to_string(m.median_abs_error));
  EXPECT_GE(m.valid_fraction, 0.95);
  EXPECT_LE(m.median_abs_error, 0.01);

  const ImageU16 now = Subsample(r.disparity);
  if (std::getenv("NSL_WRITE_SAVED_OUTPUT") != nullptr) {
    std::filesystem::create_directories(std::filesystem::path(SavedOutputPath()).parent_path());
    io::WriteGray16(SavedOutputPath(), now);
    GTEST_SKIP() << "wrote " << SavedOutputPath();
  }
  const ImageU16 saved = io::ReadGray16(SavedOutputPath(), {now.width(), now.height()});
  // Other CPUs vectorise the convolutions differently: allow rounding, not a different answer.
  size_t same_validity = 0, close = 0, both = 0;
  for (size_t i = 0; i < now.size(); ++i) {
    const int a = now.data()[i], b = saved.data()[i];
    same_validity += (a == 0) == (b == 0);
    if (a != 0 && b != 0) {
      ++both;
      close += std::abs(a - b) <= 0.02 * kUnits;
    }
  }
  EXPECT_GE(static_cast<double>(same_validity) / now.size(), 0.995);
  ASSERT_GT(both, 0u);
  EXPECT_GE(static_cast<double>(close) / both, 0.995);
}

}  // namespace
}  // namespace nsl::neural
