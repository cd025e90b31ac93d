#include "nslslam/pipeline/pipeline.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/pipeline/feedback.h"
#include "nslslam/pipeline/frame_queue.h"
#include "nslslam/pipeline/optimized_gaussian_map.h"
#include "nslslam/tracking/depth_keyframe_map.h"

namespace nsl::pipeline {
namespace {

// Resident and peak resident memory of this process from /proc/self/status (MB; 0 when absent).
double ProcStatusMb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line)) {
    if (line.compare(0, k.size(), k) != 0) continue;
    std::istringstream v(line.substr(k.size()));
    double kb = 0;
    v >> kb;
    return kb / 1024.0;
  }
  return 0.0;
}

tracking::TrackerConfig TrackerConfigFor(const io::Sequence& seq, tracking::TrackerConfig c) {
  if (c.anchor.depth_noise_px > 0 && c.anchor.baseline == 0) {
    // The rig's baseline; an RGB-D sequence without IR calibration (TUM, Replica) gets a
    // Kinect-like 7.5 cm, the sensor those datasets were recorded with or modelled on.
    c.anchor.baseline = seq.rig.has_ir() ? seq.rig.baseline() : 0.075;
  }
  if (c.anchor.rgb_rolling_shutter_ms < 0) c.anchor.rgb_rolling_shutter_ms = seq.rig.rgb_readout_ms;
  c.Validate();
  return c;
}

// The frame's colour image, or null when the sequence has none.
const ImageRgb8* RgbOf(const io::Frame& frame) { return frame.rgb.empty() ? nullptr : &frame.rgb; }

SE3 InitialPose(const io::Sequence& seq, const PipelineOptions& o) {
  if (o.start_at_groundtruth) {
    if (const auto gt = seq.GroundTruthPose(0)) return *gt;
  }
  return SE3();
}

// A one-thread pool runs the whole pipeline in the caller's thread: the backend solves inside
// AddFrame and the mapper steps after each keyframe, so that what reaches tracking does not
// depend on timing and two runs give byte-identical outputs (but for the timings).
bool Reproducible(const ThreadPool& pool) { return pool.size() == 1; }

// One run over a sequence: the stages a frame passes through, each timed into stage_seconds.
class Run {
 public:
  Run(const io::Sequence& seq, DepthSource& depth, const PipelineConfig& cfg, ThreadPool& pool)
      : seq_(seq),
        depth_(depth),
        cfg_(cfg),
        pool_(pool),
        cam_(seq.rig.rgb),
        map_(CreateMap(cfg, pool)),
        tracker_(cam_, TrackerConfigFor(seq, cfg.tracker), *map_, pool,
                 InitialPose(seq, cfg.pipeline)),
        cloud_(cfg.fusion),
        feedback_(cfg.backend.feedback_min_m, cfg.backend.feedback_min_deg) {
    res_.depth_source = depth.name();
    res_.map_kind = cfg.mapping.kind();
    if (cfg.backend.enabled) {
      backend::BackendOptions backend = cfg.backend;
      backend.threaded = backend.threaded && !Reproducible(pool);
      backend_ = std::make_unique<backend::Backend>(cam_, backend);
      res_.feedback = cfg.backend.feedback;
      segments_.emplace(cfg.fusion);
      if (cfg.backend.window_ba && cfg.backend.feedback != Feedback::kNone)
        log::Warn("backend: the window BA with ", ToName(cfg.backend.feedback),
                  " feedback has cost accuracy on every sequence measured so far (BENCHMARKS.md,",
                  " \"Backend: BA window\"); backend.feedback=none keeps its corrections out of "
                  "tracking");
    }
    for (const char* s : {"load", "depth", "wait", "tracking", "map", "backend", "reconstruction"})
      res_.stage_seconds[s] = 0;
  }

  // Loads frame i and decodes its depth: the front end, which may run on the FrameQueue's thread
  // (it touches nothing of the run but the depth source, which only it uses during the loop).
  DecodedFrame Produce(int i) {
    DecodedFrame f;
    f.index = i;
    Stopwatch t;
    f.frame = seq_.Load(i, depth_.parts() | io::kRgb);
    f.load_s = t.Seconds();
    t.Restart();
    f.depth = depth_.Depth(f.frame);
    f.depth_s = t.Seconds();
    Require(f.depth.SameSize(cam_.width, cam_.height), "depth source '", depth_.name(), "': frame ",
            i, " is ", f.depth.width(), "x", f.depth.height(), ", the RGB camera ", cam_.width, "x",
            cam_.height);
    return f;
  }

