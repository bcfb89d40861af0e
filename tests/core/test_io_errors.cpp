// Mesh readers on bad input: every error code from a small hand-written file,
// and garbage (random bytes, truncated files, bit-flipped Draco) that must end
// in a qmap::Error, never a crash, a hang or another exception.
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh.h"

using namespace qmap;

namespace {

const std::string kData = QMAP_TEST_DATA_DIR;

struct Outcome {
  bool threw = false;
  std::string code, message;
  bool format_error = false, invalid_mesh = false, io_error = false;
};

Outcome read_error(std::string_view bytes, std::string_view hint = {},
                   const ReadOptions& opt = {}) {
  Outcome o;
  try {
    read_mesh_bytes(bytes, hint, opt);
  } catch (const Error& e) {
    o.threw = true;
    o.code = e.code();
    o.message = e.what();
    o.format_error = dynamic_cast<const FormatError*>(&e) != nullptr;
    o.invalid_mesh = dynamic_cast<const InvalidMeshError*>(&e) != nullptr;
    o.io_error = dynamic_cast<const IoError*>(&e) != nullptr;
  }
  return o;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

PolyMesh small_quad_mesh() {
  PolyMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {2, 0, 0}, {2, 1, 0}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  m.add_face({0, 1, 2, 3}, {0, 1, 2, 3});
  m.add_face({1, 4, 5, 2}, {0, 1, 2, 3});
  return m;
}

std::string vertex_lines(int n) {
  std::string s;
  for (int i = 0; i < n; ++i) s += "0.125 0.250 " + std::to_string(i) + ".5\n";
  return s;
}

}  // namespace

TEST_CASE("io: empty_file", "[io][errors]") {
  for (const char* text : {"", "   \n\t\r\n", "# only\n# comments\n\n"}) {
    CAPTURE(text);
    const Outcome o = read_error(text);
    REQUIRE(o.threw);
    REQUIRE(o.code == "empty_file");
    CHECK(o.invalid_mesh);
  }
  CHECK(read_error("   ", "x.obj").code == "empty_file");
}

TEST_CASE("io: no_faces", "[io][errors]") {
  const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  REQUIRE(o.code == "no_faces");
  CHECK(contains(o.message, "3 vertices"));
  CHECK(read_error("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n").code == "no_faces");
  CHECK(read_error("solid x\nendsolid x\n").code == "no_faces");
}

TEST_CASE("io: unknown_format", "[io][errors]") {
  const Outcome o = read_error("hello, this is not a mesh\n");
  REQUIRE(o.code == "unknown_format");
  CHECK(o.format_error);
  for (const char* name : {"OBJ", "OFF", "PLY", "STL", "Draco"}) CHECK(contains(o.message, name));
  const Outcome b = read_error(std::string("OFF BINARY\n\x03\x00\x00\x00", 15));
  REQUIRE(b.code == "unknown_format");
  CHECK(contains(b.message, "binary OFF"));
  // Binary junk without a name hint.
  CHECK(read_error(std::string("\x01\x02\x03\x04\xff\xfe", 6)).code == "unknown_format");
}

TEST_CASE("io: parse_error names the line and the text", "[io][errors]") {
  SECTION("OBJ bad number") {
    const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 zero\nf 1 2 3\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 3"));
    CHECK(contains(o.message, "'zero'"));
  }
  SECTION("OBJ bad face corner, long text truncated") {
    const std::string junk(200, 'x');
    const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3" + junk + "\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 4"));
    CHECK(o.message.size() < 200);
  }
  SECTION("OBJ missing coordinate") {
    const Outcome o = read_error("v 0 0\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 1"));
  }
  SECTION("OFF bad number") {
    const Outcome o = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1,5 0\n3 0 1 2\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 5"));
  }
  SECTION("PLY ascii bad number and bad header") {
    const Outcome o = read_error(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 oops\n3 0 1 2\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 12"));
    const Outcome h =
        read_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty quux x\nend_header\n");
    REQUIRE(h.code == "parse_error");
    CHECK(contains(h.message, "line 4"));
  }
  SECTION("STL ascii") {
    const Outcome o = read_error(
        "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 x 0\n");
    REQUIRE(o.code == "parse_error");
    CHECK(contains(o.message, "line 6"));
  }
}

TEST_CASE("io: truncated", "[io][errors]") {
  SECTION("OFF vertices") {
    const std::string off = "OFF\n500 1 0\n" + vertex_lines(312);
    const Outcome o = read_error(off);
    REQUIRE(o.code == "truncated");
    CHECK(contains(o.message, "declares 500 vertices but the file ends after 312"));
  }
  SECTION("OFF faces") {
    std::string off = "OFF\n4 20 0\n" + vertex_lines(4);
    for (int i = 0; i < 19; ++i) off += "3 0 1 2\n";
    off += std::string(40, ' ');
    const Outcome o = read_error(off);
    REQUIRE(o.code == "truncated");
    CHECK(contains(o.message, "20 faces"));
    CHECK(contains(o.message, "after 19"));
  }
  SECTION("binary PLY too short") {
    const PolyMesh m = small_quad_mesh();
    const std::string ply = write_mesh_bytes(m, MeshFormat::Ply);
    const Outcome o = read_error(ply.substr(0, ply.size() - 3));
    REQUIRE(o.code == "truncated");
    CHECK(contains(o.message, "face"));
    const std::size_t header = ply.find("end_header\n") + 11;
    const Outcome p = read_error(ply.substr(0, header + 10));
    REQUIRE(p.code == "truncated");
  }
  SECTION("binary STL too short") {
    WriteOptions w;
    const std::string stl = write_mesh_bytes(small_quad_mesh(), MeshFormat::Stl, w);
    const Outcome o = read_error(stl.substr(0, stl.size() - 20), "part.stl");
    REQUIRE(o.code == "truncated");
    CHECK(contains(o.message, "4 triangles"));
    CHECK(read_error(stl.substr(0, 50), "part.stl").code == "truncated");
  }
  SECTION("PLY header without end_header") {
    CHECK(read_error("ply\nformat ascii 1.0\nelement vertex 3\n").code == "truncated");
  }
}

TEST_CASE("io: corrupt_draco", "[io][errors]") {
  const std::string drc = write_mesh_bytes(small_quad_mesh(), MeshFormat::Draco);
  const Outcome o = read_error(drc.substr(0, drc.size() / 2));
  REQUIRE(o.code == "corrupt_draco");
  CHECK(o.invalid_mesh);
  CHECK(o.message.size() > 20);
  CHECK(read_error("DRACO").code == "corrupt_draco");
}

TEST_CASE("io: too_large", "[io][errors]") {
  SECTION("an OFF header claiming 10^12 vertices is refused at once") {
    const auto start = std::chrono::steady_clock::now();
    const Outcome o = read_error("OFF\n1000000000000 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    REQUIRE(o.code == "too_large");
    CHECK(contains(o.message, "1000000000000"));
    CHECK(s < 0.1);
  }
  SECTION("counts within the limit but more than the bytes can hold") {
    const Outcome o = read_error("OFF\n5000000 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    REQUIRE(o.code == "too_large");
    const Outcome p = read_error(
        "ply\nformat ascii 1.0\nelement vertex 90000000\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n");
    REQUIRE(p.code == "too_large");
  }
  SECTION("ReadOptions::max_elements") {
    ReadOptions small;
    small.max_elements = 2;
    CHECK(read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", {}, small).code == "too_large");
    CHECK(read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", {}, small).code == "too_large");
    const std::string ply = write_mesh_bytes(small_quad_mesh(), MeshFormat::Ply);
    CHECK(read_error(ply, {}, small).code == "too_large");
    const std::string stl = write_mesh_bytes(small_quad_mesh(), MeshFormat::Stl);
    CHECK(read_error(stl, {}, small).code == "too_large");
    const std::string drc = write_mesh_bytes(small_quad_mesh(), MeshFormat::Draco);
    CHECK(read_error(drc, {}, small).code == "too_large");
  }
  SECTION("a count beyond 64 bits") {
    CHECK(read_error("OFF\n99999999999999999999999 1 0\n").code == "too_large");
  }
}

TEST_CASE("io: non_finite", "[io][errors]") {
  const Outcome o = read_error("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n");
  REQUIRE(o.code == "non_finite");
  CHECK(contains(o.message, "vertex 1"));
  CHECK(contains(o.message, "line 2"));
  CHECK(read_error("v 0 0 0\nv 1 1e999 0\nv 0 1 0\nf 1 2 3\n").code == "non_finite");
  const Outcome f = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 inf 0\n3 0 1 2\n");
  REQUIRE(f.code == "non_finite");
  CHECK(contains(f.message, "vertex 2"));
  CHECK(contains(f.message, "line 5"));
  CHECK(read_error("solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                   "vertex -inf 1 0\nendloop\nendfacet\nendsolid\n")
            .code == "non_finite");
}

TEST_CASE("io: index_out_of_range", "[io][errors]") {
  SECTION("OBJ index past the end") {
    const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 10\n");
    REQUIRE(o.code == "index_out_of_range");
    CHECK(contains(o.message, "face 1"));
    CHECK(contains(o.message, "line 5"));
    CHECK(contains(o.message, "vertex 10"));
    CHECK(contains(o.message, "3 vertices"));
  }
  SECTION("OBJ index 0 and relative index before the start") {
    const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    REQUIRE(o.code == "index_out_of_range");
    CHECK(contains(o.message, "line 4"));
    CHECK(read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n").code == "index_out_of_range");
  }
  SECTION("OBJ vt index") {
    CHECK(read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/2\n").code ==
          "index_out_of_range");
  }
  SECTION("OFF") {
    const Outcome o = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    REQUIRE(o.code == "index_out_of_range");
    CHECK(contains(o.message, "line 6"));
    CHECK(contains(o.message, "3 vertices"));
  }
  SECTION("PLY") {
    const Outcome o = read_error(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n");
    REQUIRE(o.code == "index_out_of_range");
    CHECK(contains(o.message, "line 13"));
  }
}

TEST_CASE("io: face_too_small", "[io][errors]") {
  const Outcome o = read_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n");
  REQUIRE(o.code == "face_too_small");
  CHECK(contains(o.message, "line 5"));
  const Outcome f = read_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n");
  REQUIRE(f.code == "face_too_small");
  CHECK(contains(f.message, "line 6"));
  CHECK(read_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                   "end_header\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n")
            .code == "face_too_small");
}

TEST_CASE("io: read_mesh_file: io_error names the path", "[io][errors]") {
  const std::string path = "/nonexistent/dir/model.obj";
  try {
    read_mesh_file(path);
    FAIL("no exception");
  } catch (const IoError& e) {
    CHECK(e.code() == "io_error");
    CHECK(contains(e.what(), path));
    CHECK(contains(e.what(), "No such file"));
  }
  try {
    read_mesh_file(kData);  // a directory
    FAIL("no exception");
  } catch (const IoError& e) {
    CHECK(e.code() == "io_error");
    CHECK(contains(e.what(), kData));
  }
}

namespace {

// Runs one garbage input: success or a qmap::Error are fine.
void survive(std::string_view bytes, std::string_view hint, const char* what, std::size_t i) {
  try {
    read_mesh_bytes(bytes, hint);
  } catch (const Error&) {
  } catch (const std::exception& e) {
    FAIL(what << " #" << i << " (hint '" << hint << "', " << bytes.size()
              << " bytes) threw a non-qmap exception: " << e.what());
  }
}

std::vector<std::pair<std::string, std::string>> valid_files() {
  std::vector<std::pair<std::string, std::string>> files;
  for (const char* f :
       {"decimated-knight.off", "suzanne.obj", "spot.obj", "horse_quad.obj", "fertility.off"})
    files.push_back({f, slurp(kData + "/" + f)});
  const PolyMesh m = read_mesh_bytes(files[2].second).mesh;  // spot, with uvs
  const PolyMesh q = read_mesh_bytes(files[3].second).mesh;  // horse, quads
  WriteOptions ascii;
  ascii.binary = false;
  files.push_back({"spot.ply", write_mesh_bytes(m, MeshFormat::Ply)});
  files.push_back({"spot_ascii.ply", write_mesh_bytes(m, MeshFormat::Ply, ascii)});
  files.push_back({"spot.stl", write_mesh_bytes(m, MeshFormat::Stl)});
  files.push_back({"spot_ascii.stl", write_mesh_bytes(m, MeshFormat::Stl, ascii)});
  files.push_back({"spot.drc", write_mesh_bytes(m, MeshFormat::Draco)});
  files.push_back({"horse.drc", write_mesh_bytes(q, MeshFormat::Draco)});
  return files;
}

}  // namespace

TEST_CASE("io: garbage: random bytes", "[io][errors][fuzz]") {
  std::mt19937 rng(12345);
  const char* hints[] = {"", "x.obj", "x.off", "x.ply", "x.stl", "x.drc"};
  const char* prefixes[] = {"",
                            "DRACO",
                            "ply\n",
                            "OFF\n",
                            "solid x\nfacet ",
                            "v ",
                            "ply\nformat binary_little_endian 1.0\nelement vertex 3\n"};
  std::size_t i = 0;
  for (int round = 0; round < 300; ++round, ++i) {
    const std::size_t n = std::uniform_int_distribution<std::size_t>(0, 600)(rng);
    std::string bytes = prefixes[round % 7];
    const bool text = round % 3 == 0;
    for (std::size_t k = 0; k < n; ++k) {
      if (text) {
        static const char alphabet[] = "0123456789 .-e\n/vf#nanifOFFply";
        bytes += alphabet[rng() % (sizeof(alphabet) - 1)];
      } else {
        bytes += static_cast<char>(rng() & 0xff);
      }
    }
    survive(bytes, hints[round % 6], "random input", i);
  }
}

TEST_CASE("io: garbage: truncated prefixes of valid files", "[io][errors][fuzz]") {
  for (const auto& [name, bytes] : valid_files()) {
    CAPTURE(name);
    REQUIRE_NOTHROW(read_mesh_bytes(bytes, name));
    for (int cut = 1; cut <= 20; ++cut) {
      const std::size_t n = bytes.size() * cut / 21;
      survive(std::string_view(bytes).substr(0, n), name, "prefix", n);
      survive(std::string_view(bytes).substr(0, n), "", "prefix (no hint)", n);
    }
    for (std::size_t n : {std::size_t{1}, std::size_t{5}, std::size_t{83}, std::size_t{84},
                          std::size_t{85}, bytes.size() - 1})
      survive(std::string_view(bytes).substr(0, std::min(n, bytes.size())), name, "prefix", n);
  }
}

TEST_CASE("io: garbage: bit-flipped Draco files", "[io][errors][fuzz]") {
  const PolyMesh knight = read_mesh_file(kData + "/decimated-knight.off").mesh;
  WriteOptions quantized;
  quantized.draco_position_bits = 11;
  quantized.draco_uv_bits = 10;
  const std::string files[] = {write_mesh_bytes(small_quad_mesh(), MeshFormat::Draco),
                               write_mesh_bytes(knight, MeshFormat::Draco),
                               write_mesh_bytes(small_quad_mesh(), MeshFormat::Draco, quantized)};
  std::mt19937 rng(777);
  std::size_t i = 0;
  for (const std::string& drc : files) {
    for (int round = 0; round < 400; ++round, ++i) {
      std::string bytes = drc;
      const int flips = 1 + static_cast<int>(rng() % 4);
      for (int k = 0; k < flips; ++k) {
        // Favor the header and connectivity at the start, where damage is nastiest.
        const std::size_t limit =
            (round % 2) ? bytes.size() : std::min<std::size_t>(bytes.size(), 64);
        const std::size_t pos = rng() % limit;
        bytes[pos] = static_cast<char>(bytes[pos] ^ (1u << (rng() % 8)));
      }
      survive(bytes, "x.drc", "bit-flipped draco", i);
    }
  }
}
