#include "nslslam/pipeline/frame_queue.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "nslslam/core/error.h"
#include "test_util.h"

namespace nsl::pipeline {
namespace {

DecodedFrame Numbered(int i) {
  DecodedFrame f;
  f.index = i;
  f.depth = DepthImage(4, 2, static_cast<float>(i));
  return f;
}

std::vector<double> Stamps(int n, double dt) {
  std::vector<double> t(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) t[i] = 100.0 + dt * i;  // not starting at 0
  return t;
}

// Ahead or in turn, every frame comes out once, in order, with what producing it made.
TEST(FrameQueue, DeliversEveryFrameInOrderThreadedOrNot) {
  for (const bool threaded : {true, false}) {
    FrameQueueOptions o;
    o.threaded = threaded;
    o.capacity = 3;
    FrameQueue queue(Numbered, Stamps(50, 0.01), o);
    int expected = 0;
    while (const auto f = queue.Next()) {
      ASSERT_EQ(f->index, expected);
      ASSERT_EQ(f->depth(0, 0), static_cast<float>(expected));
      ++expected;
    }
    EXPECT_EQ(expected, 50);
    EXPECT_EQ(queue.dropped(), 0);
    EXPECT_FALSE(queue.Next().has_value()) << "stays at the end";
  }
}

// What producing a frame threw reaches the consumer at that frame, after the frames before it.
TEST(FrameQueue, AProducersErrorReachesTheConsumerAtItsFrame) {
  for (const bool threaded : {true, false}) {
    FrameQueueOptions o;
    o.threaded = threaded;
    FrameQueue queue(
        [](int i) {
          if (i == 7) Fail("frame 7 is corrupt");
          return Numbered(i);
        },
        Stamps(20, 0.01), o);
    for (int i = 0; i < 7; ++i) ASSERT_EQ(queue.Next()->index, i);
    test::ExpectErrorContaining([&] { queue.Next(); }, {"frame 7 is corrupt"});
  }
}

// A consumer that stops early does not wait for the rest of the sequence.
TEST(FrameQueue, StoppingEndsProductionAtOnce) {
  FrameQueueOptions o;
  FrameQueue queue(
      [](int i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        return Numbered(i);
      },
      Stamps(100000, 0.01), o);
  ASSERT_EQ(queue.Next()->index, 0);
  const Stopwatch t;
  queue.Stop();
  EXPECT_LT(t.Seconds(), 1.0);
  EXPECT_FALSE(queue.Next().has_value());
}

// Real time: frames arrive every 10 ms; a consumer that needs 35 ms a frame gets the newest
// arrived frame each time, the others are dropped and counted, and the last frame is never lost.
TEST(FrameQueue, RealTimeDropsTheFramesASlowConsumerCannotTake) {
  for (const bool threaded : {true, false}) {
    FrameQueueOptions o;
    o.threaded = threaded;
    o.realtime = true;
    const int n = 40;
    const Stopwatch t;  // before the queue, whose clock starts when it is made
    FrameQueue queue(Numbered, Stamps(n, 0.010), o);
    std::vector<int> got;
    while (const auto f = queue.Next()) {
      got.push_back(f->index);
      std::this_thread::sleep_for(std::chrono::milliseconds(35));
    }
    ASSERT_FALSE(got.empty());
    EXPECT_EQ(got.front(), 0);
    EXPECT_EQ(got.back(), n - 1);
    for (size_t k = 1; k < got.size(); ++k) EXPECT_GT(got[k], got[k - 1]);
    EXPECT_EQ(queue.dropped(), n - static_cast<int>(got.size()));
    EXPECT_GT(queue.dropped(), n / 2) << "a consumer 3.5x too slow takes about every third frame";
    // Frames are not handed out before they arrive: 0.39 s of timestamps at least.
    EXPECT_GE(t.Seconds(), 0.39);
  }
}

// Real time with a consumer that keeps up: nothing is dropped, and frames come at their rate.
// Frames 50 ms apart: a consumer thread descheduled for less than that on a loaded machine (or
// under ThreadSanitizer, which dropped one of 20 frames 10 ms apart) still takes every frame.
TEST(FrameQueue, RealTimeDropsNothingWhenTheConsumerKeepsUp) {
  FrameQueueOptions o;
  o.realtime = true;
  const Stopwatch t;  // before the queue, whose clock starts when it is made
  FrameQueue queue(Numbered, Stamps(10, 0.050), o);
  int count = 0;
  while (queue.Next()) ++count;
  EXPECT_EQ(count, 10);
  EXPECT_EQ(queue.dropped(), 0);
  EXPECT_GE(t.Seconds(), 0.44);
}

TEST(FrameQueue, BadOptionsAreErrors) {
  FrameQueueOptions o;
  o.capacity = 0;
  test::ExpectErrorContaining([&] { FrameQueue q(Numbered, Stamps(3, 0.1), o); },
                              {"capacity must be >= 1"});
}

}  // namespace
}  // namespace nsl::pipeline