  // A produced frame enters the run: its front-end times are counted.
  void Take(const DecodedFrame& f) {
    res_.stage_seconds["load"] += f.load_s;
    res_.stage_seconds["depth"] += f.depth_s;
  }

  FrameQueueOptions QueueOptions() const {
    FrameQueueOptions o;
    o.threaded = cfg_.pipeline.prefetch > 0 && !Reproducible(pool_);
    o.capacity = std::max(1, cfg_.pipeline.prefetch);
    o.realtime = cfg_.pipeline.realtime;
    return o;
  }

  // The frame loop has ended: how long it took, how long tracking waited, what was dropped.
  void EndLoop(const FrameQueue& queue, const Stopwatch& loop) {
    res_.loop_seconds = loop.Seconds();
    res_.stage_seconds["wait"] = queue.wait_seconds();
    res_.dropped_frames = queue.dropped();
    if (res_.dropped_frames > 0)
      log::Warn("run: real time: ", res_.dropped_frames,
                " frames dropped (the system was busy when they arrived)");
  }

  tracking::TrackingResult Track(int i, const DepthImage& depth, const io::Frame& frame) {
    return TrackWith(tracker_, i, depth, frame);
  }

  tracking::TrackingResult TrackWith(tracking::Tracker& tracker, int i, const DepthImage& depth,
                                     const io::Frame& frame) {
    const Stopwatch t;
    tracking::TrackingInput in;
    in.frame = i;
    in.depth = &depth;
    in.rgb = RgbOf(frame);
    in.timestamp = frame.timestamp;
    tracking::TrackingResult r = tracker.Track(in);
    res_.stage_seconds["tracking"] += t.Seconds();
    return r;
  }

  // LOST frames and the start of each stretch of weak views are logged (not hidden).
  void ReportTracking(const tracking::TrackingResult& r) {
    if (r.status == tracking::TrackingStatus::kLost) {
      ++res_.lost_frames;
      log::Warn("frame ", r.frame, ": tracking LOST (", r.lost_detail,
                "); continuing from the motion-model prediction");
    }
    const bool weak = r.ok() && r.weak_view;
    if (weak && !in_weak_view_)
      log::Warn("frame ", r.frame,
                ": weak view (depth alone leaves a direction unobserved and no anchors constrain "
                "it); the pose may drift until the view improves");
    in_weak_view_ = weak;
    if (r.repeated != tracking::RepeatedImage::kNone && !warned_repeat_) {
      log::Warn("frame ", r.frame, ": its ", ToName(r.repeated),
                " image equals the last frame's (the sensor sent it again; tracking."
                "repeated_images = ",
                ToName(cfg_.tracker.tracking.repeated_images),
                "); metrics.json counts such frames");
      warned_repeat_ = true;
    }
  }

  void InsertKeyframe(const tracking::TrackingResult& r, const DepthImage& depth,
                      const io::Frame& frame) {
    if (r.keyframe == tracking::KeyframeKind::kNone) return;
    const Stopwatch t;
    map_->InsertKeyframe({r.frame, &depth, RgbOf(frame), cam_, r.world_from_cam});
    if (backend_ && cfg_.backend.feedback != Feedback::kNone)
      feedback_.AddMapKeyframe(r.frame, r.world_from_cam);
    ++res_.keyframes;
    res_.stage_seconds["map"] += t.Seconds();
    SampleGrowth(r.frame);
  }

  // Backend keyframes come from accepted frames with colour (its features are ORB on RGB).
  void Backend(const tracking::TrackingResult& r, const DepthImage& depth, const io::Frame& frame) {
    if (!backend_ || !r.ok()) return;
    if (frame.rgb.empty()) {
      if (!warned_no_rgb_)
        log::Info("backend: frame ", r.frame, " has no colour; the backend skips such frames");
      warned_no_rgb_ = true;
      return;
    }
    const Stopwatch t;
    const SE3 odometry = Odometry(r);
    if (backend_->AddFrame(r.frame, odometry, frame.rgb, depth, r.depth_from_rgb, r.rgb_shutter))
      segments_->StartSegment(r.frame, odometry);
    res_.stage_seconds["backend"] += t.Seconds();
  }

