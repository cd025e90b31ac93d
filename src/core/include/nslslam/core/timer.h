#pragma once
// Wall-clock timing of stages: the one helper every module times its work with.

#include <chrono>

namespace nsl {

class Stopwatch {
 public:
  using Clock = std::chrono::steady_clock;
  Stopwatch() : start_(Clock::now()) {}
  void Restart() { start_ = Clock::now(); }
  double Seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  double Ms() const { return 1e3 * Seconds(); }
  Clock::time_point start() const { return start_; }

 private:
  Clock::time_point start_;
};

}  // namespace nsl
