// Mesh readers and writers: detection, per-format features, round trips,
// the test models, Draco quad pairing.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "../../core/src/io/formats.h"  // write_draco_marked, for the mark checks
#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh.h"
#include "qmap/mesh_repair.h"

using namespace qmap;
namespace fs = std::filesystem;

namespace {

const std::string kData = QMAP_TEST_DATA_DIR;

// A directory for this process's files, removed when the tests end.
struct TempDir {
  fs::path path;
  TempDir() : path(fs::temp_directory_path() / ("qmap_test_io_" + std::to_string(::getpid()))) {
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

fs::path temp_dir() {
  static const TempDir dir;
  return dir.path;
}

// A small mixed mesh: 3 quads, 2 triangles, a pentagon; coordinates that are
// not exact in decimal; per-corner uvs with a seam around the pentagon.
PolyMesh mixed_mesh() {
  PolyMesh m;
  m.positions = {{0, 0, 0},        {1, 0, 0.1},         {2, 0, 0},      {0, 1, 1.0 / 3.0},
                 {1, 1, 0},        {2, 1, -123.456e-7}, {0.5, 2, 0},    {1.5, 2.2, 0.1},
                 {3, 0.5, 1e-300}, {3, 2, 0},           {2.5, 2.8, 0.3}};
  std::vector<std::vector<Index>> faces = {{0, 1, 4, 3}, {1, 2, 5, 4}, {3, 4, 7, 6},
                                           {4, 5, 7},    {2, 8, 5},    {5, 8, 9, 10, 7}};
  for (std::size_t f = 0; f < faces.size(); ++f) {
    std::vector<Index> uv;
    for (Index v : faces[f]) {
      const Vec3& p = m.positions[v];
      const double shift = f == 5 ? 0.5 : 0.0;  // the pentagon is its own chart
      uv.push_back(static_cast<Index>(m.uvs.size()));
      m.uvs.push_back({p.x / 3.0 + shift, p.y / 3.0});
    }
    m.add_face(faces[f], uv);
  }
  return m;
}

// A cube of 6 quads; every face is its own uv square, so every edge is a seam.
PolyMesh cube_mesh(bool with_uvs = true) {
  PolyMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                 {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
  if (with_uvs) m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  const std::vector<std::vector<Index>> faces = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                                 {1, 2, 6, 5}, {2, 3, 7, 6}, {3, 0, 4, 7}};
  for (const auto& f : faces)
    m.add_face(f, with_uvs ? std::vector<Index>{0, 1, 2, 3} : std::vector<Index>{});
  return m;
}

// A 3x2 quad grid whose uvs are per vertex (no seam).
PolyMesh grid_mesh() {
  PolyMesh m;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 4; ++i) {
      m.positions.push_back({i * 0.7, j * 1.3, 0.01 * i * j});
      m.uvs.push_back({i / 3.0, j / 2.0});
    }
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 3; ++i) {
      const Index a = static_cast<Index>(j * 4 + i);
      m.add_face({a, a + 1, a + 5, a + 4}, {a, a + 1, a + 5, a + 4});
    }
  return m;
}

double as_float(double d) {
  return static_cast<double>(static_cast<float>(d));
}

Vec2 corner_uv(const PolyMesh& m, std::size_t c) {
  return m.uvs[m.corner_uv[c]];
}

enum class Precision { Exact, Float };

void require_same_mesh(const PolyMesh& a, const PolyMesh& b, Precision prec, bool uvs) {
  REQUIRE(b.num_vertices() == a.num_vertices());
  REQUIRE(b.num_faces() == a.num_faces());
  REQUIRE(b.face_start == a.face_start);
  REQUIRE(b.corner_vertex == a.corner_vertex);
  for (std::size_t v = 0; v < a.num_vertices(); ++v) {
    const Vec3 p = a.positions[v], q = b.positions[v];
    if (prec == Precision::Exact) {
      REQUIRE(q == p);
    } else {
      REQUIRE(q.x == as_float(p.x));
      REQUIRE(q.y == as_float(p.y));
      REQUIRE(q.z == as_float(p.z));
    }
  }
  REQUIRE(b.has_uvs() == uvs);
  if (!uvs) return;
  REQUIRE(b.corner_uv.size() == b.num_corners());
  for (std::size_t c = 0; c < a.num_corners(); ++c) {
    const Vec2 s = corner_uv(a, c), t = corner_uv(b, c);
    if (prec == Precision::Exact) {
      REQUIRE(t == s);
    } else {
      REQUIRE(t.u == as_float(s.u));
      REQUIRE(t.v == as_float(s.v));
    }
  }
}

ReadResult round_trip(const PolyMesh& m, MeshFormat f, const WriteOptions& w = {},
                      const ReadOptions& r = {}) {
  const std::string bytes = write_mesh_bytes(m, f, w);
  REQUIRE(detect_mesh_format(bytes) == f);
  ReadResult res = read_mesh_bytes(bytes, {}, r);
  REQUIRE(res.format == f);
  return res;
}

// STL loses connectivity and order: compare the fan triangles' corner positions.
void require_same_triangles(const PolyMesh& a, const PolyMesh& b) {
  std::vector<Vec3> expected;
  for (std::size_t f = 0; f < a.num_faces(); ++f) {
    const Index* v = a.face_vertices(f);
    for (Index k = 1; k + 1 < a.face_size(f); ++k)
      for (Index c : {v[0], v[k], v[k + 1]}) expected.push_back(a.positions[c]);
  }
  REQUIRE(b.num_faces() * 3 == expected.size());
  for (std::size_t f = 0; f < b.num_faces(); ++f) {
    REQUIRE(b.face_size(f) == 3);
    for (int j = 0; j < 3; ++j) {
      const Vec3 p = expected[3 * f + j], q = b.positions[b.face_vertices(f)[j]];
      REQUIRE(std::abs(q.x - p.x) <= 1e-6 * (1 + std::abs(p.x)));
      REQUIRE(std::abs(q.y - p.y) <= 1e-6 * (1 + std::abs(p.y)));
      REQUIRE(std::abs(q.z - p.z) <= 1e-6 * (1 + std::abs(p.z)));
    }
  }
}

std::size_t distinct_positions(const PolyMesh& m) {
  std::vector<std::array<double, 3>> p;
  for (const Vec3& v : m.positions) p.push_back({as_float(v.x), as_float(v.y), as_float(v.z)});
  std::sort(p.begin(), p.end());
  return static_cast<std::size_t>(std::unique(p.begin(), p.end()) - p.begin());
}

std::size_t count_faces_of_size(const PolyMesh& m, Index n) {
  std::size_t k = 0;
  for (std::size_t f = 0; f < m.num_faces(); ++f) k += m.face_size(f) == n;
  return k;
}

}  // namespace