  // Backend corrections reach tracking through the map (backend.feedback soft | hard): after a
  // solve that moved keyframes, the map's keyframes go to their poses along the backend and the
  // tracker continues from its own corrected pose (FeedbackLedger).
  void Feedback() {
    if (!backend_ || cfg_.backend.feedback == Feedback::kNone) return;
    const tracking::TrackingResult& r = res_.frames.back();
    const std::optional<FeedbackLedger::Correction> c =
        feedback_.Take(*backend_->Corrections(), r.frame, r.world_from_cam);
    if (!c) return;
    const Stopwatch t;
    map_->CorrectKeyframePoses(c->keyframes);
    tracker_.CorrectPoses(c->new_world_from_old, c->keyframes);
    ++res_.feedback_events;
    res_.feedback_keyframes += static_cast<int>(c->keyframes.size());
    res_.stage_seconds["map"] += t.Seconds();
  }

  void Reconstruct(const tracking::TrackingResult& r, const DepthImage& depth,
                   const io::Frame& frame) {
    if (!r.ok() && !cfg_.pipeline.reconstruct_lost) return;
    const Stopwatch t;
    if (segments_) {
      segments_->AddFrame(depth, RgbOf(frame), cam_, Odometry(r));
      segment_of_.emplace_back(res_.frames.size(), segments_->key());  // Record comes next
    } else
      cloud_.AddFrame(depth, RgbOf(frame), cam_, r.world_from_cam);
    res_.stage_seconds["reconstruction"] += t.Seconds();
  }

  // The frame's way through the run after tracking, as the loop takes it.
  void Enter(const DecodedFrame& f, tracking::TrackingResult r, const PipelineCallbacks& cb) {
    ReportTracking(r);
    InsertKeyframe(r, f.depth, f.frame);
    Backend(r, f.depth, f.frame);
    Reconstruct(r, f.depth, f.frame);
    Record(f.frame, std::move(r), cb);
    BridgeLostFrames();
  }

  // pipeline.new_map_frames. Called with every tracked frame; true when the frame now waits in a
  // new map (it enters the run later, or LOST). A long loss without re-localisation starts one
  // (a second tracker with a map of its own, from the last good pose); when the main tracker
  // re-localises against the old keyframes, the waiting frames join the run moved by the
  // correction between the two trackers' poses of this frame.
  bool HoldInNewMap(DecodedFrame& f, const tracking::TrackingResult& r,
                    const PipelineCallbacks& cb) {
    if (cfg_.pipeline.new_map_frames == 0) return false;
    if (!new_map_) {
      if (r.ok() || r.lost_reason != tracking::LostReason::kNotRelocalized) return false;
      StartNewMap(r.frame);
    }
    const tracking::TrackingResult own = TrackInNewMap(f);
    if (r.ok()) {
      if (own.ok())
        JoinNewMap(r.world_from_cam * own.world_from_cam.Inverse(), r.frame, cb);
      else
        LeaveNewMap("its own tracking lost this frame", cb);
      return false;
    }
    // What enters the run later is the decoded depth and the colour.
    f.frame.ir_left = {};
    f.frame.ir_right = {};
    f.frame.depth_gt = {};
    f.frame.sensor_depth = {};
    new_map_->held.push_back({std::move(f), r, own});
    if (static_cast<int>(new_map_->held.size()) >= cfg_.pipeline.new_map_frames)
      LeaveNewMap("it reached pipeline.new_map_frames", cb);
    return true;
  }

  // The loop has ended: frames still waiting in a new map enter the run LOST, and the last LOST
  // stretch is bridged with the frames there are after it.
  void EndFrames(const PipelineCallbacks& cb) {
    if (new_map_) LeaveNewMap("the run ended first", cb);
    if (!res_.frames.empty()) BridgePending();
  }

  void Record(const io::Frame& frame, tracking::TrackingResult r, const PipelineCallbacks& cb) {
    res_.trajectory.push_back(StampedPose{frame.timestamp, r.world_from_cam});
    if (backend_) odometry_.push_back(Odometry(r));
    if (cb.on_frame) cb.on_frame(r);
    res_.frames.push_back(std::move(r));
  }

