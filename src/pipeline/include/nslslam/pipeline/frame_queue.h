#pragma once
// The front of the pipeline on a thread of its own: frames are loaded and their depth decoded
// ahead of tracking, so that decoding frame k+1 overlaps tracking, mapping and reconstruction of
// frame k (issue 19: "everything else hides behind decoding"). The frames come out in order and
// each is what the synchronous loop would have produced, so the run's outputs do not change.
//
// In real-time mode frames arrive at their timestamps (from the moment the queue starts), and a
// frame that has been overtaken by a newer one before the producer was free to take it is
// dropped, as a live camera's driver would drop it: the producer always takes the newest frame
// that has arrived. Dropped frames are counted, never tracked, and absent from the trajectory.

#include <condition_variable>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/timer.h"
#include "nslslam/io/sequence.h"

namespace nsl::pipeline {

// One frame as the front end hands it over, with the time each step took.
struct DecodedFrame {
  int index = 0;
  io::Frame frame;
  DepthImage depth;
  double load_s = 0, depth_s = 0;
};

struct FrameQueueOptions {
  int capacity = 2;       // decoded frames held ahead of the consumer (>= 1)
  bool threaded = true;   // false: Next() produces the frame itself, in turn
  bool realtime = false;  // frames arrive at their timestamps; late ones are dropped
  void Validate() const;
};

class FrameQueue {
 public:
  using Produce = std::function<DecodedFrame(int index)>;
  // Frames 0 .. timestamps.size() - 1; timestamps (s) matter in real-time mode only.
  FrameQueue(Produce produce, std::vector<double> timestamps, const FrameQueueOptions& options);
  ~FrameQueue();
  FrameQueue(const FrameQueue&) = delete;
  FrameQueue& operator=(const FrameQueue&) = delete;

  // The next frame, or nothing after the last one. Rethrows what producing it threw (the
  // producer stops there, as the synchronous loop would have).
  std::optional<DecodedFrame> Next();
  // Ends production early (the consumer stopped); frames in the making are discarded.
  void Stop();

  int dropped() const;          // frames dropped so far (real-time mode)
  double wait_seconds() const;  // how long Next() waited for a frame

 private:
  void ProducerLoop();
  // The index to produce next in real-time mode: the newest frame that has arrived, waiting for
  // the next one to arrive when none has (returns -1 when stopped).
  int NextArrived(std::unique_lock<std::mutex>& lock);

  Produce produce_;
  std::vector<double> timestamps_;
  FrameQueueOptions options_;
  int next_ = 0;     // the first frame not yet taken by the producer
  Stopwatch clock_;  // real-time mode: frame i arrives at timestamps_[i] - timestamps_[0]

  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<DecodedFrame> ready_;
  std::exception_ptr error_;
  bool done_ = false, stop_ = false;
  int dropped_ = 0;
  double wait_s_ = 0;
  std::thread producer_;
};

}  // namespace nsl::pipeline
