#include "nslslam/pipeline/gsmap_target.h"

#include <cmath>

#include "nslslam/tracking/cloud.h"

namespace nsl::pipeline {

tracking::GaussianSet MapGaussians(const gsmap::GaussianMap& g, double eigen_floor,
                                   int first_keyframe) {
  tracking::GaussianSet out;
  const gsmap::GaussianParams& p = g.params();
  for (size_t i = 0; i < p.size(); ++i) {
    if (g.owners()[i] < first_keyframe) continue;
    const gsmap::Vec4f& q = p.rotations[i];
    const Eigen::Quaternionf rot = Eigen::Quaternionf(q[0], q[1], q[2], q[3]).normalized();
    const gsmap::Vec3f scales = p.log_scales[i].array().exp();
    out.means.push_back(p.means[i]);
    out.covariances.push_back(
        tracking::NormalizedCovarianceFromScales(rot, scales, static_cast<float>(eigen_floor)));
    out.colors.push_back(p.colors[i]);
    out.scales.push_back(scales);
    out.rotations.push_back(rot);
    out.opacities.push_back(gsmap::Sigmoid(p.opacity_logits[i]));
  }
  return out;
}

GsMapTarget::GsMapTarget(const gsmap::MapOptions& map, const gsmap::MapperOptions& mapper,
                         int window, double eigen_floor)
    : window_(window),
      eigen_floor_(static_cast<float>(eigen_floor)),
      snapshot_(std::make_shared<tracking::MapSnapshot>()) {
  gsmap::MapOptions m = map;
  m.target_keyframes = window;
  mapper_ = std::make_unique<gsmap::Mapper>(
      m, mapper, [this](const gsmap::GaussianMap& g, uint64_t v) { Build(g, v); });
}

void GsMapTarget::Build(const gsmap::GaussianMap& g, uint64_t version) {
  auto s = std::make_shared<tracking::MapSnapshot>();
  s->version = version;
  const auto& kfs = g.keyframes();
  const int first = std::max(0, static_cast<int>(kfs.size()) - window_);
  for (int k = first; k < static_cast<int>(kfs.size()); ++k) {
    s->keyframe_frames.push_back(kfs[static_cast<size_t>(k)].frame_index);
    s->keyframe_poses.push_back(kfs[static_cast<size_t>(k)].world_from_cam);
  }
  s->gaussians = MapGaussians(g, eigen_floor_, first);
  std::lock_guard<std::mutex> lock(mutex_);
  snapshot_ = std::move(s);
}

void GsMapTarget::AddKeyframe(int frame_index, const DepthImage& depth, const ImageRgb8& rgb,
                              const PinholeCamera& camera, const SE3& world_from_cam) {
  mapper_->PushKeyframe({frame_index, rgb, depth, camera, world_from_cam});
}

std::shared_ptr<const tracking::MapSnapshot> GsMapTarget::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return snapshot_;
}

uint64_t GsMapTarget::Version() const { return Snapshot()->version; }

void GsMapTarget::Finish() { mapper_->Finish(); }

}  // namespace nsl::pipeline
