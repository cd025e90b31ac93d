#pragma once
// The SLAM pipeline as a composition: depth source -> tracking -> map -> reconstruction ->
// evaluation, with callbacks and no GUI. Frames are loaded and decoded ahead on a thread of their
// own (FrameQueue) and tracked on the calling thread; the backend and the map may work on threads
// of their own behind the same calls (the optimised Gaussian map's mapper). The stages of one
// frame are the named steps of RunPipeline (pipeline.cc).

#include <algorithm>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "nslslam/backend/backend.h"
#include "nslslam/core/map.h"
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
  std::string depth = "gt";
  bool start_at_groundtruth = true;
  int max_frames = 0;
  bool reconstruct_lost = false;
  // Frames loaded and decoded ahead of tracking, on a thread of their own (FrameQueue), so that
  // decoding the next frame overlaps the rest of this one; 0 = in turn on the tracking thread.
  // A one-thread run (threads 1) always decodes in turn.
  int prefetch = 2;
  // Frames arrive at their timestamps, as from a live camera, and the ones the system is too slow
  // for are dropped (counted in dropped_frames, absent from the trajectory).
  bool realtime = false;
  // After a long loss without re-localisation (the camera looks where no remembered keyframe
  // did), tracking goes on in a new map of its own, and its frames wait, up to this many, until
  // tracking re-localises against the old keyframes: then the new map's poses move into the old
  // world by the correction that re-localisation measured and the frames enter the run (map,
  // backend, reconstruction, trajectory) in order. Frames that never join are recorded LOST, as
  // without it. Each waiting frame holds its depth and colour (~2.8 MB at 848x480). 0 = off.
  int new_map_frames = 300;

  void Validate() const;
  // The frames a run over a sequence of `sequence_frames` takes (max_frames caps them).
  int FrameCount(int sequence_frames) const {
    return max_frames > 0 ? std::min(max_frames, sequence_frames) : sequence_frames;
  }
  template <typename V>
  void VisitFields(V&& v) {
    v("depth", depth, "depth source: gt | sensor | sgm | neural (the last two when built)");
    v("start_at_groundtruth", start_at_groundtruth,
      "start the trajectory at the ground-truth pose of frame 0 when the sequence has one "
      "(outputs then share the ground truth's world frame); else at the identity");
    v("max_frames", max_frames, "process at most this many frames (0 = all)");
    v("reconstruct_lost", reconstruct_lost, "also reproject LOST frames into the reconstruction");
    v("prefetch", prefetch,
      "frames loaded and decoded ahead of tracking on a thread of their own (0 = in turn)");
    v("realtime", realtime,
      "frames arrive at their timestamps; frames the system is too slow for are dropped");
    v("new_map_frames", new_map_frames,
      "after a long loss, track in a new map, joined to the old one when tracking re-localises; "
      "at most this many frames wait for that (0 = off)");
  }
};

// Which Map tracking aligns against and the run exports.
enum class MapKind {
  kDepthKeyframes,      // tracking::DepthKeyframeMap: the keyframes' depth, unoptimised
  kOptimizedGaussians,  // OptimizedGaussianMap: the photometric 3D Gaussian map (gsmap)
};

}  // namespace nsl::pipeline

template <>
struct nsl::EnumNames<nsl::pipeline::MapKind> {
  static constexpr std::pair<pipeline::MapKind, const char*> kNames[] = {
      {pipeline::MapKind::kDepthKeyframes, "depth_keyframes"},
      {pipeline::MapKind::kOptimizedGaussians, "optimized_gaussians"}};
};

