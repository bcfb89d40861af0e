#include "qmap_app/http_api.h"

#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <deque>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/remesh.h"
#include "qmap_app/report_json.h"

namespace qmap::app {

using json = nlohmann::json;

int http_status(const qmap::Error& e) {
  if (dynamic_cast<const OptionError*>(&e)) return 400;
  if (dynamic_cast<const FormatError*>(&e)) return 415;
  if (dynamic_cast<const InvalidMeshError*>(&e) || dynamic_cast<const TopologyError*>(&e))
    return 422;
  return 500;
}

namespace {

// An error the handlers raise on purpose: a status, a code and a message.
struct HttpError {
  int status;
  std::string code;
  std::string message;
};

void set_error(httplib::Response& res, int status, const std::string& code,
               const std::string& message) {
  res.status = status;
  res.set_content(json{{"error", {{"code", code}, {"message", message}}}}.dump() + "\n",
                  "application/json");
}

// An error after which the connection is closed: used when the request's
// body is left unread (refused before reading it), as httplib would otherwise
// parse the rest of the body as further requests on the kept-alive
// connection. The body goes out through a content provider that reports
// failure once it has written everything, which makes httplib close the socket
// after the response (its only way to close from a handler).
void set_error_and_close(httplib::Response& res, int status, const std::string& code,
                         const std::string& message) {
  res.status = status;
  auto body = std::make_shared<std::string>(
      json{{"error", {{"code", code}, {"message", message}}}}.dump() + "\n");
  res.set_header("Connection", "close");
  res.set_content_provider(body->size(), "application/json",
                           [body](std::size_t offset, std::size_t length, httplib::DataSink& sink) {
                             sink.write(body->data() + offset, length);
                             return false;
                           });
}

void set_json(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump() + "\n", "application/json");
}

json time_json(std::int64_t ms) {
  if (ms <= 0) return nullptr;
  const std::time_t s = std::time_t(ms / 1000);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, int(ms % 1000));
  return buf;
}

bool ended(JobStatus s) {
  return s == JobStatus::Succeeded || s == JobStatus::Failed || s == JobStatus::Cancelled;
}

// Connections beyond what the handler threads can take are answered 503 by a
// separate thread (without reading their bodies) instead of waiting unbounded.
thread_local bool t_overflow_connection = false;

class ServerTaskQueue : public httplib::TaskQueue {
 public:
  ServerTaskQueue(std::size_t threads, std::size_t max_pending) : limit_(threads + max_pending) {
    for (std::size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { loop(false); });
    // A few threads for the refusals: each only reads one request's headers
    // (bounded by the read timeout) and answers 503.
    for (int i = 0; i < 2; ++i) threads_.emplace_back([this] { loop(true); });
  }
  void enqueue(std::function<void()> fn) override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      // Connections being served or waiting for a handler thread.
      if (in_flight_ >= limit_) {
        overflow_.push_back(std::move(fn));
      } else {
        ++in_flight_;
        jobs_.push_back(std::move(fn));
      }
    }
    cond_.notify_all();
  }
  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      shutdown_ = true;
    }
    cond_.notify_all();
    for (auto& t : threads_) t.join();
  }

 private:
  void loop(bool overflow) {
    t_overflow_connection = overflow;
    auto& queue = overflow ? overflow_ : jobs_;
    for (;;) {
      std::function<void()> fn;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cond_.wait(lock, [&] { return !queue.empty() || shutdown_; });
        if (queue.empty()) return;  // shutting down and drained
        fn = std::move(queue.front());
        queue.pop_front();
      }
      fn();
      if (!overflow) {
        std::lock_guard<std::mutex> lock(mutex_);
        --in_flight_;
      }
    }
  }
  std::size_t limit_;
  std::size_t in_flight_ = 0;
  std::vector<std::thread> threads_;
  std::deque<std::function<void()>> jobs_, overflow_;
  bool shutdown_ = false;
  std::mutex mutex_;
  std::condition_variable cond_;
};

}  // namespace

