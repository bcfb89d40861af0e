#include "qmap_app/server_config.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

namespace qmap::app {

namespace {

std::invalid_argument bad(const std::string& flag, const std::string& why) {
  return std::invalid_argument("option " + flag + ": " + why);
}

long long parse_integer(const std::string& flag, const std::string& text, long long lo,
                        long long hi) {
  long long v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || text.empty())
    throw bad(flag, "expected an integer, got '" + text + "'");
  if (v < lo || v > hi)
    throw bad(flag, "must be in " + std::to_string(lo) + ".." + std::to_string(hi));
  return v;
}

double parse_number(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty() || !std::isfinite(v))
    throw bad(flag, "expected a number, got '" + text + "'");
  if (v < 0) throw bad(flag, "must not be negative");
  return v;
}

// FNV-1a, 64 bits: a stable, non-reversible-enough label for unnamed keys
// (the key itself is never stored in the database).
std::string key_label(const std::string& key) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : key) {
    h ^= c;
    h *= 1099511628211ull;
  }
  static const char* hex = "0123456789abcdef";
  std::string out = "key-";
  for (int i = 15; i >= 0; --i) out.push_back(hex[(h >> (4 * i)) & 15]);
  return out;
}

}  // namespace

const char* server_usage() {
  return "usage: qmap-server [--host 127.0.0.1] [--port 8080] [--workers N (default: cores)]\n"
         "                   [--data-dir ./qmap-data] [--max-upload-mb 256] [--max-queued 1000]\n"
         "                   [--job-timeout-s 600] [--retention-hours 72] [--api-keys FILE]\n"
         "                   [--max-faces 2000000] [--http-threads 32] [--read-timeout-s 20]\n"
         "  --port 0 picks a free port; the log line 'qmap-server: listening on http://HOST:PORT'\n"
         "  names it. --job-timeout-s 0 and --retention-hours 0 mean no limit.\n";
}

ServerConfig parse_server_args(const std::vector<std::string>& args, bool& help) {
  ServerConfig c;
  help = false;
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string flag = args[i];
    std::string value;
    bool has_value = false;
    if (flag == "--help" || flag == "-h") {
      help = true;
      continue;
    }
    if (flag.rfind("--", 0) != 0) throw std::invalid_argument("unexpected argument '" + flag + "'");
    if (const auto eq = flag.find('='); eq != std::string::npos) {
      value = flag.substr(eq + 1);
      flag = flag.substr(0, eq);
      has_value = true;
    }
    auto take = [&]() -> std::string {
      if (has_value) return value;
      if (i + 1 >= args.size()) throw bad(flag, "needs a value");
      return args[++i];
    };
    if (flag == "--host") {
      c.host = take();
      if (c.host.empty()) throw bad(flag, "must not be empty");
    } else if (flag == "--port") {
      c.port = int(parse_integer(flag, take(), 0, 65535));
    } else if (flag == "--workers") {
      c.workers = unsigned(parse_integer(flag, take(), 1, 1024));
    } else if (flag == "--data-dir") {
      c.data_dir = take();
      if (c.data_dir.empty()) throw bad(flag, "must not be empty");
    } else if (flag == "--max-upload-mb") {
      c.max_upload_mb = std::size_t(parse_integer(flag, take(), 1, 1 << 20));
    } else if (flag == "--max-queued") {
      c.max_queued = std::size_t(parse_integer(flag, take(), 1, 100'000'000));
    } else if (flag == "--job-timeout-s") {
      c.job_timeout_s = parse_number(flag, take());
    } else if (flag == "--retention-hours") {
      c.retention_hours = parse_number(flag, take());
    } else if (flag == "--api-keys") {
      c.api_keys_file = take();
      if (c.api_keys_file.empty()) throw bad(flag, "must not be empty");
    } else if (flag == "--max-faces") {
      c.max_faces = std::size_t(parse_integer(flag, take(), 1, 1'000'000'000));
    } else if (flag == "--http-threads") {
      c.http_threads = unsigned(parse_integer(flag, take(), 2, 4096));
    } else if (flag == "--max-pending-connections") {
      c.max_pending_connections = std::size_t(parse_integer(flag, take(), 1, 1'000'000));
    } else if (flag == "--read-timeout-s") {
      c.read_timeout_s = int(parse_integer(flag, take(), 1, 3600));
    } else if (flag == "--write-timeout-s") {
      c.write_timeout_s = int(parse_integer(flag, take(), 1, 3600));
    } else {
      throw std::invalid_argument("unknown option '" + flag + "'");
    }
  }
  return c;
}

std::vector<ApiKey> load_api_keys(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::invalid_argument("cannot read the API keys file " + file.string());
  std::vector<ApiKey> keys;
  std::set<std::string> seen_keys, seen_owners;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream fields(line);
    std::string key, name;
    if (!(fields >> key) || key[0] == '#') continue;
    std::getline(fields >> std::ws, name);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.pop_back();
    const std::string where = file.string() + " line " + std::to_string(number);
    if (key.size() < 8) throw std::invalid_argument(where + ": a key needs at least 8 characters");
    ApiKey k{key, name.empty() ? key_label(key) : name};
    if (!seen_keys.insert(k.key).second)
      throw std::invalid_argument(where + ": the key is listed twice");
    if (!seen_owners.insert(k.owner).second)
      throw std::invalid_argument(where + ": the name '" + k.owner + "' is used twice");
    keys.push_back(std::move(k));
  }
  if (keys.empty())
    throw std::invalid_argument("the API keys file " + file.string() + " holds no key");
  return keys;
}

std::optional<std::string> owner_of_bearer(const std::vector<ApiKey>& keys,
                                           std::string_view header) {
  constexpr std::string_view prefix = "Bearer ";
  if (header.size() <= prefix.size() || header.substr(0, prefix.size()) != prefix)
    return std::nullopt;
  const std::string_view given = header.substr(prefix.size());
  std::optional<std::string> owner;
  // Every key is compared over its whole length, match or not, so the time
  // taken does not tell how much of a key was right.
  for (const ApiKey& k : keys) {
    unsigned diff = given.size() == k.key.size() ? 0u : 1u;
    for (std::size_t i = 0; i < k.key.size(); ++i)
      diff |= unsigned(static_cast<unsigned char>(k.key[i]) ^
                       static_cast<unsigned char>(i < given.size() ? given[i] : 0));
    if (diff == 0) owner = k.owner;
  }
  return owner;
}

}  // namespace qmap::app
