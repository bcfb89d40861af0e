#include "qmap_app/job_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>

#include "qmap/errors.h"

namespace qmap::app {

namespace fs = std::filesystem;

const char* status_name(JobStatus s) {
  switch (s) {
    case JobStatus::Queued:
      return "queued";
    case JobStatus::Running:
      return "running";
    case JobStatus::Succeeded:
      return "succeeded";
    case JobStatus::Failed:
      return "failed";
    case JobStatus::Cancelled:
      return "cancelled";
  }
  return "unknown";
}

std::optional<JobStatus> parse_status(std::string_view s) {
  for (JobStatus v : {JobStatus::Queued, JobStatus::Running, JobStatus::Succeeded,
                      JobStatus::Failed, JobStatus::Cancelled})
    if (s == status_name(v)) return v;
  return std::nullopt;
}

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string new_job_id() {
  // std::random_device reads the kernel's generator on Linux: unpredictable,
  // so ids cannot be guessed from one another.
  static std::mutex mutex;
  static std::random_device device;
  std::lock_guard<std::mutex> lock(mutex);
  static const char* hex = "0123456789abcdef";
  std::string id;
  for (int i = 0; i < 4; ++i) {
    std::uint32_t word = device();
    for (int k = 0; k < 8; ++k) {
      id.push_back(hex[word & 15]);
      word >>= 4;
    }
  }
  return id;
}

std::optional<std::string> parse_job_id(std::string_view text) {
  if (text.size() != 32) return std::nullopt;
  for (char c : text)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return std::nullopt;
  return std::string(text);
}

void write_file_atomically(const fs::path& path, std::string_view bytes) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    throw IoError("io_error", "cannot write " + tmp.string() + ": " + std::strerror(errno));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = errno;
      ::close(fd);
      throw IoError("io_error", "cannot write " + tmp.string() + ": " + std::strerror(err));
    }
    done += std::size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0)
    throw IoError("io_error", "cannot flush " + tmp.string() + ": " + std::strerror(errno));
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw IoError("io_error", "cannot rename " + tmp.string() + ": " + ec.message());
  // The rename is durable once the folder's entry is on disk too (matters for
  // power loss; a killed process loses nothing the kernel has).
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const int dir = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

