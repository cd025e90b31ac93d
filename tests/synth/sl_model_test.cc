#include "nslslam/synth/sl_model.h"

#include <gtest/gtest.h>

#include "nslslam/synth/pattern.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/synthesizer.h"
#include "nslslam/synth/trajectory_gen.h"
#include "test_util.h"

namespace nsl::synth {
namespace {

struct View {
  Scene scene = BuildPreset("room1", 2);
  RayCaster caster{scene};
  ThreadPool pool{2};
  SynthOptions opts;
  Rig rig;
  SE3 pose;
  GBuffer g;
  View(int w = 212, int h = 120) {
    opts.width = w;
    opts.height = h;
    rig = MakeSynthRig(opts);
    const Vec3 c = scene.room.center();
    pose = LookAt(Vec3(c.x() - 0.5, c.y(), 1.3), Vec3(c.x() + 2.0, c.y() + 0.4, 0.6));
    g = caster.Render(rig.ir_left, pose, pool);
  }
  LitFunction Lit() {
    const Vec3f centre = (pose * rig.left_from_right.Translation()).cast<float>();
    return [this, centre](int x, int y, const Eigen::Vector3d&) {
      return !caster.Occluded(centre, g.point(x, y), 2e-3f);
    };
  }
};

// The geometry check of the model: the projector coordinate of every lit pixel is where ground
// truth depth puts it, u_p = u - f B / z on the same row (rectified, no rotation).
TEST(SlModel, PatternLandsWhereGroundTruthDisparityPutsIt) {
  View v;
  const PinholeCamera& cam = v.rig.ir_left;
  const double fB = cam.fx * v.rig.baseline();
  // A horizontal ramp: the IR value encodes the projector column exactly.
  ImageF32 ramp(cam.width, cam.height);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) ramp(x, y) = static_cast<float>(x) / (cam.width - 1);
  const ProjectorSample s = SampleProjector(v.g.depth, cam, v.rig.left_from_right.Inverse(),
                                            v.rig.right, ramp, v.Lit(), &v.pool);
  SlModelOptions o;
  o.alpha = 0;
  o.eta = 0;
  o.gamma = 1;
  o.retinex = false;
  const ImageF32 one(cam.width, cam.height, 1.0f);
  const ImageF32 ir = ComposeIr(one, one, s, 1.0, o);
  double sum = 0;
  int n = 0;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      if (s.zp(x, y) <= 0) continue;
      const double expected_u = x - fB / v.g.depth(x, y);
      const double implied_u = ir(x, y) * (cam.width - 1);
      sum += std::abs(implied_u - expected_u);
      EXPECT_NEAR(s.v_p(x, y), y, 1e-3);
      ++n;
    }
  ASSERT_GT(n, cam.width * cam.height / 2);
  EXPECT_LT(sum / n, 0.1) << "mean error in projector pixels";
}

// End to end through the dot pattern: a noise-free render equals the pattern warped by the
// ground-truth disparity, wherever the projector sees the point.
TEST(SlModel, NoiseFreeRenderIsThePatternWarpedByGroundTruthDisparity) {
  View v;
  const PinholeCamera& cam = v.rig.ir_left;
  const ImageF32 pattern = ToFloat(GenerateDotPattern(cam.width, cam.height, 5));
  const ProjectorSample s = SampleProjector(v.g.depth, cam, v.rig.left_from_right.Inverse(),
                                            v.rig.right, pattern, v.Lit(), &v.pool);
  SlModelOptions o;
  o.alpha = 0;
  o.eta = 0;
  o.retinex = false;
  const ImageF32 one(cam.width, cam.height, 1.0f);
  const ImageF32 ir = ComposeIr(one, one, s, 1.0, o);
  const double fB = cam.fx * v.rig.baseline();
  double err = 0;
  int n = 0, unlit = 0;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      if (s.zp(x, y) <= 0) {
        ++unlit;
        EXPECT_EQ(ir(x, y), 0.0f);  // no pattern where the projector cannot see
        continue;
      }
      const float warped = SampleBilinear(pattern, x - fB / v.g.depth(x, y), y);
      err += std::abs(ir(x, y) - warped);
      ++n;
    }
  EXPECT_LT(err / n, 1e-4);
  EXPECT_GT(unlit, 0);  // some projector shadow exists in a furnished room
}

