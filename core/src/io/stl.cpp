// STL, ascii and binary: reader (vertices welded by exact position, since STL
// stores every triangle's corners separately) and writer (polygons fanned into
// triangles, facet normals from the triangle).
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "io/formats.h"

namespace qmap::io {

namespace {

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line);
}

std::uint32_t read_u32_le(const char* p) {
  const auto* b = reinterpret_cast<const unsigned char*>(p);
  return static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
         (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
}

float read_f32_le(const char* p) {
  return std::bit_cast<float>(read_u32_le(p));
}

// Welds corners by exact position (-0 and +0 are the same position).
class Welder {
 public:
  explicit Welder(PolyMesh& mesh) : mesh_(mesh) {}
  void reserve(std::size_t n) { map_.reserve(n); }
  Index add(const Vec3& p) {
    Key k{bits(p.x), bits(p.y), bits(p.z)};
    const auto [it, inserted] = map_.try_emplace(k, static_cast<Index>(mesh_.positions.size()));
    if (inserted) mesh_.positions.push_back(p);
    return it->second;
  }

 private:
  struct Key {
    std::uint64_t x, y, z;
    bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = k.x * 0x9E3779B97F4A7C15ull;
      h ^= (k.y + 0x632BE59BD9B4E019ull + (h << 6) + (h >> 2));
      h ^= (k.z + 0x85EBCA77C2B2AE63ull + (h << 6) + (h >> 2));
      return static_cast<std::size_t>(h ^ (h >> 29));
    }
  };
  static std::uint64_t bits(double d) { return std::bit_cast<std::uint64_t>(d == 0.0 ? 0.0 : d); }

  PolyMesh& mesh_;
  std::unordered_map<Key, Index, KeyHash> map_;
};

ReadResult read_stl_binary(std::string_view bytes, const ReadOptions& options) {
  ReadResult result;
  PolyMesh& mesh = result.mesh;
  if (bytes.size() < 84)
    fail("truncated", "a binary STL needs an 84-byte header, the file has " +
                          std::to_string(bytes.size()) + " bytes");
  const std::uint64_t n = read_u32_le(bytes.data() + 80);
  if (n > options.max_elements)
    fail("too_large", "the binary STL header declares " + std::to_string(n) +
                          " triangles, more than the limit of " +
                          std::to_string(options.max_elements));
  const std::uint64_t needed = 84 + 50 * n;
  if (needed > bytes.size())
    fail("truncated", "the binary STL header declares " + std::to_string(n) +
                          " triangles (84 + 50 x " + std::to_string(n) + " = " +
                          std::to_string(needed) + " bytes) but the file has " +
                          std::to_string(bytes.size()) + " bytes (" +
                          std::to_string((bytes.size() - 84) / 50) + " complete triangles)");
  if (needed < bytes.size())
    result.warnings.push_back("ignored " + std::to_string(bytes.size() - needed) +
                              " bytes after the last STL triangle");
  Welder welder(mesh);
  welder.reserve(n / 2 + 16);
  mesh.positions.reserve(n / 2 + 16);
  mesh.face_start.reserve(n + 1);
  mesh.corner_vertex.reserve(3 * n);
  for (std::uint64_t t = 0; t < n; ++t) {
    const char* rec = bytes.data() + 84 + 50 * t;
    for (int j = 0; j < 3; ++j) {
      const char* p = rec + 12 + 12 * j;
      const Vec3 v{read_f32_le(p), read_f32_le(p + 4), read_f32_le(p + 8)};
      if (!is_finite(v))
        fail("non_finite", "triangle " + std::to_string(t) + " corner " + std::to_string(j) +
                               " (byte offset " + std::to_string(p - bytes.data()) +
                               ") has a non-finite coordinate");
      mesh.corner_vertex.push_back(welder.add(v));
    }
    mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
  }
  return result;
}