  // A LOST stretch that ended by re-localising (or by a new map joining) is bridged: the
  // stretch's poses (the motion model's extrapolation) are replaced by the best estimate of where
  // the camera went, as the frames stay reported LOST. Rotation is slerped by timestamp; the
  // position follows the cubic that leaves the last pose before the loss with the velocity it had
  // there and reaches the first pose after it with the velocity tracking finds there (a hand-held
  // camera does not move in a straight line for a second). That velocity needs kBridgeAfter
  // tracked frames after the loss, so the bridge is built once they are recorded, when tracking
  // is lost again, or when the run ends (then with the frames there are).
  static constexpr size_t kBridgeAfter = 3;

  void BridgeLostFrames() {
    const size_t last = res_.frames.size() - 1;
    if (bridge_end_ && (last - *bridge_end_ >= kBridgeAfter || !res_.frames[last].ok()))
      BridgePending();
    const tracking::TrackingResult& f = res_.frames[last];
    if (f.ok() && (f.relocalized || f.new_map) && last > 0 &&
        res_.frames[last - 1].status == tracking::TrackingStatus::kLost) {
      BridgePending();
      bridge_end_ = last;
    }
  }

  void BridgePending() {
    if (!bridge_end_) return;
    const size_t end = *bridge_end_;
    bridge_end_.reset();
    size_t begin = end;
    while (begin > 0 && res_.frames[begin - 1].status == tracking::TrackingStatus::kLost) --begin;
    if (begin == end || begin == 0) return;  // no stretch, or nothing tracked before it
    const size_t before = begin - 1;
    const double t0 = res_.trajectory[before].timestamp, t1 = res_.trajectory[end].timestamp;
    // Bridges one series of poses (pose(k): frame k's, writable): the trajectory's, and with the
    // backend the odometry.
    auto bridge = [&](auto&& pose) {
      if (!(t1 > t0)) {  // no timestamps to place the frames by: by their count, in a line
        for (size_t k = begin; k < end; ++k)
          pose(k) =
              Interpolate(pose(before), pose(end),
                          static_cast<double>(k - before) / static_cast<double>(end - before));
        return;
      }
      const Vec3 chord = (pose(end).Translation() - pose(before).Translation()) / (t1 - t0);
      // The camera's mean velocity over frames a..b when every one of them tracked, else the
      // chord's across the loss.
      auto velocity = [&](size_t a, size_t b) {
        for (size_t k = a; k <= b; ++k)
          if (!res_.frames[k].ok()) return chord;
        const double dt = res_.trajectory[b].timestamp - res_.trajectory[a].timestamp;
        return dt > 0 ? Vec3((pose(b).Translation() - pose(a).Translation()) / dt) : chord;
      };
      const size_t after = std::min(end + kBridgeAfter, res_.frames.size() - 1);
      const Vec3 v0 = before >= kBridgeAfter ? velocity(before - kBridgeAfter, before) : chord;
      const Vec3 v1 = after > end ? velocity(end, after) : chord;
      for (size_t k = begin; k < end; ++k) {
        const double s = (res_.trajectory[k].timestamp - t0) / (t1 - t0);
        pose(k) = InterpolateWithVelocities(pose(before), v0, pose(end), v1, t1 - t0, s);
      }
    };
    bridge([&](size_t k) -> SE3& { return res_.trajectory[k].world_from_cam; });
    if (backend_) bridge([&](size_t k) -> SE3& { return odometry_[k]; });
    for (size_t k = begin; k < end; ++k) {
      res_.frames[k].world_from_cam = res_.trajectory[k].world_from_cam;
      res_.frames[k].bridged = true;
    }
    res_.bridged_frames += static_cast<int>(end - begin);
    log::Info("frames ", res_.frames[begin].frame, "-", res_.frames[end - 1].frame,
              ": LOST poses bridged between frames ", res_.frames[before].frame, " and ",
              res_.frames[end].frame,
              res_.frames[end].new_map ? " (a new map's, joined)" : " (tracking re-localised)");
  }

  struct NewMap {
    std::unique_ptr<tracking::DepthKeyframeMap> map;
    std::unique_ptr<tracking::Tracker> tracker;
    struct Held {
      DecodedFrame frame;
      tracking::TrackingResult lost;  // the main tracker's verdict
      tracking::TrackingResult own;   // the new map's, in its own world
    };
    std::vector<Held> held;
  };

