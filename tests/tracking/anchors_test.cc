#include "nslslam/tracking/anchors.h"

#include <gtest/gtest.h>

#include <tuple>

#include <array>
#include <cmath>

#include <iostream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "scene_util.h"
#include "test_util.h"

namespace nsl::tracking {
namespace {

TEST(Anchors, RansacRejectsOutliers) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  const SE3 truth = SE3::Exp((Vec6() << 0.1, -0.2, 0.05, 0.3, 0.1, -0.2).finished());
  std::vector<Vec3> a, b;
  std::vector<bool> is_inlier;
  for (int i = 0; i < 80; ++i) {
    const Vec3 p(u(rng), u(rng), 2 + u(rng));
    a.push_back(p);
    const bool in = i % 5 != 0 && i % 7 != 0;  // ~34 % outliers
    const Vec3 noise(u(rng), u(rng), u(rng)), junk(u(rng), u(rng), 2 + u(rng));
    b.push_back(in ? Vec3(truth * p + 0.003 * noise) : Vec3(2.0 * junk));
    is_inlier.push_back(in);
  }
  const RansacResult r = RansacRigid(a, b, 0.02, 200, 1);
  ASSERT_TRUE(r.ok);
  for (int i : r.inliers) EXPECT_TRUE(is_inlier[static_cast<size_t>(i)]) << i;
  EXPECT_EQ(r.inliers.size(),
            static_cast<size_t>(std::count(is_inlier.begin(), is_inlier.end(), true)));
  EXPECT_LT((truth.Inverse() * r.b_from_a).TranslationNorm(), 3e-3);
  EXPECT_LT((truth.Inverse() * r.b_from_a).AngleRad(), 3e-3);
  // Deterministic for a seed.
  EXPECT_EQ(RansacRigid(a, b, 0.02, 200, 1).inliers, r.inliers);
  // Too few pairs: no model.
  EXPECT_FALSE(RansacRigid({a[0], a[1]}, {b[0], b[1]}, 0.02, 10, 1).ok);
}

TEST(Anchors, FitRigidIsExactOnCleanPairs) {
  const SE3 truth = SE3::Exp((Vec6() << -0.3, 0.2, 0.1, 1.0, -0.5, 0.2).finished());
  std::vector<Vec3> a = {{0, 0, 1}, {1, 0, 2}, {0, 1, 3}, {1, 1, 1.5}}, b;
  for (const auto& p : a) b.push_back(truth * p);
  const SE3 T = FitRigid(a, b, {0, 1, 2, 3});
  EXPECT_LT((T.Matrix() - truth.Matrix()).norm(), 1e-9);
}

// The binary matching kernels to test: the scalar reference always, the others where they run,
// and "auto" (whichever the CPU picks by default).
std::vector<std::string> BinaryKernels() {
  std::vector<std::string> k;
  for (const char* name : {"scalar", "popcnt", "avx512", "auto"})
    if (BinaryMatchKernelAvailable(name)) k.push_back(name);
  return k;
}

// Binary matching against a brute-force scan written out (ties to the smaller index), on random
// 256-bit descriptors with many exact ties, several sizes (blocks of 128 query rows, train rows
// not a multiple of 8), with and without a pool, with every kernel set.
TEST(Anchors, BinaryMatchingEqualsABruteForceScan) {
  std::mt19937_64 rng(11);
  auto make = [&](int n, int distinct) {
    FeatureSet f;
    f.detector = Detector::kOrb;
    f.binary = true;
    f.descriptor_size = 32;
    std::vector<std::array<uint64_t, 4>> pool_desc(static_cast<size_t>(distinct));
    for (auto& d : pool_desc)
      for (auto& w : d) w = rng() & rng();  // sparse bits: small distances, many ties
    for (int i = 0; i < n; ++i) {
      const auto& d = pool_desc[rng() % pool_desc.size()];
      const uint8_t* bytes = reinterpret_cast<const uint8_t*>(d.data());
      f.binary_descriptors.insert(f.binary_descriptors.end(), bytes, bytes + 32);
      f.points.emplace_back(0.0f, 0.0f, 1.0f);
      f.pixels.emplace_back(0.0f, 0.0f);
    }
    return f;
  };
  auto hamming = [](const FeatureSet& a, int i, const FeatureSet& b, int j) {
    int d = 0;
    for (int k = 0; k < 32; ++k)
      d += __builtin_popcount(a.binary_descriptors[static_cast<size_t>(i) * 32 + k] ^
                              b.binary_descriptors[static_cast<size_t>(j) * 32 + k]);
    return d;
  };
  ThreadPool pool(2);
  for (const auto& [nq, nt, distinct] : {std::tuple{300, 261, 2000}, std::tuple{129, 7, 5},
                                         std::tuple{500, 1031, 1200}, std::tuple{2, 2, 2}}) {
    const FeatureSet t = make(nt, distinct);
    // Queries: noisy copies of train rows (a few flipped bits), so that ratio tests pass, several
    // copies of one row compete in the mutual check, and equal distances are common.
    FeatureSet q = make(nq, distinct);
    for (int i = 0; i < nq; ++i) {
      const int k = static_cast<int>(rng() % static_cast<uint64_t>(nt));
      uint8_t* dst = &q.binary_descriptors[static_cast<size_t>(i) * 32];
      std::copy_n(&t.binary_descriptors[static_cast<size_t>(k) * 32], 32, dst);
      for (int f = static_cast<int>(rng() % 4); f > 0; --f)
        dst[rng() % 32] ^= uint8_t(1u << (rng() % 8));
    }
    std::vector<FeatureMatch> expected;
    std::vector<int> col_best(static_cast<size_t>(nt), -1), col_d(static_cast<size_t>(nt), 1 << 30);
    for (int i = 0; i < nq; ++i)
      for (int j = 0; j < nt; ++j)
        if (hamming(q, i, t, j) < col_d[static_cast<size_t>(j)]) {
          col_d[static_cast<size_t>(j)] = hamming(q, i, t, j);
          col_best[static_cast<size_t>(j)] = i;
        }
    for (int i = 0; i < nq; ++i) {
      int d1 = 1 << 30, d2 = 1 << 30, i1 = -1;
      for (int j = 0; j < nt; ++j) {
        const int d = hamming(q, i, t, j);
        if (d < d1) {
          d2 = d1;
          d1 = d;
          i1 = j;
        } else if (d < d2) {
          d2 = d;
        }
      }
      if (i1 < 0 || d2 == 1 << 30) continue;
      if (!(static_cast<float>(d1) < 0.8 * static_cast<float>(d2))) continue;
      if (col_best[static_cast<size_t>(i1)] != i) continue;
      expected.push_back({i, i1, static_cast<float>(d1), 0.0f});
    }
    for (const std::string& kernel : BinaryKernels())
      for (ThreadPool* p : {static_cast<ThreadPool*>(nullptr), &pool}) {
        const auto got = MatchFeatures(q, t, 0.8, true, p, kernel);
        ASSERT_EQ(got.size(), expected.size()) << kernel << " " << nq << "x" << nt;
        for (size_t k = 0; k < got.size(); ++k) {
          EXPECT_EQ(got[k].query, expected[k].query) << kernel;
          EXPECT_EQ(got[k].train, expected[k].train) << kernel;
          EXPECT_EQ(got[k].distance, expected[k].distance) << kernel;
        }
      }
    if (nq > 100) {
      EXPECT_GT(expected.size(), 0u);
    }
  }
}

// Every binary matching kernel this CPU/build runs gives exactly the scalar kernel's matches: the
// same pairs, distances and confidences in the same order. Random descriptors of 256 bits (the
// avx512 set's own), 512, 488 (AKAZE's 61 bytes: a padded last word), 128 and 24 bits, drawn from
// small pools with sparse bits (many exact ties) plus noisy copies of train rows; ratios with
// and without the mutual check (1.5 passes nearly every row, ties for the best included, so
// every row's best index and both distances are compared); query counts around the 128-row
// blocks, train counts not a multiple of 8; with and without a pool.
TEST(Anchors, BinaryMatchingKernelsAgreeWithScalar) {
  const std::vector<std::string> kernels = BinaryKernels();
  std::string names;
  for (const std::string& k : kernels) names += (names.empty() ? "" : " ") + k;
  RecordProperty("kernels", names);
  std::cout << "binary matching kernels tested: " << names << " (default "
            << BinaryMatchKernelName() << ")\n";
  std::mt19937_64 rng(23);
  auto make = [&](int n, int bytes, int distinct) {
    FeatureSet f;
    f.detector = Detector::kOrb;
    f.binary = true;
    f.descriptor_size = bytes;
    std::vector<uint8_t> pool_desc(static_cast<size_t>(distinct) * static_cast<size_t>(bytes));
    for (auto& b : pool_desc) b = static_cast<uint8_t>(rng() & rng());  // sparse bits
    for (int i = 0; i < n; ++i) {
      const size_t k = static_cast<size_t>(rng() % static_cast<uint64_t>(distinct));
      f.binary_descriptors.insert(f.binary_descriptors.end(),
                                  pool_desc.begin() + static_cast<std::ptrdiff_t>(k * bytes),
                                  pool_desc.begin() + static_cast<std::ptrdiff_t>((k + 1) * bytes));
      f.points.emplace_back(0.0f, 0.0f, 1.0f);
      f.pixels.emplace_back(0.0f, 0.0f);
    }
    return f;
  };
  ThreadPool pool(2);
  size_t compared = 0;
  for (const int bytes : {32, 64, 61, 16, 3})
    for (const auto& [nq, nt, distinct] :
         {std::tuple{300, 261, 2000}, std::tuple{129, 7, 5}, std::tuple{257, 1031, 1200},
          std::tuple{128, 9, 40}, std::tuple{2, 2, 2}, std::tuple{40, 1, 3}}) {
      const FeatureSet t = make(nt, bytes, distinct);
      FeatureSet q = make(nq, bytes, distinct);
      for (int i = 0; i < nq; i += 2) {  // every other query row: a noisy copy of a train row
        const size_t k = static_cast<size_t>(rng() % static_cast<uint64_t>(nt));
        uint8_t* dst = &q.binary_descriptors[static_cast<size_t>(i) * static_cast<size_t>(bytes)];
        std::copy_n(&t.binary_descriptors[k * static_cast<size_t>(bytes)], bytes, dst);
        for (int f = static_cast<int>(rng() % 4); f > 0; --f)
          dst[rng() % static_cast<uint64_t>(bytes)] ^= uint8_t(1u << (rng() % 8));
      }
      for (const double ratio : {0.8, 1.0, 1.5})
        for (const bool mutual : {true, false}) {
          const auto want = MatchFeatures(q, t, ratio, mutual, nullptr, "scalar");
          if (nq > 100 && nt > 100) {
            EXPECT_GT(want.size(), 0u) << bytes << " " << nq << "x" << nt;
          }
          for (const std::string& kernel : kernels)
            for (ThreadPool* p : {static_cast<ThreadPool*>(nullptr), &pool}) {
              SCOPED_TRACE(testing::Message()
                           << kernel << " bytes " << bytes << " " << nq << "x" << nt << " ratio "
                           << ratio << " mutual " << mutual << (p ? " pool" : ""));
              const auto got = MatchFeatures(q, t, ratio, mutual, p, kernel);
              ASSERT_EQ(got.size(), want.size());
              for (size_t k = 0; k < got.size(); ++k) {
                EXPECT_EQ(got[k].query, want[k].query) << k;
                EXPECT_EQ(got[k].train, want[k].train) << k;
                EXPECT_EQ(got[k].distance, want[k].distance) << k;
                EXPECT_EQ(got[k].confidence, want[k].confidence) << k;
              }
              compared += got.size();
            }
        }
    }
  EXPECT_GT(compared, 1000u);
  // Unknown names and kernels this CPU/build lacks are errors, not a silent fallback.
  const FeatureSet a = make(4, 32, 4), b = make(4, 32, 4);
  EXPECT_THROW(MatchFeatures(a, b, 0.8, true, nullptr, "avx3"), Error);
  for (const char* name : {"popcnt", "avx512"})
    if (!BinaryMatchKernelAvailable(name)) {
      EXPECT_THROW(MatchFeatures(a, b, 0.8, true, nullptr, name), Error);
    }
}

TEST(Anchors, OrbMatchesBetweenTwoViewsAreGeometricallyConsistent) {
  const test::BoxScene scene;
  const PinholeCamera cam(300, 300, 159.5, 119.5, 320, 240);
  const SE3 pa = SE3::Trans(0, 0, -0.5);
  const SE3 pb = pa * SE3::Exp((Vec6() << 0.0, 0.03, 0.0, 0.05, 0.0, 0.02).finished());
  DepthImage da, db;
  ImageRgb8 ca, cb;
  scene.Render(cam, pa, &da, &ca);
  scene.Render(cam, pb, &db, &cb);
  AnchorOptions o;
  FeatureExtractor orb(o);
  const FeatureSet fa = orb.Extract(ca, da, cam), fb = orb.Extract(cb, db, cam);
  ASSERT_GT(fa.size(), 50u);
  ASSERT_GT(fb.size(), 50u);
  // Pyramid scales for the noise model: 1.2^level, several levels present.
  ASSERT_EQ(fa.scales.size(), fa.size());
  std::set<int> levels;
  for (float sc : fa.scales) {
    const double level = std::log(sc) / std::log(1.2);
    EXPECT_NEAR(level, std::round(level), 1e-4);
    levels.insert(static_cast<int>(std::lround(level)));
  }
  EXPECT_GE(levels.size(), 3u);
  EXPECT_EQ(*levels.begin(), 0);
  const auto matches = MatchFeatures(fb, fa, o.ratio, o.mutual);
  ASSERT_GE(matches.size(), 20u);
  std::vector<Vec3> a, b;
  for (const auto& m : matches) {
    EXPECT_GT(m.confidence, 0.0f);
    EXPECT_LE(m.confidence, 1.0f);
    a.push_back(fb.points[static_cast<size_t>(m.query)].cast<double>());
    b.push_back(pa * fa.points[static_cast<size_t>(m.train)].cast<double>());
  }
  const RansacResult r = RansacRigid(a, b, 0.03, 128, 0);
  ASSERT_TRUE(r.ok);
  EXPECT_GT(r.inliers.size(), matches.size() / 2);
  EXPECT_LT((pb.Inverse() * r.b_from_a).TranslationNorm(), 0.02);
}

// The colour image is exposed after the depth (unsynchronised streams): a keypoint's point is
// read where its ray, moved by the camera's motion in between, meets the depth image.
TEST(Anchors, KeypointsOfALaterColourImageAreReadAlongTheirMovedRay) {
  const test::BoxScene scene;
  const PinholeCamera cam(300, 300, 159.5, 119.5, 320, 240);
  const SE3 depth_pose = SE3::Trans(0.1, 0, -0.5);
  // 15 ms of a 120 deg/s turn and 0.8 m/s sideways.
  const SE3 depth_from_rgb = SE3::Exp((Vec6() << 0.012, 0.0, 0.0, 0.0, 0.0314, 0.0).finished());
  DepthImage depth, unused;
  ImageRgb8 rgb;
  scene.Render(cam, depth_pose, &depth);
  scene.Render(cam, depth_pose * depth_from_rgb, &unused, &rgb);
  FeatureExtractor orb{AnchorOptions()};
  // Median distance of the features' points (depth camera) to the surface point each colour
  // pixel sees.
  auto median_error = [&](const FeatureSet& fs) {
    std::vector<double> e;
    const SE3 world_from_rgb = depth_pose * depth_from_rgb;
    for (size_t i = 0; i < fs.size(); ++i) {
      const Vec3 ray = world_from_rgb.Rotation() *
                       cam.Backproject(fs.pixels[i].x(), fs.pixels[i].y(), 1.0).normalized();
      Vec3 hit;
      if (!std::isfinite(scene.Cast(world_from_rgb.Translation(), ray, &hit))) continue;
      e.push_back((depth_pose * fs.points[i].cast<double>() - hit).norm());
    }
    EXPECT_GT(e.size(), 50u);
    std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
    return e[e.size() / 2];
  };
  const FeatureSet moved = orb.Extract(rgb, depth, cam, depth_from_rgb);
  const FeatureSet naive = orb.Extract(rgb, depth, cam);
  ASSERT_GT(moved.size(), 50u);
  EXPECT_EQ(moved.pixels.size(), moved.size());
  const double with = median_error(moved), without = median_error(naive);
  EXPECT_LT(with, 0.01) << "without the motion: " << without;
  EXPECT_GT(without, 5 * with);
}

// A rolling shutter: row y of the colour image is exposed by the camera at
// MiddleFromRow(y) from the middle row's. The keypoints come back as those of a global-shutter
// image at the middle row's instant: each pixel where the middle camera sees the surface point
// the keypoint shows, and the point that surface point.
TEST(Anchors, KeypointsOfARollingShutterAreMovedToTheMiddleRow) {
  const test::BoxScene scene;
  const PinholeCamera cam(300, 300, 159.5, 119.5, 320, 240);
  const SE3 depth_pose = SE3::Trans(0.1, 0, -0.5);
  // 120 deg/s about the vertical axis and 0.8 m/s sideways, read out over 30 ms.
  const RollingShutter shutter{0.03, (Vec6() << 0.0, 2.09, 0.0, 0.8, 0.0, 0.0).finished()};
  DepthImage depth, unused;
  ImageRgb8 rgb;
  scene.Render(cam, depth_pose, &depth);
  auto row_camera = [&](double y) { return depth_pose * shutter.MiddleFromRow(y, cam.height); };
  scene.RenderRows(
      cam, [&](int y) { return row_camera(y); }, &unused, &rgb);
  FeatureExtractor orb{AnchorOptions()};
  const FeatureSet rolled = orb.Extract(rgb, depth, cam, SE3(), shutter);
  const FeatureSet naive = orb.Extract(rgb, depth, cam);
  // The same detections in both: the naive set keeps each keypoint's pixel in the image.
  std::map<std::string, size_t> naive_of;
  for (size_t i = 0; i < naive.size(); ++i)
    naive_of[std::string(naive.binary_descriptors.begin() + 32 * i,
                         naive.binary_descriptors.begin() + 32 * (i + 1))] = i;
  std::vector<double> pixel_error, point_error, naive_pixel_error;
  for (size_t i = 0; i < rolled.size(); ++i) {
    const auto it = naive_of.find(std::string(rolled.binary_descriptors.begin() + 32 * i,
                                              rolled.binary_descriptors.begin() + 32 * (i + 1)));
    if (it == naive_of.end()) continue;
    const Eigen::Vector2f raw = naive.pixels[it->second];
    // What the keypoint shows: the surface point its row's camera sees at its pixel.
    const SE3 at_row = row_camera(raw.y());
    Vec3 hit;
    const Vec3 ray = at_row.Rotation() * cam.Backproject(raw.x(), raw.y(), 1.0).normalized();
    if (!std::isfinite(scene.Cast(at_row.Translation(), ray, &hit))) continue;
    const Vec2 want = cam.Project(depth_pose.Inverse() * hit);
    pixel_error.push_back((rolled.pixels[i].cast<double>() - want).norm());
    point_error.push_back((depth_pose * rolled.points[i].cast<double>() - hit).norm());
    naive_pixel_error.push_back((raw.cast<double>() - want).norm());
  }
  ASSERT_GT(pixel_error.size(), 50u);
  auto median = [](std::vector<double> e) {
    std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
    return e[e.size() / 2];
  };
  EXPECT_LT(median(pixel_error), 0.6);
  EXPECT_LT(median(point_error), 0.01);
  EXPECT_GT(median(naive_pixel_error), 5 * median(pixel_error));
  // Without a twist (no motion model yet) the shutter is global.
  const FeatureSet still = orb.Extract(rgb, depth, cam, SE3(), RollingShutter{0.03, std::nullopt});
  EXPECT_EQ(still.pixels, naive.pixels);
}

TEST(Anchors, GuidedMatchingWithAWideWindowEqualsExhaustive) {
  const test::BoxScene scene;
  const PinholeCamera cam(300, 300, 159.5, 119.5, 320, 240);
  const SE3 pa = SE3::Trans(0, 0, -0.5);
  const SE3 pb = pa * SE3::Exp((Vec6() << 0.0, 0.03, 0.0, 0.05, 0.0, 0.02).finished());
  DepthImage da, db;
  ImageRgb8 ca, cb;
  scene.Render(cam, pa, &da, &ca);
  scene.Render(cam, pb, &db, &cb);
  AnchorOptions o;
  FeatureExtractor orb(o);
  const FeatureSet fa = orb.Extract(ca, da, cam), fb = orb.Extract(cb, db, cam);
  ThreadPool pool(2);
  const auto all = MatchFeatures(fb, fa, o.ratio, o.mutual, &pool);
  EXPECT_EQ(all.size(), MatchFeatures(fb, fa, o.ratio, o.mutual).size());
  // Every pair inside the window: the same matches as exhaustive matching.
  const std::vector<Eigen::Vector2f> anywhere(fa.size(), Eigen::Vector2f(160, 120));
  const auto wide = MatchFeaturesGuided(fb, fa, anywhere, 1000, o.ratio, o.mutual);
  ASSERT_EQ(wide.size(), all.size());
  for (size_t k = 0; k < all.size(); ++k) {
    EXPECT_EQ(wide[k].query, all[k].query);
    EXPECT_EQ(wide[k].train, all[k].train);
    EXPECT_EQ(wide[k].distance, all[k].distance);
  }
  // Predicted from the true motion with a 20 px window: the matches found are true ones.
  std::vector<Eigen::Vector2f> where(fa.size());
  for (size_t j = 0; j < fa.size(); ++j)
    where[j] = cam.Project(pb.Inverse() * pa * fa.points[j].cast<double>()).cast<float>();
  const auto guided = MatchFeaturesGuided(fb, fa, where, 20, o.ratio, o.mutual);
  ASSERT_GE(guided.size(), all.size() / 2);
  for (const auto& m : guided)
    EXPECT_LT(
        (fb.pixels[static_cast<size_t>(m.query)] - where[static_cast<size_t>(m.train)]).norm(),
        20.0f);
}

// A fronto-parallel wall 1.3 m away with blurry, low-contrast blobs (smoothly interpolated random
// grey levels 110..180 on a 5 cm grid), seen from x = 0 and x = 2 cm.
void RenderBlurryWall(const PinholeCamera& cam, double tx, ImageRgb8* rgb, DepthImage* depth) {
  constexpr int kCells = 64;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> level(110.0f, 180.0f);
  std::vector<float> grid(kCells * kCells);
  for (float& g : grid) g = level(rng);
  auto smooth = [](double t) { return t * t * (3 - 2 * t); };
  const double z = 1.3, cell = 0.05;
  rgb->Reset(cam.width, cam.height, Rgb8{0, 0, 0});
  depth->Reset(cam.width, cam.height, static_cast<float>(z));
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const double gx = ((u - cam.cx) / cam.fx * z + tx) / cell + kCells / 2;
      const double gy = (v - cam.cy) / cam.fy * z / cell + kCells / 2;
      const int x0 = static_cast<int>(std::floor(gx)), y0 = static_cast<int>(std::floor(gy));
      const double a = smooth(gx - x0), b = smooth(gy - y0);
      auto at = [&](int x, int y) { return grid[static_cast<size_t>(y * kCells + x)]; };
      const double g = (1 - b) * ((1 - a) * at(x0, y0) + a * at(x0 + 1, y0)) +
                       b * ((1 - a) * at(x0, y0 + 1) + a * at(x0 + 1, y0 + 1));
      const auto c = static_cast<uint8_t>(std::lround(g));
      (*rgb)(u, v) = Rgb8{c, c, c};
    }
}

