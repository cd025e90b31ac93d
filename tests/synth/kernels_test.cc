// The synthesis kernels that trade a plain formulation for speed give the plain one's values
// exactly: packet shadow rays, renders into reused buffers, four-lane value noise, the sRGB
// table, pre-drawn sensor noise.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "nslslam/synth/point_rows.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/scene.h"
#include "nslslam/synth/sl_model.h"
#include "nslslam/synth/srgb.h"
#include "nslslam/synth/trajectory_gen.h"

namespace nsl::synth {
namespace {

struct RoomView {
  Scene scene = BuildPreset("room1", 3);
  RayCaster caster{scene};
  ThreadPool pool{2};
  PinholeCamera cam{150, 150, 105.5, 59.5, 212, 120};
  SE3 pose;
  RoomView() {
    const Vec3 c = scene.room.center();
    pose = LookAt(Vec3(c.x() - 0.6, c.y() - 0.2, 1.2), Vec3(c.x() + 2.0, c.y() + 0.5, 0.5));
  }
};

TEST(RayCaster, PacketShadowRaysAreTheSingleRaysResults) {
  RoomView v;
  const GBuffer g = v.caster.Render(v.cam, v.pose, v.pool);
  // Towards the projector 8 cm to the right (few shadows), and from two points low in corners of
  // the room that furniture hides much of the view from; plus segments shorter than 2 eps.
  const Vec3f proj = (v.pose * Vec3(0.08, 0, 0)).cast<float>();
  int blocked = 0, traced = 0;
  for (const Vec3f& from : {proj, Vec3f(0.3f, 0.3f, 0.3f), Vec3f(4.7f, 3.7f, 0.4f)}) {
    std::vector<Vec3f> to(g.point.pixels());
    to.push_back(from + Vec3f(1e-3f, 0, 0));  // shorter than 2 eps: free
    to.push_back(from);
    to.resize(to.size() - 3);  // a count that is not a multiple of 16
    std::vector<uint8_t> occluded(to.size(), 7);
    v.caster.OccludedFrom(from, to.data(), static_cast<int>(to.size()), 2e-3f, occluded.data());
    for (size_t i = 0; i < to.size(); ++i) {
      ASSERT_EQ(occluded[i], v.caster.Occluded(from, to[i], 2e-3f) ? 1 : 0) << i;
      blocked += occluded[i];
    }
    traced += static_cast<int>(to.size());
  }
  EXPECT_GT(blocked, 1000);  // the test sees both outcomes
  EXPECT_LT(blocked, traced - 1000);
}

TEST(PointRows, ArraysGiveThePointByPointTransformAndProjection) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  const PinholeCamera cam(431.2, 433.9, 211.5, 119.5, 424, 240);
  const size_t n = 1001;  // odd: the vector loop's scalar tail too
  std::vector<double> x(n), y(n), z(n), tx(n), ty(n), tz(n), pu(n), pv(n);
  for (int trial = 0; trial < 20; ++trial) {
    Vec6 xi;
    for (int k = 0; k < 6; ++k) xi[k] = (trial == 0 ? 0.0 : 0.7) * u(rng);
    const SE3 T = trial == 1 ? SE3::Trans(0.08, 0, 0).Inverse() : SE3::Exp(xi);
    for (size_t i = 0; i < n; ++i) {
      x[i] = 3 * u(rng);
      y[i] = 2 * u(rng);
      z[i] = i % 97 == 0 ? 0.0 : 0.3 + 4 * std::abs(u(rng));  // some pixels without depth
    }
    TransformPoints(T, n, x.data(), y.data(), z.data(), tx.data(), ty.data(), tz.data());
    ProjectPoints(cam, n, tx.data(), ty.data(), tz.data(), pu.data(), pv.data());
    for (size_t i = 0; i < n; ++i) {
      const Vec3 want = T * Vec3(x[i], y[i], z[i]);
      ASSERT_EQ(tx[i], want.x()) << trial << " " << i;
      ASSERT_EQ(ty[i], want.y());
      ASSERT_EQ(tz[i], want.z());
      if (want.z() <= 1e-6) continue;
      const Vec2 uv = cam.Project(want);
      ASSERT_EQ(pu[i], uv.x());
      ASSERT_EQ(pv[i], uv.y());
    }
  }
}

TEST(RayCaster, RenderIntoWritesTheAskedPartsExactlyAsRender) {
  RoomView v;
  const GBuffer ref = v.caster.Render(v.cam, v.pose, v.pool);
  const Vec3f junk(7, 7, 7);
  GBuffer g;  // reused: every pixel of an asked part is overwritten
  g.depth.Reset(v.cam.width, v.cam.height, -3.0f);
  g.triangle.Reset(v.cam.width, v.cam.height, 12345);
  g.point.Reset(v.cam.width, v.cam.height, junk);
  g.normal.Reset(v.cam.width, v.cam.height, junk);
  v.caster.RenderInto(v.cam, v.pose, v.pool, RayCaster::kDepth | RayCaster::kPoint, &g);
  EXPECT_EQ(g.depth, ref.depth);
  EXPECT_EQ(g.point, ref.point);
  EXPECT_TRUE(g.albedo.empty());           // not asked, not made
  EXPECT_EQ(g.triangle.data()[0], 12345);  // not asked, left alone
  EXPECT_EQ(g.normal.data()[g.normal.size() - 1], junk);
  v.caster.RenderInto(v.cam, v.pose, v.pool, RayCaster::kAllParts, &g);
  EXPECT_EQ(g.depth, ref.depth);
  EXPECT_EQ(g.triangle, ref.triangle);
  EXPECT_EQ(g.point, ref.point);
  EXPECT_EQ(g.normal, ref.normal);
  EXPECT_EQ(g.albedo, ref.albedo);
  // A camera outside the room looking away misses everywhere: misses are written too.
  const SE3 outside = LookAt(Vec3(50, 50, 50), Vec3(100, 100, 100));
  v.caster.RenderInto(v.cam, outside, v.pool, RayCaster::kAllParts, &g);
  const GBuffer miss = v.caster.Render(v.cam, outside, v.pool);
  EXPECT_EQ(g.depth, miss.depth);
  EXPECT_EQ(g.triangle, miss.triangle);
  EXPECT_EQ(g.albedo, miss.albedo);
  EXPECT_EQ(g.depth.data()[0], 0.0f);
}

TEST(RayCaster, RenderRowsIntoGivesEachRowItsOwnPose) {
  RoomView v;
  const SE3 other = v.pose * SE3::Exp((Vec6() << 0.05, -0.02, 0.03, 0.02, 0.04, -0.01).finished());
  const GBuffer a = v.caster.Render(v.cam, v.pose, v.pool);
  const GBuffer b = v.caster.Render(v.cam, other, v.pool);
  // Rows alternate in blocks of 3 (not the caster's 4-row tiles), so that tiles mix poses.
  std::vector<SE3> rows(static_cast<size_t>(v.cam.height));
  for (int y = 0; y < v.cam.height; ++y) rows[y] = (y / 3) % 2 ? other : v.pose;
  GBuffer g;
  v.caster.RenderRowsInto(v.cam, rows, v.pool, RayCaster::kAllParts, &g);
  for (int y = 0; y < v.cam.height; ++y) {
    const GBuffer& want = (y / 3) % 2 ? b : a;
    for (int x = 0; x < v.cam.width; ++x) {
      ASSERT_EQ(g.depth(x, y), want.depth(x, y)) << x << " " << y;
      ASSERT_EQ(g.triangle(x, y), want.triangle(x, y));
      ASSERT_EQ(g.point(x, y), want.point(x, y));
      ASSERT_EQ(g.normal(x, y), want.normal(x, y));
      ASSERT_EQ(g.albedo(x, y), want.albedo(x, y));
    }
  }
  EXPECT_NE(a.depth, b.depth);
  rows.pop_back();
  EXPECT_THROW(v.caster.RenderRowsInto(v.cam, rows, v.pool, RayCaster::kDepth, &g), Error);
}

// The value noise and textures as first written: one octave after the other, scalar.
namespace reference {
uint32_t Hash(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = seed * 0x9E3779B1u;
  h ^= static_cast<uint32_t>(x) * 0x85EBCA77u;
  h = (h << 13) | (h >> 19);
  h ^= static_cast<uint32_t>(y) * 0xC2B2AE3Du;
  h = (h << 17) | (h >> 15);
  h ^= static_cast<uint32_t>(z) * 0x27D4EB2Fu;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}
float Lattice(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  return static_cast<float>(Hash(x, y, z, seed) & 0xFFFFFFu) / static_cast<float>(0xFFFFFF);
}
float Smooth(float t) { return t * t * (3.0f - 2.0f * t); }
float Noise(const Vec3f& p, uint32_t seed) {
  const float fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int32_t x = static_cast<int32_t>(fx), y = static_cast<int32_t>(fy),
                z = static_cast<int32_t>(fz);
  const float tx = Smooth(p.x() - fx), ty = Smooth(p.y() - fy), tz = Smooth(p.z() - fz);
  float c[2][2][2];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 2; ++k) c[i][j][k] = Lattice(x + i, y + j, z + k, seed);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float x00 = lerp(c[0][0][0], c[1][0][0], tx), x10 = lerp(c[0][1][0], c[1][1][0], tx);
  const float x01 = lerp(c[0][0][1], c[1][0][1], tx), x11 = lerp(c[0][1][1], c[1][1][1], tx);
  return lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
}
float Fbm(const Vec3f& p, uint32_t seed, int octaves) {
  float sum = 0, amp = 0.5f, norm = 0;
  Vec3f q = p;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * Noise(q, seed + 101u * static_cast<uint32_t>(o));
    norm += amp;
    amp *= 0.5f;
    q *= 2.03f;
  }
  return sum / norm;
}
Vec3f Mix(const Vec3f& a, const Vec3f& b, float t) { return a + (b - a) * t; }
Vec3f Texture(const Material& m, const Vec3f& p) {
  const Vec3f q = p / std::max(m.scale, 1e-4f);
  switch (m.kind) {
    case TextureKind::kNoise:
      return Mix(m.color_a, m.color_b, Fbm(q, m.seed, 4));
    case TextureKind::kChecker: {
      const int s = static_cast<int>(std::floor(q.x() + 1e-4f)) +
                    static_cast<int>(std::floor(q.y() + 1e-4f)) +
                    static_cast<int>(std::floor(q.z() + 1e-4f));
      const Vec3f base = (s & 1) ? m.color_a : m.color_b;
      return base * (0.85f + 0.3f * Fbm(q * 4.0f, m.seed, 2));
    }
    case TextureKind::kStripes: {
      const float w = q.x() + 0.8f * q.y() + 2.5f * Fbm(q * 0.5f, m.seed, 3);
      const float t = 0.5f + 0.5f * std::sin(6.2831853f * w);
      return Mix(m.color_a, m.color_b, t * t);
    }
    case TextureKind::kBlotches: {
      const float n = Fbm(q, m.seed, 3);
      const float n2 = Noise(q * 2.7f, m.seed + 7u);
      Vec3f c = n > 0.5f ? m.color_a : m.color_b;
      if (n2 > 0.72f) c = Vec3f(1.0f, 1.0f, 1.0f) - c * 0.8f;
      return c;
    }
    default:
      return m.color_a;
  }
}
}  // namespace reference