namespace nsl::pipeline {

// mapping.enabled picks the optimised Gaussian map. Off by default: with ground-truth depth the
// depth keyframes still track better on the presets (with SGM depth the optimised map does).
struct MapChoice {
  bool enabled = false;
  MapKind kind() const { return enabled ? MapKind::kOptimizedGaussians : MapKind::kDepthKeyframes; }
  void Validate() const {}
  template <typename V>
  void VisitFields(V&& v) {
    v("enabled", enabled,
      "track against the optimised Gaussian map (false: the unoptimised depth keyframes)");
  }
};

struct PipelineConfig {
  PipelineOptions pipeline;
  tracking::TrackerConfig tracker;
  recon::FusionOptions fusion;
  MapChoice mapping;
  gsmap::MapOptions map;
  gsmap::MapperOptions mapper;
  backend::BackendOptions backend;
};

// The map the configuration asks for (the factory every caller uses).
std::unique_ptr<Map> CreateMap(const PipelineConfig& config, ThreadPool& pool);

// The map's size over a run, sampled at every keyframe (and after the last frame): what shows
// that memory stays bounded on long sequences.
struct MapGrowthSample {
  int frame = 0;
  MapStatistics map;
  double rss_mb = 0;  // resident memory of the process (Linux; 0 elsewhere)
};

struct PipelineCallbacks {
  std::function<void(const tracking::TrackingResult&)> on_frame;  // after each frame
  std::function<void(int, int)> progress;                         // (done, total)
  // Asked after each frame but the last: true ends the frame loop there (the caller's
  // interruption, e.g. a signal), and the run finishes on the frames so far (stopped_early).
  std::function<bool()> stop;
};

struct PipelineResult {
  std::string depth_source;
  MapKind map_kind = MapKind::kDepthKeyframes;
  Trajectory trajectory;  // world_from_rgb, one row per frame
  // The front end's poses when the backend corrected `trajectory` (empty otherwise), as the
  // tracker reported them: with feedback, in the world each correction moved it to.
  Trajectory tracked_trajectory;
  std::optional<backend::BackendStatistics> backend;
  std::vector<tracking::TrackingResult> frames;     // one per frame
  io::PointCloud reconstruction;                    // voxel-downsampled reprojection
  std::optional<TriangleMesh> reconstruction_mesh;  // recon.mesh: the TSDF mesh
  GaussianSet gaussians;                            // the map's Gaussians
  std::optional<MapQuality> map_quality;            // photometric maps
  int keyframes = 0;
  int lost_frames = 0;
  int bridged_frames = 0;  // LOST frames whose poses were interpolated after re-localisation
  // pipeline.new_map_frames: new maps started after a long loss, those joined to the old map, and
  // the frames tracked in the joined ones (the others' frames are LOST).
  int new_maps = 0, joined_maps = 0, new_map_frames = 0;
  // How backend corrections reached the map during the run (backend.feedback), how often, and
  // how many keyframes they moved in all.
  Feedback feedback = Feedback::kNone;
  int feedback_events = 0, feedback_keyframes = 0;
  std::vector<MapGrowthSample> map_growth;
  double peak_rss_mb = 0;  // high-water mark of the process (Linux)
  // load, depth, tracking, map, backend, reconstruction (the work of each stage, wherever it
  // ran) and wait (the tracking thread waiting for its next decoded frame).
  std::map<std::string, double> stage_seconds;
  double seconds = 0;          // whole run
  double loop_seconds = 0;     // the frame loop alone (from the first frame to the last one's end)
  int dropped_frames = 0;      // pipeline.realtime: frames the run was too slow to take
  bool stopped_early = false;  // callbacks.stop ended the run before the sequence's last frame
};

// Runs the pipeline over the sequence. Throws nsl::Error for bad input (missing depth parts,
// invalid options); LOST frames are data in the result, never exceptions.
PipelineResult RunPipeline(const io::Sequence& sequence, DepthSource& depth,
                           const PipelineConfig& config, ThreadPool& pool,
                           const PipelineCallbacks& callbacks = {});

struct RunMetrics {
  bool has_groundtruth = false;  // ATE measured (the run's poses associate with ground truth)
  // The sequence has ground truth, but fewer than 2 of the run's poses associate with it
  // (eval.ate.max_dt, offset): no ATE and no RPE, which the report says instead of failing.
  bool groundtruth_unmatched = false;
  eval::AteResult ate_first_frame, ate_se3;
  // se3 over the frames tracking did not lose (their own alignment): how much of ate_se3 the
  // LOST frames' bridged or predicted poses make. Not measured (false) without LOST frames or
  // with fewer than 3 tracked frames.
  bool has_ate_se3_tracked = false;
  eval::AteResult ate_se3_tracked;
  bool has_rpe = false;  // the trajectory spans at least two pairs of eval.rpe's delta
  eval::RpeResult rpe;
  double rpe_delta = 0;
  eval::DeltaUnit rpe_delta_unit = eval::DeltaUnit::kSeconds;
  bool has_scene = false;
  eval::ReconResult recon;  // against the whole scene surface
  bool has_observed = false;
  eval::ReconResult recon_observed;  // against the part of it the ground-truth views saw
  int frames = 0, lost_frames = 0, keyframes = 0;
  int bridged_frames = 0, relocalized_frames = 0;
  int new_maps = 0, joined_maps = 0, new_map_frames = 0;  // PipelineResult's
  std::map<std::string, int> status_counts;               // "initialized" / "ok" / "lost" -> frames
  std::vector<int> lost_frame_indices;
  int weak_frames = 0;  // OK frames tracked in a weak view (TrackingResult::weak_view)
  // Frames whose depth (colour) image repeated the last frame's (TrackingResult::repeated).
  int repeated_depth_frames = 0, repeated_rgb_frames = 0;
  std::vector<int> weak_frame_indices;
};

// ATE (first-frame and se3) and RPE against the sequence's ground truth when it has one,
// reconstruction P/R/F against scene.ply when it has one, and the tracking status summary.
RunMetrics EvaluateRun(const io::Sequence& sequence, const PipelineResult& result,
                       const eval::AteOptions& ate, const eval::RpeOptions& rpe,
                       const eval::ReconOptions& recon, ThreadPool& pool);

}  // namespace nsl::pipeline
