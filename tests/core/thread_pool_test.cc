#include "nslslam/core/thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <numeric>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"

namespace nsl {
namespace {

TEST(ThreadPool, ParallelForCoversEveryIndexOnce) {
  for (int threads : {1, 2, 4}) {
    ThreadPool pool(threads);
    std::vector<int> hits(10007, 0);
    pool.ParallelFor(hits.size(), [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) hits[i]++;
    });
    EXPECT_EQ(std::accumulate(hits.begin(), hits.end(), 0), 10007);
    EXPECT_EQ(*std::min_element(hits.begin(), hits.end()), 1);
  }
}

TEST(ThreadPool, RethrowsChunkErrors) {
  ThreadPool pool(3);
  EXPECT_THROW(pool.ParallelFor(100,
                                [](size_t b, size_t) {
                                  if (b > 50) throw Error("boom");
                                }),
               Error);
  // Still usable afterwards.
  std::atomic<int> n{0};
  pool.ParallelFor(10, [&](size_t b, size_t e) { n += static_cast<int>(e - b); });
  EXPECT_EQ(n.load(), 10);
}

TEST(ThreadPool, ConcurrentCallersAreSerialised) {
  ThreadPool pool(2);
  std::atomic<long> total{0};
  auto work = [&] {
    for (int r = 0; r < 50; ++r)
      pool.ParallelFor(1000, [&](size_t b, size_t e) { total += static_cast<long>(e - b); });
  };
  std::thread t1(work), t2(work);
  t1.join();
  t2.join();
  EXPECT_EQ(total.load(), 2L * 50 * 1000);
}

TEST(ThreadOptions, ValidateNamesField) {
  ThreadOptions o;
  EXPECT_GE(o.Resolved(), 1);
  o.num_threads = -2;
  try {
    o.Validate();
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("num_threads must be", 0), 0u) << e.what();
  }
}

TEST(Log, MessagesGoToTheInstalledSinkOnly) {
  std::vector<std::string> got;
  log::SetSink([&](log::Level, const std::string& m) { got.push_back(m); }, log::Level::kInfo);
  log::Debug("hidden");
  log::Info("frame ", 3);
  log::Warn("w");
  log::SetSink(nullptr);
  log::Info("dropped");
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0], "frame 3");
}

}  // namespace
}  // namespace nsl
