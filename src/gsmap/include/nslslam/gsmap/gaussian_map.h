#pragma once
// The online 3D Gaussian map: keyframes add Gaussians only where the map does not yet explain
// their depth (so the count stays bounded), and Optimize() refines the Gaussians from keyframes
// with the paper's loss (0.8 L1 + 0.2 (1 - SSIM) on colour + weighted depth L1) and Adam.
// Every Gaussian remembers the keyframe that created it: the tracking target is the Gaussians
// of the latest keyframes, and backend corrections move or re-optimise a keyframe's Gaussians.
//
// Not thread-safe by itself: the mapper thread owns it; tracking reads published snapshots.

#include <memory>
#include <random>
#include <string>
#include <unordered_set>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/enum_names.h"
#include "nslslam/core/image.h"
#include "nslslam/core/map.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/gsmap/adam.h"
#include "nslslam/gsmap/rasterizer.h"

namespace nsl::gsmap {

struct MapOptions {
  int mapping_downsample = 2;
  double block_depth_spread = 0.05;
  int init_stride = 2;
  // GS-ICP SLAM's initial opacity.
  double init_opacity = 0.1;
  bool edge_aware_seeding = true;
  double explained_alpha = 0.6;
  double explained_depth = 0.05;
  double max_depth = 8.0;
  double occupancy_voxel = 0.01;
  // See GaussianMap::Fuse. On by default: with SGM depth it brought the map's rendered depth from
  // 5.6 to 4.7 mm MAE on office0; without it office1 and office2 tracked better (ATE 1.3-1.5
  // against 2.0-2.2 mm) but rendered depth 1.9-2.8 mm farther from the truth.
  bool fuse_depth = true;
  double fuse_gate = 0.03;
  double fuse_gate_min = 0.02;
  double surface_tolerance = 0.015;
  double w_l1 = 0.8, w_ssim = 0.2;
  double depth_weight_updated = 1.0;
  // The paper weights new and random keyframes' depth 0.1; 1.0 here: with 0.1 the map's rendered
  // depth stayed farther from the truth than its SGM input on 3 of the 8 presets.
  double depth_weight_new = 1.0;
  int iterations_per_keyframe = 10;
  int prune_every = 200;
  double prune_opacity = 0.005;
  double prune_scale = 0.25;
  int target_keyframes = 30;
  double target_voxel = 0.02;
  int max_keyframe_images = 150;
  // The paper's mapping rates except rotation: 1e-4 instead of 1e-3. Rotations learnt from colour
  // tilt the flat Gaussians off the surface: with ground-truth depth the rendered depth's median
  // error was 2.97 mm at 1e-3 and 0.38 mm at 0.
  LearningRates lr{1.6e-6, 2.5e-3, 5e-2, 5e-3, 1e-4};
  LearningRates feedback_lr{5e-3, 2.5e-5, 5e-4, 5e-5, 1e-5};
  int feedback_steps = 5;
  // How a corrected keyframe's Gaussians follow it: set from backend.feedback by the pipeline
  // (the one place the choice is configured), so it is no field of the mapping section.
  Feedback feedback = Feedback::kSoft;
  int seed = 0;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("mapping_downsample", mapping_downsample, "mapping resolution = input / this");
    v("block_depth_spread", block_depth_spread,
      "downsampled keyframe depth is the block mean, invalid where (max - min) / min of the block "
      "exceeds this (depth edges)");
    v("init_stride", init_stride, "pixel step of new Gaussians at mapping resolution");
    v("init_opacity", init_opacity, "opacity of new Gaussians");
    v("edge_aware_seeding", edge_aware_seeding,
      "a new Gaussian within 3 px of a depth jump (relative, > block_depth_spread) or hole of its "
      "keyframe's depth gets a lateral std of at most half its distance to it, so that its "
      "footprint does not spill over the edge; false: 0.6 x init_stride px everywhere");
    v("explained_alpha", explained_alpha, "rendered alpha above which a pixel is explained");
    v("explained_depth", explained_depth, "relative depth error below which a pixel is explained");
    v("max_depth", max_depth, "depth beyond this seeds no Gaussians (m)");
    v("occupancy_voxel", occupancy_voxel,
      "voxel size of the seeding occupancy grid (m); the tracking target is thinned to "
      "target_voxel independently");
    v("fuse_depth", fuse_depth,
      "a new keyframe's depth moves the Gaussians it sees along its viewing rays to the "
      "inverse-variance weighted mean of all their depth observations (weight 1/z^4, the "
      "structured-light noise model); false: keyframe depth only seeds new Gaussians");
    v("fuse_gate", fuse_gate, "fusion: largest |observed - Gaussian depth| as a fraction of depth");
    v("fuse_gate_min", fuse_gate_min, "fusion: the gate is at least this (m)");
    v("surface_tolerance", surface_tolerance,
      "the map's rendered depth (metrics, nslslam render): contributions along a ray within this "
      "fraction of depth form one surface, and the strongest surface is reported "
      "(gsmap/median_depth.h)");
    v("w_l1", w_l1, "weight of the colour L1 loss");
    v("w_ssim", w_ssim, "weight of the colour 1 - SSIM loss");
    v("depth_weight_updated", depth_weight_updated, "depth L1 weight, backend-updated keyframes");
    v("depth_weight_new", depth_weight_new,
      "depth L1 weight, new or random keyframes (the paper: 0.1)");
    v("iterations_per_keyframe", iterations_per_keyframe,
      "optimisation steps per new keyframe, before random ones");
    v("prune_every", prune_every, "prune every this many steps");
    v("prune_opacity", prune_opacity, "prune Gaussians with opacity below this");
    v("prune_scale", prune_scale, "prune Gaussians larger than this (m)");
    v("target_keyframes", target_keyframes, "keyframes whose Gaussians form the tracking target");
    v("target_voxel", target_voxel,
      "the tracking target holds at most one Gaussian (the most opaque) per voxel of this size "
      "(m); 0 = every Gaussian the latest keyframes see");
    v("max_keyframe_images", max_keyframe_images,
      "keyframes whose colour and depth stay in memory for optimisation; beyond this a random "
      "keyframe older than the tracking window drops its images (its Gaussians and pose stay)");
    v("feedback_steps", feedback_steps, "soft feedback: optimisation steps per updated keyframe");
  }
};

