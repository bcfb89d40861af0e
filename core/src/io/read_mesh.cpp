// The read dispatcher: format names, detection from content, file reading.
#include "qmap/io/read_mesh.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "io/formats.h"
#include "qmap/errors.h"

namespace qmap {

namespace {

using io::iequals;

bool starts_with(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && s.compare(0, prefix.size(), prefix) == 0;
}

// Skips whitespace (newlines included) and '#' comments from `pos`.
std::size_t skip_blank_and_comments(std::string_view s, std::size_t pos) {
  while (pos < s.size()) {
    const char c = s[pos];
    if (c == '\n' || io::is_space(c)) {
      ++pos;
    } else if (c == '#') {
      const std::size_t nl = s.find('\n', pos);
      if (nl == std::string_view::npos) return s.size();
      pos = nl + 1;
    } else {
      break;
    }
  }
  return pos;
}

std::string_view token_at(std::string_view s, std::size_t pos) {
  std::size_t end = pos;
  while (end < s.size() && !io::is_space(s[end]) && s[end] != '\n' && s[end] != '#') ++end;
  return s.substr(pos, end - pos);
}

// OFF, COFF, NOFF, CNOFF, NCOFF, STOFF ... (not 4OFF / nOFF: other dimensions).
bool is_off_keyword(std::string_view t) {
  if (t.size() < 3 || t.substr(t.size() - 3) != "OFF") return false;
  for (char c : t.substr(0, t.size() - 3))
    if (c != 'S' && c != 'T' && c != 'C' && c != 'N') return false;
  return true;
}

bool looks_like_off(std::string_view bytes) {
  const std::size_t pos = skip_blank_and_comments(bytes, 0);
  return pos < bytes.size() && is_off_keyword(token_at(bytes, pos));
}

bool looks_like_ascii_stl(std::string_view bytes) {
  std::size_t pos = 0;
  while (pos < bytes.size() && (io::is_space(bytes[pos]) || bytes[pos] == '\n')) ++pos;
  if (!iequals(bytes.substr(pos, 5), "solid")) return false;
  const std::size_t nl = bytes.find('\n', pos);
  if (nl == std::string_view::npos) return false;
  pos = nl + 1;
  while (pos < bytes.size() && (io::is_space(bytes[pos]) || bytes[pos] == '\n')) ++pos;
  const std::string_view t = token_at(bytes, pos);
  return iequals(t, "facet") || iequals(t, "endsolid");
}

bool is_obj_keyword(std::string_view t) {
  static constexpr std::string_view kKeywords[] = {"v", "vt", "vn", "vp", "f",      "l",
                                                   "o", "g",  "s",  "p",  "usemtl", "mtllib"};
  for (std::string_view k : kKeywords)
    if (t == k) return true;
  return false;
}

bool looks_like_obj(std::string_view bytes) {
  io::LineCursor lines(bytes);
  std::string_view line;
  int directives = 0;
  while (directives < 3 && lines.next(line)) {
    std::string_view rest = line, tok;
    if (!io::next_token(rest, tok)) continue;  // blank
    if (tok.front() == '#') continue;          // comment
    if (!is_obj_keyword(tok)) return false;
    ++directives;
  }
  return directives > 0;
}

// Only whitespace and '#' comment lines.
bool blank_or_comments(std::string_view bytes) {
  return skip_blank_and_comments(bytes, 0) == bytes.size();
}

}  // namespace

const char* format_name(MeshFormat format) {
  switch (format) {
    case MeshFormat::Obj:
      return "obj";
    case MeshFormat::Off:
      return "off";
    case MeshFormat::Ply:
      return "ply";
    case MeshFormat::Stl:
      return "stl";
    case MeshFormat::Draco:
      return "drc";
    case MeshFormat::Unknown:
      break;
  }
  return "unknown";
}

MeshFormat format_from_extension(std::string_view path) {
  const std::size_t dot = path.find_last_of('.');
  if (dot == std::string_view::npos) return MeshFormat::Unknown;
  const std::size_t slash = path.find_last_of("/\\");
  if (slash != std::string_view::npos && slash > dot) return MeshFormat::Unknown;
  const std::string_view ext = path.substr(dot + 1);
  if (iequals(ext, "obj")) return MeshFormat::Obj;
  if (iequals(ext, "off")) return MeshFormat::Off;
  if (iequals(ext, "ply")) return MeshFormat::Ply;
  if (iequals(ext, "stl")) return MeshFormat::Stl;
  if (iequals(ext, "drc")) return MeshFormat::Draco;
  return MeshFormat::Unknown;
}

MeshFormat detect_mesh_format(std::string_view bytes, std::string_view name_hint) {
  if (starts_with(bytes, "DRACO")) return MeshFormat::Draco;
  if (starts_with(bytes, "ply\n") || starts_with(bytes, "ply\r\n")) return MeshFormat::Ply;
  if (looks_like_off(bytes)) return MeshFormat::Off;
  if (io::is_binary_stl_size(bytes)) return MeshFormat::Stl;
  if (looks_like_ascii_stl(bytes)) return MeshFormat::Stl;
  if (looks_like_obj(bytes)) return MeshFormat::Obj;
  return format_from_extension(name_hint);
}

ReadResult read_mesh_bytes(std::string_view bytes, std::string_view name_hint,
                           const ReadOptions& options) {
  if (bytes.empty()) throw InvalidMeshError("empty_file", "the file is empty (0 bytes)");
  const bool binary =
      starts_with(bytes, "DRACO") || starts_with(bytes, "ply") || io::is_binary_stl_size(bytes);
  // A UTF-8 byte order mark in front of a text format.
  if (!binary && starts_with(bytes, "\xEF\xBB\xBF")) bytes.remove_prefix(3);
  const MeshFormat format = detect_mesh_format(bytes, name_hint);
  if (!binary && blank_or_comments(bytes))
    throw InvalidMeshError("empty_file", "the file contains only whitespace and comments (" +
                                             std::to_string(bytes.size()) + " bytes), no mesh");

  ReadResult result;
  switch (format) {
    case MeshFormat::Obj:
      result = io::read_obj(bytes, options);
      break;
    case MeshFormat::Off:
      result = io::read_off(bytes, options);
      break;
    case MeshFormat::Ply:
      result = io::read_ply(bytes, options);
      break;
    case MeshFormat::Stl:
      result = io::read_stl(bytes, options);
      break;
    case MeshFormat::Draco:
      result = io::read_draco(bytes, options);
      break;
    case MeshFormat::Unknown:
      throw FormatError("unknown_format",
                        "not a mesh format qmap reads (OBJ, OFF, PLY ascii/binary, STL "
                        "ascii/binary, Draco .drc); the file starts with " +
                            io::excerpt(bytes.substr(0, 24)));
  }
  result.format = format;
  if (result.mesh.num_faces() == 0)
    throw InvalidMeshError("no_faces", std::string("the ") + format_name(format) + " file has " +
                                           std::to_string(result.mesh.num_vertices()) +
                                           " vertices but no faces");
  return result;
}

ReadResult read_mesh_file(const std::string& path, const ReadOptions& options) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) throw IoError("io_error", "cannot open '" + path + "': " + std::strerror(errno));
  std::string bytes;
  struct stat st {};
  if (::fstat(::fileno(file), &st) == 0) {
    if (S_ISDIR(st.st_mode)) {
      std::fclose(file);
      throw IoError("io_error", "cannot read '" + path + "': " + std::strerror(EISDIR));
    }
    if (S_ISREG(st.st_mode) && st.st_size > 0) bytes.reserve(static_cast<std::size_t>(st.st_size));
  }
  char buffer[1 << 16];
  for (;;) {
    const std::size_t n = std::fread(buffer, 1, sizeof(buffer), file);
    bytes.append(buffer, n);
    if (n < sizeof(buffer)) break;
  }
  const bool failed = std::ferror(file) != 0;
  const int err = errno;
  std::fclose(file);
  if (failed) throw IoError("io_error", "cannot read '" + path + "': " + std::strerror(err));
  return read_mesh_bytes(bytes, path, options);
}

}  // namespace qmap