TEST_CASE("io: format names and extensions", "[io]") {
  CHECK(std::string(format_name(MeshFormat::Obj)) == "obj");
  CHECK(std::string(format_name(MeshFormat::Off)) == "off");
  CHECK(std::string(format_name(MeshFormat::Ply)) == "ply");
  CHECK(std::string(format_name(MeshFormat::Stl)) == "stl");
  CHECK(std::string(format_name(MeshFormat::Draco)) == "drc");
  CHECK(format_from_extension("a/b/model.OBJ") == MeshFormat::Obj);
  CHECK(format_from_extension("x.off") == MeshFormat::Off);
  CHECK(format_from_extension("x.Ply") == MeshFormat::Ply);
  CHECK(format_from_extension("x.stl") == MeshFormat::Stl);
  CHECK(format_from_extension("/tmp/x.drc") == MeshFormat::Draco);
  CHECK(format_from_extension("x.txt") == MeshFormat::Unknown);
  CHECK(format_from_extension("dir.obj/file") == MeshFormat::Unknown);
  CHECK(format_from_extension("noext") == MeshFormat::Unknown);
}

TEST_CASE("io: format detection from content", "[io]") {
  CHECK(detect_mesh_format("DRACO\x02\x02") == MeshFormat::Draco);
  CHECK(detect_mesh_format("ply\nformat ascii 1.0\n") == MeshFormat::Ply);
  CHECK(detect_mesh_format("ply\r\nformat ascii 1.0\r\n") == MeshFormat::Ply);
  CHECK(detect_mesh_format("OFF\n3 1 0\n") == MeshFormat::Off);
  CHECK(detect_mesh_format("# made by hand\n\nCOFF\n3 1 0\n") == MeshFormat::Off);
  CHECK(detect_mesh_format("NOFF 3 1 0\n") == MeshFormat::Off);
  CHECK(detect_mesh_format("solid cube\n  facet normal 0 0 1\n") == MeshFormat::Stl);
  CHECK(detect_mesh_format("solid empty\nendsolid empty\n") == MeshFormat::Stl);
  CHECK(detect_mesh_format("#### header\n# more\nv 1 2 3\nv 1 2 3\nf 1 2 3\n") == MeshFormat::Obj);
  CHECK(detect_mesh_format("mtllib a.mtl\no thing\nv 0 0 0\n") == MeshFormat::Obj);
  CHECK(detect_mesh_format("hello world\n") == MeshFormat::Unknown);
  CHECK(detect_mesh_format("hello world\n", "x.obj") == MeshFormat::Obj);
  CHECK(detect_mesh_format("solid but not stl\nblah\n") == MeshFormat::Unknown);
  // A binary STL is recognized by its size, even with a header saying "solid".
  std::string stl(84 + 50, '\0');
  std::memcpy(stl.data(), "solid binary header", 19);
  stl[80] = 1;
  CHECK(detect_mesh_format(stl) == MeshFormat::Stl);
  CHECK(detect_mesh_format(stl, "x.obj") == MeshFormat::Stl);
  // Content wins over the name.
  CHECK(detect_mesh_format("OFF\n3 1 0\n", "model.obj") == MeshFormat::Off);
}

