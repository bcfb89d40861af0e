// Object File Format (OFF, and the COFF / NOFF / CNOFF / STOFF header
// variants): reader and writer. The reader is line based: a vertex is the
// first three numbers of its line (colors, normals, texture values after them
// are ignored), a face is its vertex count and that many indices (a face color
// after them is ignored). '#' starts a comment anywhere.
#include <string>
#include <vector>

#include "io/formats.h"

namespace qmap::io {

namespace {

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line);
}

std::string_view strip_comment(std::string_view line) {
  const std::size_t hash = line.find('#');
  return hash == std::string_view::npos ? line : line.substr(0, hash);
}

// The next line with content (comments stripped); false at the end.
bool next_content_line(LineCursor& lines, std::string_view& out) {
  std::string_view line;
  while (lines.next(line)) {
    line = trim(strip_comment(line));
    if (!line.empty()) {
      out = line;
      return true;
    }
  }
  return false;
}

}  // namespace

ReadResult read_off(std::string_view bytes, const ReadOptions& options) {
  ReadResult result;
  PolyMesh& mesh = result.mesh;
  LineCursor lines(bytes);
  std::string_view line, tok;

  if (!next_content_line(lines, line)) fail("empty_file", "the OFF file has no content");
  std::string_view rest = line;
  next_token(rest, tok);
  if (tok.size() < 3 || tok.substr(tok.size() - 3) != "OFF")
    fail("parse_error",
         at_line(lines.line_number()) + ": expected the OFF header, found " + excerpt(line));
  if (tok.find('4') != std::string_view::npos || tok.find('n') != std::string_view::npos)
    fail("parse_error", at_line(lines.line_number()) + ": " + excerpt(tok) +
                            " (a vertex dimension other than 3) is not supported");

  {
    std::string_view peek = rest, word;
    if (next_token(peek, word) && word == "BINARY")
      throw FormatError("unknown_format",
                        "binary OFF ('OFF BINARY') is not supported; qmap reads ascii OFF, OBJ, "
                        "PLY (ascii/binary), STL (ascii/binary) and Draco (.drc)");
  }
  // Counts: vertices, faces, [edges]; on the header line or the next lines.
  std::uint64_t counts[2] = {0, 0};
  int have = 0;
  std::size_t count_line = lines.line_number();
  while (have < 2) {
    if (!next_token(rest, tok)) {
      if (!next_content_line(lines, line))
        fail("truncated", "the OFF file ends before the vertex and face counts (after " +
                              at_line(lines.line_number()) + ")");
      rest = line;
      count_line = lines.line_number();
      continue;
    }
    bool overflow = false;
    if (!parse_count(tok, counts[have], overflow)) {
      if (overflow)
        fail("too_large", at_line(count_line) + ": the OFF header declares " + excerpt(tok) +
                              " elements, more than the limit of " +
                              std::to_string(options.max_elements));
      fail("parse_error",
           at_line(count_line) + ": cannot read " + excerpt(tok) + " as a vertex or face count");
    }
    ++have;
  }
  // The edge count (if any) and anything else on the counts line is ignored.
  const std::uint64_t nv = counts[0], nf = counts[1];
  if (nv > options.max_elements || nf > options.max_elements)
    fail("too_large", at_line(count_line) + ": the OFF header declares " + std::to_string(nv) +
                          " vertices and " + std::to_string(nf) +
                          " faces, more than the limit of " + std::to_string(options.max_elements));
  // Plausibility before allocating: a vertex takes at least 6 bytes ("0 0 0\n"),
  // a face at least 2 (its count and a newline; a count below 3 is reported
  // as face_too_small when read).
  const std::size_t remaining = bytes.size() - lines.position();
  const double needed = 6.0 * static_cast<double>(nv) + 2.0 * static_cast<double>(nf) - 1.0;
  if (needed > static_cast<double>(remaining))
    fail("too_large", at_line(count_line) + ": the OFF header declares " + std::to_string(nv) +
                          " vertices and " + std::to_string(nf) + " faces, which need at least " +
                          std::to_string(static_cast<std::uint64_t>(needed)) + " bytes, but only " +
                          std::to_string(remaining) +
                          " bytes follow (wrong header or truncated file)");
  mesh.positions.reserve(nv);
  mesh.face_start.reserve(nf + 1);
  mesh.corner_vertex.reserve(3 * nf);

  for (std::uint64_t i = 0; i < nv; ++i) {
    if (!next_content_line(lines, line))
      fail("truncated", "the OFF header declares " + std::to_string(nv) +
                            " vertices but the file ends after " + std::to_string(i));
    rest = line;
    double c[3];
    for (int k = 0; k < 3; ++k) {
      if (!next_token(rest, tok))
        fail("parse_error", at_line(lines.line_number()) + ": vertex " + std::to_string(i) +
                                " needs 3 coordinates, found " + excerpt(line));
      if (!parse_double(tok, c[k]))
        fail("parse_error", at_line(lines.line_number()) + ": cannot read " + excerpt(tok) +
                                " as a number (vertex " + std::to_string(i) + ")");
    }
    const Vec3 p{c[0], c[1], c[2]};
    if (!is_finite(p))
      fail("non_finite", "vertex " + std::to_string(i) + " at " + at_line(lines.line_number()) +
                             " has a non-finite coordinate: " + excerpt(line));
    mesh.positions.push_back(p);
  }

  for (std::uint64_t f = 0; f < nf; ++f) {
    if (!next_content_line(lines, line))
      fail("truncated", "the OFF header declares " + std::to_string(nf) +
                            " faces but the file ends after " + std::to_string(f));
    const std::size_t line_no = lines.line_number();
    rest = line;
    next_token(rest, tok);
    long long n = 0;
    if (!parse_int(tok, n))
      fail("parse_error", at_line(line_no) + ": cannot read " + excerpt(tok) +
                              " as the vertex count of face " + std::to_string(f));
    if (n < 3)
      fail("face_too_small", "face " + std::to_string(f) + " at " + at_line(line_no) + " has " +
                                 std::to_string(n) + " vertices; a face needs at least 3");
    for (long long k = 0; k < n; ++k) {
      if (!next_token(rest, tok))
        fail("parse_error", at_line(line_no) + ": face " + std::to_string(f) + " declares " +
                                std::to_string(n) + " vertices but lists " + std::to_string(k));
      long long v = 0;
      if (!parse_int(tok, v))
        fail("parse_error", at_line(line_no) + ": cannot read " + excerpt(tok) +
                                " as a vertex index (face " + std::to_string(f) + ")");
      if (v < 0 || static_cast<std::uint64_t>(v) >= nv)
        fail("index_out_of_range", "face " + std::to_string(f) + " at " + at_line(line_no) +
                                       " references vertex " + std::to_string(v) +
                                       ", the file has " + std::to_string(nv) + " vertices");
      mesh.corner_vertex.push_back(static_cast<Index>(v));
    }
    mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
  }
  return result;
}

std::string write_off(const PolyMesh& mesh, const WriteOptions&) {
  std::string out;
  out.reserve(mesh.num_vertices() * 40 + mesh.num_corners() * 8 + 64);
  out += "OFF\n";
  append_number(out, static_cast<std::uint64_t>(mesh.num_vertices()));
  out += ' ';
  append_number(out, static_cast<std::uint64_t>(mesh.num_faces()));
  out += " 0\n";
  for (const Vec3& p : mesh.positions) {
    append_point_line(out, p);
  }
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    append_number(out, mesh.face_size(f));
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      out += ' ';
      append_number(out, mesh.corner_vertex[c]);
    }
    out += '\n';
  }
  return out;
}

}  // namespace qmap::io
