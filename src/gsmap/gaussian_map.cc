#include "nslslam/gsmap/gaussian_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/gsmap/losses.h"

namespace nsl::gsmap {
namespace {

// Inverse variance of a structured-light depth observation up to a constant: the disparity noise
// is constant, so sigma_z grows with z^2.
float DepthWeight(float z) { return 1.0f / (z * z * z * z); }

// Bilinear depth at (u, v) when the four neighbours are valid and agree within `spread` of their
// minimum, else 0.
float BilinearDepth(const DepthImage& d, float u, float v, float spread) {
  const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= d.width() || y0 + 1 >= d.height()) return 0;
  const float z00 = d(x0, y0), z10 = d(x0 + 1, y0), z01 = d(x0, y0 + 1), z11 = d(x0 + 1, y0 + 1);
  const float lo = std::min(std::min(z00, z10), std::min(z01, z11));
  const float hi = std::max(std::max(z00, z10), std::max(z01, z11));
  if (!(lo > 0) || hi - lo > spread * lo) return 0;
  const float a = u - static_cast<float>(x0), b = v - static_cast<float>(y0);
  return (1 - b) * ((1 - a) * z00 + a * z10) + b * ((1 - a) * z01 + a * z11);
}

// A keyframe's pose and pinhole model in float, for per-Gaussian loops: world point -> camera
// frame -> pixel (in front of the camera only, z > 5 cm).
struct FloatView {
  Eigen::Matrix3f R_cw, R_wc;
  Vec3f t_cw;
  float fx, fy, cx, cy;
  explicit FloatView(const MapKeyframe& kf) {
    const SE3 cw = kf.world_from_cam.Inverse();
    R_cw = cw.Rotation().cast<float>();
    R_wc = R_cw.transpose();
    t_cw = cw.Translation().cast<float>();
    fx = static_cast<float>(kf.camera.fx);
    fy = static_cast<float>(kf.camera.fy);
    cx = static_cast<float>(kf.camera.cx);
    cy = static_cast<float>(kf.camera.cy);
  }
  Vec3f ToCamera(const Vec3f& p_world) const { return R_cw * p_world + t_cw; }
  Vec3f ToWorld(const Vec3f& p_cam) const { return R_wc * (p_cam - t_cw); }
  // False behind or too close to the camera.
  bool Project(const Vec3f& c, float* u, float* v) const {
    if (!(c.z() > 0.05f)) return false;
    *u = fx * c.x() / c.z() + cx;
    *v = fy * c.y() / c.z() + cy;
    return true;
  }
};

Vec4f QuatFromRotation(const Eigen::Matrix3f& R) {
  const Eigen::Quaternionf q(R);
  return Vec4f(q.w(), q.x(), q.y(), q.z());
}

}  // namespace

PinholeCamera DownsampledCamera(const PinholeCamera& c, int f) {
  return PinholeCamera(c.fx / f, c.fy / f, (c.cx + 0.5) / f - 0.5, (c.cy + 0.5) / f - 0.5,
                       c.width / f, c.height / f);
}

DepthImage DownsampleDepth(const DepthImage& depth, int f, double max_spread) {
  Require(f >= 1, "depth downsampling factor must be >= 1");
  DepthImage out(depth.width() / f, depth.height() / f, 0.0f);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      float zmin = std::numeric_limits<float>::infinity(), zmax = 0, zsum = 0;
      bool valid = true;
      for (int dy = 0; dy < f && valid; ++dy)
        for (int dx = 0; dx < f; ++dx) {
          const float z = depth(x * f + dx, y * f + dy);
          if (!(std::isfinite(z) && z > 0)) {
            valid = false;
            break;
          }
          zmin = std::min(zmin, z);
          zmax = std::max(zmax, z);
          zsum += z;
        }
      if (valid && zmax - zmin <= max_spread * zmin) out(x, y) = zsum / static_cast<float>(f * f);
    }
  return out;
}