TEST_CASE("io: OBJ reader: polygons, corner forms, negative indices, ignored lines", "[io]") {
  const std::string obj =
      "# comment\r\n"
      "mtllib x.mtl\r\n"
      "o thing\r\n"
      "g group\r\n"
      "s 1\r\n"
      "usemtl red\r\n"
      "v 0 0 0\r\n"
      "v 1 0 0 1.0\r\n"          // w ignored
      "v 1 1 0 0.5 0.5 0.5\r\n"  // vertex colors ignored
      "v 0 1 0\r\n"
      "v +2 -1e-3 .5\r\n"
      "vt 0 0\r\nvt 1 0\r\nvt 1 1\r\nvt 0 1\r\nvt 0.5\r\n"
      "vn 0 0 1\r\n"
      "f 1/1/1 2/2/1 3/3/1 4/4/1\r\n"   // quad, v/vt/vn
      "f -4/-4 -3/-3 \\\r\n -1/-1\r\n"  // relative, continued line: (2,3,5)
      "l 1 2\r\n"
      "f 1/1 3/3 4/4 # trailing comment\r\n";
  const ReadResult r = read_mesh_bytes(obj);
  REQUIRE(r.format == MeshFormat::Obj);
  const PolyMesh& m = r.mesh;
  REQUIRE(m.num_vertices() == 5);
  REQUIRE(m.num_faces() == 3);
  CHECK(m.face_size(0) == 4);
  CHECK(m.positions[4] == Vec3{2, -1e-3, 0.5});
  CHECK(std::vector<Index>(m.face_vertices(1), m.face_vertices(1) + 3) ==
        std::vector<Index>{1, 2, 4});
  REQUIRE(m.has_uvs());
  CHECK(m.uvs.size() == 5);
  CHECK(m.uvs[4] == Vec2{0.5, 0});
  CHECK(m.corner_uv[4] == 1);
  CHECK(m.corner_uv[6] == 4);
  CHECK(r.warnings.empty());
}

TEST_CASE("io: OBJ reader: v//vn form, repeated indices kept, partial vt dropped", "[io]") {
  SECTION("v//vn") {
    const ReadResult r = read_mesh_bytes("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n");
    CHECK(r.mesh.num_faces() == 1);
    CHECK_FALSE(r.mesh.has_uvs());
  }
  SECTION("repeated index is not a reader error") {
    const ReadResult r = read_mesh_bytes("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 1 2\nf 1 2 3\n");
    REQUIRE(r.mesh.num_faces() == 2);
    CHECK(r.mesh.face_vertices(0)[0] == 0);
    CHECK(r.mesh.face_vertices(0)[1] == 0);
  }
  SECTION("only some faces have vt") {
    const ReadResult r = read_mesh_bytes(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
        "f 1/1 2/2 3/3\nf 2 4 3\n");
    REQUIRE(r.mesh.num_faces() == 2);
    CHECK_FALSE(r.mesh.has_uvs());
    CHECK(r.mesh.uvs.empty());
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].find("texture coordinates") != std::string::npos);
  }
  SECTION("forward references are fine") {
    const ReadResult r = read_mesh_bytes("v 0 0 0\nf 1 2 3\nv 1 0 0\nv 0 1 0\n");
    CHECK(r.mesh.num_faces() == 1);
  }
}

