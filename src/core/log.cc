#include "nslslam/core/log.h"

#include <atomic>
#include <mutex>

namespace nsl::log {
namespace {

struct SinkState {
  std::mutex mutex;
  Sink sink;
  std::atomic<int> min_level{static_cast<int>(Level::kOff)};
};

SinkState& State() {
  static SinkState state;
  return state;
}

}  // namespace

void SetSink(Sink sink, Level min_level) {
  SinkState& s = State();
  std::lock_guard<std::mutex> lock(s.mutex);
  s.min_level = sink ? static_cast<int>(min_level) : static_cast<int>(Level::kOff);
  s.sink = std::move(sink);
}

Level MinLevel() { return static_cast<Level>(State().min_level.load(std::memory_order_relaxed)); }

void Write(Level level, const std::string& message) {
  SinkState& s = State();
  std::lock_guard<std::mutex> lock(s.mutex);
  if (s.sink && static_cast<int>(level) >= s.min_level) s.sink(level, message);
}

}  // namespace nsl::log
