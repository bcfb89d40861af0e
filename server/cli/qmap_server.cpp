// qmap-server: the remeshing service (issue 6). This file only parses the
// configuration and wires the job store, the worker pool and the HTTP API;
// they live in the qmap_http library so the tests exercise the same code.
//
// Signals: SIGINT and SIGTERM are blocked in every thread and taken by one
// thread with sigwait() (no work in a signal handler). It refuses new jobs,
// interrupts running ones and puts them back in the queue, then stops the
// HTTP server; main() exits 0.

#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#include "qmap_app/http_api.h"
#include "qmap_app/job_runner.h"
#include "qmap_app/job_store.h"
#include "qmap_app/server_config.h"

namespace {

void log_line(const std::string& text) {
  std::fprintf(stderr, "qmap-server: %s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace qmap::app;
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  // A client that disconnects mid-response must not kill the process.
  signal(SIGPIPE, SIG_IGN);

  ServerConfig config;
  std::vector<ApiKey> keys;
  try {
    bool help = false;
    config = parse_server_args(std::vector<std::string>(argv + 1, argv + argc), help);
    if (help) {
      std::fputs(server_usage(), stdout);
      return 0;
    }
    if (!config.api_keys_file.empty()) keys = load_api_keys(config.api_keys_file);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "qmap-server: error: %s\n%s", e.what(), server_usage());
    return 2;
  }
  if (config.workers == 0) config.workers = std::max(1u, std::thread::hardware_concurrency());

  try {
    std::unique_ptr<JobStore> store = JobStore::open(config.data_dir);
    RunnerOptions ro;
    ro.workers = config.workers;
    // The cores are shared between the workers.
    ro.threads_per_job = std::max(1u, std::thread::hardware_concurrency() / config.workers);
    ro.job_timeout_s = config.job_timeout_s;
    ro.retention_hours = config.retention_hours;
    const std::size_t queued = store->count(JobStatus::Queued);
    JobRunner runner(*store, ro);
    HttpApi api(config, keys, *store, runner);
    const int port = api.bind();
    runner.start();

    if (keys.empty()) {
      log_line(
          "auth is off (no --api-keys): every client sees and can delete every job" +
          std::string(config.host == "127.0.0.1" || config.host == "localhost"
                          ? "; listening on the loopback address only"
                          : "; WARNING: listening on " + config.host + " without authentication"));
    } else {
      log_line("auth is on: " + std::to_string(keys.size()) + " API key(s) from " +
               config.api_keys_file);
    }
    if (queued) log_line(std::to_string(queued) + " job(s) queued from a previous run");
    // The line scripts and tests wait for (the port matters with --port 0).
    log_line("listening on http://" + config.host + ":" + std::to_string(port) + " (workers " +
             std::to_string(config.workers) + ", data dir " + config.data_dir.string() +
             ", max upload " + std::to_string(config.max_upload_mb) + " MB, max queued " +
             std::to_string(config.max_queued) + ")");

    std::thread signal_thread([&] {
      int sig = 0;
      sigwait(&signals, &sig);
      if (sig == SIGINT || sig == SIGTERM)
        log_line(std::string("received ") + (sig == SIGINT ? "SIGINT" : "SIGTERM") +
                 ": stopping (running jobs go back to the queue)");
      // No new jobs; running ones stop at their next checkpoint and go back
      // to the queue (before the HTTP side winds down, so they cannot finish
      // in the meantime and the shutdown stays quick); then stop serving.
      api.refuse_new_jobs();
      runner.stop();
      api.stop();
    });
    const bool ok = api.listen();
    if (!ok) {
      log_line("error: the HTTP server stopped unexpectedly");
      pthread_kill(signal_thread.native_handle(), SIGTERM);
    }
    signal_thread.join();
    runner.stop();
    log_line("stopped");
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "qmap-server: error: %s\n", e.what());
    return 1;
  }
}