  void StartNewMap(int frame) {
    // The last good pose is where the new map's world starts: the old world up to what the loss
    // hides, and the join corrects that.
    SE3 start = InitialPose(seq_, cfg_.pipeline);
    for (auto it = res_.frames.rbegin(); it != res_.frames.rend(); ++it)
      if (it->ok()) {
        start = it->world_from_cam;
        break;
      }
    new_map_.emplace();
    new_map_->map = std::make_unique<tracking::DepthKeyframeMap>(
        cfg_.tracker.map, cfg_.tracker.keyframes.window, &pool_);
    new_map_->tracker = std::make_unique<tracking::Tracker>(
        cam_, TrackerConfigFor(seq_, cfg_.tracker), *new_map_->map, pool_, start);
    ++res_.new_maps;
    log::Warn("frame ", frame,
              ": tracking stays LOST against the map; tracking goes on in a new map until it "
              "re-localises against the old keyframes (pipeline.new_map_frames)");
  }

  tracking::TrackingResult TrackInNewMap(const DecodedFrame& f) {
    tracking::TrackingResult own = TrackWith(*new_map_->tracker, f.index, f.depth, f.frame);
    if (own.keyframe != tracking::KeyframeKind::kNone) {
      const Stopwatch t;
      new_map_->map->InsertKeyframe(
          {own.frame, &f.depth, RgbOf(f.frame), cam_, own.world_from_cam});
      res_.stage_seconds["map"] += t.Seconds();
    }
    return own;
  }

  // The main tracker re-localised this frame: the waiting frames enter the run at their poses in
  // the new map moved by world_from_new, in order, before this frame.
  void JoinNewMap(const SE3& world_from_new, int frame, const PipelineCallbacks& cb) {
    NewMap m = std::move(*new_map_);
    new_map_.reset();
    const SE3& first = m.held.front().own.world_from_cam;
    const SE3 moved = first.Inverse() * world_from_new * first;
    log::Info("frames ", m.held.front().frame.index, "-", m.held.back().frame.index,
              ": the new map joins the old one at frame ", frame, " (its first frame moved by ",
              moved.TranslationNorm(), " m, ", moved.AngleDeg(), " deg)");
    for (NewMap::Held& h : m.held) {
      tracking::TrackingResult r = std::move(h.own);
      r.world_from_cam = world_from_new * r.world_from_cam;
      r.predicted = world_from_new * r.predicted;
      r.new_map = true;
      if (r.ok()) ++res_.new_map_frames;
      Enter(h.frame, std::move(r), cb);
    }
    tracker_.AdoptKeyframes(*m.tracker, world_from_new);
    ++res_.joined_maps;
  }

  void LeaveNewMap(const char* why, const PipelineCallbacks& cb) {
    NewMap m = std::move(*new_map_);
    new_map_.reset();
    if (!m.held.empty())
      log::Warn("frames ", m.held.front().frame.index, "-", m.held.back().frame.index,
                ": the new map never joined the old one (", why, "); the frames stay LOST");
    for (NewMap::Held& h : m.held) Enter(h.frame, std::move(h.lost), cb);
  }

  // Extracts the reconstruction, finishes the map, exports its Gaussians and measures it.
  PipelineResult Finish(int last_frame, const Stopwatch& run) {
    Stopwatch t;
    if (backend_) {
      const Stopwatch b;
      backend_->Finish();
      res_.stage_seconds["backend"] += b.Seconds();
      // Every frame along the backend's keyframes, and its depth with it.
      res_.tracked_trajectory = res_.trajectory;
      const std::shared_ptr<const backend::KeyframeCorrections> c = backend_->Corrections();
      for (size_t k = 0; k < res_.trajectory.size(); ++k)
        res_.trajectory[k].world_from_cam = c->Corrected(res_.frames[k].frame, odometry_[k]);
      cloud_ = segments_->Place(
          [&](int key, const SE3& world_from_key) { return c->Corrected(key, world_from_key); });
      res_.backend = backend_->Statistics();
    }
    ReadDepthAgain();
    cloud_.Extract(&res_.reconstruction.points, &res_.reconstruction.colors);
    res_.stage_seconds["reconstruction"] += t.Seconds();
    t.Restart();
    map_->Finish();
    res_.stage_seconds["map"] += t.Seconds();
    res_.gaussians = map_->Gaussians();
    const GroundTruthDepth gt = [this](int frame) {
      if (!seq_.has(io::kDepthGt) || frame < 0 || frame >= seq_.size()) return DepthImage();
      return seq_.Load(frame, io::kDepthGt).depth_gt;
    };
    res_.map_quality = map_->Quality(gt, pool_);
    SampleGrowth(last_frame);
    res_.map_growth.back().map.gaussians = res_.gaussians.size();
    res_.map_growth.back().map.keyframes = res_.keyframes;
    res_.peak_rss_mb = ProcStatusMb("VmHWM");
    res_.seconds = run.Seconds();
    return std::move(res_);
  }