struct HttpApi::Impl {
  ServerConfig config;
  std::vector<ApiKey> keys;
  JobStore& store;
  JobRunner& runner;
  httplib::Server server;
  std::atomic<bool> stopping{false};
  std::atomic<bool> listening_done{false};
  std::atomic<int> event_streams{0};
  std::size_t max_body = 0;

  std::mutex counts_mutex;
  std::map<int, std::uint64_t> request_counts;

  Impl(const ServerConfig& c, std::vector<ApiKey> k, JobStore& s, JobRunner& r)
      : config(c), keys(std::move(k)), store(s), runner(r) {
    // The limit is on the mesh; multipart framing and an options part get a
    // little room on top.
    max_body = config.max_upload_mb * 1024 * 1024 + 64 * 1024;
    setup();
  }

  // The caller's identity: "" when auth is off; nullopt = not authenticated.
  std::optional<std::string> owner(const httplib::Request& req) const {
    if (keys.empty()) return std::string();
    return owner_of_bearer(keys, req.get_header_value("Authorization"));
  }

  std::string owner_or_throw(const httplib::Request& req) const {
    std::optional<std::string> o = owner(req);
    if (!o)
      throw HttpError{401, "unauthorized",
                      "missing or unknown API key (Authorization: Bearer KEY)"};
    return *o;
  }

  // The job named by the path, if the caller may see it; 404 otherwise (also
  // for other owners' jobs, so ids of others cannot be probed).
  JobRecord visible_job(const httplib::Request& req, const std::string& owner) const {
    const std::optional<std::string> id = parse_job_id(req.matches[1].str());
    std::optional<JobRecord> job;
    if (id) job = store.get(*id);
    if (!job || job->owner != owner) throw HttpError{404, "not_found", "no such job"};
    return *job;
  }

  json job_json(const JobRecord& r) const {
    std::string stage = r.stage;
    double progress = r.progress;
    if (r.status == JobStatus::Running) {
      if (const std::optional<LiveProgress> live = runner.live(r.id)) {
        stage = live->stage;
        progress = std::max(progress, live->progress);
      }
    }
    if (r.status == JobStatus::Succeeded) progress = 1;
    json options = json::object();
    try {
      options = json::parse(r.options_json);
    } catch (const std::exception&) {
    }
    const std::string self = "/v1/jobs/" + r.id;
    json links = {{"self", self}, {"events", self + "/events"}};
    if (r.status == JobStatus::Succeeded) {
      links["result"] = self + "/result?format=obj";
      links["result_drc"] = self + "/result?format=drc";
      links["base"] = self + "/base";
      links["metrics"] = self + "/metrics";
    }
    json j = {
        {"id", r.id},
        {"status", status_name(r.status)},
        {"stage", stage},
        {"progress", progress},
        {"created_at", time_json(r.created_at)},
        {"started_at", time_json(r.started_at)},
        {"finished_at", time_json(r.finished_at)},
        {"options", options},
        {"input",
         {{"format", r.input_format}, {"vertices", r.input_vertices}, {"faces", r.input_faces}}},
        {"attempts", r.attempts},
        {"links", links}};
    j["error"] = r.status == JobStatus::Failed
                     ? json{{"code", r.error_code}, {"message", r.error_message}}
                     : json(nullptr);
    return j;
  }

  void setup();
  void post_job(const httplib::Request& req, httplib::Response& res,
                const httplib::ContentReader& reader);
  void list_jobs(const httplib::Request& req, httplib::Response& res);
  void get_file(const httplib::Request& req, httplib::Response& res, const std::string& what);
  void delete_job(const httplib::Request& req, httplib::Response& res);
  void events(const httplib::Request& req, httplib::Response& res);
  void metrics(httplib::Response& res);
  // Refusals decided from the request line and headers alone (see setup()).
  bool refuse_early(const httplib::Request& req, httplib::Response& res) const;
  bool queue_full() const { return store.count(JobStatus::Queued) >= config.max_queued; }
};