ReadResult read_stl_ascii(std::string_view bytes, const ReadOptions& options) {
  ReadResult result;
  PolyMesh& mesh = result.mesh;
  Welder welder(mesh);
  TextTokens tokens(bytes);
  std::string_view tok;
  std::vector<Index> face;

  const auto expect = [&](std::string_view word) {
    if (!tokens.next(tok))
      fail("truncated", "the STL file ends inside facet " + std::to_string(mesh.num_faces()) +
                            " (" + at_line(tokens.line()) + "), expected '" + std::string(word) +
                            "'");
    if (!iequals(tok, word))
      fail("parse_error", at_line(tokens.line()) + ": expected '" + std::string(word) +
                              "', found " + excerpt(tok));
  };
  const auto number = [&]() {
    if (!tokens.next(tok))
      fail("truncated", "the STL file ends inside facet " + std::to_string(mesh.num_faces()) +
                            " (" + at_line(tokens.line()) + ")");
    double d;
    if (!parse_double(tok, d))
      fail("parse_error",
           at_line(tokens.line()) + ": cannot read " + excerpt(tok) + " as a number");
    return d;
  };

  while (tokens.next(tok)) {
    if (iequals(tok, "solid") || iequals(tok, "endsolid")) {
      tokens.skip_line();  // the solid's name
      continue;
    }
    if (!iequals(tok, "facet"))
      fail("parse_error",
           at_line(tokens.line()) + ": expected 'facet' or 'endsolid', found " + excerpt(tok));
    expect("normal");
    for (int i = 0; i < 3; ++i) number();  // the normal is recomputed downstream
    expect("outer");
    expect("loop");
    face.clear();
    for (;;) {
      if (!tokens.next(tok))
        fail("truncated", "the STL file ends inside facet " + std::to_string(mesh.num_faces()) +
                              " (" + at_line(tokens.line()) + ")");
      if (iequals(tok, "endloop")) break;
      if (!iequals(tok, "vertex"))
        fail("parse_error",
             at_line(tokens.line()) + ": expected 'vertex' or 'endloop', found " + excerpt(tok));
      const double x = number(), y = number(), z = number();
      const Vec3 p{x, y, z};
      if (!is_finite(p))
        fail("non_finite", "facet " + std::to_string(mesh.num_faces()) + " at " +
                               at_line(tokens.line()) +
                               " has a vertex with a non-finite coordinate");
      face.push_back(welder.add(p));
      if (mesh.positions.size() > options.max_elements)
        fail("too_large", "the file has more than " + std::to_string(options.max_elements) +
                              " vertices (the limit), at " + at_line(tokens.line()));
    }
    if (face.size() < 3)
      fail("face_too_small", "facet " + std::to_string(mesh.num_faces()) + " ending at " +
                                 at_line(tokens.line()) + " has " + std::to_string(face.size()) +
                                 " vertices; a face needs at least 3");
    expect("endfacet");
    mesh.corner_vertex.insert(mesh.corner_vertex.end(), face.begin(), face.end());
    mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
    if (mesh.num_faces() > options.max_elements)
      fail("too_large", "the file has more than " + std::to_string(options.max_elements) +
                            " facets (the limit), at " + at_line(tokens.line()));
  }
  return result;
}

bool starts_as_ascii_solid(std::string_view bytes) {
  std::size_t pos = 0;
  while (pos < bytes.size() && (is_space(bytes[pos]) || bytes[pos] == '\n')) ++pos;
  if (!iequals(bytes.substr(pos, 5), "solid")) return false;
  // Binary headers often start with "solid" too: text has no control bytes.
  const std::size_t n = std::min<std::size_t>(bytes.size(), 512);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(bytes[i]);
    if (c < 0x20 && c != '\n' && c != '\r' && c != '\t') return false;
    if (c >= 0x7f) return false;
  }
  return true;
}

}  // namespace

bool is_binary_stl_size(std::string_view bytes) {
  if (bytes.size() < 84) return false;
  const std::uint64_t n = read_u32_le(bytes.data() + 80);
  return 84 + 50 * n == bytes.size();
}

ReadResult read_stl(std::string_view bytes, const ReadOptions& options) {
  if (!is_binary_stl_size(bytes) && starts_as_ascii_solid(bytes))
    return read_stl_ascii(bytes, options);
  return read_stl_binary(bytes, options);
}

std::string write_stl(const PolyMesh& mesh, const WriteOptions& options) {
  std::size_t triangles = 0;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) triangles += mesh.face_size(f) - 2;
  std::string out;

  const auto each_triangle = [&](auto&& emit) {
    for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
      const Index* v = mesh.face_vertices(f);
      for (Index k = 1; k + 1 < mesh.face_size(f); ++k) {
        const Vec3& a = mesh.positions[v[0]];
        const Vec3& b = mesh.positions[v[k]];
        const Vec3& c = mesh.positions[v[k + 1]];
        emit(normalized(cross(b - a, c - a)), a, b, c);
      }
    }
  };

  if (options.binary) {
    if (triangles > 0xffffffffull)
      throw InvalidMeshError("too_large",
                             "a binary STL holds at most 2^32-1 triangles, the mesh "
                             "has " +
                                 std::to_string(triangles));
    out.reserve(84 + 50 * triangles);
    std::string header = "qmap binary STL";
    header.resize(80, ' ');
    out += header;
    const auto put_u32 = [&](std::uint32_t x) {
      const char b[4] = {static_cast<char>(x & 0xff), static_cast<char>((x >> 8) & 0xff),
                         static_cast<char>((x >> 16) & 0xff), static_cast<char>((x >> 24) & 0xff)};
      out.append(b, 4);
    };
    const auto put_vec = [&](const Vec3& p) {
      put_u32(std::bit_cast<std::uint32_t>(static_cast<float>(p.x)));
      put_u32(std::bit_cast<std::uint32_t>(static_cast<float>(p.y)));
      put_u32(std::bit_cast<std::uint32_t>(static_cast<float>(p.z)));
    };
    put_u32(static_cast<std::uint32_t>(triangles));
    each_triangle([&](const Vec3& n, const Vec3& a, const Vec3& b, const Vec3& c) {
      put_vec(n);
      put_vec(a);
      put_vec(b);
      put_vec(c);
      out.append(2, '\0');
    });
  } else {
    out.reserve(32 + triangles * 260);
    out += "solid qmap\n";
    const auto put_vec = [&](const Vec3& p) { append_point_line(out, p); };
    each_triangle([&](const Vec3& n, const Vec3& a, const Vec3& b, const Vec3& c) {
      out += "facet normal ";
      put_vec(n);
      out += " outer loop\n  vertex ";
      put_vec(a);
      out += "  vertex ";
      put_vec(b);
      out += "  vertex ";
      put_vec(c);
      out += " endloop\nendfacet\n";
    });
    out += "endsolid qmap\n";
  }
  return out;
}

}  // namespace qmap::io