// The camera of a block downsampling by an integer factor f (pixel x' sees the centre of the
// full-resolution block f x' .. f x' + f - 1).
PinholeCamera DownsampledCamera(const PinholeCamera& camera, int f);
// Block downsampling of depth: the block mean when every pixel of the block is valid and
// (max - min) <= max_spread * min, else 0 (invalid: holes and depth edges).
DepthImage DownsampleDepth(const DepthImage& depth, int f, double max_spread);

struct MapKeyframe {
  int id = -1;
  int frame_index = -1;
  PinholeCamera camera;  // at mapping resolution
  SE3 world_from_cam;
  Image<Vec3f> color;  // [0, 1], mapping resolution
  DepthImage depth;    // metres, 0 = invalid, mapping resolution
  bool backend_updated = false;
  // False once the images were dropped to bound memory (MapOptions::max_keyframe_images): the
  // keyframe is no longer optimised from, and soft feedback on it moves its Gaussians rigidly.
  bool has_images = true;
};

struct MapStats {
  size_t gaussians = 0;
  int keyframes = 0;
  uint64_t steps = 0;
  size_t pruned = 0;
  int keyframes_with_images = 0;
  double last_loss = 0;
};

// `select` thinned to at most one Gaussian per voxel of edge `voxel` (m), the most opaque (ties:
// the lower index); voxel <= 0 returns `select` unchanged. The tracking target's density does not
// follow the map's: the map seeds finer than GICP needs (MapOptions::occupancy_voxel).
std::vector<char> ThinOnVoxels(const GaussianParams& params, std::vector<char> select,
                               double voxel);

class GaussianMap {
 public:
  explicit GaussianMap(const MapOptions& options = {});

  // Adds a keyframe (full-resolution colour and depth; downsampled here) and seeds Gaussians
  // where the map does not explain its depth. Returns the keyframe id.
  int AddKeyframe(int frame_index, const ImageRgb8& rgb, const DepthImage& depth,
                  const PinholeCamera& camera, const SE3& world_from_cam, ThreadPool& pool);
  // Runs `steps` optimisation steps: pending new keyframes first, then random ones.
  void Optimize(int steps, ThreadPool& pool);
  // Backend feedback: the keyframe's corrected pose. soft: re-optimise its view with the feedback
  // learning rates; hard: move its Gaussians rigidly; none: only record the pose.
  void SetKeyframePose(int keyframe_id, const SE3& world_from_cam, ThreadPool& pool);

  // The tracking target (TargetSelection) as a snapshot of the latest target_keyframes keyframes,
  // covariances normalised with eigen_floor as tracking expects.
  MapSnapshot Snapshot(uint64_t version, float eigen_floor) const;
  // Marks the Gaussians the latest `n` keyframes see: the mean projects into the keyframe's
  // image, in front of it, within max(3 cm, 3 %) of that keyframe's depth there. This (not the
  // keyframe that created a Gaussian) defines the tracking target, so revisited places, where new
  // keyframes seed nothing, stay in it.
  std::vector<char> VisibleInLatestKeyframes(int n) const;
  // The tracking target: VisibleInLatestKeyframes(target_keyframes) thinned to target_voxel.
  std::vector<char> TargetSelection() const;
  const GaussianParams& params() const { return params_; }
  const std::vector<int>& owners() const { return owner_; }
  const std::vector<MapKeyframe>& keyframes() const { return keyframes_; }
  MapStats stats() const { return stats_; }
  const MapOptions& options() const { return options_; }
  // Renders the map at any camera/pose (full resolution of that camera).
  RenderOutput Render(const PinholeCamera& camera, const SE3& world_from_cam, ThreadPool& pool);

 private:
  double Step(const MapKeyframe& kf, double depth_weight, const LearningRates& lr,
              ThreadPool& pool);
  void Seed(const MapKeyframe& kf, ThreadPool& pool);
  // Depth fusion: every Gaussian whose mean projects onto valid keyframe depth within the gate
  // moves along the keyframe's viewing ray to the weighted mean of its observations so far.
  void Fuse(const MapKeyframe& kf, ThreadPool& pool);
  void Prune();
  void RebuildOccupancy();
  void EvictImages();  // drops one old keyframe's images while over max_keyframe_images
  void MoveRigidly(int keyframe_id, const SE3& delta);
  std::vector<int> with_images_;  // ids of keyframes that still have images
  uint64_t VoxelKey(const Vec3f& p) const;

  MapOptions options_;
  GaussianParams params_;
  std::vector<int> owner_;                 // keyframe id per Gaussian
  std::vector<float> fusion_weight_;       // summed depth-observation weights per Gaussian
  std::unordered_set<uint64_t> occupied_;  // voxels holding a Gaussian mean
  std::vector<MapKeyframe> keyframes_;
  std::vector<int> pending_;  // new keyframe ids awaiting their iterations
  std::vector<int> pending_steps_;
  Adam adam_;
  Rasterizer raster_;
  GaussianGrads grads_;
  MapStats stats_;
  std::mt19937 rng_;
};

}  // namespace nsl::gsmap