// Wraps a handler: HttpError and the core's errors become JSON responses.
template <class F>
httplib::Server::Handler guarded(F f) {
  return [f](const httplib::Request& req, httplib::Response& res) {
    try {
      f(req, res);
    } catch (const HttpError& e) {
      set_error(res, e.status, e.code, e.message);
    }
  };
}

bool HttpApi::Impl::refuse_early(const httplib::Request& req, httplib::Response& res) const {
  auto refuse = [&](int status, const std::string& code, const std::string& message) {
    set_error_and_close(res, status, code, message);
    return true;
  };
  if (t_overflow_connection) {
    res.set_header("Retry-After", "1");
    return refuse(503, "overloaded", "too many open connections; retry later");
  }
  const bool v1 = req.path == "/v1" || req.path.rfind("/v1/", 0) == 0;
  if (v1 && !owner(req)) {
    res.set_header("WWW-Authenticate", "Bearer");
    return refuse(401, "unauthorized", "missing or unknown API key (Authorization: Bearer KEY)");
  }
  if (req.method == "POST" && req.path == "/v1/jobs") {
    if (stopping) {
      res.set_header("Retry-After", "5");
      return refuse(503, "shutting_down", "the server is shutting down; retry later");
    }
    if (req.has_header("Content-Length")) {
      const std::string text = req.get_header_value("Content-Length");
      std::size_t length = 0;
      bool ok = !text.empty();
      for (char c : text) {
        if (c < '0' || c > '9' || length > (std::size_t(1) << 50)) {
          ok = false;
          break;
        }
        length = length * 10 + std::size_t(c - '0');
      }
      if (!ok) return refuse(400, "bad_request", "invalid Content-Length");
      if (length > max_body)
        return refuse(413, "payload_too_large",
                      "the upload has " + text + " bytes; the limit is " +
                          std::to_string(config.max_upload_mb) + " MB (--max-upload-mb)");
    }
    if (queue_full()) {
      res.set_header("Retry-After", "10");
      return refuse(429, "queue_full",
                    "the queue holds " + std::to_string(config.max_queued) +
                        " jobs (--max-queued); retry later");
    }
  }
  return false;
}