void MapOptions::Validate() const {
  Require(mapping_downsample >= 1 && mapping_downsample <= 16,
          "mapping_downsample must be in [1, 16]");
  Require(block_depth_spread > 0, "block_depth_spread must be positive");
  Require(init_stride >= 1 && init_stride <= 64, "init_stride must be in [1, 64]");
  Require(init_opacity > 0 && init_opacity < 1, "init_opacity must be in (0, 1)");
  Require(explained_alpha > 0 && explained_alpha < 1, "explained_alpha must be in (0, 1)");
  Require(explained_depth > 0, "explained_depth must be positive");
  Require(max_depth > 0, "max_depth must be positive");
  Require(occupancy_voxel > 0, "occupancy_voxel must be positive");
  Require(std::isfinite(target_voxel) && target_voxel >= 0 && target_voxel <= 1.0,
          "target_voxel must be in [0, 1] m");
  Require(fuse_gate > 0 && fuse_gate < 1, "fuse_gate must be in (0, 1)");
  Require(fuse_gate_min >= 0, "fuse_gate_min must be >= 0");
  Require(surface_tolerance > 0 && surface_tolerance < 1, "surface_tolerance must be in (0, 1)");
  Require(w_l1 >= 0 && w_ssim >= 0 && w_l1 + w_ssim > 0, "w_l1 / w_ssim must be >= 0");
  Require(depth_weight_updated >= 0 && depth_weight_new >= 0,
          "depth_weight_updated and depth_weight_new must be >= 0");
  Require(iterations_per_keyframe >= 0, "iterations_per_keyframe must be >= 0");
  Require(prune_every >= 1, "prune_every must be >= 1");
  Require(prune_opacity >= 0 && prune_opacity < 1, "prune_opacity must be in [0, 1)");
  Require(prune_scale > 0, "prune_scale must be positive");
  Require(target_keyframes >= 1, "target_keyframes must be >= 1");
  Require(max_keyframe_images >= target_keyframes,
          "max_keyframe_images must be >= target_keyframes");
  Require(feedback_steps >= 0, "feedback_steps must be >= 0");
  WithPrefix("lr", [&] { lr.Validate(); });
  WithPrefix("feedback_lr", [&] { feedback_lr.Validate(); });
}

GaussianMap::GaussianMap(const MapOptions& options)
    : options_(options), rng_(static_cast<uint32_t>(options.seed) * 7919u + 1u) {
  options_.Validate();
}

RenderOutput GaussianMap::Render(const PinholeCamera& camera, const SE3& world_from_cam,
                                 ThreadPool& pool) {
  RenderView view{camera, world_from_cam.Inverse()};
  return raster_.Forward(params_, view, pool);
}

int GaussianMap::AddKeyframe(int frame_index, const ImageRgb8& rgb, const DepthImage& depth,
                             const PinholeCamera& camera, const SE3& world_from_cam,
                             ThreadPool& pool) {
  Require(rgb.SameSize(camera.width, camera.height) && depth.SameSize(rgb), "map keyframe: colour ",
          rgb.width(), "x", rgb.height(), " and depth ", depth.width(), "x", depth.height(),
          " must match the camera ", camera.width, "x", camera.height);
  Require(world_from_cam.AllFinite(), "map keyframe: pose is not finite");
  const int f = options_.mapping_downsample;
  MapKeyframe kf;
  kf.id = static_cast<int>(keyframes_.size());
  kf.frame_index = frame_index;
  kf.camera = DownsampledCamera(camera, f);
  kf.world_from_cam = world_from_cam;
  kf.color.Reset(kf.camera.width, kf.camera.height, Vec3f::Zero());
  kf.depth.Reset(kf.camera.width, kf.camera.height, 0.0f);
  for (int y = 0; y < kf.camera.height; ++y)
    for (int x = 0; x < kf.camera.width; ++x) {
      Vec3f sum = Vec3f::Zero();
      for (int dy = 0; dy < f; ++dy)
        for (int dx = 0; dx < f; ++dx) {
          const Rgb8& p = rgb(x * f + dx, y * f + dy);
          sum += Vec3f(p.r, p.g, p.b);
        }
      kf.color(x, y) = sum / (255.0f * f * f);
    }
  kf.depth = DownsampleDepth(depth, f, options_.block_depth_spread);
  if (options_.fuse_depth) Fuse(kf, pool);
  Seed(kf, pool);
  keyframes_.push_back(std::move(kf));
  with_images_.push_back(keyframes_.back().id);
  EvictImages();
  pending_.push_back(keyframes_.back().id);
  pending_steps_.push_back(options_.iterations_per_keyframe);
  stats_.keyframes = static_cast<int>(keyframes_.size());
  stats_.keyframes_with_images = static_cast<int>(with_images_.size());
  stats_.gaussians = params_.size();
  return keyframes_.back().id;
}

