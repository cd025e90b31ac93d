// SGM on a real RealSense D435i pair (../shared/data/real/d435i_pair, absent from a user's clone:
// the test skips then) against the camera's own depth, with the calibration estimates the project
// ships (docs/examples/d435i_calibration.yaml). The camera's depth is the ASIC's decoding, a
// reference and not ground truth: the bounds are the measured values with a margin, so that a
// change that loses coverage between the dots or accuracy shows.

#include <gtest/gtest.h>

#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/depth_neural/neural_decoder.h"
#include "nslslam/eval/depth_metrics.h"
#include "nslslam/io/sequence.h"
#include "test_util.h"

namespace nsl::depth {
namespace {

// Decodes the pair in `dir` with the default options and compares with the camera's depth.
eval::DepthMetrics DecodeAgainstTheCamera(const std::string& dir) {
  io::SequenceOptions so;
  so.calibration = test::SourceDir() + "/docs/examples/d435i_calibration.yaml";
  const io::Sequence seq = io::OpenSequence(dir, so);
  EXPECT_EQ(seq.format, "realsense");
  EXPECT_TRUE(seq.has(io::kSensorDepth));
  // The scene spans about 0.3-3 m: at fx * B = 32.1 px m that is 10.7-107 px of disparity.
  const DepthOptions o;
  const StereoGeometry g = RectifiedGeometry(seq.rig);
  const DisparityRange range =
      DisparityRangeFor(g, o.sgm.min_depth, o.sgm.max_depth, seq.rig.ir_left.width);
  EXPECT_LE(range.min, g.fx_b / 3.0);
  EXPECT_GE(range.max(), g.fx_b / 0.3);

  ThreadPool pool(2);
  const std::unique_ptr<DepthDecoder> decoder = CreateDepthDecoder("sgm", o, pool);
  const io::Frame f = seq.Load(0);
  const DecodeResult r = decoder->Decode({&seq.rig, &f.ir_left, &f.ir_right});
  return eval::ComputeDepthMetrics(f.sensor_depth, r.depth_rgb);
}

TEST(RealPair, D435iEmitterOnAgreesWithTheCameraDepth) {
  const std::string dir = test::SharedDir() + "/data/real/d435i_pair/emitter_on";
  if (!test::Exists(dir + "/left.png")) GTEST_SKIP() << dir << " is not there";
  const eval::DepthMetrics m = DecodeAgainstTheCamera(dir);
  // Measured: 0.906 of the camera's pixels, median |dz| 3.64 mm, MAE 15.3 mm (without the plane
  // smoothing, depth.sgm.smooth=false: 0.906, 6.1 mm, 22.5 mm; before flat windows between the
  // dots kept the plain disparity: 0.868 and 5.9 mm, with holes between the dots).
  EXPECT_GT(m.gt_count, 700000);
  EXPECT_GT(m.valid_fraction, 0.89) << "median |dz| " << m.median_abs_error;
  EXPECT_LT(m.median_abs_error, 0.0045) << "valid " << m.valid_fraction;
  EXPECT_LT(m.mae, 0.018) << "valid " << m.valid_fraction;
}

TEST(RealPair, D435iEmitterOffAgreesWithTheCameraDepth) {
  // Passive: no dots, so SGM finds less (the camera's own decoder covers more of it).
  const std::string dir = test::SharedDir() + "/data/real/d435i_pair/emitter_off";
  if (!test::Exists(dir + "/left.png")) GTEST_SKIP() << dir << " is not there";
  const eval::DepthMetrics m = DecodeAgainstTheCamera(dir);
  // Measured: 0.634 of the camera's pixels, median |dz| 4.27 mm, MAE 17.4 mm (without the plane
  // smoothing: 0.634, 6.5 mm, 24.2 mm).
  EXPECT_GT(m.gt_count, 690000);
  EXPECT_GT(m.valid_fraction, 0.62) << "median |dz| " << m.median_abs_error;
  EXPECT_LT(m.median_abs_error, 0.005) << "valid " << m.valid_fraction;
  EXPECT_LT(m.mae, 0.020) << "valid " << m.valid_fraction;
}

}  // namespace
}  // namespace nsl::depth