 private:
  // What needs frames' depth once more along the final trajectory, in one pass: the frames whose
  // reconstruction segment was dropped to bound memory (fused again at their final poses) and the
  // TSDF mesh (recon.mesh, every reconstructed frame).
  void ReadDepthAgain() {
    std::vector<char> refuse(res_.frames.size(), 0);
    if (segments_)
      for (const auto& [slot, key] : segment_of_)
        if (segments_->Dropped(key)) refuse[slot] = 1;
    std::optional<recon::TsdfVolume> tsdf;
    if (cfg_.fusion.mesh) {
      recon::TsdfOptions o = cfg_.fusion.tsdf;
      o.min_depth = cfg_.fusion.min_depth;
      o.max_depth = cfg_.fusion.max_depth;
      tsdf.emplace(o);
    }
    int again = 0;
    for (size_t k = 0; k < res_.frames.size(); ++k) {
      const tracking::TrackingResult& r = res_.frames[k];
      const bool mesh = tsdf && (r.ok() || cfg_.pipeline.reconstruct_lost);
      if (!refuse[k] && !mesh) continue;
      const DecodedFrame f = Produce(r.frame);
      Take(f);
      const io::Frame& frame = f.frame;
      const DepthImage& depth = f.depth;
      const SE3& world_from_cam = res_.trajectory[k].world_from_cam;
      if (refuse[k]) {
        cloud_.AddFrame(depth, RgbOf(frame), cam_, world_from_cam);
        ++again;
      }
      if (mesh) tsdf->Integrate(depth, RgbOf(frame), cam_, world_from_cam);
    }
    if (again > 0)
      log::Info("reconstruction: ", again, " frames read again to place them along the final ",
                "trajectory (their segments exceeded recon.segment_memory_mb)");
    if (tsdf) res_.reconstruction_mesh = tsdf->ExtractMesh();
  }

  SE3 Odometry(const tracking::TrackingResult& r) const {
    return feedback_.Odometry(r.world_from_cam);
  }

  void SampleGrowth(int frame) {
    MapGrowthSample g;
    g.frame = frame;
    g.map = map_->Statistics();
    g.rss_mb = ProcStatusMb("VmRSS");
    res_.map_growth.push_back(g);
  }

  const io::Sequence& seq_;
  DepthSource& depth_;
  const PipelineConfig& cfg_;
  ThreadPool& pool_;
  const PinholeCamera& cam_;
  std::unique_ptr<Map> map_;
  tracking::Tracker tracker_;
  std::optional<NewMap> new_map_;
  recon::VoxelCloud cloud_;
  std::unique_ptr<backend::Backend> backend_;
  std::optional<recon::SegmentedCloud> segments_;  // with the backend: follows its corrections
  FeedbackLedger feedback_;
  std::vector<SE3> odometry_;  // with the backend: each frame's odometry (FeedbackLedger)
  // With the backend: (slot in res_.frames, its segment's key) of each reconstructed frame.
  std::vector<std::pair<size_t, int>> segment_of_;
  bool warned_no_rgb_ = false;
  bool warned_repeat_ = false;
  PipelineResult res_;
  bool in_weak_view_ = false;         // the previous frame was a weak view (warn once per stretch)
  std::optional<size_t> bridge_end_;  // a LOST stretch's recovering frame, not bridged yet
};

}  // namespace

void PipelineOptions::Validate() const {
  Require(!depth.empty(), "depth must name a depth source");
  Require(max_frames >= 0, "max_frames must be >= 0");
  Require(prefetch >= 0 && prefetch <= 64, "prefetch must be in [0, 64], got ", prefetch);
  Require(new_map_frames >= 0 && new_map_frames <= 100000,
          "new_map_frames must be in [0, 100000], got ", new_map_frames);
}