void GaussianMap::Fuse(const MapKeyframe& kf, ThreadPool& pool) {
  const FloatView view(kf);
  const float gate = static_cast<float>(options_.fuse_gate);
  const float gate_min = static_cast<float>(options_.fuse_gate_min);
  const float spread = static_cast<float>(options_.block_depth_spread);
  pool.ParallelFor(
      params_.size(),
      [&](size_t begin, size_t end) {
        for (size_t i = begin; i < end; ++i) {
          const Vec3f c = view.ToCamera(params_.means[i]);
          float u, v;
          if (!view.Project(c, &u, &v)) continue;
          const float z_obs = BilinearDepth(kf.depth, u, v, spread);
          if (!(z_obs > 0) || std::abs(z_obs - c.z()) > std::max(gate_min, gate * z_obs)) continue;
          // Move along the ray through the keyframe's centre: the projection in this view stays.
          const float w = DepthWeight(z_obs), W = fusion_weight_[i];
          const float z_new = (W * c.z() + w * z_obs) / (W + w);
          params_.means[i] = view.ToWorld(c * (z_new / c.z()));
          fusion_weight_[i] = W + w;
        }
      },
      1024);
  RebuildOccupancy();
}

void GaussianMap::Seed(const MapKeyframe& kf, ThreadPool& pool) {
  const PinholeCamera& cam = kf.camera;
  // Render the map as it is before seeding (the loop below appends to it).
  const bool have_map = params_.size() > 0;
  RenderOutput rendered;
  if (have_map) rendered = raster_.Forward(params_, {cam, kf.world_from_cam.Inverse()}, pool);
  const int s = options_.init_stride;
  const float init_logit = Logit(options_.init_opacity);
  const Eigen::Matrix3f R_wc = kf.world_from_cam.Rotation().cast<float>();
  for (int y = 0; y < cam.height; y += s) {
    for (int x = 0; x < cam.width; x += s) {
      const float z = kf.depth(x, y);
      if (!(z > 0 && z < options_.max_depth)) continue;
      if (have_map) {
        const float a = rendered.alpha(x, y);
        if (a > options_.explained_alpha &&
            std::abs(rendered.depth(x, y) / a - z) < options_.explained_depth * z) {
          continue;  // the map already explains this depth
        }
      }
      const Vec3 pc = cam.Backproject(x, y, z);
      const Vec3f pw = (kf.world_from_cam * pc).cast<float>();
      const uint64_t key = VoxelKey(pw);
      if (occupied_.count(key)) continue;  // a Gaussian already sits here
      // Surface normal from the neighbours on the grid (camera frame), else facing the camera.
      Vec3f n = -pc.cast<float>().normalized();
      auto at = [&](int xx, int yy, Vec3* out) {
        if (xx < 0 || yy < 0 || xx >= cam.width || yy >= cam.height) return false;
        const float zz = kf.depth(xx, yy);
        if (!(zz > 0) || std::abs(zz - z) > 0.1f * z) return false;
        *out = cam.Backproject(xx, yy, zz);
        return true;
      };
      Vec3 l, r, u, d;
      if (at(x - s, y, &l) && at(x + s, y, &r) && at(x, y - s, &u) && at(x, y + s, &d)) {
        Vec3f nn = (r - l).cross(d - u).cast<float>();
        if (nn.norm() > 1e-9f) {
          nn.normalize();
          if (nn.dot(pc.cast<float>()) > 0) nn = -nn;
          n = nn;
        }
      }
      const Vec3f nw = R_wc * n;
      Vec3f t1 = nw.unitOrthogonal();
      const Vec3f t2 = nw.cross(t1);
      Eigen::Matrix3f R;
      R.col(0) = t1;
      R.col(1) = t2;
      R.col(2) = nw;
      float sigma_px = 0.6f * static_cast<float>(s);
      if (options_.edge_aware_seeding) {
        // Nearest pixel (within 3 px) across a depth jump or hole: keep 2 sigma inside the edge,
        // which lies about half a pixel before that pixel. A jump is what the depth
        // downsampling calls an edge: a relative difference above block_depth_spread.
        const float jump = static_cast<float>(options_.block_depth_spread);
        float nearest = std::numeric_limits<float>::infinity();
        for (int dy = -3; dy <= 3; ++dy)
          for (int dx = -3; dx <= 3; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= cam.width || yy >= cam.height) continue;
            const float zz = kf.depth(xx, yy);
            if (zz > 0 && std::abs(zz - z) <= jump * z) continue;
            nearest = std::min(nearest, std::sqrt(static_cast<float>(dx * dx + dy * dy)));
          }
        sigma_px = std::min(sigma_px, std::max(0.3f, 0.5f * (nearest - 0.5f)));
      }
      const float sigma = sigma_px * z / static_cast<float>(cam.fx);
      occupied_.insert(key);
      fusion_weight_.push_back(DepthWeight(z));
      params_.Append(pw, Vec3f(std::log(sigma), std::log(sigma), std::log(0.1f * sigma)),
                     QuatFromRotation(R), init_logit, kf.color(x, y));
      owner_.push_back(kf.id);
    }
  }
}

