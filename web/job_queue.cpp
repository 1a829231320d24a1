#include "web/job_queue.h"

#include "core/error.h"

namespace hs::web {

void JobQueueOptions::Check() const {
  HS_CHECK(num_workers >= 1, "num_workers=", num_workers);
  HS_CHECK(capacity >= 1, "capacity=", capacity);
}

JobQueue::JobQueue(JobQueueOptions options) : options_(options) {
  options_.Check();
  for (int i = 0; i < options_.num_workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

JobQueue::~JobQueue() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    waiting_.clear();
  }
  wake_.notify_all();
  for (std::thread& t : workers_) t.join();
}

bool JobQueue::TrySubmitWith(const std::function<Work()>& make) {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ || static_cast<int>(waiting_.size()) >= options_.capacity) return false;
    waiting_.push_back(make());
  }
  wake_.notify_one();
  return true;
}

int JobQueue::NumWaiting() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(waiting_.size());
}

int JobQueue::NumRunning() const {
  std::lock_guard lock(mutex_);
  return running_;
}

void JobQueue::WaitIdle() {
  std::unique_lock lock(mutex_);
  idle_.wait(lock, [&] { return waiting_.empty() && running_ == 0; });
}

void JobQueue::WorkerLoop() {
  for (;;) {
    Work work;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || !waiting_.empty(); });
      if (stopping_) return;
      work = std::move(waiting_.front());
      waiting_.pop_front();
      ++running_;
    }
    try {
      work();
    } catch (...) {
      // Work reports its own failures (the server records them in the catalogue);
      // a throw here must not take the worker down.
    }
    {
      std::lock_guard lock(mutex_);
      --running_;
      if (waiting_.empty() && running_ == 0) idle_.notify_all();
    }
  }
}

}  // namespace hs::web
