#pragma once
// The core's exceptions. Every error a user can cause carries a stable code
// (part of the API: the server maps codes to HTTP statuses, the CLI to exit
// codes) and a message that says what to fix: which line, which index, how many.

#include <stdexcept>
#include <string>

namespace qmap {

class Error : public std::runtime_error {
 public:
  Error(std::string code, const std::string& message)
      : std::runtime_error(message), code_(std::move(code)) {}
  const std::string& code() const { return code_; }

 private:
  std::string code_;
};

// The bytes are not a mesh in any format we read (HTTP 415).
class FormatError : public Error {
 public:
  using Error::Error;
};

// The file is a mesh format we read, but its content is invalid: parse errors,
// truncated data, out-of-range indices, non-finite coordinates (HTTP 422).
class InvalidMeshError : public Error {
 public:
  using Error::Error;
};

// The mesh parses but its topology cannot be repaired into a manifold surface:
// non-manifold edges, non-orientable components (HTTP 422).
class TopologyError : public Error {
 public:
  using Error::Error;
};

// Files that cannot be opened, read or written.
class IoError : public Error {
 public:
  using Error::Error;
};

// Bad options: an option name or value out of range (HTTP 400, CLI exit 2).
class OptionError : public Error {
 public:
  using Error::Error;
};

// A long stage observed its cancel flag.
class CancelledError : public Error {
 public:
  CancelledError() : Error("cancelled", "the job was cancelled") {}
};

}  // namespace qmap