namespace {

// A prepared statement, finalized on scope exit.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK)
      throw IoError("db_error", std::string("job database: ") + sqlite3_errmsg(db));
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& bind(int i, const std::string& s) {
    sqlite3_bind_text(stmt_, i, s.data(), int(s.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Statement& bind(int i, double v) {
    sqlite3_bind_double(stmt_, i, v);
    return *this;
  }
  // True while there is a row.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw IoError("db_error", std::string("job database: ") + sqlite3_errmsg(db_));
  }
  std::string text(int col) const {
    const unsigned char* t = sqlite3_column_text(stmt_, col);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  std::int64_t integer(int col) const { return sqlite3_column_int64(stmt_, col); }
  double real(int col) const { return sqlite3_column_double(stmt_, col); }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

constexpr const char* kColumns =
    "id, owner, status, stage, progress, created_at, started_at, finished_at, options, "
    "input_format, input_vertices, input_faces, error_code, error_message, attempts";

JobRecord read_record(const Statement& s) {
  JobRecord r;
  r.id = s.text(0);
  r.owner = s.text(1);
  r.status = parse_status(s.text(2)).value_or(JobStatus::Failed);
  r.stage = s.text(3);
  r.progress = s.real(4);
  r.created_at = s.integer(5);
  r.started_at = s.integer(6);
  r.finished_at = s.integer(7);
  r.options_json = s.text(8);
  r.input_format = s.text(9);
  r.input_vertices = s.integer(10);
  r.input_faces = s.integer(11);
  r.error_code = s.text(12);
  r.error_message = s.text(13);
  r.attempts = int(s.integer(14));
  return r;
}

}  // namespace

struct JobStore::Impl {
  fs::path dir;
  sqlite3* db = nullptr;
  int lock_fd = -1;          // flock()ed for the store's lifetime
  mutable std::mutex mutex;  // one connection, used by one thread at a time

  void exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string msg = err ? err : "unknown error";
      sqlite3_free(err);
      throw IoError("db_error", "job database: " + msg);
    }
  }
  ~Impl() {
    if (db) sqlite3_close(db);
    if (lock_fd >= 0) ::close(lock_fd);  // releases the lock
  }
};

std::unique_ptr<JobStore> JobStore::open(const fs::path& data_dir) {
  std::error_code ec;
  fs::create_directories(data_dir / "jobs", ec);
  if (ec)
    throw IoError("io_error",
                  "cannot create " + (data_dir / "jobs").string() + ": " + ec.message());
  std::unique_ptr<JobStore> store(new JobStore());
  store->impl_ = std::make_unique<Impl>();
  Impl& im = *store->impl_;
  im.dir = data_dir;
  // One process per data directory: a second one would re-queue the first
  // one's running jobs as if they had been interrupted. The kernel drops the
  // lock when the process dies, also by kill -9.
  const fs::path lock_path = data_dir / "lock";
  im.lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (im.lock_fd < 0)
    throw IoError("io_error", "cannot open " + lock_path.string() + ": " + std::strerror(errno));
  if (::flock(im.lock_fd, LOCK_EX | LOCK_NB) != 0)
    throw IoError("data_dir_in_use", "the data directory " + data_dir.string() +
                                         " is in use by another process (" + lock_path.string() +
                                         " is locked)");
  const fs::path db_path = data_dir / "jobs.sqlite3";
  if (sqlite3_open_v2(db_path.c_str(), &im.db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK)
    throw IoError("db_error", "cannot open " + db_path.string() + ": " +
                                  (im.db ? sqlite3_errmsg(im.db) : "out of memory"));
  sqlite3_busy_timeout(im.db, 5000);
  // WAL with synchronous=FULL: a committed transaction survives a crash.
  im.exec("PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;");
  im.exec(
      "CREATE TABLE IF NOT EXISTS jobs ("
      " id TEXT PRIMARY KEY, owner TEXT NOT NULL, status TEXT NOT NULL, stage TEXT NOT NULL,"
      " progress REAL NOT NULL, created_at INTEGER NOT NULL, started_at INTEGER NOT NULL,"
      " finished_at INTEGER NOT NULL, options TEXT NOT NULL, input_format TEXT NOT NULL,"
      " input_vertices INTEGER NOT NULL, input_faces INTEGER NOT NULL,"
      " error_code TEXT NOT NULL, error_message TEXT NOT NULL, attempts INTEGER NOT NULL,"
      " seq INTEGER NOT NULL);"
      "CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs(status, seq);"
      "CREATE INDEX IF NOT EXISTS jobs_by_owner ON jobs(owner, seq);");
  // Jobs that were running when the last process stopped run again.
  im.exec("UPDATE jobs SET status='queued', stage='', progress=0 WHERE status='running';");
  // A crash between writing a job's input and committing its record leaves a
  // folder no record names (the client got no 202): remove it.
  for (const fs::directory_entry& e : fs::directory_iterator(data_dir / "jobs", ec)) {
    const std::string name = e.path().filename().string();
    if (!parse_job_id(name) || store->get(name)) continue;
    std::error_code ignored;
    fs::remove_all(e.path(), ignored);
  }
  return store;
}

JobStore::~JobStore() = default;

fs::path JobStore::job_dir(const std::string& id) const {
  return impl_->dir / "jobs" / id;
}

JobRecord JobStore::create(const std::string& owner, const std::string& options_json,
                           const std::string& input_format, std::int64_t vertices,
                           std::int64_t faces, std::string_view input_bytes) {
  JobRecord r;
  r.id = new_job_id();
  r.owner = owner;
  r.created_at = now_ms();
  r.options_json = options_json;
  r.input_format = input_format;
  r.input_vertices = vertices;
  r.input_faces = faces;
  const fs::path dir = job_dir(r.id);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw IoError("io_error", "cannot create " + dir.string() + ": " + ec.message());
  write_file_atomically(dir / ("input." + input_format), input_bytes);
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "INSERT INTO jobs (id, owner, status, stage, progress, created_at, started_at,"
              " finished_at, options, input_format, input_vertices, input_faces, error_code,"
              " error_message, attempts, seq) VALUES (?1, ?2, 'queued', '', 0, ?3, 0, 0, ?4, ?5,"
              " ?6, ?7, '', '', 0, (SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs));");
  s.bind(1, r.id).bind(2, owner).bind(3, r.created_at).bind(4, options_json);
  s.bind(5, input_format).bind(6, vertices).bind(7, faces);
  s.step();
  return r;
}

std::optional<JobRecord> JobStore::get(const std::string& id) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, (std::string("SELECT ") + kColumns + " FROM jobs WHERE id = ?1").c_str());
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read_record(s);
}