TEST_CASE("io: OFF reader: header variants, comments, face colors", "[io]") {
  SECTION("COFF with vertex and face colors, comments") {
    const ReadResult r = read_mesh_bytes(
        "COFF\n# a comment\n4 2 0\n"
        "0 0 0 255 0 0 255\n1 0 0 0 255 0 255  # trailing\n\n1 1 0 0 0 255 255\n0 1 0 1 1 1 1\n"
        "3 0 1 2 255 0 0\n4 0 2 3 1 0.5 0.5 0.5\n");
    REQUIRE(r.format == MeshFormat::Off);
    CHECK(r.mesh.num_vertices() == 4);
    CHECK(r.mesh.num_faces() == 2);
    CHECK(r.mesh.face_size(1) == 4);
  }
  SECTION("NOFF, counts on the header line, CRLF") {
    const ReadResult r =
        read_mesh_bytes("NOFF 3 1 3\r\n0 0 0 0 0 1\r\n1 0 0 0 0 1\r\n0 1 0 0 0 1\r\n3 0 1 2\r\n");
    CHECK(r.mesh.num_faces() == 1);
    CHECK(r.mesh.positions[1] == Vec3{1, 0, 0});
  }
}

TEST_CASE("io: PLY reader: ascii with unknown elements, lists and s,t uvs", "[io]") {
  const std::string ply =
      "ply\nformat ascii 1.0\ncomment hello\nobj_info x\n"
      "element material 1\nproperty list uchar float values\nproperty int id\n"
      "element vertex 4\nproperty float x\nproperty uchar flags\nproperty double y\n"
      "property list int int junk\nproperty float z\nproperty float s\nproperty float t\n"
      "element face 2\nproperty uchar flags\nproperty list uint short vertex_index\n"
      "element edge 1\nproperty int a\nproperty int b\n"
      "end_header\n"
      "3 0.5 1 2 7\n"
      "0 9 0 2 1 2 0 0 0\n"
      "1 9 0 0 0 1 0\n"
      "1 9 1 1 5 0 1 1\n"
      "0 9 1 0 0 0 1\n"
      "1 3 0 1 2\n"
      "0 3 0 2 3\n"
      "0 1\n";
  const ReadResult r = read_mesh_bytes(ply);
  REQUIRE(r.format == MeshFormat::Ply);
  const PolyMesh& m = r.mesh;
  REQUIRE(m.num_vertices() == 4);
  REQUIRE(m.num_faces() == 2);
  CHECK(m.positions[2] == Vec3{1, 1, 0});
  REQUIRE(m.has_uvs());
  CHECK(corner_uv(m, 1) == Vec2{1, 0});
  CHECK(corner_uv(m, 2) == Vec2{1, 1});
}

namespace {

template <class T>
void put(std::string& s, T v, bool big) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  s.append(b, sizeof(T));
}

std::string binary_ply(bool big) {
  std::string s =
      std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
      " 1.0\n"
      "element vertex 4\nproperty double x\nproperty float y\nproperty short z\n"
      "property list uchar int extra\nproperty float texture_u\nproperty float texture_v\n"
      "element face 2\nproperty list ushort uint vertex_indices\nproperty int8 tag\n"
      "element other 2\nproperty list uint double stuff\n"
      "end_header\n";
  const double xs[4] = {0, 1.5, 1, 0};
  const float ys[4] = {0, 0, 1, 1};
  for (int i = 0; i < 4; ++i) {
    put<double>(s, xs[i], big);
    put<float>(s, ys[i], big);
    put<std::int16_t>(s, static_cast<std::int16_t>(-i), big);
    put<std::uint8_t>(s, static_cast<std::uint8_t>(i), big);
    for (int k = 0; k < i; ++k) put<std::int32_t>(s, 77, big);
    put<float>(s, 0.25f * i, big);
    put<float>(s, 0.5f, big);
  }
  put<std::uint16_t>(s, 3, big);
  for (std::uint32_t v : {0u, 1u, 2u}) put<std::uint32_t>(s, v, big);
  put<std::int8_t>(s, -1, big);
  put<std::uint16_t>(s, 4, big);
  for (std::uint32_t v : {0u, 1u, 2u, 3u}) put<std::uint32_t>(s, v, big);
  put<std::int8_t>(s, 1, big);
  put<std::uint32_t>(s, 2, big);
  put<double>(s, 1.0, big);
  put<double>(s, 2.0, big);
  put<std::uint32_t>(s, 0, big);
  return s;
}

}  // namespace

