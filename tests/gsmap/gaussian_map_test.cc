#include "nslslam/gsmap/gaussian_map.h"

#include <gtest/gtest.h>

#include <random>

#include "nslslam/gsmap/median_depth.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::gsmap {
namespace {

// room1, 12 frames, synthesised once per size.
struct Data {
  test::TempDir dir;
  io::Sequence seq;
  Data(int width, int height) {
    ThreadPool pool(2);
    synth::SynthOptions o;
    o.preset = "room1";
    o.frames = 12;
    o.width = width;
    o.height = height;
    synth::Synthesize(o, dir / "seq", pool);
    seq = io::OpenSequence(dir / "seq");
  }
};

const Data& D() {
  static Data d(160, 96);
  return d;
}

// A larger sequence for the depth-fusion test (the map needs a few pixels per surface element).
const Data& L() {
  static Data d(320, 192);
  return d;
}

double Psnr(const Image<Vec3f>& a, const Image<Vec3f>& b) {
  double se = 0;
  for (size_t i = 0; i < a.size(); ++i) se += (a.data()[i] - b.data()[i]).squaredNorm();
  return 10 * std::log10(1.0 / (se / (3.0 * a.size())));
}

// A step edge: 1 m for full-resolution columns x < 81, 2 m beyond. At mapping resolution (/2)
// block 40 straddles it (invalid), so the edge lies between columns 39.5 and 40.5.
TEST(GaussianMap, EdgeAwareSeedsKeepTheirFootprintInsideTheEdge) {
  const PinholeCamera cam(150, 150, 79.5, 47.5, 160, 96);
  DepthImage depth(160, 96, 2.0f);
  ImageRgb8 rgb(160, 96, Rgb8{128, 128, 128});
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 81; ++x) depth(x, y) = 1.0f;
  // The largest u + 2 sigma (px, mapping resolution) over the foreground seeds, and the smallest
  // u - 2 sigma over the background seeds.
  auto reach = [&](bool edge_aware) {
    ThreadPool pool(1);
    MapOptions o;
    o.edge_aware_seeding = edge_aware;
    GaussianMap map(o);
    map.AddKeyframe(0, rgb, depth, cam, SE3(), pool);
    const PinholeCamera mc = DownsampledCamera(cam, o.mapping_downsample);
    std::pair<float, float> r{-1e9f, 1e9f};
    for (size_t i = 0; i < map.params().size(); ++i) {
      const Vec3f& m = map.params().means[i];
      const float u = static_cast<float>(mc.fx) * m.x() / m.z() + static_cast<float>(mc.cx);
      const float sigma_px =
          std::exp(map.params().log_scales[i].x()) * static_cast<float>(mc.fx) / m.z();
      if (m.z() < 1.5f)
        r.first = std::max(r.first, u + 2 * sigma_px);
      else
        r.second = std::min(r.second, u - 2 * sigma_px);
    }
    return r;
  };
  const auto plain = reach(false), aware = reach(true);
  EXPECT_GT(plain.first, 40.0f) << "the default footprint spills over the edge";
  EXPECT_LE(aware.first, 40.0f + 1e-3f);
  EXPECT_GE(aware.second, 40.0f - 1e-3f);
}

TEST(GaussianMap, SeedsOnlyWhereTheMapDoesNotExplainTheDepth) {
  ThreadPool pool(2);
  MapOptions o;
  GaussianMap map(o);
  const io::Frame f = D().seq.Load(0, io::kRgb | io::kDepthGt);
  const SE3 pose = *D().seq.GroundTruthPose(0);
  map.AddKeyframe(0, f.rgb, f.depth_gt, D().seq.rig.rgb, pose, pool);
  const size_t first = map.params().size();
  EXPECT_GT(first, 500u);
  map.Optimize(100, pool);  // opacities grow from 0.1, so the view becomes explained
  const size_t before = map.params().size();
  map.AddKeyframe(1, f.rgb, f.depth_gt, D().seq.rig.rgb, pose, pool);  // the same view again
  EXPECT_LT(map.params().size() - before, first / 10) << "re-seeding an explained view";
  EXPECT_EQ(map.owners().size(), map.params().size());
}

