#include "web/job_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <future>

namespace hs::web {
namespace {

TEST(JobQueue, RunsEveryJobOnTheWorkers) {
  JobQueue q({.num_workers = 2, .capacity = 1000});
  std::atomic<int> done = 0;
  for (int i = 0; i < 500; ++i) ASSERT_TRUE(q.TrySubmit([&] { ++done; }));
  q.WaitIdle();
  EXPECT_EQ(done.load(), 500);
}

TEST(JobQueue, RefusesWhenCapacityJobsWait) {
  JobQueue q({.num_workers = 1, .capacity = 2});
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::atomic<int> started = 0;
  ASSERT_TRUE(q.TrySubmit([&] { ++started; gate.wait(); }));
  while (q.NumRunning() == 0) std::this_thread::yield();
  EXPECT_TRUE(q.TrySubmit([&] { ++started; }));
  EXPECT_TRUE(q.TrySubmit([&] { ++started; }));
  bool made = false;
  EXPECT_FALSE(q.TrySubmitWith([&] { made = true; return JobQueue::Work([] {}); }));
  EXPECT_FALSE(made) << "the factory must not run when the queue is full";
  EXPECT_EQ(q.NumWaiting(), 2);
  release.set_value();
  q.WaitIdle();
  EXPECT_EQ(started.load(), 3);
}

TEST(JobQueue, AThrowingJobDoesNotStopTheWorker) {
  JobQueue q({.num_workers = 1, .capacity = 4});
  std::atomic<int> done = 0;
  ASSERT_TRUE(q.TrySubmit([] { throw std::runtime_error("boom"); }));
  ASSERT_TRUE(q.TrySubmit([&] { ++done; }));
  q.WaitIdle();
  EXPECT_EQ(done.load(), 1);
}

}  // namespace
}  // namespace hs::web