std::unique_ptr<Map> CreateMap(const PipelineConfig& cfg, ThreadPool& pool) {
  const int window = cfg.tracker.keyframes.window;
  switch (cfg.mapping.kind()) {
    case MapKind::kDepthKeyframes:
      return std::make_unique<tracking::DepthKeyframeMap>(cfg.tracker.map, window, &pool);
    case MapKind::kOptimizedGaussians: {
      gsmap::MapOptions map = cfg.map;
      map.feedback = cfg.backend.feedback;  // the one place the choice is configured
      gsmap::MapperOptions mapper = cfg.mapper;
      mapper.async = mapper.async && !Reproducible(pool);
      return std::make_unique<OptimizedGaussianMap>(map, mapper, cfg.tracker.map, window,
                                                    cfg.tracker.source.eigen_floor, &pool);
    }
  }
  Fail("mapping: unknown map kind");
}

// Each frame: take it loaded and decoded from the queue, track it, report the verdict, give the
// map the keyframes tracking asks for, reproject it into the reconstruction, record it.
PipelineResult RunPipeline(const io::Sequence& seq, DepthSource& depth_source,
                           const PipelineConfig& cfg, ThreadPool& pool,
                           const PipelineCallbacks& cb) {
  cfg.pipeline.Validate();
  const Stopwatch total;
  const int n = cfg.pipeline.FrameCount(seq.size());
  Require(n >= 1, seq.root, ": the sequence has no frames");
  Run run(seq, depth_source, cfg, pool);
  std::vector<double> timestamps(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) timestamps[i] = seq.frames[i].timestamp;
  // Declared after the run, so that its producer has stopped before the run goes.
  FrameQueue queue([&run](int i) { return run.Produce(i); }, std::move(timestamps),
                   run.QueueOptions());
  const Stopwatch loop;
  int last = -1;
  while (std::optional<DecodedFrame> decoded = queue.Next()) {
    run.Take(*decoded);
    const int i = decoded->index;
    const io::Frame& frame = decoded->frame;
    const DepthImage& depth = decoded->depth;
    tracking::TrackingResult r = run.Track(i, depth, frame);
    if (!run.HoldInNewMap(*decoded, r, cb)) {
      run.Enter(*decoded, std::move(r), cb);
      run.Feedback();
    }
    last = i;
    if (cb.progress) cb.progress(i + 1, n);
    if (i < n - 1 && cb.stop && cb.stop()) {
      queue.Stop();
      break;
    }
  }
  run.EndFrames(cb);
  run.EndLoop(queue, loop);
  PipelineResult result = run.Finish(last, total);
  result.stopped_early = last < n - 1;
  return result;
}

