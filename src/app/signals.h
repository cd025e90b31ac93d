#pragma once
// Stopping a command cleanly on SIGINT / SIGTERM (run, batch): the frame loop asks between
// frames and ends with partial, marked outputs.

#include <signal.h>

#include <array>
#include <atomic>

namespace nsl::app {

// The signal (SIGINT, SIGTERM) that asked the run to stop, 0 while none did. The handler may run
// on any of the process's threads while the frame loop reads it on its own: a lock-free atomic
// is safe for both, a plain variable for neither.
inline std::atomic<int> stop_signal{0};
static_assert(ATOMIC_INT_LOCK_FREE == 2, "the signal handler needs a lock-free atomic int");

inline void RecordStopSignal(int signal) {
  int none = 0;
  stop_signal.compare_exchange_strong(none, signal);
}

// While alive, SIGINT and SIGTERM ask the run to stop at the next frame boundary; the same
// signal again ends the process at once (SA_RESETHAND restores the default action), for a run
// that does not stop soon enough. A signal the process ignores (a background job's SIGINT) stays
// ignored.
class StopOnSignals {
 public:
  StopOnSignals() {
    struct sigaction stop {};
    stop.sa_handler = RecordStopSignal;
    sigemptyset(&stop.sa_mask);
    stop.sa_flags = SA_RESETHAND | SA_RESTART;
    stop_signal.store(0);
    for (size_t k = 0; k < kSignals.size(); ++k) {
      sigaction(kSignals[k], nullptr, &previous_[k]);
      if (previous_[k].sa_handler != SIG_IGN) sigaction(kSignals[k], &stop, nullptr);
    }
  }
  ~StopOnSignals() {
    for (size_t k = 0; k < kSignals.size(); ++k) sigaction(kSignals[k], &previous_[k], nullptr);
  }
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;

  static bool Requested() { return stop_signal.load() != 0; }
  static int Signal() { return stop_signal.load(); }

 private:
  static constexpr std::array<int, 2> kSignals = {SIGINT, SIGTERM};
  std::array<struct sigaction, 2> previous_{};
};

}  // namespace nsl::app
