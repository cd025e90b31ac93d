#include "nslslam/gsmap/rasterizer.h"

#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "test_util.h"

namespace nsl::gsmap {
namespace {

// A small scene in front of a camera at the origin looking down +z.
GaussianParams RandomScene(int n, uint32_t seed, float opacity_logit_mean = 0.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  GaussianParams g;
  for (int i = 0; i < n; ++i) {
    const Vec3f mean(0.6f * u(rng), 0.45f * u(rng), 2.0f + 0.8f * u(rng));
    const Vec3f log_scale(std::log(0.08f + 0.04f * u(rng)), std::log(0.06f + 0.03f * u(rng)),
                          std::log(0.05f + 0.02f * u(rng)));
    const Vec4f q = Vec4f(1.0f + 0.3f * u(rng), 0.4f * u(rng), 0.4f * u(rng), 0.4f * u(rng));
    g.Append(mean, log_scale, q, opacity_logit_mean + 0.5f * u(rng),
             Vec3f(0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng)));
  }
  return g;
}

// The kernel sets to test: the four-lane one always, the eight-lane one where it runs.
std::vector<std::string> Kernels() {
  std::vector<std::string> k = {"sse2"};
  if (RasterKernelName() == "avx2") k.push_back("avx2");
  return k;
}

RenderView View(int w = 48, int h = 36) {
  RenderView v;
  v.camera = PinholeCamera(40, 40, (w - 1) / 2.0, (h - 1) / 2.0, w, h);
  v.cam_from_world = SE3::Exp((Vec6() << 0.02, -0.03, 0.01, 0.05, -0.02, 0.1).finished());
  return v;
}

// Naive reference: every pixel composites every visible Gaussian whose rectangle holds it, in
// global (depth, index) order, with the same arithmetic as the tiled kernel (including its
// exponential, RasterExp).
RenderOutput NaiveComposite(const GaussianParams& params, const std::vector<Projected>& pr,
                            const RenderView& view, const RasterOptions& o) {
  std::vector<int> order;
  for (size_t i = 0; i < pr.size(); ++i)
    if (pr[i].visible) order.push_back(static_cast<int>(i));
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return pr[a].z < pr[b].z || (pr[a].z == pr[b].z && a < b); });
  const int W = view.camera.width, H = view.camera.height;
  RenderOutput out;
  out.color.Reset(W, H, Vec3f::Zero());
  out.depth.Reset(W, H, 0.0f);
  out.alpha.Reset(W, H, 0.0f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      float T = 1.0f, D = 0, A = 0;
      Vec3f C = Vec3f::Zero();
      for (int id : order) {
        const Projected& p = pr[id];
        if (x < p.x0 || x >= p.x1 || y < p.y0 || y >= p.y1) continue;
        const float dx = x - p.u, dy = y - p.v;
        const float power =
            -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) - p.conic_b * dx * dy;
        if (power > 0) continue;
        const float alpha = std::min(o.max_alpha, p.opacity * RasterExp(power));
        if (alpha < o.min_alpha) continue;
        const float test_t = T * (1.0f - alpha);
        if (test_t < o.min_transmittance) break;
        const float w = alpha * T;
        C += w * params.colors[id];
        D += w * p.z;
        A += w;
        T = test_t;
      }
      out.color(x, y) = C;
      out.depth(x, y) = D;
      out.alpha(x, y) = A;
    }
  return out;
}

// Needle-like Gaussians (one scale 30x the others) with a wide opacity range: their ellipses
// are thin and oblique, which exercises the tile and row-span culling near its margins.
GaussianParams ThinScene(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  GaussianParams g;
  for (int i = 0; i < n; ++i) {
    const Vec3f mean(0.6f * u(rng), 0.45f * u(rng), 2.0f + 0.8f * u(rng));
    const Vec3f log_scale(std::log(0.15f), std::log(0.005f), std::log(0.005f));
    const Vec4f q(1.0f, 0.1f * u(rng), 0.1f * u(rng), 1.5f * u(rng));
    g.Append(mean, log_scale, q, 3.0f * u(rng), Vec3f(0.5f + 0.4f * u(rng), 0.5f, 0.3f));
  }
  return g;
}

