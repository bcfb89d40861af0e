#pragma once
// The HTTP API v1 of the server (issue 6, proto/openapi.yaml) on cpp-httplib.
// Handlers validate and store requests; the pipeline runs on JobRunner's
// threads. Errors are JSON {"error": {"code", "message"}}; the mapping from
// the core's exception kinds to statuses is http_status() below, used by the
// one exception handler.
//
// httplib stays inside http_api.cpp (it is heavy and its class layout depends
// on the .pc's defines).

#include <memory>
#include <string>
#include <vector>

#include "qmap_app/job_runner.h"
#include "qmap_app/job_store.h"
#include "qmap_app/server_config.h"

namespace qmap {
class Error;
}

namespace qmap::app {

// 400 OptionError, 415 FormatError, 422 InvalidMeshError / TopologyError,
// 500 anything else.
int http_status(const qmap::Error& e);

class HttpApi {
 public:
  // `keys` empty = auth off. The store and runner outlive the HttpApi.
  HttpApi(const ServerConfig& config, std::vector<ApiKey> keys, JobStore& store, JobRunner& runner);
  ~HttpApi();
  HttpApi(const HttpApi&) = delete;
  HttpApi& operator=(const HttpApi&) = delete;

  // Binds config.host:config.port (0 = any free port); returns the port.
  // Throws std::runtime_error when the address cannot be bound.
  int bind();
  // Serves until stop(); returns false if listening failed.
  bool listen();
  // First step of a shutdown: new jobs get 503 and /readyz says so; the rest
  // of the API keeps answering.
  void refuse_new_jobs();
  // Stops accepting, ends event streams, returns once listen() is unblocked.
  // Safe to call from another thread, also before listen() started.
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace qmap::app
