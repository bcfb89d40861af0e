#pragma once
// The durable record of remesh jobs (issue 6, "an accepted job is never
// lost"): one SQLite database in the data directory (WAL journal, every change
// in a transaction) plus one folder of files per job, each file written to a
// temporary name and renamed into place. A job exists for clients from the
// moment create() returns; after a crash, open() puts jobs that were running
// back in the queue.
//
// Job ids are 128 random bits as 32 lowercase hex digits; parse_job_id()
// checks a client's id before it gets near a query or a path.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace qmap::app {

enum class JobStatus { Queued, Running, Succeeded, Failed, Cancelled };
const char* status_name(JobStatus s);  // "queued", ...
std::optional<JobStatus> parse_status(std::string_view s);

struct JobRecord {
  std::string id;
  std::string owner;  // API key name, or "" when auth is off
  JobStatus status = JobStatus::Queued;
  std::string stage;             // pipeline stage while running
  double progress = 0;           // 0..1
  std::int64_t created_at = 0;   // Unix milliseconds
  std::int64_t started_at = 0;   // 0 = not yet
  std::int64_t finished_at = 0;  // 0 = not yet
  std::string options_json;      // the options as the client gave them (validated)
  std::string input_format;      // "obj", "drc", ...
  std::int64_t input_vertices = 0;
  std::int64_t input_faces = 0;
  std::string error_code;  // failed jobs
  std::string error_message;
  int attempts = 0;  // times a worker started it
};

// A random 128-bit id, 32 hex digits.
std::string new_job_id();
// The id if `text` is exactly 32 lowercase hex digits, else nullopt.
std::optional<std::string> parse_job_id(std::string_view text);

class JobStore {
 public:
  // Opens or creates `data_dir`/jobs.sqlite3 and `data_dir`/jobs/. Jobs left
  // running by a previous process are queued again. Holds an exclusive lock
  // on `data_dir`/lock while open. Throws qmap::IoError (code
  // "data_dir_in_use" when another store has the directory open).
  static std::unique_ptr<JobStore> open(const std::filesystem::path& data_dir);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Writes the input file, then the record (queued). The job is durable when
  // this returns.
  JobRecord create(const std::string& owner, const std::string& options_json,
                   const std::string& input_format, std::int64_t vertices, std::int64_t faces,
                   std::string_view input_bytes);

  std::optional<JobRecord> get(const std::string& id) const;
  // Newest first; `cursor` is the id of the last job of the previous page.
  std::vector<JobRecord> list(const std::string& owner, std::optional<JobStatus> status,
                              std::size_t limit, const std::string& cursor = {}) const;
  std::size_t count(JobStatus status) const;

  // The oldest queued job, marked running (attempts + 1), or nullopt.
  std::optional<JobRecord> claim_next();
  void set_progress(const std::string& id, const std::string& stage, double progress);
  // Result files first (atomically), then the record: a succeeded job always
  // has its files.
  void succeed(const std::string& id,
               const std::vector<std::pair<std::string, std::string>>& files);
  void fail(const std::string& id, const std::string& code, const std::string& message);
  // Queued or running -> cancelled; false when the job had already ended.
  bool cancel(const std::string& id);
  // A running job back to the queue (shutdown before it finished).
  void requeue(const std::string& id);
  // Removes the record and its files.
  bool remove(const std::string& id);
  // Removes ended jobs that finished before `before_ms`; returns how many.
  std::size_t expire(std::int64_t before_ms);

  // The folder of a job's files, and one file in it (names are ours, never a
  // client's).
  std::filesystem::path job_dir(const std::string& id) const;
  std::optional<std::string> read_file(const std::string& id, const std::string& name) const;

 private:
  JobStore() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Writes `bytes` to `path` through a temporary file in the same folder,
// flushed to disk, then renamed over `path`. Throws qmap::IoError.
void write_file_atomically(const std::filesystem::path& path, std::string_view bytes);

std::int64_t now_ms();

}  // namespace qmap::app