TEST(Textures, FourLaneNoiseAndTheLatticeMemoGiveTheScalarValues) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> coord(-6.0f, 6.0f);
  NoiseCache cache;
  int checked = 0;
  for (TextureKind kind : {TextureKind::kNoise, TextureKind::kChecker, TextureKind::kStripes,
                           TextureKind::kBlotches}) {
    Material m;
    m.kind = kind;
    m.color_a = Vec3f(0.8f, 0.3f, 0.1f);
    m.color_b = Vec3f(0.1f, 0.5f, 0.9f);
    m.seed = 1234u + static_cast<uint32_t>(kind);
    for (float scale : {0.1f, 0.037f, 1.0f}) {
      m.scale = scale;
      std::vector<Vec3f> points;
      for (int i = 0; i < 3000; ++i) points.emplace_back(coord(rng), coord(rng), coord(rng));
      // Lattice-cell edges, negative zero and exact integers (floor's special cases); nearby
      // points, as a render's, that share cells.
      for (float e : {0.0f, -0.0f, 1.0f, -1.0f, -2.5f, 3.0f * scale, -7.0f * scale})
        points.emplace_back(e, -e, e * 0.5f);
      for (int i = 0; i < 500; ++i)
        points.push_back(Vec3f(0.31f, -1.2f, 0.77f) + Vec3f(1e-3f * i, 2e-4f * i, -5e-4f * i));
      for (const Vec3f& p : points) {
        const Vec3f want = reference::Texture(m, p);
        ASSERT_EQ(EvaluateTexture(m, p), want) << p.transpose();
        ASSERT_EQ(EvaluateTexture(m, p, &cache), want) << p.transpose();
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 40000);
  for (int i = 0; i < 1000; ++i) {
    const Vec3f p(coord(rng) * 50, coord(rng), coord(rng) * 1e3f);
    ASSERT_EQ(ValueNoise3(p, 9u), reference::Noise(p, 9u));
    ASSERT_EQ(ValueNoise3(p, 9u, &cache), reference::Noise(p, 9u));
  }
}

TEST(Srgb, TableEncoderIsThePowCurve) {
  const Srgb8Encoder enc;
  auto from_bits = [](uint32_t b) {
    float f;
    std::memcpy(&f, &b, sizeof f);
    return f;
  };
  // A stride through every float in [0, 1], and the floats next to every level's boundary.
  for (uint32_t b = 0; b <= 0x3F800000u; b += 997) {
    const float f = from_bits(b);
    ASSERT_EQ(enc(f), LinearToSrgb8(f)) << f;
    ASSERT_EQ(enc(-f), LinearToSrgb8(-f)) << -f;
  }
  for (int k = 1; k < 256; ++k) {
    // The boundary of level k by bisection, then 300 floats either side.
    uint32_t lo = 0, hi = 0x3F800000u;
    while (hi - lo > 1) {
      const uint32_t mid = lo + (hi - lo) / 2;
      (LinearToSrgb8(from_bits(mid)) >= k ? hi : lo) = mid;
    }
    for (uint32_t b = hi - 300; b <= hi + 300 && b <= 0x3F800000u; ++b)
      ASSERT_EQ(enc(from_bits(b)), LinearToSrgb8(from_bits(b))) << k << " " << b;
  }
  for (float f : {1.0f, 1.5f, 1e30f, std::numeric_limits<float>::infinity(),
                  -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN(),
                  std::numeric_limits<float>::denorm_min()})
    EXPECT_EQ(enc(f), LinearToSrgb8(f)) << f;
  EXPECT_EQ(LinearToSrgb8(0.5f), 188);
  EXPECT_EQ(LinearToSrgb8(1.0f), 255);
}

// ApplySensor's noise as first written, without the blur: each pixel's draws taken as they are
// applied (shot, then read).
ImageU8 NoiseInline(const ImageF32& ir, const SlModelOptions& o, std::mt19937& rng) {
  std::normal_distribution<float> n01(0.0f, 1.0f);
  ImageU8 out(ir.width(), ir.height());
  for (int y = 0; y < ir.height(); ++y)
    for (int x = 0; x < ir.width(); ++x) {
      float v = ir(x, y);
      if (o.shot_noise > 0)
        v += static_cast<float>(o.shot_noise) * std::sqrt(std::max(v, 0.0f)) * n01(rng);
      if (o.read_noise > 0) v += static_cast<float>(o.read_noise) * n01(rng);
      out(x, y) = static_cast<uint8_t>(std::lround(255.0f * std::clamp(v, 0.0f, 1.0f)));
    }
  return out;
}

TEST(SlModel, PreDrawnSensorNoiseGivesTheInlineDrawsBytes) {
  ThreadPool pool(2);
  for (int variant = 0; variant < 4; ++variant) {
    SlModelOptions o;
    if (variant == 1) o.shot_noise = 0;
    if (variant == 2) o.read_noise = 0.03;
    if (variant != 3) o.blur_sigma = 0;  // the reference has no blur; variant 3 checks the pool
    const int w = 33, h = 17;            // odd pixel count: the last pair's second draw is dropped
    ImageF32 ir(w, h);
    for (int i = 0; i < w * h; ++i) ir.data()[i] = 0.5f + 0.5f * std::sin(0.37f * i);
    std::mt19937 a(77), b(77), c(77);
    for (int frame = 0; frame < 3; ++frame) {
      SensorNoise noise;
      DrawSensorNoise(w, h, o, b, &noise);
      const ImageU8 pooled = ApplySensor(ir, o, noise, &pool);
      EXPECT_EQ(ApplySensor(ir, o, c), pooled) << variant << " " << frame;
      if (variant != 3) {
        EXPECT_EQ(NoiseInline(ir, o, a), pooled) << variant << " " << frame;
      }
    }
    if (variant != 3) {
      EXPECT_EQ(a, b);  // the generator is left where the inline draws leave it
    }
    EXPECT_EQ(b, c);
  }
}

}  // namespace
}  // namespace nsl::synth