TEST_CASE("io: PLY reader: binary little and big endian, skipped lists", "[io]") {
  for (bool big : {false, true}) {
    CAPTURE(big);
    const ReadResult r = read_mesh_bytes(binary_ply(big));
    const PolyMesh& m = r.mesh;
    REQUIRE(m.num_vertices() == 4);
    REQUIRE(m.num_faces() == 2);
    CHECK(m.positions[1] == Vec3{1.5, 0, -1});
    CHECK(m.positions[3] == Vec3{0, 1, -3});
    CHECK(m.face_size(1) == 4);
    REQUIRE(m.has_uvs());
    CHECK(corner_uv(m, 5) == Vec2{0.5, 0.5});
    CHECK(r.warnings.empty());
  }
}

TEST_CASE("io: STL reader: ascii and binary, vertices welded", "[io]") {
  const std::string ascii =
      "solid two\n"
      " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n"
      "  endloop\n endfacet\n"
      " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 1 0\n   vertex -0 1 0\n"
      "  endloop\n endfacet\n"
      "endsolid two\n";
  const ReadResult a = read_mesh_bytes(ascii);
  REQUIRE(a.format == MeshFormat::Stl);
  CHECK(a.mesh.num_vertices() == 4);
  CHECK(a.mesh.num_faces() == 2);

  // Binary with a header that starts with "solid".
  std::string bin = "solid but binary";
  bin.resize(80, ' ');
  const auto u32 = [&](std::uint32_t x) { put<std::uint32_t>(bin, x, false); };
  const auto f32 = [&](float x) { put<float>(bin, x, false); };
  u32(2);
  const float t[2][9] = {{0, 0, 0, 1, 0, 0, 1, 1, 0}, {0, 0, 0, 1, 1, 0, 0, 1, 0}};
  for (const auto& tri : t) {
    f32(0), f32(0), f32(1);
    for (float x : tri) f32(x);
    bin.append(2, '\0');
  }
  const ReadResult b = read_mesh_bytes(bin);
  REQUIRE(b.format == MeshFormat::Stl);
  CHECK(b.mesh.num_vertices() == 4);
  CHECK(b.mesh.num_faces() == 2);
  CHECK(b.mesh.face_vertices(1)[0] == 0);
}

TEST_CASE("io: round trip OBJ: exact positions, polygons, per-corner uvs", "[io]") {
  const PolyMesh m = mixed_mesh();
  const ReadResult r = round_trip(m, MeshFormat::Obj);
  require_same_mesh(m, r.mesh, Precision::Exact, true);
  CHECK(r.mesh.uvs.size() == m.uvs.size());
  const std::string text = write_mesh_bytes(m, MeshFormat::Obj);
  CHECK(text.rfind("# qmap\n", 0) == 0);
  CHECK(text.find("f 1/1 2/2 5/3 4/4\n") != std::string::npos);
  PolyMesh plain = m;
  plain.uvs.clear();
  plain.corner_uv.clear();
  CHECK(write_mesh_bytes(plain, MeshFormat::Obj).find("f 1 2 5 4\n") != std::string::npos);
  require_same_mesh(plain, round_trip(plain, MeshFormat::Obj).mesh, Precision::Exact, false);
}

TEST_CASE("io: round trip OFF", "[io]") {
  const PolyMesh m = mixed_mesh();
  const ReadResult r = round_trip(m, MeshFormat::Off);
  PolyMesh expected = m;
  expected.uvs.clear();
  expected.corner_uv.clear();
  require_same_mesh(expected, r.mesh, Precision::Exact, false);
}