RunMetrics EvaluateRun(const io::Sequence& seq, const PipelineResult& r,
                       const eval::AteOptions& ate, const eval::RpeOptions& rpe,
                       const eval::ReconOptions& recon, ThreadPool& pool) {
  RunMetrics m;
  m.frames = static_cast<int>(r.frames.size());
  m.lost_frames = r.lost_frames;
  m.keyframes = r.keyframes;
  m.bridged_frames = r.bridged_frames;
  m.new_maps = r.new_maps;
  m.joined_maps = r.joined_maps;
  m.new_map_frames = r.new_map_frames;
  for (const auto& f : r.frames) {
    if (f.ok() && f.relocalized) ++m.relocalized_frames;
    ++m.status_counts[ToName(f.status)];
    if (f.status == tracking::TrackingStatus::kLost) m.lost_frame_indices.push_back(f.frame);
    if (f.ok() && f.weak_view) m.weak_frame_indices.push_back(f.frame);
    m.repeated_depth_frames += f.repeated == tracking::RepeatedImage::kDepth ? 1 : 0;
    m.repeated_rgb_frames += f.repeated == tracking::RepeatedImage::kRgb ? 1 : 0;
  }
  m.weak_frames = static_cast<int>(m.weak_frame_indices.size());
  size_t gt_pairs = 0;
  if (!seq.groundtruth.empty() && r.trajectory.size() >= 2) {
    std::vector<double> gt_stamps, est_stamps;
    for (const auto& p : seq.groundtruth) gt_stamps.push_back(p.timestamp);
    for (const auto& p : r.trajectory) est_stamps.push_back(p.timestamp);
    gt_pairs = eval::AssociateTimestamps(gt_stamps, est_stamps, ate.max_dt, ate.offset).size();
    m.groundtruth_unmatched = gt_pairs < 2;
    if (m.groundtruth_unmatched)
      log::Warn("run: no ATE: ", gt_pairs, " of the ", r.trajectory.size(),
                " poses associate with a ground-truth pose (eval.ate.max_dt ", ate.max_dt,
                " s, offset ", ate.offset, " s)");
  }
  if (gt_pairs >= 2) {
    m.has_groundtruth = true;
    eval::AteOptions o = ate;
    o.align = eval::Alignment::kFirstFrame;
    m.ate_first_frame = eval::ComputeAte(seq.groundtruth, r.trajectory, o);
    o.align = eval::Alignment::kSe3;
    m.ate_se3 = eval::ComputeAte(seq.groundtruth, r.trajectory, o);
    Trajectory tracked;
    if (r.lost_frames > 0)
      for (size_t k = 0; k < r.trajectory.size() && k < r.frames.size(); ++k)
        if (r.frames[k].ok()) tracked.push_back(r.trajectory[k]);
    if (tracked.size() >= 3) {
      try {
        m.ate_se3_tracked = eval::ComputeAte(seq.groundtruth, tracked, o);
        m.has_ate_se3_tracked = true;
      } catch (const Error& e) {
        log::Info("no ATE over the tracked frames: ", e.what());
      }
    }
    // A run shorter than two pairs of the RPE's delta has no RPE (not an error).
    const double span = r.trajectory.back().timestamp - r.trajectory.front().timestamp;
    const bool long_enough = rpe.delta_unit != eval::DeltaUnit::kSeconds || span > 2 * rpe.delta;
    if (long_enough && r.trajectory.size() > 2) {
      try {
        m.rpe = eval::ComputeRpe(seq.groundtruth, r.trajectory, rpe);
        m.rpe.pair_errors.clear();
        m.has_rpe = true;
        m.rpe_delta = rpe.delta;
        m.rpe_delta_unit = rpe.delta_unit;
      } catch (const Error& e) {
        log::Info("no RPE for this run: ", e.what());
      }
    }
  }
  if (seq.scene_mesh.empty()) return m;
  m.has_scene = true;
  const TriangleMesh mesh = io::ReadTriangleMesh(seq.scene_mesh);
  std::vector<Vec3> est;
  est.reserve(r.reconstruction.size());
  // The estimate lives in the ground truth's world when the run started at its first pose;
  // otherwise bring it there with the first-frame alignment.
  const SE3 gt_from_est = m.has_groundtruth ? m.ate_first_frame.gt_from_est : SE3();
  for (const auto& p : r.reconstruction.points) est.push_back(gt_from_est * p.cast<double>());
  m.recon = eval::ComputeReconMetrics(est, mesh, recon, pool);
  if (!seq.has(io::kDepthGt) || !m.has_groundtruth) return m;
  // Against the part of the scene the ground-truth views saw (about 60 of them, evenly spaced).
  const std::vector<Vec3> samples =
      eval::SampleMeshUniform(mesh, recon.mesh_samples, static_cast<uint64_t>(recon.seed));
  const size_t step = static_cast<size_t>(std::max(1, seq.size() / 60));
  const size_t views = (static_cast<size_t>(seq.size()) + step - 1) / step;
  const std::vector<char> seen = eval::SeenByViews(
      samples, seq.rig.rgb, views,
      [&](size_t k) {
        const int i = static_cast<int>(k * step);
        eval::DepthView v;
        if (const auto pose = seq.GroundTruthPose(i)) {
          v.world_from_cam = *pose;
          v.depth = seq.Load(i, io::kDepthGt).depth_gt;
        }
        return v;
      },
      eval::VisibilityOptions(), pool);
  std::vector<Vec3> observed;
  for (size_t k = 0; k < samples.size(); ++k)
    if (seen[k]) observed.push_back(samples[k]);
  if (!observed.empty()) {
    m.has_observed = true;
    m.recon_observed = eval::ComputeReconMetrics(est, observed, recon, pool);
  }
  return m;
}

}  // namespace nsl::pipeline