void HttpApi::Impl::setup() {
  httplib::Server& s = server;
  const std::size_t threads = config.http_threads;
  const std::size_t pending = config.max_pending_connections;
  s.new_task_queue = [threads, pending] { return new ServerTaskQueue(threads, pending); };
  s.set_payload_max_length(max_body);
  // httplib's default also sets SO_REUSEPORT, which lets a second server bind
  // the same port and take half the connections; only reuse TIME_WAIT ports.
  s.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  s.set_read_timeout(config.read_timeout_s, 0);
  s.set_write_timeout(config.write_timeout_s, 0);
  // Short: an idle keep-alive connection also delays shutdown by up to this.
  s.set_keep_alive_timeout(2);
  s.set_keep_alive_max_count(100);

  // Before routing, so before the body is read: overload, auth, body size and
  // a full queue are refused without reading the upload. Clients that ask
  // "Expect: 100-continue" (curl, for bodies over 1 MB) get the refusal
  // instead of the 100 and never send the body.
  s.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    return refuse_early(req, res) ? httplib::Server::HandlerResponse::Handled
                                  : httplib::Server::HandlerResponse::Unhandled;
  });
  s.set_expect_100_continue_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (!refuse_early(req, res)) return 100;
    // httplib writes this answer without computing its length.
    res.set_header("Content-Length", std::to_string(res.content_length_));
    return res.status;
  });

  // httplib's own errors (404 no route, 413 over the payload limit, 400 bad
  // requests) get the JSON error body too.
  s.set_error_handler(httplib::Server::HandlerWithResponse([](const httplib::Request&,
                                                              httplib::Response& res) {
    using R = httplib::Server::HandlerResponse;
    if (!res.body.empty() || res.content_length_ > 0) return R::Unhandled;  // ours already
    switch (res.status) {
      case 404:
        set_error(res, 404, "not_found", "no such resource");
        break;
      case 405:
        set_error(res, 405, "method_not_allowed", "method not allowed");
        break;
      case 413:
        set_error(res, 413, "payload_too_large", "the upload is over the limit (--max-upload-mb)");
        res.set_header("Connection", "close");
        break;
      default:
        set_error(res, res.status, res.status >= 500 ? "internal_error" : "bad_request",
                  res.status >= 500 ? "internal error" : "bad request");
    }
    return R::Handled;
  }));

  // The one place where exceptions become statuses.
  s.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        try {
          std::rethrow_exception(ep);
        } catch (const HttpError& e) {
          set_error(res, e.status, e.code, e.message);
        } catch (const qmap::Error& e) {
          set_error(res, http_status(e), e.code(), e.what());
        } catch (const json::exception& e) {
          set_error(res, 400, "bad_json", e.what());
        } catch (const std::exception& e) {
          std::fprintf(stderr, "qmap-server: internal error: %s\n", e.what());
          set_error(res, 500, "internal_error", e.what());
        } catch (...) {
          set_error(res, 500, "internal_error", "unknown error");
        }
      });

  s.set_logger([this](const httplib::Request& req, const httplib::Response& res) {
    {
      std::lock_guard<std::mutex> lock(counts_mutex);
      ++request_counts[res.status];
    }
    // Server-side failures are logged (client errors are the client's news).
    if (res.status >= 500 && res.status != 503) {
      std::string path = req.path.substr(0, 200);
      for (char& c : path)
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';  // no log injection
      std::fprintf(stderr, "qmap-server: %s %s -> %d %s\n", req.method.c_str(), path.c_str(),
                   res.status, res.body.substr(0, 300).c_str());
    }
  });

  s.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
    set_json(res, 200, {{"status", "ok"}});
  });
  s.Get("/readyz", [this](const httplib::Request&, httplib::Response& res) {
    const std::size_t queued = store.count(JobStatus::Queued);
    json body = {{"queued", queued},
                 {"max_queued", config.max_queued},
                 {"workers", runner.workers()},
                 {"busy_workers", runner.busy()}};
    if (stopping) {
      body["status"] = "shutting_down";
      set_json(res, 503, body);
    } else if (queued >= config.max_queued) {
      body["status"] = "queue_full";
      set_json(res, 503, body);
    } else {
      body["status"] = "ready";
      set_json(res, 200, body);
    }
  });
  s.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) { metrics(res); });

  s.Post("/v1/jobs", [this](const httplib::Request& q, httplib::Response& r,
                            const httplib::ContentReader& reader) {
    try {
      post_job(q, r, reader);
    } catch (const HttpError& e) {
      // 413: the rest of the body is unread.
      if (e.status == 413) {
        set_error_and_close(r, e.status, e.code, e.message);
      } else {
        set_error(r, e.status, e.code, e.message);
      }
    }
  });
  s.Get("/v1/jobs",
        guarded([this](const httplib::Request& q, httplib::Response& r) { list_jobs(q, r); }));
  s.Get(R"(/v1/jobs/([^/]+))", guarded([this](const httplib::Request& q, httplib::Response& r) {
          set_json(r, 200, job_json(visible_job(q, owner_or_throw(q))));
        }));
  s.Get(R"(/v1/jobs/([^/]+)/result)",
        guarded(
            [this](const httplib::Request& q, httplib::Response& r) { get_file(q, r, "result"); }));
  s.Get(
      R"(/v1/jobs/([^/]+)/base)",
      guarded([this](const httplib::Request& q, httplib::Response& r) { get_file(q, r, "base"); }));
  s.Get(R"(/v1/jobs/([^/]+)/metrics)",
        guarded([this](const httplib::Request& q, httplib::Response& r) {
          get_file(q, r, "metrics");
        }));
  s.Get(R"(/v1/jobs/([^/]+)/events)",
        guarded([this](const httplib::Request& q, httplib::Response& r) { events(q, r); }));
  s.Delete(R"(/v1/jobs/([^/]+))",
           guarded([this](const httplib::Request& q, httplib::Response& r) { delete_job(q, r); }));
}

