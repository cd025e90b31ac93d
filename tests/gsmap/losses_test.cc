#include "nslslam/gsmap/losses.h"

#include <gtest/gtest.h>

#include <random>

#include "nslslam/gsmap/adam.h"
#include "nslslam/gsmap/rasterizer.h"
#include "test_util.h"

namespace nsl::gsmap {
namespace {

Image<Vec3f> RandomImage(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  Image<Vec3f> img(w, h, Vec3f::Zero());
  for (auto& p : img.pixels()) p = Vec3f(u(rng), u(rng), u(rng));
  return img;
}

template <typename LossFn>
void CheckImageGradient(const char* name, Image<Vec3f> x, LossFn loss, const Image<Vec3f>& grad,
                        double eps, double tol) {
  double worst = 0, scale = 0;
  for (size_t i = 0; i < x.size(); i += 7) {
    for (int c = 0; c < 3; ++c) {
      const float v0 = x.data()[i][c];
      x.data()[i][c] = static_cast<float>(v0 + eps);
      const double lp = loss(x);
      x.data()[i][c] = static_cast<float>(v0 - eps);
      const double lm = loss(x);
      x.data()[i][c] = v0;
      const double fd = (lp - lm) / (2 * eps);
      worst = std::max(worst, std::abs(fd - grad.data()[i][c]));
      scale = std::max(scale, std::abs(fd));
    }
  }
  EXPECT_LT(worst, tol * scale) << name << " (max |grad| " << scale << ")";
}

TEST(Losses, SsimGradientMatchesFiniteDifferencesIncludingBorders) {
  const Image<Vec3f> x = RandomImage(23, 17, 1), y = RandomImage(23, 17, 2);
  Image<Vec3f> grad(23, 17, Vec3f::Zero());
  const double l = SsimLoss(x, y, &grad);
  EXPECT_GT(l, 0.5);  // unrelated images
  CheckImageGradient(
      "ssim", x, [&](const Image<Vec3f>& img) { return SsimLoss(img, y, nullptr); }, grad, 1e-3,
      2e-2);
  EXPECT_NEAR(SsimLoss(y, y, nullptr), 0.0, 1e-5);
}

TEST(Losses, L1AndDepthGradients) {
  const Image<Vec3f> x = RandomImage(9, 7, 3), y = RandomImage(9, 7, 4);
  Image<Vec3f> grad(9, 7, Vec3f::Zero());
  L1Loss(x, y, &grad, 0.8f);
  CheckImageGradient(
      "l1", x, [&](const Image<Vec3f>& img) { return 0.8 * L1Loss(img, y, nullptr); }, grad, 1e-4,
      1e-2);
  ImageF32 d(4, 1), a(4, 1), gd(4, 1, 0.0f), ga(4, 1, 0.0f);
  DepthImage t(4, 1);
  d.pixels() = {1.0f, 0.9f, 2.0f, 0.01f};
  a.pixels() = {1.0f, 0.5f, 1.0f, 0.01f};  // the last one is below alpha_min
  t.pixels() = {1.5f, 1.5f, 0.0f, 1.0f};   // the third has no target
  const double l = DepthL1Loss(d, a, t, &gd, &ga, 0.1f);
  EXPECT_NEAR(l, (0.5 + 0.3) / 2, 1e-6);  // mean depth 1.0 and 1.8 against 1.5
  EXPECT_NEAR(gd(0, 0), -0.1f / 2, 1e-7);
  EXPECT_NEAR(gd(1, 0), 0.1f / 2 / 0.5f, 1e-6);
  EXPECT_NEAR(ga(1, 0), -0.1f / 2 * 1.8f / 0.5f, 1e-6);
  EXPECT_EQ(gd(2, 0), 0.0f);
  EXPECT_EQ(gd(3, 0), 0.0f);
}

// PSNR: known values, the rendering clamped to [0, 1], the 120 dB cap, and the size check.
TEST(Losses, PsnrOfKnownImages) {
  Image<Vec3f> target(4, 3, Vec3f::Constant(0.5f));
  Image<Vec3f> render(4, 3, Vec3f::Constant(0.6f));
  EXPECT_NEAR(Psnr(render, target), 20.0, 1e-4);  // mse 0.01
  render.Reset(4, 3, Vec3f::Constant(2.0f));      // clamped to 1: mse 0.25
  EXPECT_NEAR(Psnr(render, target), 10.0 * std::log10(4.0), 1e-4);
  EXPECT_NEAR(Psnr(target, target), 120.0, 1e-9);
  test::ExpectErrorContaining([&] { Psnr(Image<Vec3f>(2, 3, Vec3f::Zero()), target); }, {"psnr"});
}

TEST(Adam, FitsGaussiansToATargetRender) {
  // Render a target from known Gaussians, perturb colours and opacities, and fit them back with
  // the rasterizer's gradients of an L1 loss: the loss must fall substantially.
  ThreadPool pool(2);
  GaussianParams truth;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int i = 0; i < 60; ++i) {
    truth.Append(Vec3f(0.5f * u(rng), 0.4f * u(rng), 2.0f + 0.3f * u(rng)),
                 Vec3f::Constant(std::log(0.07f)), Vec4f(1, 0, 0, 0), 1.0f,
                 Vec3f(0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng)));
  }
  RenderView view;
  view.camera = PinholeCamera(50, 50, 31.5, 23.5, 64, 48);
  Rasterizer r;
  const Image<Vec3f> target = r.Forward(truth, view, pool).color;
  GaussianParams p = truth;
  for (size_t i = 0; i < p.size(); ++i) p.colors[i] = Vec3f::Constant(0.5f);
  LearningRates lr;
  lr.appearance = 0.02;
  Adam adam;
  GaussianGrads g;
  double first = 0, last = 0;
  for (int it = 0; it < 150; ++it) {
    const RenderOutput& out = r.Forward(p, view, pool);
    Image<Vec3f> dc(64, 48, Vec3f::Zero());
    const double l = L1Loss(out.color, target, &dc);
    if (it == 0) first = l;
    last = l;
    r.Backward(p, view, dc, {}, {}, &g, pool);
    adam.Step(&p, g, lr);
  }
  EXPECT_LT(last, 0.25 * first) << first << " -> " << last;
  // Pruning keeps moments aligned.
  std::vector<bool> keep(p.size(), true);
  keep[3] = false;
  adam.Compact(keep);
  EXPECT_EQ(adam.size(), p.size() - 1);
}

}  // namespace
}  // namespace nsl::gsmap

#include "nslslam/gsmap/convert.h"

namespace nsl::gsmap {
namespace {

TEST(PlyConvert, RoundTripThroughTheStandardLayout) {
  test::TempDir dir;
  GaussianParams p;
  p.Append(Vec3f(1, 2, 3), Vec3f(-3, -4, -5), Vec4f(0.9f, 0.1f, -0.2f, 0.3f), 0.7f,
           Vec3f(0.2f, 0.5f, 0.9f));
  p.Append(Vec3f(-1, 0, 2), Vec3f(-2, -2, -6), Vec4f(1, 0, 0, 0), -1.5f, Vec3f(1, 0, 0));
  io::WriteGaussians(dir / "g.ply", ToGaussianCloud(p));
  const GaussianParams q = FromGaussianCloud(io::ReadGaussians(dir / "g.ply"));
  ASSERT_EQ(q.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(q.means[i], p.means[i]);
    EXPECT_EQ(q.rotations[i], p.rotations[i]);
    EXPECT_EQ(q.opacity_logits[i], p.opacity_logits[i]);
    EXPECT_LT((q.colors[i] - p.colors[i]).norm(), 1e-6f);
  }
}

}  // namespace
}  // namespace nsl::gsmap
