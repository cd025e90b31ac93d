#pragma once
// The map, as every part of the system speaks to it: tracking aligns against its snapshots, the
// pipeline inserts the keyframes tracking asks for, the backend corrects keyframe poses, and the
// run reports its statistics and exports its Gaussians when it finishes. Two implementations:
// tracking::DepthKeyframeMap (the keyframes' own depth as Gaussians, unoptimised) and
// pipeline::OptimizedGaussianMap (the photometric 3D Gaussian map of gsmap, refined on the
// mapper's thread). pipeline::CreateMap picks one from the configuration.
//
// THREADING CONTRACT. InsertKeyframe, CorrectKeyframePoses and Finish are called from one thread
// (the pipeline's); Snapshot may be called from any thread at any time. Snapshot copies a
// shared_ptr under a short lock and never waits for a map update in progress: the writer builds
// the next snapshot off to the side and swaps it in. A snapshot never changes after
// publication, so a tracker may keep using an old one while a new one is built; its version grows
// by one with every publication (0 = nothing published yet).

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/enum_names.h"
#include "nslslam/core/gaussians.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl {

// How a backend-corrected keyframe pose reaches the map's Gaussians (backend.feedback).
enum class Feedback {
  kSoft,  // re-optimise the keyframe's view with the feedback learning rates (the paper's choice)
  kHard,  // move the keyframe's Gaussians rigidly with its pose
  kNone,  // corrections reach only the final trajectory: the map is never told
};

template <>
struct EnumNames<Feedback> {
  static constexpr std::pair<Feedback, const char*> kNames[] = {
      {Feedback::kSoft, "soft"}, {Feedback::kHard, "hard"}, {Feedback::kNone, "none"}};
};

// What tracking registers against: the Gaussians of the map's latest keyframes.
struct MapSnapshot {
  uint64_t version = 0;
  std::vector<int> keyframe_frames;  // frame indices of the keyframes it holds, oldest first
  std::vector<SE3> keyframe_poses;   // their world_from_cam
  GaussianSet gaussians;             // world frame
};

// A keyframe as tracking chose it. The images are read during the call only.
struct KeyframeInput {
  int frame = -1;
  const DepthImage* depth = nullptr;  // required (metres, in `camera`)
  const ImageRgb8* rgb = nullptr;     // optional for the depth map, required by photometric maps
  PinholeCamera camera;
  SE3 world_from_cam;
};

// A keyframe's corrected pose (from the backend), by the frame index it was inserted with.
struct KeyframePose {
  int frame = -1;
  SE3 world_from_cam;
};

struct MapStatistics {
  size_t gaussians = 0;         // in the whole map (optimised map: as of its last publication)
  size_t target_gaussians = 0;  // in the current snapshot
  int keyframes = 0;
  int keyframes_with_images = 0;  // keyframes whose images the map still holds
};

// How well a photometric map re-renders its keyframes (at mapping resolution).
struct MapQuality {
  int keyframes = 0;
  double psnr = 0;      // dB, mean over keyframes
  double ssim = 0;      // mean
  double depth_l1 = 0;  // m, mean over keyframes of the masked mean |rendered - input depth|
  size_t gaussians = 0;
  uint64_t steps = 0;
  // Against ground-truth depth (when given), at the keyframes, downsampled like the map's
  // keyframes, on the pixels where ground truth, the input depth and the rendered depth
  // (alpha > 0.5) are all valid: does the map regularise the input depth's noise? The rendered
  // depth is the strongest-surface depth; the median depth and the mean depth D / A of the
  // compositing, which the optimisation uses, are given on the same pixels.
  bool has_depth_gt = false;
  double rendered_depth_mae = 0, rendered_depth_rmse = 0;  // m, rendered vs ground truth
  double rendered_median_depth_mae = 0, rendered_median_depth_rmse = 0;  // m, median depth
  double rendered_mean_depth_mae = 0, rendered_mean_depth_rmse = 0;      // m, mean depth D / A
  double input_depth_mae = 0, input_depth_rmse = 0;  // m, input (e.g. SGM) vs ground truth
  double compared_fraction = 0;                      // compared pixels / pixels with ground truth
};

// Ground-truth depth of a frame at full resolution (empty image: none).
using GroundTruthDepth = std::function<DepthImage(int frame)>;

class ThreadPool;

class Map {
 public:
  virtual ~Map() = default;
  // Adds a keyframe and publishes a snapshot that holds it before returning, so that tracking
  // never registers against a map that lacks the keyframe it just asked for.
  virtual void InsertKeyframe(const KeyframeInput& keyframe) = 0;
  // The latest published snapshot (never null; version 0 and empty before the first keyframe).
  virtual std::shared_ptr<const MapSnapshot> Snapshot() const = 0;
  uint64_t Version() const { return Snapshot()->version; }
  // Moves keyframes to corrected poses (unknown frames are an error) and publishes a snapshot
  // that reflects them; how the Gaussians follow is the map's feedback policy.
  virtual void CorrectKeyframePoses(const std::vector<KeyframePose>& corrected) = 0;
  virtual MapStatistics Statistics() const = 0;
  // Finishes background work; Gaussians() and Quality() are final afterwards.
  virtual void Finish() = 0;
  // Every Gaussian of the map, for export.
  virtual GaussianSet Gaussians() const = 0;
  // Re-rendering quality (photometric maps; nullopt for a map that renders nothing).
  virtual std::optional<MapQuality> Quality(const GroundTruthDepth& ground_truth,
                                            ThreadPool& pool) const = 0;
  virtual const char* name() const = 0;
};

}  // namespace nsl