void HttpApi::Impl::post_job(const httplib::Request& req, httplib::Response& res,
                             const httplib::ContentReader& reader) {
  const std::string owner = owner_or_throw(req);
  if (stopping) {
    res.set_header("Retry-After", "5");
    throw HttpError{503, "shutting_down", "the server is shutting down; retry later"};
  }
  // The body is read here, through httplib's content reader, and not by
  // httplib itself: that way an upload stops being read as soon as it passes
  // the limit (also a chunked one, which has no Content-Length), and a body
  // sent as application/x-www-form-urlencoded (curl --data-binary's default)
  // is not parsed into parameters or refused past 8 KB.
  const std::size_t limit = config.max_upload_mb * 1024 * 1024;
  bool too_large = false;
  std::string body;
  std::map<std::string, httplib::MultipartFormData> parts;
  std::string current;
  bool duplicate = false;
  bool read_ok;
  if (req.is_multipart_form_data()) {
    std::size_t total = 0;
    read_ok = reader(
        [&](const httplib::MultipartFormData& header) {
          current = header.name;
          if (parts.count(current)) duplicate = true;
          parts[current] = header;
          parts[current].content.clear();
          return true;
        },
        [&](const char* data, std::size_t n) {
          total += n;
          if (total > limit) {
            too_large = true;
            return false;
          }
          parts[current].content.append(data, n);
          return true;
        });
  } else {
    read_ok = reader([&](const char* data, std::size_t n) {
      if (body.size() + n > limit) {
        too_large = true;
        return false;
      }
      body.append(data, n);
      return true;
    });
  }
  if (too_large || (!read_ok && res.status == 413)) {
    throw HttpError{413, "payload_too_large",
                    "the upload is over the limit of " + std::to_string(config.max_upload_mb) +
                        " MB (--max-upload-mb)"};
  }
  if (!read_ok) {
    res.set_header("Connection", "close");
    throw HttpError{400, "bad_request", "the request body could not be read"};
  }
  RemeshOptions options;
  std::string_view bytes;
  std::string name_hint;
  if (req.is_multipart_form_data()) {
    if (duplicate) throw HttpError{400, "duplicate_part", "a multipart part is repeated"};
    if (!parts.count("mesh"))
      throw HttpError{400, "missing_mesh", "the multipart request needs a 'mesh' file part"};
    for (const auto& [name, part] : parts)
      if (name != "mesh" && name != "options")
        throw HttpError{400, "unknown_part",
                        "unknown multipart part '" + name + "' (known: mesh, options)"};
    const auto& mesh = parts["mesh"];
    bytes = mesh.content;
    name_hint = mesh.filename;
    if (parts.count("options")) {
      json j;
      try {
        j = json::parse(parts["options"].content);
      } catch (const json::exception& e) {
        throw HttpError{400, "bad_options",
                        std::string("the options part is not JSON: ") + e.what()};
      }
      options = remesh_options_from_json(j);
    }
  } else {
    bytes = body;
  }
  for (const auto& [name, value] : req.params) set_remesh_option(options, name, value);
  validate(options);
  if (bytes.empty())
    throw HttpError{400, "missing_mesh",
                    "no mesh: send OBJ or Draco bytes as the body, or a multipart 'mesh' part"};
  const MeshFormat format = detect_mesh_format(bytes, name_hint);
  if (format == MeshFormat::Unknown)
    throw HttpError{415, "unsupported_format",
                    "the body is not a mesh format qmap reads (OBJ, Draco; also OFF, PLY, STL)"};
  ReadOptions read_options;
  // Refuse absurd element counts before allocating for them.
  read_options.max_elements = std::max<std::size_t>(config.max_faces * 2, 1024);
  ReadResult input;
  try {
    input = read_mesh_bytes(bytes, name_hint, read_options);
  } catch (const InvalidMeshError& e) {
    if (e.code() != "too_large") throw;
    throw HttpError{422, "too_many_faces",
                    std::string(e.what()) + "; the server takes at most " +
                        std::to_string(config.max_faces) + " faces (--max-faces)"};
  }
  const std::size_t faces = input.mesh.num_faces();
  const std::size_t vertices = input.mesh.num_vertices();
  if (faces > config.max_faces)
    throw HttpError{422, "too_many_faces",
                    "the mesh has " + std::to_string(faces) + " faces; the limit is " +
                        std::to_string(config.max_faces) + " (--max-faces)"};
  // Validation with the foundation's messages (non-orientable, ...) now,
  // as a 422, rather than as a failed job later.
  repair_mesh(input.mesh);
  if (queue_full()) {
    res.set_header("Retry-After", "10");
    throw HttpError{429, "queue_full",
                    "the queue holds " + std::to_string(config.max_queued) +
                        " jobs (--max-queued); retry later"};
  }
  // All options, defaults included, so a re-run after a restart (or another
  // server version's defaults) does the same job; unset ones (null) left out
  // as remesh_options_from_json() takes them.
  json stored = remesh_options_json(options);
  for (auto it = stored.begin(); it != stored.end();) {
    if (it->is_null()) {
      it = stored.erase(it);
    } else {
      ++it;
    }
  }
  const JobRecord job = store.create(owner, stored.dump(), format_name(format),
                                     std::int64_t(vertices), std::int64_t(faces), bytes);
  runner.notify();
  res.set_header("Location", "/v1/jobs/" + job.id);
  set_json(res, 202, job_json(job));
}