TEST(Anchors, WeakTextureIsDetectedAgainAtTheLowFastThreshold) {
  const PinholeCamera cam(276, 276, 211.5, 119.5, 424, 240);
  ImageRgb8 ca, cb;
  DepthImage da, db;
  RenderBlurryWall(cam, 0.0, &ca, &da);
  RenderBlurryWall(cam, 0.02, &cb, &db);
  AnchorOptions single;
  single.fast_threshold_low = 0;
  const FeatureSet weak = FeatureExtractor(single).Extract(ca, da, cam);
  AnchorOptions o;  // the defaults: a second detection at fast_threshold_low
  FeatureExtractor orb(o);
  const FeatureSet fa = orb.Extract(ca, da, cam), fb = orb.Extract(cb, db, cam);
  EXPECT_LT(weak.size(), static_cast<size_t>(o.min_keypoints)) << "the wall should be weak at 20";
  ASSERT_GE(fa.size(), static_cast<size_t>(o.min_keypoints));
  ASSERT_GE(fb.size(), static_cast<size_t>(o.min_keypoints));
  const auto matches = MatchFeatures(fb, fa, o.ratio, o.mutual);
  ASSERT_GE(matches.size(), 50u);
  std::vector<Vec3> a, b;
  for (const auto& m : matches) {
    a.push_back(fb.points[static_cast<size_t>(m.query)].cast<double>());
    b.push_back(fa.points[static_cast<size_t>(m.train)].cast<double>());
  }
  // Points of view b in view a's frame are shifted by +2 cm in x.
  const RansacResult r = RansacRigid(a, b, 0.01, 128, 0);
  ASSERT_TRUE(r.ok);
  EXPECT_GT(r.inliers.size(), matches.size() / 2);
  EXPECT_LT((r.b_from_a.Translation() - Vec3(0.02, 0, 0)).norm(), 0.004)
      << r.b_from_a.Translation().transpose();
}

TEST(Anchors, BadDetectorIsAnError) {
  // The detector is an enum: only its names convert (the config edge names the field).
  EXPECT_FALSE(ParseName<Detector>("surf").has_value());
  EXPECT_EQ(ParseName<Detector>("akaze"), Detector::kAkaze);
  EXPECT_EQ(ChoicesOf<Detector>(), "orb | akaze | sift");
  AnchorOptions low;
  low.fast_threshold_low = 30;
  test::ExpectErrorContaining([&] { FeatureExtractor f(low); }, {"fast_threshold_low must be"});
}

}  // namespace
}  // namespace nsl::tracking
