#pragma once
// The configuration of `qmap-server` (issue 6): command-line flags with their
// defaults, and the API keys file. Parsing lives here, not in main(), so the
// tests and the binary agree on one set of names.

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace qmap::app {

struct ServerConfig {
  std::string host = "127.0.0.1";
  int port = 8080;       // 0 = any free port (the log line says which)
  unsigned workers = 0;  // 0 = one per core
  std::filesystem::path data_dir = "./qmap-data";
  std::size_t max_upload_mb = 256;
  std::size_t max_queued = 1000;
  double job_timeout_s = 600;   // 0 = no limit
  double retention_hours = 72;  // 0 = keep forever
  std::string api_keys_file;    // empty = auth off
  // A remesh's peak memory grows about 4 KB an input face (a 1.1M-triangle
  // scan: 4.6 GB, 250 s): two jobs of 2M faces at once fit in 24 GB.
  std::size_t max_faces = 2'000'000;
  // Connection handling: threads serving HTTP (never the pipeline), sockets
  // waiting for one beyond that get 503, idle reads time out.
  unsigned http_threads = 32;
  std::size_t max_pending_connections = 256;
  int read_timeout_s = 20;
  int write_timeout_s = 20;
};

// Parses `qmap-server` arguments (`--name value` or `--name=value`). Throws
// std::invalid_argument with a message for the user; `help` is set for
// --help / -h.
ServerConfig parse_server_args(const std::vector<std::string>& args, bool& help);
const char* server_usage();

struct ApiKey {
  std::string key;
  std::string owner;  // the key's name, or "key-" + a hash of the key when unnamed
};

// One key per line, optionally followed by whitespace and a name; blank lines
// and lines starting with '#' are skipped. Throws std::invalid_argument when
// the file cannot be read, holds no key, or repeats a key or a name.
std::vector<ApiKey> load_api_keys(const std::filesystem::path& file);

// The owner of a request's `Authorization: Bearer KEY` header among `keys`
// (compared in constant time), or nullopt.
std::optional<std::string> owner_of_bearer(const std::vector<ApiKey>& keys,
                                           std::string_view authorization_header);

}  // namespace qmap::app