TEST(GaussianMap, OptimisationImprovesColourAndDepth) {
  ThreadPool pool(2);
  MapOptions o;
  o.lr.position = 1e-4;  // a short test run: faster than the paper's schedule
  GaussianMap map(o);
  const auto& seq = D().seq;
  for (int i : {0, 5, 10}) {
    const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
    map.AddKeyframe(i, f.rgb, f.depth_gt, seq.rig.rgb, *seq.GroundTruthPose(i), pool);
  }
  const MapKeyframe& kf = map.keyframes()[1];
  auto measure = [&](double* psnr, double* depth_err) {
    const RenderOutput out = map.Render(kf.camera, kf.world_from_cam, pool);
    *psnr = Psnr(out.color, kf.color);
    double e = 0;
    int n = 0;
    for (size_t k = 0; k < kf.depth.size(); ++k) {
      if (kf.depth.data()[k] <= 0 || out.alpha.data()[k] < 0.5f) continue;
      e += std::abs(out.depth.data()[k] / out.alpha.data()[k] - kf.depth.data()[k]);
      ++n;
    }
    *depth_err = n ? e / n : 1e9;
  };
  double psnr0, depth0, psnr1, depth1;
  map.Optimize(1, pool);
  measure(&psnr0, &depth0);
  map.Optimize(120, pool);
  measure(&psnr1, &depth1);
  EXPECT_GT(psnr1, psnr0 + 2.0) << psnr0 << " -> " << psnr1;
  EXPECT_LT(depth1, 0.05) << "mean depth error of the rendered keyframe (m)";
  EXPECT_GT(map.stats().steps, 100u);
}

// Keyframe depth with independent noise per view (sigma = 1 cm at 1 m, growing with z^2 as
// structured-light depth does): fusion makes the rendered depth closer to the ground truth than
// any single input; without fusion the map only keeps the noise of the view that seeded it.
// Keyframe depth with independent noise per view (sigma = 1 cm at 1 m, growing with z^2 as
// structured-light depth does), 20 optimisation steps after each keyframe: with fusion the
// rendered (median) depth is closer to the ground truth than without, and in the bulk of the
// pixels closer than the input of any single view.
TEST(GaussianMap, DepthFusionAveragesIndependentNoiseAcrossKeyframes) {
  const auto& seq = L().seq;
  struct Errors {
    double rendered_mae = 0, rendered_median = 0, input_median = 0;
  };
  auto run = [&](bool fuse) {
    ThreadPool pool(2);
    MapOptions o;
    o.fuse_depth = fuse;
    GaussianMap map(o);
    std::mt19937 rng(7);
    std::normal_distribution<float> unit(0.0f, 1.0f);
    for (int i = 0; i < 12; ++i) {
      const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
      DepthImage noisy = f.depth_gt;
      for (float& z : noisy.pixels())
        if (z > 0) z += 0.01f * z * z * unit(rng);
      map.AddKeyframe(i, f.rgb, noisy, seq.rig.rgb, *seq.GroundTruthPose(i), pool);
      map.Optimize(20, pool);
    }
    std::vector<float> rendered, input;
    Rasterizer raster;
    for (const MapKeyframe& kf : map.keyframes()) {
      const RenderView view{kf.camera, kf.world_from_cam.Inverse()};
      raster.Forward(map.params(), view, pool);
      const ImageF32 median = MedianDepth(raster.projected(), kf.camera.width, kf.camera.height,
                                          raster.options(), pool);
      const DepthImage gt = DownsampleDepth(seq.Load(kf.frame_index, io::kDepthGt).depth_gt,
                                            o.mapping_downsample, o.block_depth_spread);
      for (size_t k = 0; k < gt.size(); ++k) {
        const float t = gt.data()[k], z = kf.depth.data()[k], m = median.data()[k];
        if (!(t > 0 && z > 0 && m > 0)) continue;
        rendered.push_back(std::abs(m - t));
        input.push_back(std::abs(z - t));
      }
    }
    EXPECT_GT(rendered.size(), 100000u);
    Errors e;
    for (float v : rendered) e.rendered_mae += v;
    e.rendered_mae /= static_cast<double>(std::max<size_t>(rendered.size(), 1));
    auto median_of = [](std::vector<float> v) {
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      return v.empty() ? 0.0 : static_cast<double>(v[v.size() / 2]);
    };
    e.rendered_median = median_of(rendered);
    e.input_median = median_of(input);
    return e;
  };
  const Errors fused = run(true), unfused = run(false);
  EXPECT_LT(fused.rendered_mae, 0.85 * unfused.rendered_mae)
      << "fused " << fused.rendered_mae << " m vs unfused " << unfused.rendered_mae << " m";
  EXPECT_LT(fused.rendered_median, 0.8 * fused.input_median)
      << "median error: rendered " << fused.rendered_median << " m, input " << fused.input_median;
  EXPECT_GT(unfused.rendered_median, 0.8 * unfused.input_median) << "unfused keeps the noise";
}