void HttpApi::Impl::list_jobs(const httplib::Request& req, httplib::Response& res) {
  const std::string owner = owner_or_throw(req);
  std::optional<JobStatus> status;
  std::size_t limit = 20;
  std::string cursor;
  for (const auto& [name, value] : req.params) {
    if (name == "status") {
      if (value.empty()) continue;
      status = parse_status(value);
      if (!status)
        throw HttpError{400, "bad_status",
                        "status must be queued, running, succeeded, failed or cancelled"};
    } else if (name == "limit") {
      std::size_t v = 0;
      bool ok = !value.empty() && value.size() < 6;
      for (char c : value) ok = ok && c >= '0' && c <= '9';
      if (ok) v = std::stoul(value);
      if (!ok || v < 1 || v > 100) throw HttpError{400, "bad_limit", "limit must be in 1..100"};
      limit = v;
    } else if (name == "cursor") {
      if (value.empty()) continue;
      const std::optional<std::string> id = parse_job_id(value);
      if (!id) throw HttpError{400, "bad_cursor", "cursor must be a job id from next_cursor"};
      cursor = *id;
    } else {
      throw HttpError{400, "unknown_parameter",
                      "unknown parameter '" + name + "' (known: status, limit, cursor)"};
    }
  }
  std::vector<JobRecord> jobs = store.list(owner, status, limit + 1, cursor);
  json next = nullptr;
  if (jobs.size() > limit) {
    jobs.resize(limit);
    next = jobs.back().id;
  }
  json list = json::array();
  for (const JobRecord& j : jobs) list.push_back(job_json(j));
  set_json(res, 200, {{"jobs", list}, {"next_cursor", next}});
}