TEST(Rasterizer, TiledForwardEqualsNaiveReferenceExactly) {
  ThreadPool pool(2);
  const RenderView view = View(70, 50);
  for (int scene = 0; scene < 2; ++scene) {
    const GaussianParams g = scene == 0 ? RandomScene(300, 7, 1.0f) : ThinScene(300, 8);
    for (const std::string& kernel : Kernels())
      for (int tile : {4, 7, 16, 64}) {
        for (float min_alpha : {1.0f / 255.0f, 0.0f, 0.05f}) {
          RasterOptions o;
          o.tile_size = tile;
          o.min_alpha = min_alpha;
          Rasterizer r(o, kernel);
          const RenderOutput out = r.Forward(g, view, pool);
          const RenderOutput ref = NaiveComposite(g, r.projected(), view, o);
          SCOPED_TRACE(testing::Message() << kernel << " scene " << scene << " tile " << tile
                                          << " min_alpha " << min_alpha);
          EXPECT_EQ(out.color, ref.color);
          EXPECT_EQ(out.depth, ref.depth);
          EXPECT_EQ(out.alpha, ref.alpha);
          EXPECT_GT(r.evaluations(), 0u);
          float max_alpha = 0;
          for (float a : out.alpha.pixels()) max_alpha = std::max(max_alpha, a);
          EXPECT_GT(max_alpha, 0.9f);  // opaque somewhere: early termination is exercised
        }
      }
  }
}

TEST(Rasterizer, RasterExpIsCloseToExp) {
  for (float x = -86.0f; x <= 88.0f; x += 0.0137f) {
    const double e = std::exp(static_cast<double>(x));
    EXPECT_NEAR(RasterExp(x) / e, 1.0, 1e-6) << x;
  }
  EXPECT_EQ(RasterExp(0.0f), 1.0f);
}

TEST(Rasterizer, ProjectionOfAnIsotropicGaussianOnTheAxis) {
  ThreadPool pool(1);
  Rasterizer r;
  GaussianParams g;
  g.Append(Vec3f(0, 0, 2), Vec3f::Constant(std::log(0.1f)), Vec4f(1, 0, 0, 0), 10.0f,
           Vec3f(1, 0.5f, 0.25f));
  RenderView view = View(64, 48);
  view.cam_from_world = SE3();
  const RenderOutput& out = r.Forward(g, view, pool);
  const Projected& p = r.projected()[0];
  ASSERT_TRUE(p.visible);
  EXPECT_NEAR(p.u, view.camera.cx, 1e-5);
  const float var = 40.0f * 40.0f * 0.01f / 4.0f + 0.3f;  // (f s / z)^2 + dilation
  EXPECT_NEAR(p.conic_a, 1.0f / var, 1e-5);
  EXPECT_NEAR(p.conic_b, 0.0f, 1e-6);
  // Opacity ~1 clamps alpha at 0.99 at the centre; depth over alpha is the Gaussian's depth.
  const int cx = 31, cy = 23;
  EXPECT_NEAR(out.depth(cx, cy) / out.alpha(cx, cy), 2.0f, 1e-5);
  EXPECT_NEAR(out.color(cx, cy).x(), out.alpha(cx, cy), 1e-6);
  // Behind the camera: culled.
  g.means[0] = Vec3f(0, 0, -1);
  r.Forward(g, view, pool);
  EXPECT_FALSE(r.projected()[0].visible);
}

