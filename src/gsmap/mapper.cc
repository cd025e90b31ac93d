#include "nslslam/gsmap/mapper.h"

#include <algorithm>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"

namespace nsl::gsmap {

void MapperOptions::Validate() const {
  Require(threads >= 1 && threads <= 64, "threads must be in [1, 64]");
  Require(steps_per_keyframe >= 0, "steps_per_keyframe must be >= 0");
  Require(publish_every >= 1, "publish_every must be >= 1");
  Require(final_steps >= 0, "final_steps must be >= 0");
}

Mapper::Mapper(const MapOptions& map_options, const MapperOptions& options, PublishHook hook)
    : options_(options),
      hook_(std::move(hook)),
      map_(map_options),
      pool_([&] {
        options.Validate();
        return options.threads;
      }()),
      snapshot_(std::make_shared<MapSnapshot>()) {
  if (options_.async) thread_ = std::thread([this] { Loop(); });
}

Mapper::~Mapper() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Mapper::Apply(Command& c) {
  if (c.keyframe) {
    const MapperKeyframe& k = *c.keyframe;
    map_.AddKeyframe(k.frame_index, k.rgb, k.depth, k.camera, k.world_from_cam, pool_);
  } else {
    map_.SetKeyframePose(c.pose_id, c.pose, pool_);
  }
}

void Mapper::Publish() {
  ++version_;
  std::shared_ptr<const MapSnapshot> snap;
  if (hook_) {
    hook_(map_, version_);  // the adapter builds its own snapshot: do not build one twice
    auto s = std::make_shared<MapSnapshot>();
    s->version = version_;
    snap = std::move(s);
  } else {
    snap = std::make_shared<const MapSnapshot>(map_.Snapshot(version_, kDefaultEigenFloor));
  }
  std::lock_guard<std::mutex> lock(mutex_);
  snapshot_ = std::move(snap);
  stats_ = map_.stats();
}

void Mapper::Loop() {
  int since_publish = 0;
  while (true) {
    // The next command, or the run of pose corrections at the queue's front: a backend solve
    // sends many at once, and one publication after all of them is what tracking needs.
    std::vector<Command> cmds;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (queue_.empty() && map_.keyframes().empty()) {
        cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      }
      if (stop_ && queue_.empty()) return;
      while (!queue_.empty()) {
        const bool pose = !queue_.front().keyframe;
        if (!cmds.empty() && (!pose || cmds.front().keyframe)) break;
        cmds.push_back(std::move(queue_.front()));
        queue_.pop_front();
        if (!pose) break;
      }
    }
    try {
      if (!cmds.empty()) {
        for (Command& cmd : cmds) Apply(cmd);
        Publish();
        since_publish = 0;
      } else {
        map_.Optimize(1, pool_);
        if (++since_publish >= options_.publish_every) {
          Publish();
          since_publish = 0;
        }
      }
    } catch (const std::exception& e) {
      log::Debug("mapper: stopped by ", e.what());
      std::lock_guard<std::mutex> lock(mutex_);
      failure_ = std::current_exception();
      stop_ = true;
      queue_.clear();
      return;
    }
  }
}

void Mapper::RethrowFailure() {
  std::exception_ptr f;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    f = failure_;
  }
  if (f) std::rethrow_exception(f);
}

int Mapper::PushKeyframe(MapperKeyframe keyframe) {
  Require(!finished_, "mapper: keyframe pushed after Finish()");
  RethrowFailure();
  Command c;
  c.keyframe = std::make_unique<MapperKeyframe>(std::move(keyframe));
  const int id = next_id_++;
  if (!options_.async) {
    Apply(c);
    map_.Optimize(options_.steps_per_keyframe, pool_);
    Publish();
    return id;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(c));
  }
  cv_.notify_all();
  return id;
}

void Mapper::SetKeyframePose(int keyframe_id, const SE3& world_from_cam) {
  Require(keyframe_id >= 0 && keyframe_id < next_id_, "mapper: no keyframe ", keyframe_id);
  RethrowFailure();
  Command c;
  c.pose_id = keyframe_id;
  c.pose = world_from_cam;
  if (!options_.async) {
    Apply(c);
    Publish();
    return;
  }
  {
    // A correction still waiting for the same keyframe is replaced: only the latest pose counts,
    // and soft feedback then optimises the keyframe's view once instead of once per correction.
    std::lock_guard<std::mutex> lock(mutex_);
    const auto waiting = std::find_if(queue_.begin(), queue_.end(), [&](const Command& q) {
      return !q.keyframe && q.pose_id == keyframe_id;
    });
    if (waiting != queue_.end())
      waiting->pose = c.pose;
    else
      queue_.push_back(std::move(c));
  }
  cv_.notify_all();
}

std::shared_ptr<const MapSnapshot> Mapper::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return snapshot_;
}

MapStats Mapper::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void Mapper::Finish() {
  if (finished_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();  // the loop drains the queue before it returns
  RethrowFailure();
  map_.Optimize(options_.final_steps, pool_);
  Publish();
  finished_ = true;
}

const GaussianMap& Mapper::map() const {
  Require(finished_, "mapper: the map is readable only after Finish()");
  return map_;
}

}  // namespace nsl::gsmap