TEST(GaussianMap, SnapshotHoldsTheLatestKeyframesAndHardFeedbackMovesThemRigidly) {
  ThreadPool pool(2);
  MapOptions o;
  o.target_keyframes = 1;
  o.target_voxel = 0;  // not thinned: the snapshot is every Gaussian the keyframe sees
  o.feedback = Feedback::kHard;
  GaussianMap map(o);
  const auto& seq = D().seq;
  for (int i : {0, 11}) {
    const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
    map.AddKeyframe(i, f.rgb, f.depth_gt, seq.rig.rgb, *seq.GroundTruthPose(i), pool);
  }
  size_t owned_by_last = 0;
  for (int owner : map.owners()) owned_by_last += owner == 1;
  const MapSnapshot snap = map.Snapshot(7, kDefaultEigenFloor);
  EXPECT_EQ(snap.version, 7u);
  // The target is what the latest keyframe sees: nearly all it created, plus what keyframe 0
  // created in its view.
  const std::vector<char> visible = map.VisibleInLatestKeyframes(1);
  size_t n_visible = 0, own_visible = 0, other_visible = 0;
  for (size_t i = 0; i < visible.size(); ++i) {
    n_visible += visible[i];
    own_visible += visible[i] && map.owners()[i] == 1;
    other_visible += visible[i] && map.owners()[i] == 0;
  }
  EXPECT_EQ(map.TargetSelection(), visible);
  EXPECT_EQ(snap.gaussians.size(), n_visible);
  snap.gaussians.Validate();
  EXPECT_EQ(snap.keyframe_frames, std::vector<int>{11});
  EXPECT_GT(own_visible, owned_by_last * 9 / 10);
  EXPECT_GT(other_visible, 0u) << "frames 0 and 11 overlap";
  // Hard feedback: keyframe 0 moves 10 cm along x; its Gaussians follow, the others stay.
  const std::vector<Vec3f> before = map.params().means;
  const SE3 moved = SE3::Trans(0.1, 0, 0) * map.keyframes()[0].world_from_cam;
  map.SetKeyframePose(0, moved, pool);
  for (size_t i = 0; i < before.size(); ++i) {
    const Vec3f d = map.params().means[i] - before[i];
    if (map.owners()[i] == 0) {
      EXPECT_LT((d - Vec3f(0.1f, 0, 0)).norm(), 1e-5f);
    } else {
      EXPECT_EQ(d.norm(), 0.0f);
    }
  }
  test::ExpectErrorContaining([&] { map.SetKeyframePose(9, moved, pool); }, {"keyframe 9"});
}