TEST_CASE("io: round trip PLY binary and ascii", "[io]") {
  for (bool binary : {true, false}) {
    CAPTURE(binary);
    WriteOptions w;
    w.binary = binary;
    SECTION("per-corner uvs with a seam (texcoord lists)") {
      const PolyMesh m = mixed_mesh();
      const std::string bytes = write_mesh_bytes(m, MeshFormat::Ply, w);
      CHECK(bytes.find(binary ? "binary_little_endian" : "format ascii") != std::string::npos);
      require_same_mesh(m, round_trip(m, MeshFormat::Ply, w).mesh, Precision::Exact, true);
    }
    SECTION("per-vertex uvs (u, v properties)") {
      const PolyMesh m = grid_mesh();
      const std::string bytes = write_mesh_bytes(m, MeshFormat::Ply, w);
      CHECK(bytes.find("property double u") != std::string::npos);
      require_same_mesh(m, round_trip(m, MeshFormat::Ply, w).mesh, Precision::Exact, true);
    }
  }
}

TEST_CASE("io: round trip of a 300-gon (PLY int list counts)", "[io]") {
  PolyMesh m;
  std::vector<Index> face;
  for (int i = 0; i < 300; ++i) {
    const double a = 2 * std::numbers::pi * i / 300;
    m.positions.push_back({std::cos(a), std::sin(a), 0});
    face.push_back(static_cast<Index>(i));
  }
  m.add_face(face);
  for (bool binary : {true, false}) {
    WriteOptions w;
    w.binary = binary;
    CHECK(write_mesh_bytes(m, MeshFormat::Ply, w).find("property list int int vertex_indices") !=
          std::string::npos);
    require_same_mesh(m, round_trip(m, MeshFormat::Ply, w).mesh, Precision::Exact, false);
  }
  require_same_mesh(m, round_trip(m, MeshFormat::Obj).mesh, Precision::Exact, false);
  require_same_mesh(m, round_trip(m, MeshFormat::Off).mesh, Precision::Exact, false);
  CHECK(round_trip(m, MeshFormat::Draco).mesh.num_faces() == 298);
  CHECK(round_trip(m, MeshFormat::Stl).mesh.num_faces() == 298);
}

TEST_CASE("io: round trip STL binary and ascii", "[io]") {
  const PolyMesh m = mixed_mesh();
  for (bool binary : {true, false}) {
    CAPTURE(binary);
    WriteOptions w;
    w.binary = binary;
    const std::string bytes = write_mesh_bytes(m, MeshFormat::Stl, w);
    if (binary)
      CHECK(bytes.size() == 84 + 50 * 11);
    else
      CHECK(bytes.rfind("solid", 0) == 0);
    const ReadResult r = round_trip(m, MeshFormat::Stl, w);
    CHECK(r.mesh.num_vertices() == m.num_vertices());  // welded back
    require_same_triangles(m, r.mesh);
  }
}

TEST_CASE("io: round trip Draco: quads restored, uvs across seams, float positions", "[io]") {
  SECTION("quad cube with a seam on every edge") {
    const PolyMesh m = cube_mesh();
    const ReadResult r = round_trip(m, MeshFormat::Draco);
    require_same_mesh(m, r.mesh, Precision::Float, true);
    CHECK(r.mesh.is_quad_only());
    CHECK(r.warnings.empty());
  }
  SECTION("quad grid, per-vertex uvs") {
    const PolyMesh m = grid_mesh();
    require_same_mesh(m, round_trip(m, MeshFormat::Draco).mesh, Precision::Float, true);
  }
  SECTION("quads without uvs") {
    const PolyMesh m = cube_mesh(false);
    require_same_mesh(m, round_trip(m, MeshFormat::Draco).mesh, Precision::Float, false);
  }
  SECTION("mixed polygons come back as fanned triangles") {
    const PolyMesh m = mixed_mesh();
    const ReadResult r = round_trip(m, MeshFormat::Draco);
    REQUIRE(r.mesh.num_faces() == 3 * 2 + 2 * 1 + 3);  // 3 quads, 2 triangles, a pentagon
    CHECK(r.mesh.num_vertices() == m.num_vertices());
    CHECK(r.mesh.has_uvs());
  }
}

