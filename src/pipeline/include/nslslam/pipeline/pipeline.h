#pragma once
// The SLAM pipeline as a composition: depth source -> tracking -> map target -> reconstruction
// -> evaluation, with callbacks and no GUI. Today it runs sequentially on the calling thread
// (the map is the interim KeyframeGaussianMap, updated synchronously when tracking asks for a
// keyframe); the mapping and backend threads of the design join later behind the same calls.

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "nslslam/core/thread_pool.h"
#include "nslslam/core/trajectory.h"
#include "nslslam/eval/ate.h"
#include "nslslam/eval/recon_metrics.h"
#include "nslslam/gsmap/mapper.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/sequence.h"
#include "nslslam/pipeline/depth_source.h"
#include "nslslam/recon/depth_fusion.h"
#include "nslslam/tracking/tracker.h"

namespace nsl::pipeline {

struct PipelineOptions {
  std::string depth = "gt";          // depth source: gt | sensor | sgm | neural (when built)
  bool start_at_groundtruth = true;  // first pose = ground truth of frame 0 when it exists
  int max_frames = 0;                // 0 = all frames
  bool reconstruct_lost = false;     // also reproject LOST frames into reconstruction.ply

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("depth", depth, "depth source: gt | sensor | sgm | neural (the last two when built)");
    v("start_at_groundtruth", start_at_groundtruth,
      "start the trajectory at the ground-truth pose of frame 0 when the sequence has one "
      "(outputs then share the ground truth's world frame); else at the identity");
    v("max_frames", max_frames, "process at most this many frames (0 = all)");
    v("reconstruct_lost", reconstruct_lost, "also reproject LOST frames into the reconstruction");
  }
};

// The optimised Gaussian map (gsmap) as the tracking target; disabled, tracking uses the interim
// keyframe map of module tracking. Off by default until the optimised map tracks at least as well
// as the interim target on the presets (measured in BENCHMARKS.md).
struct MappingSwitch {
  bool enabled = false;
  void Validate() const {}
  template <typename V>
  void VisitFields(V&& v) {
    v("enabled", enabled,
      "track against the optimised Gaussian map (false: the interim unoptimised keyframe map)");
  }
};

struct PipelineConfig {
  PipelineOptions pipeline;
  tracking::TrackerConfig tracker;
  recon::FusionOptions fusion;
  MappingSwitch mapping;
  gsmap::MapOptions map;
  gsmap::MapperOptions mapper;
};

// How well the optimised map re-renders its keyframes (at mapping resolution).
struct MapQuality {
  int keyframes = 0;
  double psnr = 0;      // dB, mean over keyframes
  double ssim = 0;      // mean
  double depth_l1 = 0;  // m, mean over keyframes of the masked mean |rendered - input depth|
  size_t gaussians = 0;
  uint64_t steps = 0;
  // Against the sequence's ground-truth depth (when it has one), at the keyframes, downsampled
  // like the map's keyframes, on the pixels where ground truth, the input depth and the rendered
  // depth (alpha > 0.5) are all valid: does the map regularise the input depth's noise?
  // The rendered depth is the strongest-surface depth (gsmap::SurfaceDepth); the median depth
  // and the mean depth D / A of the compositing, which the optimisation uses, are given on the
  // same pixels.
  bool has_depth_gt = false;
  double rendered_depth_mae = 0, rendered_depth_rmse = 0;  // m, rendered vs ground truth
  double rendered_median_depth_mae = 0, rendered_median_depth_rmse = 0;  // m, median depth
  double rendered_mean_depth_mae = 0, rendered_mean_depth_rmse = 0;      // m, mean depth D / A
  double input_depth_mae = 0, input_depth_rmse = 0;  // m, input (e.g. SGM) vs ground truth
  double compared_fraction = 0;                      // compared pixels / pixels with ground truth
};

// The map's size over a run, sampled at every keyframe (and after the last frame): what shows
// that memory stays bounded on long sequences.
struct MapGrowthSample {
  int frame = 0;
  size_t gaussians = 0;         // in the whole map (optimised map: as of its last publication)
  size_t target_gaussians = 0;  // in the tracking target's current snapshot
  int keyframes = 0;
  int keyframes_with_images = 0;  // optimised map: keyframes whose images are still held
  double rss_mb = 0;              // resident memory of the process (Linux; 0 elsewhere)
};

struct PipelineCallbacks {
  std::function<void(const tracking::TrackingResult&)> on_frame;  // after each frame
  std::function<void(int, int)> progress;                         // (done, total)
};

struct PipelineResult {
  std::string depth_source;
  Trajectory trajectory;                         // world_from_rgb, one row per frame
  std::vector<tracking::TrackingResult> frames;  // one per frame
  io::PointCloud reconstruction;                 // voxel-downsampled reprojection
  tracking::GaussianSet gaussians;               // the map's Gaussians
  bool optimized_map = false;                    // gaussians come from the optimised map
  MapQuality map_quality;                        // when optimized_map
  int keyframes = 0;
  int lost_frames = 0;
  std::vector<MapGrowthSample> map_growth;
  double peak_rss_mb = 0;                       // high-water mark of the process (Linux)
  std::map<std::string, double> stage_seconds;  // load, depth, tracking, map, reconstruction
  double seconds = 0;                           // whole run
};

// Runs the pipeline over the sequence. Throws nsl::Error for bad input (missing depth parts,
// invalid options); LOST frames are data in the result, never exceptions.
PipelineResult RunPipeline(const io::Sequence& sequence, DepthSource& depth,
                           const PipelineConfig& config, ThreadPool& pool,
                           const PipelineCallbacks& callbacks = {});

struct RunMetrics {
  bool has_groundtruth = false;
  eval::AteResult ate_first_frame, ate_se3;
  bool has_scene = false;
  eval::ReconResult recon;  // against the whole scene surface
  bool has_observed = false;
  eval::ReconResult recon_observed;  // against the part of it the ground-truth views saw
  int frames = 0, lost_frames = 0, keyframes = 0;
  std::map<std::string, int> status_counts;  // "initialized" / "ok" / "lost" -> frames
  std::vector<int> lost_frame_indices;
  int weak_frames = 0;  // OK frames tracked in a weak view (TrackingResult::weak_view)
  std::vector<int> weak_frame_indices;
};

// ATE (first-frame and se3) against the sequence's ground truth when it has one, reconstruction
// P/R/F against scene.ply when it has one, and the tracking status summary.
RunMetrics EvaluateRun(const io::Sequence& sequence, const PipelineResult& result,
                       const eval::AteOptions& ate, const eval::ReconOptions& recon,
                       ThreadPool& pool);

// How well the optimised map re-renders its keyframes; with `sequence` (having depth ground
// truth) also how close its rendered depth is to the ground truth, next to the input depth's.
MapQuality MeasureMapQuality(const gsmap::GaussianMap& map, ThreadPool& pool,
                             const io::Sequence* sequence = nullptr);

// The map's Gaussians in the 3DGS layout (log scales, logit opacities, SH DC colours).
io::GaussianCloud ToGaussianCloud(const tracking::GaussianSet& gaussians);

}  // namespace nsl::pipeline