TEST(GaussianMap, KeyframeImagesAreBoundedAndEvictedKeyframesTakeFeedbackRigidly) {
  ThreadPool pool(2);
  MapOptions o;
  o.target_keyframes = 1;
  o.max_keyframe_images = 2;
  o.iterations_per_keyframe = 1;
  GaussianMap map(o);  // soft feedback (the default)
  const auto& seq = D().seq;
  for (int i = 0; i < 6; ++i) {
    const io::Frame f = seq.Load(i * 2, io::kRgb | io::kDepthGt);
    map.AddKeyframe(i * 2, f.rgb, f.depth_gt, seq.rig.rgb, *seq.GroundTruthPose(i * 2), pool);
    map.Optimize(1, pool);  // the new keyframe's iteration, so older ones may be evicted
  }
  int with_images = 0;
  for (const MapKeyframe& kf : map.keyframes()) {
    with_images += kf.has_images;
    EXPECT_EQ(kf.has_images, !kf.color.empty()) << kf.id;
  }
  EXPECT_EQ(with_images, 2);
  EXPECT_EQ(map.stats().keyframes_with_images, 2);
  EXPECT_TRUE(map.keyframes().back().has_images) << "the tracking window keeps its images";
  map.Optimize(20, pool);  // random replay only picks keyframes that have images
  // Soft feedback on a keyframe without images moves its Gaussians rigidly.
  int evicted = -1;
  for (const MapKeyframe& kf : map.keyframes())
    if (!kf.has_images) evicted = kf.id;
  ASSERT_GE(evicted, 0);
  const std::vector<Vec3f> before = map.params().means;
  map.SetKeyframePose(
      evicted,
      SE3::Trans(0, 0.05, 0) * map.keyframes()[static_cast<size_t>(evicted)].world_from_cam, pool);
  for (size_t i = 0; i < before.size(); ++i) {
    const Vec3f d = map.params().means[i] - before[i];
    EXPECT_LT((d - (map.owners()[i] == evicted ? Vec3f(0, 0.05f, 0) : Vec3f::Zero())).norm(),
              1e-5f);
  }
  MapOptions bad;
  bad.max_keyframe_images = 0;
  test::ExpectErrorContaining([&] { GaussianMap m(bad); },
                              {"max_keyframe_images must be >= target_keyframes"});
}

// The tracking target keeps the most opaque selected Gaussian of each voxel.
TEST(ThinOnVoxels, KeepsTheMostOpaqueSelectedGaussianPerVoxel) {
  GaussianParams p;
  const Vec3f s(-4, -4, -4);
  const Vec4f q(1, 0, 0, 0);
  const Vec3f c(0.5f, 0.5f, 0.5f);
  p.Append({0.011f, 0.012f, 0.013f}, s, q, 0.0f, c);    // voxel A
  p.Append({0.019f, 0.001f, 0.029f}, s, q, 2.0f, c);    // voxel A, more opaque
  p.Append({0.015f, 0.015f, 0.015f}, s, q, 5.0f, c);    // voxel A, most opaque, not selected
  p.Append({-0.001f, 0.012f, 0.013f}, s, q, -1.0f, c);  // voxel B (negative x)
  p.Append({0.05f, 0.012f, 0.013f}, s, q, 1.0f, c);     // voxel C
  p.Append({0.051f, 0.012f, 0.013f}, s, q, 1.0f, c);    // voxel C, a tie: the first stays
  const std::vector<char> select{1, 1, 0, 1, 1, 1};
  EXPECT_EQ(ThinOnVoxels(p, select, 0.03), (std::vector<char>{0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(ThinOnVoxels(p, select, 0.0), select);
  EXPECT_EQ(ThinOnVoxels(p, select, 1e-4), select);  // every Gaussian in its own voxel
}

}  // namespace
}  // namespace nsl::gsmap