double GaussianMap::Step(const MapKeyframe& kf, double depth_weight, const LearningRates& lr,
                         ThreadPool& pool) {
  if (params_.size() == 0) return 0.0;
  const RenderView view{kf.camera, kf.world_from_cam.Inverse()};
  const RenderOutput& out = raster_.Forward(params_, view, pool);
  Image<Vec3f> d_color(kf.camera.width, kf.camera.height, Vec3f::Zero());
  ImageF32 d_depth(kf.camera.width, kf.camera.height, 0.0f);
  ImageF32 d_alpha(kf.camera.width, kf.camera.height, 0.0f);
  double loss = 0;
  if (options_.w_l1 > 0) {
    loss +=
        options_.w_l1 * L1Loss(out.color, kf.color, &d_color, static_cast<float>(options_.w_l1));
  }
  if (options_.w_ssim > 0) {
    loss += options_.w_ssim *
            SsimLoss(out.color, kf.color, &d_color, static_cast<float>(options_.w_ssim));
  }
  if (depth_weight > 0) {
    loss += depth_weight * DepthL1Loss(out.depth, out.alpha, kf.depth, &d_depth, &d_alpha,
                                       static_cast<float>(depth_weight));
  }
  raster_.Backward(params_, view, d_color, d_depth, d_alpha, &grads_, pool);
  adam_.Step(&params_, grads_, lr);
  ++stats_.steps;
  stats_.last_loss = loss;
  if (stats_.steps % static_cast<uint64_t>(options_.prune_every) == 0) Prune();
  return loss;
}