// Loss L = sum_px wc . C + wd D + wa A with fixed random weights, so dL/dOutputs = weights.
struct Loss {
  Image<Vec3f> wc;
  ImageF32 wd, wa;
  explicit Loss(const RenderView& v, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1);
    const int W = v.camera.width, H = v.camera.height;
    wc.Reset(W, H, Vec3f::Zero());
    wd.Reset(W, H, 0.0f);
    wa.Reset(W, H, 0.0f);
    for (size_t i = 0; i < wc.size(); ++i) {
      wc.data()[i] = Vec3f(u(rng), u(rng), u(rng));
      wd.data()[i] = 0.3f * u(rng);
      wa.data()[i] = u(rng);
    }
  }
  double operator()(const RenderOutput& o) const {
    double l = 0;
    for (size_t i = 0; i < wc.size(); ++i) {
      l += wc.data()[i].cast<double>().dot(o.color.data()[i].cast<double>()) +
           static_cast<double>(wd.data()[i]) * o.depth.data()[i] +
           static_cast<double>(wa.data()[i]) * o.alpha.data()[i];
    }
    return l;
  }
};

// Compares analytic and central finite-difference gradients of one parameter block.
template <typename Get>
void CheckBlock(const char* name, GaussianParams g, const RenderView& view, const Loss& loss,
                const std::vector<float>& analytic, Get get, float eps, ThreadPool& pool,
                const RasterOptions& options, const std::string& kernel) {
  Rasterizer r(options, kernel);
  std::vector<float> numeric(analytic.size());
  for (size_t k = 0; k < analytic.size(); ++k) {
    float& v = get(g, k);
    const float v0 = v;
    v = v0 + eps;
    const double lp = loss(r.Forward(g, view, pool));
    v = v0 - eps;
    const double lm = loss(r.Forward(g, view, pool));
    v = v0;
    numeric[k] = static_cast<float>((lp - lm) / (2 * eps));
  }
  double dot = 0, na = 0, nn = 0, err = 0;
  for (size_t k = 0; k < analytic.size(); ++k) {
    dot += analytic[k] * numeric[k];
    na += analytic[k] * analytic[k];
    nn += numeric[k] * numeric[k];
    err += (analytic[k] - numeric[k]) * (analytic[k] - numeric[k]);
  }
  ASSERT_GT(nn, 0) << name;
  EXPECT_GT(dot / std::sqrt(na * nn), 0.9999) << name;
  EXPECT_LT(std::sqrt(err / nn), 0.01) << name;
}

TEST(Rasterizer, BackwardMatchesFiniteDifferences) {
  ThreadPool pool(2);
  const RenderView view = View(40, 30);
  // Moderate opacities keep alpha away from the clamp and the cut-offs.
  const GaussianParams g = RandomScene(12, 3, -0.5f);
  const Loss loss(view, 9);
  // A wide footprint and no alpha cut-off make the rendered images smooth functions of the
  // parameters (the cut-offs are steps that finite differences would pick up).
  RasterOptions o;
  o.radius_sigmas = 6.0f;
  o.min_alpha = 0.0f;
  for (const std::string& kernel : Kernels()) {
    SCOPED_TRACE(kernel);
    Rasterizer r(o, kernel);
    r.Forward(g, view, pool);
    GaussianGrads grads;
    r.Backward(g, view, loss.wc, loss.wd, loss.wa, &grads, pool);
    const size_t n = g.size();
    auto flat3 = [&](const std::vector<Vec3f>& v) {
      std::vector<float> f;
      for (const auto& x : v) f.insert(f.end(), {x[0], x[1], x[2]});
      return f;
    };
    std::vector<float> rot;
    for (const auto& x : grads.rotations) rot.insert(rot.end(), {x[0], x[1], x[2], x[3]});
    CheckBlock(
        "means", g, view, loss, flat3(grads.means),
        [](GaussianParams& p, size_t k) -> float& { return p.means[k / 3][k % 3]; }, 1e-3f, pool, o,
        kernel);
    CheckBlock(
        "log_scales", g, view, loss, flat3(grads.log_scales),
        [](GaussianParams& p, size_t k) -> float& { return p.log_scales[k / 3][k % 3]; }, 2e-3f,
        pool, o, kernel);
    CheckBlock(
        "rotations", g, view, loss, rot,
        [](GaussianParams& p, size_t k) -> float& { return p.rotations[k / 4][k % 4]; }, 2e-3f,
        pool, o, kernel);
    CheckBlock(
        "opacity", g, view, loss, grads.opacity_logits,
        [](GaussianParams& p, size_t k) -> float& { return p.opacity_logits[k]; }, 2e-3f, pool, o,
        kernel);
    CheckBlock(
        "colors", g, view, loss, flat3(grads.colors),
        [](GaussianParams& p, size_t k) -> float& { return p.colors[k / 3][k % 3]; }, 1e-2f, pool,
        o, kernel);
    EXPECT_EQ(grads.means.size(), n);
  }
}