TEST(SlModel, BetaCalibrationKeepsSaturationLowAndContrastHigh) {
  View v;
  const PinholeCamera& cam = v.rig.ir_left;
  SlModelOptions o;
  ImageRgb8 rgb(cam.width, cam.height);
  for (size_t i = 0; i < rgb.size(); ++i) {
    const Vec3f a = v.g.albedo.data()[i] * 255.0f;
    rgb.data()[i] =
        Rgb8{static_cast<uint8_t>(a.x()), static_cast<uint8_t>(a.y()), static_cast<uint8_t>(a.z())};
  }
  const ImageF32 lum = Luminance(rgb);
  const ImageF32 refl = RetinexReflectance(lum, o.retinex_sigma);
  const ImageF32 pattern = ToFloat(GenerateDotPattern(cam.width, cam.height, 5));
  const ProjectorSample s = SampleProjector(v.g.depth, cam, v.rig.left_from_right.Inverse(),
                                            v.rig.right, pattern, v.Lit(), &v.pool);
  const double beta = CalibrateBeta(lum, refl, s, o);
  EXPECT_GT(beta, 0.1);
  const ImageF32 ir = ComposeIr(lum, refl, s, beta, o);
  size_t sat = 0;
  for (size_t i = 0; i < ir.size(); ++i) sat += ir.data()[i] >= 1.0f;
  EXPECT_LE(static_cast<double>(sat) / ir.size(), o.saturation_target + 1e-9);
  // Dots stand out: bright dot pixels versus the gaps between them.
  std::vector<float> vals(ir.pixels());
  std::sort(vals.begin(), vals.end());
  EXPECT_GT(vals[vals.size() * 95 / 100] - vals[vals.size() * 30 / 100], 0.25f);
}

TEST(SlModel, RetinexSeparatesReflectanceFromSmoothIllumination) {
  ImageF32 lum(64, 64);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x)
      lum(x, y) = (0.2f + 0.6f * x / 63.0f) * ((x / 8 + y / 8) % 2 ? 1.0f : 0.5f);
  const ImageF32 r = RetinexReflectance(lum, 12.0);
  // Neighbouring squares differ by the albedo ratio (2x) regardless of the illumination ramp,
  // which the luminance ratio still contains.
  EXPECT_NEAR(r(20, 4) / r(28, 4), 0.5, 0.03);
  EXPECT_NEAR(r(44, 4) / r(52, 4), 2.0, 0.1);
  EXPECT_GT(std::abs(lum(44, 4) / lum(52, 4) - 2.0), 0.15);
  SlModelOptions o;
  o.alpha = -1;
  test::ExpectErrorContaining([&] { o.Validate(); }, {"alpha must be non-negative"});
}

TEST(SlModel, DepthMapVisibilityMatchesRayCastShadowsMostly) {
  View v;
  const PinholeCamera& cam = v.rig.ir_left;
  const SE3 proj_from_cam = v.rig.left_from_right.Inverse();
  const LitFunction zbuf = DepthMapVisibility(v.g.depth, cam, proj_from_cam, v.rig.right);
  const LitFunction rays = v.Lit();
  int agree = 0, n = 0;
  for (int y = 0; y < cam.height; y += 2)
    for (int x = 0; x < cam.width; x += 2) {
      const Vec3 xc = cam.Backproject(x, y, v.g.depth(x, y));
      const Vec2 uv = v.rig.right.Project(proj_from_cam * xc);
      if (!v.rig.right.InImage(uv)) continue;
      agree += zbuf(x, y, xc) == rays(x, y, xc);
      ++n;
    }
  EXPECT_GT(static_cast<double>(agree) / n, 0.97);
}

TEST(Patterns, ProceduralAndFileBackedPatterns) {
  const ImageU8 d = GenerateDotPattern(200, 100, 1);
  const ImageU8 k = GenerateSpeckle(200, 100, 1);
  auto fill = [](const ImageU8& p) {
    size_t bright = 0;
    for (auto v : p.pixels()) bright += v > 128;
    return static_cast<double>(bright) / p.size();
  };
  EXPECT_GT(fill(d), 0.03);
  EXPECT_LT(fill(d), 0.4);
  EXPECT_GT(fill(k), 0.03);
  EXPECT_EQ(GenerateDotPattern(200, 100, 1), d);
  const ImageU8 fit = FitPattern(d, 300, 50);  // tiles horizontally, crops vertically
  EXPECT_EQ(fit.width(), 300);
  EXPECT_EQ(fit(50, 0), d(0, 25));  // centred: 50 columns of mirrored tiling on each side
  EXPECT_EQ(fit(49, 0), d(0, 25));
  EXPECT_EQ(fit(48, 7), d(1, 32));
  test::ExpectErrorContaining([] { MakePattern("nope.png", 10, 10, 0); }, {"nope.png"});
  const std::string real = test::SharedDir() + "/data/patterns/D435.png";
  if (test::Exists(real)) {
    const ImageU8 p = MakePattern(real, 848, 480, 0);
    EXPECT_EQ(p.width(), 848);
    EXPECT_GT(fill(p), 0.01);
  }
}

}  // namespace
}  // namespace nsl::synth
