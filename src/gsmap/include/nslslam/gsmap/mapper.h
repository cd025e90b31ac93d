#pragma once
// The mapper: owns the GaussianMap and refines it on its own thread, while tracking reads
// published snapshots (a shared pointer swapped under a short lock: readers never wait for an
// optimisation step). In synchronous mode the same work runs in the caller's thread, which makes
// runs reproducible.

#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>

#include "nslslam/gsmap/gaussian_map.h"

namespace nsl::gsmap {

struct MapperOptions {
  bool async = true;
  int threads = 1;
  int steps_per_keyframe = 10;
  int publish_every = 5;
  int final_steps = 0;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("async", async, "run the mapper on its own thread (false: reproducible, in the caller)");
    v("threads", threads, "threads of the mapper");
    v("steps_per_keyframe", steps_per_keyframe, "synchronous mode: steps after each keyframe");
    v("publish_every", publish_every, "publish a tracking snapshot every this many steps");
    v("final_steps", final_steps, "optimisation steps after the last frame");
  }
};

struct MapperKeyframe {
  int frame_index = -1;
  ImageRgb8 rgb;
  DepthImage depth;
  PinholeCamera camera;
  SE3 world_from_cam;
};

class Mapper {
 public:
  // Called on the mapper's thread (or the caller's, in synchronous mode) after every change, with
  // the map and the new version: what a tracking-side adapter uses to build its own snapshot.
  using PublishHook = std::function<void(const GaussianMap& map, uint64_t version)>;

  Mapper(const MapOptions& map_options, const MapperOptions& options, PublishHook hook = {});
  ~Mapper();
  Mapper(const Mapper&) = delete;
  Mapper& operator=(const Mapper&) = delete;

  // Queues a keyframe; returns its keyframe id (ids are given in push order).
  int PushKeyframe(MapperKeyframe keyframe);
  // Queues a corrected keyframe pose (backend feedback); replaces a correction of the same
  // keyframe that is still waiting.
  void SetKeyframePose(int keyframe_id, const SE3& world_from_cam);
  // The latest published snapshot (never null; empty before the first keyframe). With a
  // PublishHook the hook builds the tracking snapshot and this one carries only the version.
  std::shared_ptr<const MapSnapshot> Snapshot() const;
  // Processes everything queued, runs final_steps, stops the thread. The map is then readable.
  // A failure on the mapper's thread (bad keyframe data, a failed step) stops the mapper; the
  // next PushKeyframe / SetKeyframePose / Finish rethrows it in the caller's thread.
  void Finish();
  const GaussianMap& map() const;  // only after Finish()
  MapStats stats() const;

 private:
  struct Command {
    std::unique_ptr<MapperKeyframe> keyframe;
    int pose_id = -1;
    SE3 pose;
  };
  void Loop();
  void Apply(Command& c);
  void Publish();
  void RethrowFailure();  // caller's thread: rethrows the mapper thread's failure, if any

  MapperOptions options_;
  PublishHook hook_;
  GaussianMap map_;
  ThreadPool pool_;
  mutable std::mutex mutex_;  // guards queue_, stop_, snapshot_, stats_
  std::condition_variable cv_;
  std::deque<Command> queue_;
  bool stop_ = false;
  bool finished_ = false;
  std::exception_ptr failure_;  // guarded by mutex_
  int next_id_ = 0;
  uint64_t version_ = 0;
  std::shared_ptr<const MapSnapshot> snapshot_;
  MapStats stats_;
  std::thread thread_;
};

}  // namespace nsl::gsmap