TEST(Rasterizer, ResultsDoNotDependOnTheThreadCount) {
  const RenderView view = View(64, 40);
  const GaussianParams g = RandomScene(200, 5);
  const Loss loss(view, 4);
  ThreadPool p1(1), p3(3);
  Rasterizer r1, r3;
  const RenderOutput a = r1.Forward(g, view, p1);
  const RenderOutput b = r3.Forward(g, view, p3);
  EXPECT_EQ(a.color, b.color);
  GaussianGrads g1, g3;
  r1.Backward(g, view, loss.wc, loss.wd, loss.wa, &g1, p1);
  r3.Backward(g, view, loss.wc, loss.wd, loss.wa, &g3, p3);
  for (size_t i = 0; i < g.size(); ++i) {
    EXPECT_LT((g1.means[i] - g3.means[i]).norm(), 1e-4f * (1.0f + g1.means[i].norm()));
  }
  test::ExpectErrorContaining(
      [&] { r1.Backward(RandomScene(3, 1), view, loss.wc, loss.wd, loss.wa, &g1, p1); },
      {"Backward"});
}

// The eight-lane kernels render the same images bit for bit and the same gradients up to the
// order of float additions (bench-like scene: small Gaussians, every tile size).
TEST(Rasterizer, Avx2AndSse2KernelsAgree) {
  if (RasterKernelName() != "avx2") GTEST_SKIP() << "no AVX2 on this CPU/build";
  ThreadPool pool(2);
  const RenderView view = View(70, 50);
  const GaussianParams g = RandomScene(400, 11, 1.0f);
  const Loss loss(view, 12);
  for (int tile : {4, 7, 16, 64}) {
    SCOPED_TRACE(tile);
    RasterOptions o;
    o.tile_size = tile;
    Rasterizer a(o, "sse2"), b(o, "avx2");
    EXPECT_STREQ(a.kernel(), "sse2");
    EXPECT_STREQ(b.kernel(), "avx2");
    const RenderOutput oa = a.Forward(g, view, pool);
    const RenderOutput ob = b.Forward(g, view, pool);
    EXPECT_EQ(oa.color, ob.color);
    EXPECT_EQ(oa.depth, ob.depth);
    EXPECT_EQ(oa.alpha, ob.alpha);
    GaussianGrads ga, gb;
    a.Backward(g, view, loss.wc, loss.wd, loss.wa, &ga, pool);
    b.Backward(g, view, loss.wc, loss.wd, loss.wa, &gb, pool);
    const auto close = [](const auto& x, const auto& y) {
      return (x - y).norm() <= 1e-4f * (1.0f + x.norm());
    };
    for (size_t i = 0; i < g.size(); ++i) {
      EXPECT_TRUE(close(ga.means[i], gb.means[i])) << i;
      EXPECT_TRUE(close(ga.log_scales[i], gb.log_scales[i])) << i;
      EXPECT_TRUE(close(ga.rotations[i], gb.rotations[i])) << i;
      EXPECT_TRUE(close(ga.colors[i], gb.colors[i])) << i;
      EXPECT_NEAR(ga.opacity_logits[i], gb.opacity_logits[i],
                  1e-4f * (1.0f + std::abs(ga.opacity_logits[i])))
          << i;
    }
  }
  test::ExpectErrorContaining([] { Rasterizer r(RasterOptions{}, "avx512"); }, {"unknown kernel"});
}

}  // namespace
}  // namespace nsl::gsmap
