#include "nslslam/pipeline/frame_queue.h"

#include <chrono>
#include <utility>

#include "nslslam/core/error.h"

namespace nsl::pipeline {

void FrameQueueOptions::Validate() const {
  Require(capacity >= 1, "capacity must be >= 1, got ", capacity);
}

FrameQueue::FrameQueue(Produce produce, std::vector<double> timestamps,
                       const FrameQueueOptions& options)
    : produce_(std::move(produce)), timestamps_(std::move(timestamps)), options_(options) {
  options_.Validate();
  // A live camera hands over its newest frame: nothing older waits in a queue.
  if (options_.realtime) options_.capacity = 1;
  if (options_.threaded) producer_ = std::thread([this] { ProducerLoop(); });
}

FrameQueue::~FrameQueue() { Stop(); }

void FrameQueue::Stop() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  if (producer_.joinable()) producer_.join();
}

int FrameQueue::dropped() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

double FrameQueue::wait_seconds() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return wait_s_;
}

int FrameQueue::NextArrived(std::unique_lock<std::mutex>& lock) {
  const int n = static_cast<int>(timestamps_.size());
  if (next_ >= n) return n;
  const auto arrival = [&](int i) {
    return clock_.start() + std::chrono::duration_cast<Stopwatch::Clock::duration>(
                                std::chrono::duration<double>(timestamps_[i] - timestamps_[0]));
  };
  // Wait for frame next_ to arrive, then take the newest one that has.
  if (changed_.wait_until(lock, arrival(next_), [&] { return stop_; })) return -1;
  int newest = next_;
  const auto now = Stopwatch::Clock::now();
  while (newest + 1 < n && arrival(newest + 1) <= now) ++newest;
  dropped_ += newest - next_;
  return newest;
}

void FrameQueue::ProducerLoop() {
  const int n = static_cast<int>(timestamps_.size());
  for (;;) {
    int index = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock,
                    [&] { return stop_ || static_cast<int>(ready_.size()) < options_.capacity; });
      if (stop_) return;
      index = options_.realtime ? NextArrived(lock) : next_;
      if (index < 0) return;
      if (index >= n) {
        done_ = true;
        changed_.notify_all();
        return;
      }
      next_ = index + 1;
    }
    bool failed = false;
    try {
      DecodedFrame f = produce_(index);
      const std::lock_guard<std::mutex> lock(mutex_);
      ready_.push_back(std::move(f));
    } catch (...) {
      const std::lock_guard<std::mutex> lock(mutex_);
      error_ = std::current_exception();
      done_ = true;
      failed = true;
    }
    changed_.notify_all();
    if (failed) return;
  }
}

std::optional<DecodedFrame> FrameQueue::Next() {
  if (!options_.threaded) {
    const int n = static_cast<int>(timestamps_.size());
    int index = next_;
    if (options_.realtime) {
      std::unique_lock<std::mutex> lock(mutex_);
      index = NextArrived(lock);
    }
    if (stop_ || index < 0 || index >= n) return std::nullopt;
    next_ = index + 1;
    return produce_(index);
  }
  const Stopwatch wait;
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [&] { return !ready_.empty() || done_ || stop_; });
  wait_s_ += wait.Seconds();
  if (stop_) return std::nullopt;
  if (!ready_.empty()) {
    DecodedFrame f = std::move(ready_.front());
    ready_.pop_front();
    lock.unlock();
    changed_.notify_all();
    return f;
  }
  if (error_) std::rethrow_exception(error_);
  return std::nullopt;
}

}  // namespace nsl::pipeline
