#pragma once
// The worker pool of the server (issue 6): a fixed number of threads that
// claim queued jobs from the JobStore and run qmap::remesh() on them. Request
// handlers never run the pipeline; they queue a job and call notify().
//
// Each running job has a cancel flag handed to the pipeline, which checks it
// at its checkpoints; the flag is raised by a client's DELETE, by the job
// timeout, or by shutdown (the job then goes back to the queue). A watchdog
// thread applies the timeout and removes expired jobs (retention).
//
// Files a succeeded job gets: result.obj (quads with per-corner vt),
// result.drc, base.obj, base.drc, metrics.json.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "qmap_app/job_store.h"

namespace qmap::app {

struct RunnerOptions {
  unsigned workers = 1;
  unsigned threads_per_job = 1;  // RemeshOptions::threads of each job
  double job_timeout_s = 600;    // 0 = none
  double retention_hours = 72;   // 0 = keep forever
  int max_attempts = 3;          // a job interrupted this often fails instead of running again
};

struct LiveProgress {
  std::string stage;
  double progress = 0;
};

// Cumulative histogram of job durations (seconds), Prometheus style.
struct DurationHistogram {
  std::vector<double> bounds;         // upper bounds, ascending (+Inf implied)
  std::vector<std::uint64_t> counts;  // per bucket (not cumulative), bounds.size() + 1
  double sum = 0;
  std::uint64_t count = 0;
};

class JobRunner {
 public:
  JobRunner(JobStore& store, RunnerOptions options);
  ~JobRunner();
  JobRunner(const JobRunner&) = delete;
  JobRunner& operator=(const JobRunner&) = delete;

  void start();
  // Wakes a worker: a job was queued.
  void notify();
  // Raises the cancel flag of a running job (its record is already marked
  // cancelled by the caller). False when no worker runs it.
  bool cancel_running(const std::string& id);
  // Stage and overall progress of a running job, from memory (the database
  // gets them only at stage changes).
  std::optional<LiveProgress> live(const std::string& id) const;
  unsigned busy() const { return busy_.load(); }
  unsigned workers() const { return options_.workers; }
  DurationHistogram durations() const;
  // Stops claiming, interrupts running jobs, puts them back in the queue and
  // joins every thread. Idempotent.
  void stop();

 private:
  enum class Reason : int { None = 0, Client = 1, Timeout = 2, Shutdown = 3 };
  struct Running {
    std::atomic<bool> cancel{false};
    std::atomic<int> reason{0};
    std::int64_t started_ms = 0;
    mutable std::mutex mutex;
    LiveProgress progress;
  };

  void worker_loop();
  void watchdog_loop();
  void run(const JobRecord& job);
  void interrupt_all(Reason reason);

  JobStore& store_;
  RunnerOptions options_;
  std::vector<std::thread> threads_;
  std::thread watchdog_;
  std::atomic<bool> stopping_{false};
  std::atomic<unsigned> busy_{0};
  std::mutex wake_mutex_;
  std::condition_variable wake_;
  std::uint64_t wakeups_ = 0;
  std::mutex watchdog_mutex_;
  std::condition_variable watchdog_wake_;
  mutable std::mutex running_mutex_;
  std::map<std::string, std::shared_ptr<Running>> running_;
  mutable std::mutex histogram_mutex_;
  DurationHistogram histogram_;
};

// Overall progress 0..1 of a pipeline at `fraction` of `stage` (stages weighted
// by their typical share of the run time).
double overall_progress(const std::string& stage, double fraction);

}  // namespace qmap::app