void GaussianMap::Optimize(int steps, ThreadPool& pool) {
  for (int i = 0; i < steps && !keyframes_.empty(); ++i) {
    if (!pending_.empty()) {
      const MapKeyframe& kf = keyframes_[static_cast<size_t>(pending_.front())];
      Step(kf, kf.backend_updated ? options_.depth_weight_updated : options_.depth_weight_new,
           options_.lr, pool);
      if (--pending_steps_.front() <= 0) {
        pending_.erase(pending_.begin());
        pending_steps_.erase(pending_steps_.begin());
      }
      continue;
    }
    std::uniform_int_distribution<size_t> pick(0, with_images_.size() - 1);
    const MapKeyframe& kf = keyframes_[static_cast<size_t>(with_images_[pick(rng_)])];
    Step(kf, kf.backend_updated ? options_.depth_weight_updated : options_.depth_weight_new,
         options_.lr, pool);
  }
  stats_.gaussians = params_.size();
}

void GaussianMap::Prune() {
  const size_t n = params_.size();
  std::vector<bool> keep(n, true);
  size_t removed = 0;
  for (size_t i = 0; i < n; ++i) {
    const bool faint = Sigmoid(params_.opacity_logits[i]) < options_.prune_opacity;
    const bool huge = std::exp(params_.log_scales[i].maxCoeff()) > options_.prune_scale;
    if (faint || huge) {
      keep[i] = false;
      ++removed;
    }
  }
  if (removed == 0) return;
  GaussianParams kept;
  std::vector<int> owners;
  std::vector<float> weights;
  for (size_t i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    kept.Append(params_.means[i], params_.log_scales[i], params_.rotations[i],
                params_.opacity_logits[i], params_.colors[i]);
    owners.push_back(owner_[i]);
    weights.push_back(fusion_weight_[i]);
  }
  params_ = std::move(kept);
  owner_ = std::move(owners);
  fusion_weight_ = std::move(weights);
  adam_.Compact(keep);
  RebuildOccupancy();
  stats_.pruned += removed;
  stats_.gaussians = params_.size();
}

void GaussianMap::SetKeyframePose(int id, const SE3& world_from_cam, ThreadPool& pool) {
  Require(id >= 0 && id < static_cast<int>(keyframes_.size()), "map: no keyframe ", id);
  Require(world_from_cam.AllFinite(), "map: corrected pose of keyframe ", id, " is not finite");
  MapKeyframe& kf = keyframes_[static_cast<size_t>(id)];
  const SE3 delta = world_from_cam * kf.world_from_cam.Inverse();
  kf.world_from_cam = world_from_cam;
  kf.backend_updated = true;
  const Feedback fb = options_.feedback;
  if (fb == Feedback::kHard || (fb == Feedback::kSoft && !kf.has_images)) {
    MoveRigidly(id, delta);
  } else if (fb == Feedback::kSoft) {
    for (int s = 0; s < options_.feedback_steps; ++s) {
      Step(kf, options_.depth_weight_updated, options_.feedback_lr, pool);
    }
  }
}

void GaussianMap::MoveRigidly(int id, const SE3& delta) {
  const Eigen::Matrix3f R = delta.Rotation().cast<float>();
  const Eigen::Quaternionf qd(R);
  for (size_t i = 0; i < params_.size(); ++i) {
    if (owner_[i] != id) continue;
    params_.means[i] = (delta * params_.means[i].cast<double>()).cast<float>();
    const Vec4f& q = params_.rotations[i];
    const Eigen::Quaternionf qn = qd * Eigen::Quaternionf(q[0], q[1], q[2], q[3]);
    params_.rotations[i] = Vec4f(qn.w(), qn.x(), qn.y(), qn.z());
  }
  RebuildOccupancy();
}

