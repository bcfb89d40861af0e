#include "qmap_app/job_runner.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/remesh.h"
#include "qmap_app/report_json.h"

namespace qmap::app {

namespace {

struct StageWeight {
  const char* name;
  double weight;
};
// Shares of a typical run (the simplification dominates); they sum to 1.
constexpr StageWeight kStages[] = {{"repair", 0.03}, {"split", 0.02},    {"simplify", 0.45},
                                   {"map", 0.20},    {"resample", 0.20}, {"metrics", 0.10}};

void log_line(const std::string& text) {
  std::fprintf(stderr, "qmap-server: %s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace

double overall_progress(const std::string& stage, double fraction) {
  double before = 0;
  for (const StageWeight& s : kStages) {
    if (stage == s.name)
      return std::clamp(before + s.weight * std::clamp(fraction, 0.0, 1.0), 0.0, 1.0);
    before += s.weight;
  }
  return -1;  // unknown stage: the caller keeps its last value
}

JobRunner::JobRunner(JobStore& store, RunnerOptions options) : store_(store), options_(options) {
  if (options_.workers == 0) options_.workers = 1;
  histogram_.bounds = {0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1800};
  histogram_.counts.assign(histogram_.bounds.size() + 1, 0);
}

JobRunner::~JobRunner() {
  stop();
}

void JobRunner::start() {
  for (unsigned i = 0; i < options_.workers; ++i) threads_.emplace_back([this] { worker_loop(); });
  watchdog_ = std::thread([this] { watchdog_loop(); });
}

void JobRunner::notify() {
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    ++wakeups_;
  }
  wake_.notify_one();
}

bool JobRunner::cancel_running(const std::string& id) {
  std::lock_guard<std::mutex> lock(running_mutex_);
  const auto it = running_.find(id);
  if (it == running_.end()) return false;
  int none = int(Reason::None);
  it->second->reason.compare_exchange_strong(none, int(Reason::Client));
  it->second->cancel = true;
  return true;
}

std::optional<LiveProgress> JobRunner::live(const std::string& id) const {
  std::lock_guard<std::mutex> lock(running_mutex_);
  const auto it = running_.find(id);
  if (it == running_.end()) return std::nullopt;
  std::lock_guard<std::mutex> plock(it->second->mutex);
  return it->second->progress;
}

DurationHistogram JobRunner::durations() const {
  std::lock_guard<std::mutex> lock(histogram_mutex_);
  return histogram_;
}

void JobRunner::interrupt_all(Reason reason) {
  std::lock_guard<std::mutex> lock(running_mutex_);
  for (auto& [id, r] : running_) {
    int none = int(Reason::None);
    r->reason.compare_exchange_strong(none, int(reason));
    r->cancel = true;
  }
}

void JobRunner::stop() {
  if (stopping_.exchange(true)) {
    for (auto& t : threads_)
      if (t.joinable()) t.join();
    if (watchdog_.joinable()) watchdog_.join();
    return;
  }
  interrupt_all(Reason::Shutdown);
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    ++wakeups_;
  }
  wake_.notify_all();
  { std::lock_guard<std::mutex> lock(watchdog_mutex_); }
  watchdog_wake_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
  if (watchdog_.joinable()) watchdog_.join();
}

void JobRunner::worker_loop() {
  while (!stopping_) {
    std::uint64_t seen;
    {
      std::lock_guard<std::mutex> lock(wake_mutex_);
      seen = wakeups_;
    }
    std::optional<JobRecord> job;
    try {
      job = store_.claim_next();
    } catch (const std::exception& e) {
      log_line(std::string("cannot claim a job: ") + e.what());
    }
    if (job) {
      if (stopping_) {
        store_.requeue(job->id);
        break;
      }
      run(*job);
      continue;
    }
    // Nothing queued: sleep until notified (or poll again in a while, in case
    // a job was queued by a request we did not hear about).
    std::unique_lock<std::mutex> lock(wake_mutex_);
    wake_.wait_for(lock, std::chrono::seconds(1), [&] { return stopping_ || wakeups_ != seen; });
  }
}

void JobRunner::watchdog_loop() {
  using clock = std::chrono::steady_clock;
  // Expiry runs at startup and then every tenth of the retention (1 s to 60 s).
  const double retention_ms = options_.retention_hours * 3600e3;
  const auto expiry_period =
      std::chrono::milliseconds(std::int64_t(std::clamp(retention_ms / 10, 1000.0, 60000.0)));
  auto next_expiry = clock::now();
  while (!stopping_) {
    if (options_.job_timeout_s > 0) {
      const std::int64_t now = now_ms();
      std::lock_guard<std::mutex> lock(running_mutex_);
      for (auto& [id, r] : running_) {
        if (double(now - r->started_ms) > options_.job_timeout_s * 1000) {
          int none = int(Reason::None);
          r->reason.compare_exchange_strong(none, int(Reason::Timeout));
          r->cancel = true;
        }
      }
    }
    if (retention_ms > 0 && clock::now() >= next_expiry) {
      try {
        const std::size_t n = store_.expire(now_ms() - std::int64_t(retention_ms));
        if (n) log_line("expired " + std::to_string(n) + " finished job(s)");
      } catch (const std::exception& e) {
        log_line(std::string("expiry failed: ") + e.what());
      }
      next_expiry = clock::now() + expiry_period;
    }
    std::unique_lock<std::mutex> lock(watchdog_mutex_);
    watchdog_wake_.wait_for(lock, std::chrono::milliseconds(100), [&] { return stopping_.load(); });
  }
}

void JobRunner::run(const JobRecord& job) {
  auto slot = std::make_shared<Running>();
  slot->started_ms = now_ms();
  {
    std::lock_guard<std::mutex> lock(running_mutex_);
    running_[job.id] = slot;
  }
  ++busy_;
  const auto t0 = std::chrono::steady_clock::now();
  bool finished = false;  // succeeded or failed (for the duration histogram)
  auto fail = [&](const std::string& code, const std::string& message) {
    try {
      store_.fail(job.id, code, message);
    } catch (const std::exception& e) {
      log_line("cannot record the failure of job " + job.id + ": " + e.what());
    }
    finished = true;
  };
  try {
    // A client may have cancelled the job between the claim and now.
    const std::optional<JobRecord> current = store_.get(job.id);
    if (!current || current->status != JobStatus::Running) throw CancelledError();
    if (job.attempts > options_.max_attempts)
      throw Error("interrupted",
                  "the job was interrupted " + std::to_string(job.attempts - 1) +
                      " times (server stopped or crashed while running it); not retried again");
    const std::string input_name = "input." + job.input_format;
    const std::optional<std::string> bytes = store_.read_file(job.id, input_name);
    if (!bytes) throw Error("internal_error", "the job's input file is missing");
    ReadResult input = read_mesh_bytes(*bytes, input_name);
    RemeshOptions options = remesh_options_from_json(nlohmann::json::parse(job.options_json));
    options.threads = options_.threads_per_job;

    std::string db_stage;
    auto last_db_write = std::chrono::steady_clock::now();
    const ProgressFn progress = [&](std::string_view stage, double fraction) {
      const std::string name(stage);
      double overall;
      {
        std::lock_guard<std::mutex> lock(slot->mutex);
        const double p = overall_progress(name, fraction);
        if (p > slot->progress.progress) slot->progress.progress = p;
        slot->progress.stage = name;
        overall = slot->progress.progress;
      }
      // The database hears of stage changes, and at most every 2 s otherwise.
      const auto now = std::chrono::steady_clock::now();
      if (name != db_stage || now - last_db_write > std::chrono::seconds(2)) {
        db_stage = name;
        last_db_write = now;
        try {
          store_.set_progress(job.id, name, overall);
        } catch (const std::exception&) {
          // Progress is advisory; the job goes on.
        }
      }
    };
    RemeshResult result = remesh(input.mesh, options, progress, &slot->cancel);
    std::vector<std::pair<std::string, std::string>> files;
    files.emplace_back("result.obj", write_mesh_bytes(result.remesh, MeshFormat::Obj));
    files.emplace_back("result.drc", write_mesh_bytes(result.remesh, MeshFormat::Draco));
    files.emplace_back("base.obj", write_mesh_bytes(result.base, MeshFormat::Obj));
    files.emplace_back("base.drc", write_mesh_bytes(result.base, MeshFormat::Draco));
    files.emplace_back("metrics.json", remesh_metrics_json(result, options).dump(2) + "\n");
    store_.succeed(job.id, files);
    finished = true;
  } catch (const CancelledError&) {
    switch (Reason(slot->reason.load())) {
      case Reason::Shutdown:
        try {
          store_.requeue(job.id);
        } catch (const std::exception& e) {
          log_line("cannot requeue job " + job.id + ": " + e.what() +
                   " (it is queued again at the next start)");
        }
        break;
      case Reason::Timeout:
        fail("timeout", "the job ran longer than the server's limit of " +
                            std::to_string(std::int64_t(options_.job_timeout_s)) + " s");
        break;
      default:
        break;  // cancelled by its client: the record says so already
    }
  } catch (const Error& e) {
    fail(e.code(), e.what());
  } catch (const std::exception& e) {
    fail("internal_error", e.what());
  }
  {
    std::lock_guard<std::mutex> lock(running_mutex_);
    running_.erase(job.id);
  }
  --busy_;
  if (finished) {
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::lock_guard<std::mutex> lock(histogram_mutex_);
    std::size_t b = 0;
    while (b < histogram_.bounds.size() && s > histogram_.bounds[b]) ++b;
    ++histogram_.counts[b];
    histogram_.sum += s;
    ++histogram_.count;
  }
}

}  // namespace qmap::app
