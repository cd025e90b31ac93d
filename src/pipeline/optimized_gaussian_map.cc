#include "nslslam/pipeline/optimized_gaussian_map.h"

#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/gsmap/losses.h"
#include "nslslam/gsmap/median_depth.h"
#include "nslslam/tracking/cloud.h"

namespace nsl::pipeline {
namespace {

struct ErrorSum {
  double abs = 0, sq = 0;
  void Add(double e) {
    abs += std::abs(e);
    sq += e * e;
  }
  double Mae(double n) const { return abs / n; }
  double Rmse(double n) const { return std::sqrt(sq / n); }
};

}  // namespace

OptimizedGaussianMap::OptimizedGaussianMap(const gsmap::MapOptions& map,
                                           const gsmap::MapperOptions& mapper,
                                           const tracking::DepthMapOptions& interim, int window,
                                           double eigen_floor, ThreadPool* pool)
    : interim_(interim),
      window_(window),
      eigen_floor_(static_cast<float>(eigen_floor)),
      pool_(pool),
      optimized_(std::make_shared<MapSnapshot>()),
      snapshot_(std::make_shared<MapSnapshot>()) {
  interim_.Validate();
  Require(window >= 1, "Gaussian map: the keyframe window must be at least 1, got ", window);
  // The tracking target is the latest `window` keyframes, and those must keep their images.
  Require(window <= map.max_keyframe_images, "Gaussian map: the keyframe window (", window,
          ", tracking.keyframes.window) exceeds mapping.max_keyframe_images (",
          map.max_keyframe_images, ")");
  gsmap::MapOptions m = map;
  m.target_keyframes = window;
  mapper_ = std::make_unique<gsmap::Mapper>(
      m, mapper, [this](const gsmap::GaussianMap& g, uint64_t) { Build(g); });
}

void OptimizedGaussianMap::Build(const gsmap::GaussianMap& g) {
  // Mapper thread: the optimised Gaussians of the latest keyframes, built outside the lock.
  auto s = std::make_shared<MapSnapshot>(g.Snapshot(0, eigen_floor_));
  std::vector<int> integrated;
  integrated.reserve(g.keyframes().size());
  for (const auto& kf : g.keyframes()) integrated.push_back(kf.frame_index);
  std::lock_guard<std::mutex> lock(mutex_);
  optimized_ = std::move(s);
  integrated_ = std::move(integrated);
  pending_.erase(std::remove_if(pending_.begin(), pending_.end(),
                                [&](const Pending& p) {
                                  return std::find(integrated_.begin(), integrated_.end(),
                                                   p.frame) != integrated_.end();
                                }),
                 pending_.end());
  PublishLocked();
}

void OptimizedGaussianMap::PublishLocked() {
  auto s = std::make_shared<MapSnapshot>(*optimized_);
  s->version = ++version_;
  for (const Pending& p : pending_) {
    s->keyframe_frames.push_back(p.frame);
    s->keyframe_poses.push_back(p.world_from_cam);
    // The optimised Gaussians carry no normals, so the interim ones leave theirs out.
    for (size_t i = 0; i < p.world.size(); ++i)
      tracking::AppendAsGaussian(p.world, i, /*with_normals=*/false, &s->gaussians);
  }
  snapshot_ = std::move(s);
}

void OptimizedGaussianMap::InsertKeyframe(const KeyframeInput& kf) {
  Require(kf.depth != nullptr, "Gaussian map: keyframe ", kf.frame, " has no depth");
  Require(kf.rgb != nullptr, "Gaussian map: keyframe ", kf.frame,
          " has no colour image; the photometric map needs one (mapping.enabled=false tracks "
          "against the depth keyframes instead)");
  Require(kf.world_from_cam.AllFinite(), "Gaussian map: pose of frame ", kf.frame,
          " is not finite");
  // The interim Gaussians of this keyframe, on the caller's thread, before the mapper sees it.
  Pending p{kf.frame, kf.world_from_cam,
            tracking::TransformCloud(
                tracking::PrepareDepthCloud(*kf.depth, kf.rgb, kf.camera, interim_, pool_),
                kf.world_from_cam)};
  {
    std::lock_guard<std::mutex> lock(mutex_);
    pending_.push_back(std::move(p));
    // A mapper far behind: the snapshot holds at most `window` keyframes of interim Gaussians.
    if (static_cast<int>(pending_.size()) > window_) pending_.erase(pending_.begin());
    PublishLocked();
  }
  keyframe_ids_.push_back(kf.frame);
  const int id =
      mapper_->PushKeyframe({kf.frame, *kf.rgb, *kf.depth, kf.camera, kf.world_from_cam});
  Require(id == static_cast<int>(keyframe_ids_.size()) - 1,
          "Gaussian map: mapper keyframe ids out of step");
}

void OptimizedGaussianMap::CorrectKeyframePoses(const std::vector<KeyframePose>& corrected) {
  for (const KeyframePose& c : corrected) {
    Require(c.world_from_cam.AllFinite(), "Gaussian map: corrected pose of frame ", c.frame,
            " is not finite");
    const auto it = std::find(keyframe_ids_.begin(), keyframe_ids_.end(), c.frame);
    Require(it != keyframe_ids_.end(), "Gaussian map: frame ", c.frame, " is no keyframe");
    mapper_->SetKeyframePose(static_cast<int>(it - keyframe_ids_.begin()), c.world_from_cam);
    std::lock_guard<std::mutex> lock(mutex_);
    for (Pending& p : pending_) {
      if (p.frame != c.frame) continue;
      p.world = tracking::TransformCloud(p.world, c.world_from_cam * p.world_from_cam.Inverse());
      p.world_from_cam = c.world_from_cam;
    }
  }
  if (corrected.empty()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  // Until the mapper publishes the corrected Gaussians, the optimised part of the snapshot moves
  // with the correction of its newest keyframe: the tracking window's keyframes move nearly
  // together, and tracking continues from a pose corrected the same way.
  const auto correction_of = [&](int frame) -> const SE3* {
    for (const KeyframePose& c : corrected)
      if (c.frame == frame) return &c.world_from_cam;
    return nullptr;
  };
  for (size_t k = optimized_->keyframe_frames.size(); k-- > 0;) {
    const SE3* newest = correction_of(optimized_->keyframe_frames[k]);
    if (!newest) continue;
    auto moved = std::make_shared<MapSnapshot>(*optimized_);
    const SE3 delta = *newest * moved->keyframe_poses[k].Inverse();
    moved->gaussians.Transform(delta);
    for (size_t j = 0; j < moved->keyframe_poses.size(); ++j) {
      const SE3* c = correction_of(moved->keyframe_frames[j]);
      moved->keyframe_poses[j] = c ? *c : delta * moved->keyframe_poses[j];
    }
    optimized_ = std::move(moved);
    break;
  }
  PublishLocked();
}

std::shared_ptr<const MapSnapshot> OptimizedGaussianMap::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return snapshot_;
}

MapStatistics OptimizedGaussianMap::Statistics() const {
  const gsmap::MapStats st = mapper_->stats();
  MapStatistics s;
  s.gaussians = st.gaussians;
  s.keyframes = st.keyframes;
  s.keyframes_with_images = st.keyframes_with_images;
  s.target_gaussians = Snapshot()->gaussians.size();
  return s;
}

int OptimizedGaussianMap::pending_keyframes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(pending_.size());
}

