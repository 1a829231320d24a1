#pragma once
// A bounded job queue: N worker threads, at most `capacity` jobs waiting.
// Stage work (capture, reconstruction, model rebuild) runs here, never on an
// HTTP thread, so a long job does not block API requests.
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace hs::web {

struct JobQueueOptions {
  int num_workers = 2;  // >= 1: jobs running at once (the station has 2 cores)
  int capacity = 32;    // >= 1: jobs waiting beyond the running ones; more are refused
  void Check() const;
};

class JobQueue {
 public:
  using Work = std::function<void()>;
  explicit JobQueue(JobQueueOptions options = {});
  // Lets running jobs finish; waiting jobs are dropped (their catalogue rows stay
  // "queued" and become "interrupted" at the next start).
  ~JobQueue();
  JobQueue(const JobQueue&) = delete;
  JobQueue& operator=(const JobQueue&) = delete;

  // Calls `make` (under the queue lock, so only when there is room) and queues the
  // work it returns. false when `capacity` jobs are already waiting; `make` is
  // then not called. An exception from `make` propagates and queues nothing.
  bool TrySubmitWith(const std::function<Work()>& make);
  bool TrySubmit(Work work) {
    return TrySubmitWith([&] { return std::move(work); });
  }

  int NumWaiting() const;
  int NumRunning() const;
  void WaitIdle();  // until nothing waits or runs

  const JobQueueOptions& options() const { return options_; }

 private:
  void WorkerLoop();
  JobQueueOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  std::deque<Work> waiting_;
  int running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace hs::web
