#pragma once
// Internal to the I/O module: one reader and one writer per format, plus the
// small text-scanning helpers the text readers share. Not installed, not part
// of the API (qmap/io/read_mesh.h and write_mesh.h are).
//
// Every reader gets the whole file as bytes and returns a ReadResult whose
// mesh has indices already checked against the vertex count. The dispatcher
// (read_mesh.cpp) sets ReadResult::format and rejects meshes without faces.

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <system_error>

#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh.h"

namespace qmap::io {

// ---- readers ----------------------------------------------------------------
ReadResult read_obj(std::string_view bytes, const ReadOptions& options);
ReadResult read_off(std::string_view bytes, const ReadOptions& options);
ReadResult read_ply(std::string_view bytes, const ReadOptions& options);
// ASCII or binary, decided by the size rule (84 + 50 * count) and "solid".
ReadResult read_stl(std::string_view bytes, const ReadOptions& options);
ReadResult read_draco(std::string_view bytes, const ReadOptions& options);

// True if the bytes are a binary STL by the size rule.
bool is_binary_stl_size(std::string_view bytes);

// ---- writers ----------------------------------------------------------------
std::string write_obj(const PolyMesh& mesh, const WriteOptions& options);
std::string write_off(const PolyMesh& mesh, const WriteOptions& options);
std::string write_ply(const PolyMesh& mesh, const WriteOptions& options);
std::string write_stl(const PolyMesh& mesh, const WriteOptions& options);
std::string write_draco(const PolyMesh& mesh, const WriteOptions& options);
// write_draco with the "qmap_quads" mark chosen by the caller (write_draco
// marks exactly the quad-only meshes); for tests of the reader's checks.
std::string write_draco_marked(const PolyMesh& mesh, const WriteOptions& options, bool mark_quads);

// ---- errors -------------------------------------------------------------------
[[noreturn]] inline void fail(const char* code, const std::string& message) {
  throw InvalidMeshError(code, message);
}

// The offending text for a message: at most ~40 characters, quoted, with
// non-printable bytes shown as '?'.
inline std::string excerpt(std::string_view text, std::size_t max_chars = 40) {
  std::string out = "'";
  const std::size_t n = text.size() < max_chars ? text.size() : max_chars;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (n < text.size()) out += "...";
  out += "'";
  return out;
}

// ---- text scanning --------------------------------------------------------------
inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

inline char ascii_lower(char c) {
  return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
}

// Case-insensitive comparison of ASCII strings.
inline bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (ascii_lower(a[i]) != ascii_lower(b[i])) return false;
  return true;
}

// Whitespace-separated tokens of a text format, counting lines (1-based).
class TextTokens {
 public:
  explicit TextTokens(std::string_view data, std::size_t pos = 0, std::size_t line = 1)
      : data_(data), pos_(pos), line_(line) {}
  bool next(std::string_view& tok) {
    while (pos_ < data_.size()) {
      const char c = data_[pos_];
      if (c == '\n')
        ++line_;
      else if (!is_space(c))
        break;
      ++pos_;
    }
    if (pos_ >= data_.size()) return false;
    const std::size_t start = pos_;
    while (pos_ < data_.size() && data_[pos_] != '\n' && !is_space(data_[pos_])) ++pos_;
    tok = data_.substr(start, pos_ - start);
    return true;
  }
  void skip_line() {
    while (pos_ < data_.size() && data_[pos_] != '\n') ++pos_;
  }
  std::size_t line() const { return line_; }
  std::size_t remaining() const { return data_.size() - pos_; }

 private:
  std::string_view data_;
  std::size_t pos_;
  std::size_t line_;
};

// Lines of a text file, without the '\n' and without a trailing '\r'.
// line_number() is 1-based and names the line last returned.
class LineCursor {
 public:
  explicit LineCursor(std::string_view data, std::size_t start = 0) : data_(data), pos_(start) {}

  bool next(std::string_view& line) {
    if (pos_ >= data_.size()) return false;
    const char* begin = data_.data() + pos_;
    const std::size_t left = data_.size() - pos_;
    const void* nl = std::memchr(begin, '\n', left);
    std::size_t len = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - begin) : left;
    pos_ += nl ? len + 1 : len;
    if (len > 0 && begin[len - 1] == '\r') --len;
    line = std::string_view(begin, len);
    ++line_;
    return true;
  }

  std::size_t line_number() const { return line_; }
  std::size_t position() const { return pos_; }
  bool at_end() const { return pos_ >= data_.size(); }

 private:
  std::string_view data_;
  std::size_t pos_ = 0;
  std::size_t line_ = 0;
};

// Splits off the next whitespace-separated token of `rest`; false at the end.
inline bool next_token(std::string_view& rest, std::string_view& token) {
  std::size_t i = 0;
  while (i < rest.size() && is_space(rest[i])) ++i;
  if (i == rest.size()) {
    rest = {};
    return false;
  }
  std::size_t j = i;
  while (j < rest.size() && !is_space(rest[j])) ++j;
  token = rest.substr(i, j - i);
  rest.remove_prefix(j);
  return true;
}

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

// Parses the whole token as a floating-point number (from_chars, plus a
// leading '+'). "nan"/"inf" parse (the caller rejects non-finite values);
// values beyond the double range become +-inf, tiny ones 0 or subnormal.
inline bool parse_double(std::string_view token, double& out) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && (token.front() == '-' || token.front() == '+')) return false;
  }
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, out);
  if (ptr != end) return false;
  if (ec == std::errc()) return true;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `out` untouched here; strtod gives +-HUGE_VAL or the
    // underflowed value, which is what the text means.
    const std::string copy(token);
    out = std::strtod(copy.c_str(), nullptr);
    return true;
  }
  return false;
}

// Parses the whole token as a signed integer (leading '+' allowed).
inline bool parse_int(std::string_view token, long long& out) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && token.front() == '-') return false;
  }
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, out);
  return ec == std::errc() && ptr == end;
}

// Parses a non-negative count; `overflow` is set (and false returned) when
// the digits are valid but do not fit 64 bits.
inline bool parse_count(std::string_view token, std::uint64_t& out, bool& overflow) {
  overflow = false;
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, out);
  if (ptr != end) return false;
  if (ec == std::errc::result_out_of_range) {
    overflow = true;
    return false;
  }
  return ec == std::errc();
}

// Appends the shortest round-trip text of a double.
inline void append_number(std::string& out, double value) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof(buf), value);
  out.append(buf, res.ptr);
}
inline void append_number(std::string& out, std::uint64_t value) {
  char buf[24];
  const auto res = std::to_chars(buf, buf + sizeof(buf), value);
  out.append(buf, res.ptr);
}
inline void append_number(std::string& out, std::uint32_t value) {
  append_number(out, static_cast<std::uint64_t>(value));
}

// "x y z\n" with shortest round-trip numbers (OBJ, OFF and ASCII STL lines).
inline void append_point_line(std::string& out, const Vec3& p) {
  append_number(out, p.x);
  out += ' ';
  append_number(out, p.y);
  out += ' ';
  append_number(out, p.z);
  out += '\n';
}

// Checks that the faces of a mesh to be written index existing vertices and
// uvs (writers must not emit files our readers reject).
void check_mesh_for_writing(const PolyMesh& mesh);

}  // namespace qmap::io