void HttpApi::Impl::get_file(const httplib::Request& req, httplib::Response& res,
                             const std::string& what) {
  const JobRecord job = visible_job(req, owner_or_throw(req));
  std::string file, type, ext;
  if (what == "metrics") {
    file = "metrics.json";
    type = "application/json";
  } else {
    std::string format = req.has_param("format") ? req.get_param_value("format") : "obj";
    if (format == "obj") {
      type = "model/obj";
    } else if (format == "drc") {
      type = "application/octet-stream";
    } else {
      throw HttpError{400, "bad_format", "format must be obj or drc"};
    }
    file = what + "." + format;
    ext = format;
  }
  if (job.status != JobStatus::Succeeded)
    throw HttpError{
        409, "not_ready",
        std::string("the job is ") + status_name(job.status) +
            (ended(job.status) ? " and has no result" : "; retry when it has succeeded")};
  std::optional<std::string> bytes = store.read_file(job.id, file);
  if (!bytes) throw HttpError{500, "internal_error", "the job's " + file + " is missing"};
  if (!ext.empty())
    res.set_header("Content-Disposition",
                   "attachment; filename=\"" + job.id + "-" + what + "." + ext + "\"");
  res.status = 200;
  res.set_content(std::move(*bytes), type.c_str());
}

void HttpApi::Impl::delete_job(const httplib::Request& req, httplib::Response& res) {
  const JobRecord job = visible_job(req, owner_or_throw(req));
  if (!ended(job.status) && store.cancel(job.id)) {
    runner.cancel_running(job.id);
    const std::optional<JobRecord> now = store.get(job.id);
    set_json(res, 200, job_json(now ? *now : job));
    return;
  }
  store.remove(job.id);
  res.status = 204;
}