std::vector<JobRecord> JobStore::list(const std::string& owner, std::optional<JobStatus> status,
                                      std::size_t limit, const std::string& cursor) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  std::string sql = std::string("SELECT ") + kColumns + " FROM jobs WHERE owner = ?1";
  if (status) sql += " AND status = ?2";
  if (!cursor.empty()) sql += " AND seq < (SELECT seq FROM jobs WHERE id = ?3)";
  sql += " ORDER BY seq DESC LIMIT ?4";
  Statement s(impl_->db, sql.c_str());
  s.bind(1, owner);
  if (status) s.bind(2, std::string(status_name(*status)));
  if (!cursor.empty()) s.bind(3, cursor);
  s.bind(4, std::int64_t(limit));
  std::vector<JobRecord> out;
  while (s.step()) out.push_back(read_record(s));
  return out;
}

std::size_t JobStore::count(JobStatus status) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db, "SELECT COUNT(*) FROM jobs WHERE status = ?1");
  s.bind(1, std::string(status_name(status)));
  s.step();
  return std::size_t(s.integer(0));
}

std::optional<JobRecord> JobStore::claim_next() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->exec("BEGIN IMMEDIATE;");
  try {
    std::optional<JobRecord> r;
    {
      Statement s(impl_->db, (std::string("SELECT ") + kColumns +
                              " FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1")
                                 .c_str());
      if (s.step()) r = read_record(s);
    }
    if (r) {
      r->status = JobStatus::Running;
      r->started_at = now_ms();
      ++r->attempts;
      Statement u(impl_->db,
                  "UPDATE jobs SET status = 'running', started_at = ?2, attempts = ?3,"
                  " stage = '', progress = 0 WHERE id = ?1");
      u.bind(1, r->id).bind(2, r->started_at).bind(3, std::int64_t(r->attempts));
      u.step();
    }
    impl_->exec("COMMIT;");
    return r;
  } catch (...) {
    impl_->exec("ROLLBACK;");
    throw;
  }
}

void JobStore::set_progress(const std::string& id, const std::string& stage, double progress) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "UPDATE jobs SET stage = ?2, progress = ?3 WHERE id = ?1 AND status = 'running'");
  s.bind(1, id).bind(2, stage).bind(3, progress);
  s.step();
}

void JobStore::succeed(const std::string& id,
                       const std::vector<std::pair<std::string, std::string>>& files) {
  for (const auto& [name, bytes] : files) write_file_atomically(job_dir(id) / name, bytes);
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "UPDATE jobs SET status = 'succeeded', stage = '', progress = 1, finished_at = ?2"
              " WHERE id = ?1 AND status = 'running'");
  s.bind(1, id).bind(2, now_ms());
  s.step();
}

void JobStore::fail(const std::string& id, const std::string& code, const std::string& message) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "UPDATE jobs SET status = 'failed', finished_at = ?2, error_code = ?3,"
              " error_message = ?4 WHERE id = ?1 AND status IN ('queued', 'running')");
  s.bind(1, id).bind(2, now_ms()).bind(3, code).bind(4, message);
  s.step();
}

bool JobStore::cancel(const std::string& id) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "UPDATE jobs SET status = 'cancelled', finished_at = ?2"
              " WHERE id = ?1 AND status IN ('queued', 'running')");
  s.bind(1, id).bind(2, now_ms());
  s.step();
  return sqlite3_changes(impl_->db) > 0;
}

void JobStore::requeue(const std::string& id) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Statement s(impl_->db,
              "UPDATE jobs SET status = 'queued', stage = '', progress = 0"
              " WHERE id = ?1 AND status = 'running'");
  s.bind(1, id);
  s.step();
}

bool JobStore::remove(const std::string& id) {
  bool removed = false;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    Statement s(impl_->db, "DELETE FROM jobs WHERE id = ?1");
    s.bind(1, id);
    s.step();
    removed = sqlite3_changes(impl_->db) > 0;
  }
  std::error_code ec;
  fs::remove_all(job_dir(id), ec);
  return removed;
}

std::size_t JobStore::expire(std::int64_t before_ms) {
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    Statement s(impl_->db,
                "SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled')"
                " AND finished_at < ?1");
    s.bind(1, before_ms);
    while (s.step()) ids.push_back(s.text(0));
  }
  for (const std::string& id : ids) remove(id);
  return ids.size();
}

std::optional<std::string> JobStore::read_file(const std::string& id,
                                               const std::string& name) const {
  std::ifstream in(job_dir(id) / name, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace qmap::app
