#include "nslslam/core/thread_pool.h"

#include <algorithm>

#include "nslslam/core/error.h"

namespace nsl {

void ThreadOptions::Validate() const {
  Require(num_threads >= 0 && num_threads <= 1024, "num_threads must be in [0, 1024], got ",
          num_threads);
}

int ThreadOptions::Resolved() const {
  Validate();
  if (num_threads > 0) return num_threads;
  return std::max(1u, std::thread::hardware_concurrency());
}

ThreadPool::ThreadPool(int num_threads) {
  Require(num_threads >= 1, "thread pool needs at least one thread, got ", num_threads);
  for (int i = 1; i < num_threads; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_work_.notify_all();
  for (auto& w : workers_) w.join();
}

bool ThreadPool::RunOneChunk() {
  // Called with mutex_ held; releases it while running the chunk.
  if (job_ == nullptr || next_ >= job_n_) return false;
  const size_t begin = next_;
  const size_t end = std::min(job_n_, begin + job_chunk_);
  next_ = end;
  const auto* job = job_;
  mutex_.unlock();
  std::exception_ptr err;
  try {
    (*job)(begin, end);
  } catch (...) {
    err = std::current_exception();
  }
  mutex_.lock();
  if (err && !error_) error_ = err;
  if (--pending_ == 0) cv_done_.notify_all();
  return true;
}

void ThreadPool::WorkerLoop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    cv_work_.wait(lock, [&] { return stop_ || (job_ != nullptr && next_ < job_n_); });
    if (stop_) return;
    while (RunOneChunk()) {
    }
  }
}

void ThreadPool::ParallelFor(size_t n, const std::function<void(size_t, size_t)>& fn,
                             size_t min_chunk) {
  if (n == 0) return;
  const size_t threads = static_cast<size_t>(size());
  if (threads == 1 || n <= min_chunk) {
    fn(0, n);
    return;
  }
  const size_t chunk = std::max(min_chunk, (n + 4 * threads - 1) / (4 * threads));
  std::unique_lock<std::mutex> lock(mutex_);
  // Another thread's job may be running: wait for the pool to be free.
  cv_done_.wait(lock, [&] { return job_ == nullptr; });
  job_ = &fn;
  job_n_ = n;
  job_chunk_ = chunk;
  next_ = 0;
  pending_ = (n + chunk - 1) / chunk;
  error_ = nullptr;
  cv_work_.notify_all();
  while (RunOneChunk()) {
  }
  cv_done_.wait(lock, [&] { return pending_ == 0; });
  job_ = nullptr;
  std::exception_ptr err = error_;
  error_ = nullptr;
  lock.unlock();
  cv_done_.notify_all();
  if (err) std::rethrow_exception(err);
}

}  // namespace nsl