void GaussianMap::EvictImages() {
  const int newest_kept = static_cast<int>(keyframes_.size()) - options_.target_keyframes;
  while (static_cast<int>(with_images_.size()) > options_.max_keyframe_images) {
    // Candidates: keyframes older than the tracking window (with_images_ is in id order) that
    // are not waiting for their first iterations.
    size_t n = 0;
    while (n < with_images_.size() && with_images_[n] < newest_kept) ++n;
    std::vector<size_t> candidates;
    for (size_t k = 0; k < n; ++k)
      if (std::find(pending_.begin(), pending_.end(), with_images_[k]) == pending_.end())
        candidates.push_back(k);
    if (candidates.empty()) return;
    std::uniform_int_distribution<size_t> pick(0, candidates.size() - 1);
    const size_t k = candidates[pick(rng_)];
    MapKeyframe& kf = keyframes_[static_cast<size_t>(with_images_[k])];
    kf.color = Image<Vec3f>();
    kf.depth = DepthImage();
    kf.has_images = false;
    with_images_.erase(with_images_.begin() + static_cast<std::ptrdiff_t>(k));
  }
}

uint64_t GaussianMap::VoxelKey(const Vec3f& p) const {
  return VoxelKeyOf(p, 1.0 / options_.occupancy_voxel);
}

void GaussianMap::RebuildOccupancy() {
  occupied_.clear();
  for (const Vec3f& m : params_.means) occupied_.insert(VoxelKey(m));
}

std::vector<char> GaussianMap::VisibleInLatestKeyframes(int n) const {
  std::vector<char> seen(params_.size(), 0);
  std::vector<std::pair<FloatView, const MapKeyframe*>> views;
  for (size_t k = keyframes_.size(); k-- > 0 && static_cast<int>(views.size()) < n;) {
    const MapKeyframe& kf = keyframes_[k];
    if (kf.has_images) views.emplace_back(FloatView(kf), &kf);
  }
  for (size_t i = 0; i < params_.size(); ++i) {
    for (const auto& [view, kf] : views) {
      const Vec3f c = view.ToCamera(params_.means[i]);
      float u, v;
      if (!view.Project(c, &u, &v)) continue;
      const int x = static_cast<int>(std::lround(u)), y = static_cast<int>(std::lround(v));
      if (x < 0 || y < 0 || x >= kf->camera.width || y >= kf->camera.height) continue;
      const float z = kf->depth(x, y);
      if (z > 0 && std::abs(z - c.z()) < std::max(0.03f, 0.03f * z)) {
        seen[i] = 1;
        break;
      }
    }
  }
  return seen;
}

std::vector<char> ThinOnVoxels(const GaussianParams& p, std::vector<char> select, double voxel) {
  if (!(voxel > 0)) return select;
  const double inv = 1.0 / voxel;
  std::unordered_map<uint64_t, size_t> best;  // voxel -> the most opaque selected Gaussian
  best.reserve(p.size() / 4 + 1);
  for (size_t i = 0; i < p.size(); ++i) {
    if (!select[i]) continue;
    const auto [it, inserted] = best.emplace(VoxelKeyOf(p.means[i], inv), i);
    if (inserted) continue;
    const size_t j = it->second;
    // Ties keep the lower index: the result does not depend on anything but the map.
    if (p.opacity_logits[i] > p.opacity_logits[j]) {
      select[j] = 0;
      it->second = i;
    } else {
      select[i] = 0;
    }
  }
  return select;
}

std::vector<char> GaussianMap::TargetSelection() const {
  return ThinOnVoxels(params_, VisibleInLatestKeyframes(options_.target_keyframes),
                      options_.target_voxel);
}

MapSnapshot GaussianMap::Snapshot(uint64_t version, float eigen_floor) const {
  MapSnapshot s;
  s.version = version;
  const size_t n = keyframes_.size();
  const size_t window = static_cast<size_t>(std::max(0, options_.target_keyframes));
  for (size_t k = n > window ? n - window : 0; k < n; ++k) {
    s.keyframe_frames.push_back(keyframes_[k].frame_index);
    s.keyframe_poses.push_back(keyframes_[k].world_from_cam);
  }
  const std::vector<char> target = TargetSelection();
  s.gaussians = ToGaussianSet(params_, eigen_floor, &target);
  return s;
}

}  // namespace nsl::gsmap