TEST_CASE("io: Draco quad-pair convention seen as plain triangles", "[io]") {
  const PolyMesh m = cube_mesh();
  ReadOptions plain;
  plain.restore_draco_quads = false;
  const ReadResult r = round_trip(m, MeshFormat::Draco, {}, plain);
  const PolyMesh& t = r.mesh;
  REQUIRE(t.num_faces() == 12);
  REQUIRE(t.has_uvs());
  for (std::size_t k = 0; k < m.num_faces(); ++k) {
    const Index* q = m.face_vertices(k);
    const Index* t0 = t.face_vertices(2 * k);
    const Index* t1 = t.face_vertices(2 * k + 1);
    CHECK(std::vector<Index>(t0, t0 + 3) == std::vector<Index>{q[0], q[1], q[2]});
    CHECK(std::vector<Index>(t1, t1 + 3) == std::vector<Index>{q[0], q[2], q[3]});
    // and the uvs follow the same corners
    CHECK(corner_uv(t, t.face_start[2 * k + 1] + 2) == corner_uv(m, m.face_start[k] + 3));
  }
}

TEST_CASE("io: Draco: quantization, unused vertices, broken quad pairs", "[io]") {
  SECTION("quantized positions are close") {
    const PolyMesh m = mixed_mesh();
    WriteOptions w;
    w.draco_position_bits = 14;
    w.draco_uv_bits = 12;
    const ReadResult r = round_trip(m, MeshFormat::Draco, w);
    REQUIRE(r.mesh.num_faces() == 11);
    const double diag = bounding_box(m).diagonal();
    for (std::size_t f = 0; f < r.mesh.num_faces(); ++f)
      for (Index k = 0; k < 3; ++k) CHECK(r.mesh.face_vertices(f)[k] < r.mesh.num_vertices());
    CHECK(std::abs(bounding_box(r.mesh).diagonal() - diag) < 1e-3 * diag);
  }
  SECTION("a vertex no face uses survives") {
    PolyMesh m = cube_mesh();
    m.positions.push_back({5, 5, 5});
    const ReadResult r = round_trip(m, MeshFormat::Draco);
    require_same_mesh(m, r.mesh, Precision::Float, true);
  }
}

TEST_CASE("io: Draco quad mark is checked against the triangles", "[io]") {
  SECTION("odd triangle count") {
    const std::string drc = io::write_draco_marked(mixed_mesh(), {}, true);
    const ReadResult r = read_mesh_bytes(drc);
    CHECK(r.mesh.num_faces() == 11);
    CHECK(count_faces_of_size(r.mesh, 3) == 11);
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].find("qmap_quads") != std::string::npos);
  }
  SECTION("pairs that are not (a,b,c)+(a,c,d)") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
    m.add_face({0, 1, 2});
    m.add_face({1, 3, 2});
    const ReadResult r = read_mesh_bytes(io::write_draco_marked(m, {}, true));
    REQUIRE(r.mesh.num_faces() == 2);
    CHECK(r.mesh.corner_vertex == m.corner_vertex);
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].find("triangles 0 and 1") != std::string::npos);
  }
  SECTION("triangles in the quad pattern but unmarked stay triangles") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    m.add_face({0, 1, 2});
    m.add_face({0, 2, 3});
    const ReadResult r = read_mesh_bytes(write_mesh_bytes(m, MeshFormat::Draco));
    CHECK(r.mesh.num_faces() == 2);
    CHECK(r.warnings.empty());
  }
}

