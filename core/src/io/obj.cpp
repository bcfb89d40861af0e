// Wavefront OBJ: reader (polygons, v/vt/vn, all four face-corner forms,
// negative indices, line continuation) and writer.
#include <string>
#include <vector>

#include "io/formats.h"

namespace qmap::io {

namespace {

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line);
}

// Keywords we read past without a word: grouping, materials, smoothing,
// polylines, points, parameter-space vertices.
bool silently_ignored(std::string_view kw) {
  return kw == "o" || kw == "g" || kw == "s" || kw == "usemtl" || kw == "mtllib" || kw == "l" ||
         kw == "p" || kw == "vp";
}

bool is_word(std::string_view kw) {
  for (char c : kw) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
    if (!ok) return false;
  }
  return true;
}

// The highest 1-based positive index seen, and where: positive indices may
// point forward, so they are checked against the final count at the end.
struct ForwardRef {
  long long index = 0;
  std::size_t face = 0;
  std::size_t line = 0;
  void note(long long i, std::size_t f, std::size_t l) {
    if (i > index) *this = {i, f, l};
  }
};

}  // namespace

ReadResult read_obj(std::string_view bytes, const ReadOptions& options) {
  ReadResult result;
  PolyMesh& mesh = result.mesh;
  std::vector<Vec2> texcoords;
  std::size_t faces_with_uv = 0;
  std::size_t faces_with_some_uv = 0;
  ForwardRef max_v, max_vt;
  std::size_t unknown_lines = 0;
  std::string first_unknown;

  std::vector<Index> fv, ft;
  std::string joined;
  LineCursor lines(bytes);
  std::string_view line;
  while (lines.next(line)) {
    const std::size_t line_no = lines.line_number();

    // A trailing backslash continues the line on the next one.
    std::string_view t = trim(line);
    if (!t.empty() && t.back() == '\\') {
      joined.assign(t.substr(0, t.size() - 1));
      std::string_view more;
      while (lines.next(more)) {
        more = trim(more);
        joined += ' ';
        if (!more.empty() && more.back() == '\\') {
          joined.append(more.substr(0, more.size() - 1));
        } else {
          joined.append(more);
          break;
        }
      }
      line = joined;
    }

    std::string_view rest = line, kw;
    if (!next_token(rest, kw)) continue;
    if (kw.front() == '#') continue;

    if (kw == "v") {
      double c[3];
      for (int i = 0; i < 3; ++i) {
        std::string_view tok;
        if (!next_token(rest, tok) || tok.front() == '#')
          fail("parse_error",
               at_line(line_no) + ": a vertex needs 3 coordinates, found " + excerpt(trim(line)));
        if (!parse_double(tok, c[i]))
          fail("parse_error", at_line(line_no) + ": cannot read " + excerpt(tok) + " as a number");
      }
      const Vec3 p{c[0], c[1], c[2]};
      if (!is_finite(p))
        fail("non_finite", "vertex " + std::to_string(mesh.positions.size()) + " at " +
                               at_line(line_no) +
                               " has a non-finite coordinate: " + excerpt(trim(line)));
      mesh.positions.push_back(p);
      if (mesh.positions.size() > options.max_elements)
        fail("too_large", "the file has more than " + std::to_string(options.max_elements) +
                              " vertices (the limit), at " + at_line(line_no));
    } else if (kw == "vt") {
      double c[2] = {0, 0};
      for (int i = 0; i < 2; ++i) {
        std::string_view tok;
        if (!next_token(rest, tok) || tok.front() == '#') {
          if (i == 0)
            fail("parse_error", at_line(line_no) + ": a texture coordinate needs a value, found " +
                                    excerpt(trim(line)));
          break;
        }
        if (!parse_double(tok, c[i]))
          fail("parse_error", at_line(line_no) + ": cannot read " + excerpt(tok) + " as a number");
      }
      if (!std::isfinite(c[0]) || !std::isfinite(c[1]))
        fail("non_finite", "texture coordinate " + std::to_string(texcoords.size()) + " at " +
                               at_line(line_no) + " is not finite: " + excerpt(trim(line)));
      texcoords.push_back({c[0], c[1]});
      if (texcoords.size() > options.max_elements)
        fail("too_large", "the file has more than " + std::to_string(options.max_elements) +
                              " texture coordinates (the limit), at " + at_line(line_no));
    } else if (kw == "vn") {
      // Normals are recomputed downstream; their values are not needed.
    } else if (kw == "f") {
      const std::size_t face = mesh.num_faces();
      fv.clear();
      ft.clear();
      bool all_uv = true;
      std::string_view tok;
      while (next_token(rest, tok)) {
        if (tok.front() == '#') break;
        // a, a/b, a//c, a/b/c
        std::string_view a = tok, b, c;
        const std::size_t s1 = tok.find('/');
        if (s1 != std::string_view::npos) {
          a = tok.substr(0, s1);
          std::string_view bc = tok.substr(s1 + 1);
          const std::size_t s2 = bc.find('/');
          b = bc.substr(0, s2);
          if (s2 != std::string_view::npos) c = bc.substr(s2 + 1);
        }
        long long ia = 0, ib = 0, ic = 0;
        if (!parse_int(a, ia) || (!b.empty() && !parse_int(b, ib)) ||
            (!c.empty() && !parse_int(c, ic)))
          fail("parse_error", at_line(line_no) + ": cannot read face corner " + excerpt(tok) +
                                  " (expected v, v/vt, v//vn or v/vt/vn)");
        // OBJ indices are 1-based, negative ones count back from the last
        // element read so far; positive ones are checked at the end of the
        // file (they may refer forward).
        auto resolve = [&](long long index, std::size_t count, ForwardRef& forward,
                           const char* what) -> Index {
          if (index > 0) {
            forward.note(index, face, line_no);
            return static_cast<Index>(index - 1);
          }
          if (index == 0)
            fail("index_out_of_range", "face " + std::to_string(face) + " at " + at_line(line_no) +
                                           " references " + what +
                                           " 0; OBJ indices start at 1 (negative ones count "
                                           "back from the last one read)");
          const long long resolved = static_cast<long long>(count) + index;
          if (resolved < 0)
            fail("index_out_of_range", "face " + std::to_string(face) + " at " + at_line(line_no) +
                                           " references " + what + " " + std::to_string(index) +
                                           " (relative), but only " + std::to_string(count) +
                                           " precede it");
          return static_cast<Index>(resolved);
        };
        fv.push_back(resolve(ia, mesh.positions.size(), max_v, "vertex"));
        if (b.empty()) {
          all_uv = false;
        } else {
          ft.push_back(resolve(ib, texcoords.size(), max_vt, "texture coordinate"));
        }
      }
      if (fv.size() < 3)
        fail("face_too_small", "face " + std::to_string(face) + " at " + at_line(line_no) +
                                   " has " + std::to_string(fv.size()) +
                                   " vertex references; a face needs at least 3");
      mesh.corner_vertex.insert(mesh.corner_vertex.end(), fv.begin(), fv.end());
      mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
      if (all_uv) {
        mesh.corner_uv.insert(mesh.corner_uv.end(), ft.begin(), ft.end());
        ++faces_with_uv;
      } else if (!ft.empty()) {
        ++faces_with_some_uv;
      }
      if (mesh.num_faces() > options.max_elements)
        fail("too_large", "the file has more than " + std::to_string(options.max_elements) +
                              " faces (the limit), at " + at_line(line_no));
    } else if (silently_ignored(kw)) {
      // nothing
    } else if (is_word(kw)) {
      if (unknown_lines++ == 0) first_unknown = excerpt(kw) + " at " + at_line(line_no);
    } else {
      fail("parse_error", at_line(line_no) + ": not an OBJ statement: " + excerpt(trim(line)));
    }
  }

  const std::size_t nv = mesh.positions.size();
  if (max_v.index > static_cast<long long>(nv))
    fail("index_out_of_range", "face " + std::to_string(max_v.face) + " at " + at_line(max_v.line) +
                                   " references vertex " + std::to_string(max_v.index) +
                                   ", the file has " + std::to_string(nv) + " vertices");
  // Texture indices only matter if we keep the uvs.
  const std::size_t nf = mesh.num_faces();
  if (nf > 0 && faces_with_uv == nf) {
    if (max_vt.index > static_cast<long long>(texcoords.size()))
      fail("index_out_of_range", "face " + std::to_string(max_vt.face) + " at " +
                                     at_line(max_vt.line) + " references texture coordinate " +
                                     std::to_string(max_vt.index) + ", the file has " +
                                     std::to_string(texcoords.size()));
    mesh.uvs = std::move(texcoords);
  } else {
    if (faces_with_uv > 0 || faces_with_some_uv > 0)
      result.warnings.push_back(
          "only " + std::to_string(faces_with_uv) + " of " + std::to_string(nf) +
          " faces have texture coordinates (vt) on every corner; all texture coordinates were "
          "dropped");
    mesh.corner_uv.clear();
  }
  if (unknown_lines > 0)
    result.warnings.push_back("ignored " + std::to_string(unknown_lines) +
                              " line(s) with unsupported OBJ statements (first: " + first_unknown +
                              ")");
  return result;
}

std::string write_obj(const PolyMesh& mesh, const WriteOptions&) {
  std::string out;
  out.reserve(mesh.num_vertices() * 40 + mesh.uvs.size() * 28 + mesh.num_corners() * 14);
  out += "# qmap\n";
  for (const Vec3& p : mesh.positions) {
    out += "v ";
    append_point_line(out, p);
  }
  const bool uv = mesh.has_uvs();
  if (uv) {
    for (const Vec2& t : mesh.uvs) {
      out += "vt ";
      append_number(out, t.u);
      out += ' ';
      append_number(out, t.v);
      out += '\n';
    }
  }
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    out += 'f';
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      out += ' ';
      append_number(out, static_cast<std::uint64_t>(mesh.corner_vertex[c]) + 1);
      if (uv) {
        out += '/';
        append_number(out, static_cast<std::uint64_t>(mesh.corner_uv[c]) + 1);
      }
    }
    out += '\n';
  }
  return out;
}

}  // namespace qmap::io
