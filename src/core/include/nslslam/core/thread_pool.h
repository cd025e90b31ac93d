#pragma once
// A fixed-size thread pool with a blocking ParallelFor. Sized by ThreadOptions; libraries take a
// ThreadPool& (or create one from options) instead of spawning threads of their own.

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace nsl {

struct ThreadOptions {
  int num_threads = 0;
  void Validate() const;
  int Resolved() const;  // the actual count (>= 1)
  template <typename V>
  void VisitFields(V&& v) {
    v("num_threads", num_threads,
      "worker threads; 0 = all hardware threads; 1 = the whole run in one thread (the backend "
      "and the mapper too): two runs give byte-identical outputs but for their timings");
  }
};

class ThreadPool {
 public:
  explicit ThreadPool(int num_threads);
  explicit ThreadPool(const ThreadOptions& options) : ThreadPool(options.Resolved()) {}
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return static_cast<int>(workers_.size()) + 1; }

  // Calls fn(begin, end) on disjoint chunks covering [0, n), using the workers and the calling
  // thread; returns when all chunks are done. Rethrows the first exception a chunk threw.
  // Calls from several threads are serialised. Must not be called from inside a chunk.
  void ParallelFor(size_t n, const std::function<void(size_t, size_t)>& fn, size_t min_chunk = 1);

 private:
  void WorkerLoop();
  bool RunOneChunk();

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable cv_work_;
  std::condition_variable cv_done_;
  bool stop_ = false;
  // Current job.
  const std::function<void(size_t, size_t)>* job_ = nullptr;
  size_t job_n_ = 0, job_chunk_ = 1, next_ = 0, pending_ = 0;
  std::exception_ptr error_;
};

}  // namespace nsl