void OptimizedGaussianMap::Finish() { mapper_->Finish(); }

GaussianSet OptimizedGaussianMap::Gaussians() const {
  return gsmap::ToGaussianSet(map().params(), eigen_floor_);
}

std::optional<MapQuality> OptimizedGaussianMap::Quality(const GroundTruthDepth& ground_truth,
                                                        ThreadPool& pool) const {
  const gsmap::GaussianMap& g = map();
  MapQuality q;
  ErrorSum rendered, median_sum, mean_sum, input;
  size_t compared = 0, gt_pixels = 0;
  q.gaussians = g.params().size();
  q.steps = g.stats().steps;
  gsmap::Rasterizer raster;
  for (const gsmap::MapKeyframe& kf : g.keyframes()) {
    if (!kf.has_images) continue;  // dropped to bound memory
    const gsmap::RenderView view{kf.camera, kf.world_from_cam.Inverse()};
    const gsmap::RenderOutput& out = raster.Forward(g.params(), view, pool);
    q.psnr += gsmap::Psnr(out.color, kf.color);
    q.ssim += 1.0 - gsmap::SsimLoss(out.color, kf.color, nullptr);
    q.depth_l1 += gsmap::DepthL1Loss(out.depth, out.alpha, kf.depth, nullptr, nullptr);
    ++q.keyframes;
    const DepthImage gt_full = ground_truth ? ground_truth(kf.frame_index) : DepthImage();
    if (gt_full.empty()) continue;
    const int f = gt_full.width() / kf.camera.width;
    if (f < 1 || gt_full.width() / f != kf.camera.width) continue;
    const DepthImage gt = gsmap::DownsampleDepth(gt_full, f, g.options().block_depth_spread);
    const ImageF32 surface =
        gsmap::SurfaceDepth(g.params(), view, raster.projected(), raster.options(), pool,
                            static_cast<float>(g.options().surface_tolerance));
    const ImageF32 median =
        gsmap::MedianDepth(g.params(), view, raster.projected(), raster.options(), pool);
    for (size_t k = 0; k < gt.size(); ++k) {
      const float t = gt.data()[k];
      if (!(t > 0)) continue;
      ++gt_pixels;
      const float in = kf.depth.data()[k], a = out.alpha.data()[k];
      const float s = surface.data()[k], md = median.data()[k];
      if (!(in > 0) || !(a > 0.5f) || !(s > 0) || !(md > 0)) continue;
      rendered.Add(s - t);
      median_sum.Add(md - t);
      mean_sum.Add(out.depth.data()[k] / a - t);
      input.Add(in - t);
      ++compared;
    }
  }
  if (compared > 0) {
    q.has_depth_gt = true;
    const double n = static_cast<double>(compared);
    q.rendered_depth_mae = rendered.Mae(n);
    q.rendered_depth_rmse = rendered.Rmse(n);
    q.rendered_median_depth_mae = median_sum.Mae(n);
    q.rendered_median_depth_rmse = median_sum.Rmse(n);
    q.rendered_mean_depth_mae = mean_sum.Mae(n);
    q.rendered_mean_depth_rmse = mean_sum.Rmse(n);
    q.input_depth_mae = input.Mae(n);
    q.input_depth_rmse = input.Rmse(n);
    q.compared_fraction = n / static_cast<double>(gt_pixels);
  }
  if (q.keyframes > 0) {
    q.psnr /= q.keyframes;
    q.ssim /= q.keyframes;
    q.depth_l1 /= q.keyframes;
  }
  return q;
}

}  // namespace nsl::pipeline