void HttpApi::Impl::events(const httplib::Request& req, httplib::Response& res) {
  const JobRecord job = visible_job(req, owner_or_throw(req));
  // Every stream holds a handler thread: keep half of them for other requests.
  if (event_streams.load() >= int(config.http_threads / 2)) {
    res.set_header("Retry-After", "5");
    throw HttpError{503, "overloaded", "too many event streams open; poll the job instead"};
  }
  ++event_streams;
  struct State {
    std::string last;
    std::chrono::steady_clock::time_point last_sent = std::chrono::steady_clock::now();
  };
  auto state = std::make_shared<State>();
  const std::string id = job.id;
  res.set_header("Cache-Control", "no-cache");
  res.set_header("X-Accel-Buffering", "no");
  res.set_chunked_content_provider(
      "text/event-stream",
      [this, state, id](std::size_t, httplib::DataSink& sink) {
        // One call sends what changed, waiting up to ~1 s for a change.
        for (int i = 0; i < 10; ++i) {
          const std::optional<JobRecord> now = store.get(id);
          if (!now) {
            sink.done();
            return true;
          }
          const json j = job_json(*now);
          const std::string data = j.dump();
          if (data != state->last) {
            state->last = data;
            const std::string event = std::string("event: ") +
                                      (ended(now->status) ? "end" : "progress") +
                                      "\ndata: " + data + "\n\n";
            if (!sink.write(event.data(), event.size())) return false;
            state->last_sent = std::chrono::steady_clock::now();
            if (ended(now->status)) {
              sink.done();
              return true;
            }
            return true;
          }
          if (stopping) {
            const std::string bye = "event: shutdown\ndata: {}\n\n";
            sink.write(bye.data(), bye.size());
            sink.done();
            return true;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        if (std::chrono::steady_clock::now() - state->last_sent > std::chrono::seconds(15)) {
          const std::string ping = ": keep-alive\n\n";
          if (!sink.write(ping.data(), ping.size())) return false;
          state->last_sent = std::chrono::steady_clock::now();
        }
        return true;
      },
      [this](bool) { --event_streams; });
}

void HttpApi::Impl::metrics(httplib::Response& res) {
  std::ostringstream o;
  o << "# HELP qmap_jobs Jobs in the store by status.\n# TYPE qmap_jobs gauge\n";
  std::size_t queued = 0;
  for (JobStatus s : {JobStatus::Queued, JobStatus::Running, JobStatus::Succeeded,
                      JobStatus::Failed, JobStatus::Cancelled}) {
    const std::size_t n = store.count(s);
    if (s == JobStatus::Queued) queued = n;
    o << "qmap_jobs{status=\"" << status_name(s) << "\"} " << n << "\n";
  }
  o << "# HELP qmap_queue_depth Jobs waiting for a worker.\n# TYPE qmap_queue_depth gauge\n"
    << "qmap_queue_depth " << queued << "\n";
  o << "# HELP qmap_queue_capacity The --max-queued limit.\n# TYPE qmap_queue_capacity gauge\n"
    << "qmap_queue_capacity " << config.max_queued << "\n";
  o << "# HELP qmap_workers Worker threads.\n# TYPE qmap_workers gauge\n"
    << "qmap_workers " << runner.workers() << "\n";
  o << "# HELP qmap_workers_busy Worker threads running a job.\n# TYPE qmap_workers_busy gauge\n"
    << "qmap_workers_busy " << runner.busy() << "\n";
  o << "# HELP qmap_event_streams Open server-sent event streams.\n"
    << "# TYPE qmap_event_streams gauge\nqmap_event_streams " << event_streams.load() << "\n";
  const DurationHistogram h = runner.durations();
  o << "# HELP qmap_job_duration_seconds Run time of jobs that succeeded or failed.\n"
    << "# TYPE qmap_job_duration_seconds histogram\n";
  std::uint64_t cumulative = 0;
  for (std::size_t b = 0; b < h.bounds.size(); ++b) {
    cumulative += h.counts[b];
    o << "qmap_job_duration_seconds_bucket{le=\"" << h.bounds[b] << "\"} " << cumulative << "\n";
  }
  cumulative += h.counts.back();
  o << "qmap_job_duration_seconds_bucket{le=\"+Inf\"} " << cumulative << "\n"
    << "qmap_job_duration_seconds_sum " << h.sum << "\n"
    << "qmap_job_duration_seconds_count " << h.count << "\n";
  o << "# HELP qmap_http_requests_total HTTP responses by status code.\n"
    << "# TYPE qmap_http_requests_total counter\n";
  {
    std::lock_guard<std::mutex> lock(counts_mutex);
    for (const auto& [code, n] : request_counts)
      o << "qmap_http_requests_total{code=\"" << code << "\"} " << n << "\n";
  }
  res.status = 200;
  res.set_content(o.str(), "text/plain; version=0.0.4");
}

HttpApi::HttpApi(const ServerConfig& config, std::vector<ApiKey> keys, JobStore& store,
                 JobRunner& runner)
    : impl_(std::make_unique<Impl>(config, std::move(keys), store, runner)) {}

HttpApi::~HttpApi() = default;

int HttpApi::bind() {
  Impl& im = *impl_;
  int port = im.config.port;
  if (port == 0) {
    port = im.server.bind_to_any_port(im.config.host);
    if (port <= 0) throw std::runtime_error("cannot bind " + im.config.host + " to a free port");
  } else if (!im.server.bind_to_port(im.config.host, port)) {
    throw std::runtime_error("cannot bind " + im.config.host + ":" + std::to_string(port) +
                             " (in use, or not an address of this machine)");
  }
  return port;
}

bool HttpApi::listen() {
  const bool ok = impl_->stopping ? true : impl_->server.listen_after_bind();
  impl_->listening_done = true;
  return ok;
}

void HttpApi::refuse_new_jobs() {
  impl_->stopping = true;
}

void HttpApi::stop() {
  Impl& im = *impl_;
  im.stopping = true;
  // Event streams see `stopping` within 0.1 s and end with a "shutdown" event;
  // httplib's stop() would cut them mid-stream.
  for (int i = 0; i < 30 && im.event_streams.load() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  // httplib's stop() only acts once the accept loop runs.
  while (!im.server.is_running() && !im.listening_done)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  im.server.stop();
}

}  // namespace qmap::app