TEST_CASE("io: a UTF-8 byte order mark before a text format is skipped", "[io]") {
  const ReadResult r = read_mesh_bytes("\xEF\xBB\xBFv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  CHECK(r.format == MeshFormat::Obj);
  CHECK(r.mesh.num_faces() == 1);
}

TEST_CASE("io: write_mesh_file: by extension, atomic, errors", "[io]") {
  const PolyMesh m = mixed_mesh();
  for (const char* ext : {".obj", ".off", ".ply", ".stl", ".drc"}) {
    const std::string path = (temp_dir() / (std::string("mixed") + ext)).string();
    write_mesh_file(m, path);
    CHECK(fs::exists(path));
    CHECK_FALSE(fs::exists(path + ".tmp"));
    const ReadResult r = read_mesh_file(path);
    CHECK(r.format == format_from_extension(path));
    CHECK(r.mesh.num_faces() > 0);
    fs::remove(path);
  }
  try {
    write_mesh_file(m, (temp_dir() / "mixed.xyz").string());
    FAIL("no exception");
  } catch (const FormatError& e) {
    CHECK(e.code() == "unknown_format");
  }
  try {
    write_mesh_file(m, (temp_dir() / "no" / "such" / "dir.obj").string());
    FAIL("no exception");
  } catch (const IoError& e) {
    CHECK(e.code() == "write_error");
  }
}

namespace {

struct Model {
  const char* file;
  std::size_t vertices, faces, triangles, quads;
  bool uvs;
};

const Model kModels[] = {
    {"stanford-bunny.obj", 35947, 69451, 69451, 0, false},
    {"fertility.off", 4494, 9000, 9000, 0, false},
    {"3holes.off", 3596, 7200, 7200, 0, false},
    {"fandisk.obj", 6475, 12946, 12946, 0, false},
    {"camelhead.off", 11381, 22704, 22704, 0, false},
    {"cow.obj", 2903, 5804, 5804, 0, false},
    {"spot.obj", 2930, 5856, 5856, 0, true},
    {"horse_quad.obj", 2400, 2398, 0, 2398, false},
    {"suzanne.obj", 507, 500, 32, 468, false},
    {"decimated-knight.off", 502, 1000, 1000, 0, false},
};

}  // namespace

TEST_CASE("io: every test model loads with the documented counts", "[io]") {
  for (const Model& model : kModels) {
    CAPTURE(model.file);
    const ReadResult r = read_mesh_file(kData + "/" + model.file);
    CHECK(r.mesh.num_vertices() == model.vertices);
    CHECK(r.mesh.num_faces() == model.faces);
    CHECK(count_faces_of_size(r.mesh, 3) == model.triangles);
    CHECK(count_faces_of_size(r.mesh, 4) == model.quads);
    CHECK(r.mesh.has_uvs() == model.uvs);
    CHECK(r.warnings.empty());
  }
}

TEST_CASE("io: test models survive our own Draco writer", "[io]") {
  for (const char* file : {"horse_quad.obj", "spot.obj", "suzanne.obj", "decimated-knight.off"}) {
    CAPTURE(file);
    const PolyMesh m = read_mesh_file(kData + "/" + file).mesh;
    const std::string path = (temp_dir() / (fs::path(file).stem().string() + ".drc")).string();
    write_mesh_file(m, path);
    const ReadResult r = read_mesh_file(path);
    REQUIRE(r.format == MeshFormat::Draco);
    if (m.is_quad_only()) {
      require_same_mesh(m, r.mesh, Precision::Float, m.has_uvs());
    } else {
      std::size_t tris = 0;
      for (std::size_t f = 0; f < m.num_faces(); ++f) tris += m.face_size(f) - 2;
      CHECK(r.mesh.num_faces() == tris);
      // Points with the same position merge into one vertex on reading.
      CHECK(r.mesh.num_vertices() == distinct_positions(m));
      CHECK(r.mesh.has_uvs() == m.has_uvs());
      // The quads' diagonals are chosen so that none doubles an edge:
      // suzanne has a quad whose (a, c) diagonal is an edge already, which
      // made a non-manifold edge when read as triangles.
      PolyMesh tri = r.mesh;
      CHECK_NOTHROW(repair_mesh(tri));
    }
    fs::remove(path);
  }
}

TEST_CASE("io: a .drc made by draco_encoder loads", "[io]") {
  if (std::system("command -v draco_encoder > /dev/null 2>&1") != 0) {
    WARN("draco_encoder is not on PATH; skipped");
    return;
  }
  const std::string out = (temp_dir() / "spot_encoder.drc").string();
  const std::string cmd =
      "draco_encoder -i '" + kData + "/spot.obj' -o '" + out + "' > /dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const ReadResult r = read_mesh_file(out);
  CHECK(r.format == MeshFormat::Draco);
  CHECK(r.mesh.num_faces() == 5856);
  CHECK(r.mesh.has_uvs());
  CHECK(r.mesh.num_vertices() <= 2930);  // quantization may merge a few positions
  CHECK(r.mesh.num_vertices() > 2800);
  fs::remove(out);
}
