#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>

#include "mesh_builders.h"
#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {
template <class E>
std::string error_code(PolyMesh m) {
  try {
    repair_mesh(m);
  } catch (const E& e) {
    return e.code() + ": " + e.what();
  }
  return "no error";
}
}  // namespace

TEST_CASE("a clean mesh is left alone", "[repair]") {
  PolyMesh m = test::cube();
  const PolyMesh before = m;
  const RepairReport r = repair_mesh(m);
  CHECK(r.total() == 0);
  CHECK(r.reoriented_components == 0);
  CHECK(r.describe().empty());
  CHECK(m.corner_vertex == before.corner_vertex);
  CHECK(m.positions.size() == before.positions.size());
}

TEST_CASE("duplicate vertices are welded", "[repair]") {
  // A triangle soup of the tetrahedron, as STL stores it.
  const PolyMesh t = test::tetrahedron();
  PolyMesh soup;
  for (std::size_t f = 0; f < t.num_faces(); ++f) {
    std::vector<Index> face;
    for (Index i = 0; i < 3; ++i) {
      face.push_back(Index(soup.positions.size()));
      soup.positions.push_back(t.positions[t.face_vertices(f)[i]]);
    }
    soup.add_face(face);
  }
  const RepairReport r = repair_mesh(soup);
  CHECK(r.welded_vertices == 8);
  CHECK(soup.num_vertices() == 4);
  CHECK(r.unreferenced_vertices == 0);
  const TopologyReport topo = analyze_topology(soup);
  CHECK(topo.genus == 0);
  CHECK(topo.closed());
}

TEST_CASE("welding within tolerance", "[repair]") {
  PolyMesh m = test::grid(1);               // vertices 0..3, vertex 3 = (1, 1, 0)
  m.positions.push_back({1 + 1e-9, 1, 0});  // 4: a near-copy of vertex 3
  m.positions.push_back({2, 1, 0});         // 5
  m.positions.push_back({2, 0, 0});         // 6
  m.add_face({1, 6, 5, 4});
  RepairOptions exact;
  exact.weld_tolerance = 0;
  PolyMesh copy = m;
  CHECK(repair_mesh(copy, exact).welded_vertices == 0);
  CHECK(analyze_topology(copy).components == 2);  // the quads touch only at vertex 1
  CHECK(repair_mesh(m).welded_vertices == 1);
  CHECK(analyze_topology(m).components == 1);
  CHECK(m.num_vertices() == 6);
  CHECK(analyze_topology(m).edges == 7);
}

TEST_CASE("degenerate and duplicate faces are dropped and counted", "[repair]") {
  PolyMesh m = test::cube();
  m.add_face({0, 0, 1});        // fewer than 3 distinct vertices
  m.add_face({0, 2, 2, 3, 1});  // a repeated corner: becomes the quad 0 2 3 1 = duplicate
  m.positions.push_back({0, -0.5, -0.5});  // on the edge 0-1
  m.add_face({0, 8, 1});                   // zero area (collinear)
  m.add_face({1, 3, 7, 5});                // duplicate of face 5
  const RepairReport r = repair_mesh(m);
  CHECK(r.repeated_index_faces == 1);
  CHECK(r.repeated_corners == 1);
  CHECK(r.zero_area_faces == 1);
  CHECK(r.duplicate_faces == 2);
  CHECK(r.unreferenced_vertices == 1);
  CHECK(m.num_faces() == 6);
  CHECK(m.num_vertices() == 8);
  CHECK(analyze_topology(m).closed());
}

TEST_CASE("orientation is made consistent, closed components face outward", "[repair]") {
  SECTION("one flipped face") {
    PolyMesh m = test::cube();
    std::swap(m.corner_vertex[1], m.corner_vertex[3]);  // reverse face 0
    const RepairReport r = repair_mesh(m);
    CHECK(r.flipped_faces == 1);
    CHECK(analyze_topology(m).consistently_oriented());
    CHECK(face_vector_area(m, 0).z < 0);  // bottom face points down again
  }
  SECTION("an inside-out cube is turned outward") {
    PolyMesh m = test::cube();
    for (std::size_t f = 0; f < 6; ++f)
      std::swap(m.corner_vertex[m.face_start[f] + 1], m.corner_vertex[m.face_start[f] + 3]);
    const RepairReport r = repair_mesh(m);
    CHECK(r.reoriented_components == 1);
    CHECK(r.flipped_faces == 6);
    CHECK(face_vector_area(m, 1).z > 0);
  }
}

TEST_CASE("non-manifold vertices are split", "[repair]") {
  // Two triangles touching at one vertex (a bow tie).
  PolyMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  m.add_face({0, 1, 2});
  m.add_face({0, 3, 4});
  const RepairReport r = repair_mesh(m);
  CHECK(r.split_vertices == 1);
  CHECK(m.num_vertices() == 6);
  const TopologyReport t = analyze_topology(m);
  CHECK(t.manifold());
  CHECK(t.components == 2);
  CHECK(t.boundary_loops == 2);
}

TEST_CASE("what cannot be repaired is refused with a message", "[repair]") {
  SECTION("non-manifold edge") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
    m.add_face({0, 1, 2});
    m.add_face({1, 0, 3});
    m.add_face({0, 1, 4});
    const std::string e = error_code<TopologyError>(m);
    CHECK_THAT(e, Catch::StartsWith("non_manifold_edge"));
    CHECK_THAT(e, Catch::Contains("1 non-manifold edge"));
    CHECK_THAT(e, Catch::Contains("vertices 0"));
    CHECK_THAT(e, Catch::Contains("has 3 faces"));
  }
  SECTION("Moebius strip") {
    PolyMesh m;
    const int n = 8;
    for (int i = 0; i < n; ++i) {
      const double t = 2 * 3.14159265358979 * i / n;
      const Vec3 c{std::cos(t), std::sin(t), 0};
      const Vec3 w =
          Vec3{std::cos(t / 2) * std::cos(t), std::cos(t / 2) * std::sin(t), std::sin(t / 2)} * 0.3;
      m.positions.push_back(c - w);  // 2i
      m.positions.push_back(c + w);  // 2i + 1
    }
    for (int i = 0; i < n - 1; ++i)
      m.add_face({Index(2 * i), Index(2 * i + 2), Index(2 * i + 3), Index(2 * i + 1)});
    m.add_face({Index(2 * n - 2), 1, 0, Index(2 * n - 1)});  // the half twist
    CHECK_THAT(error_code<TopologyError>(m), Catch::StartsWith("non_orientable"));
  }
  SECTION("no faces") {
    PolyMesh m;
    m.positions = {{0, 0, 0}};
    CHECK_THAT(error_code<InvalidMeshError>(m), Catch::StartsWith("no_faces"));
  }
  SECTION("all faces degenerate") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
    m.add_face({0, 1, 2});
    CHECK_THAT(error_code<InvalidMeshError>(m), Catch::Contains("all 1 faces are degenerate"));
  }
  SECTION("index out of range") {
    PolyMesh m = test::tetrahedron();
    m.corner_vertex[5] = 99;
    CHECK_THAT(error_code<InvalidMeshError>(m), Catch::StartsWith("index_out_of_range"));
  }
  SECTION("non-finite coordinates") {
    PolyMesh m = test::tetrahedron();
    m.positions[2].y = std::numeric_limits<double>::quiet_NaN();
    CHECK_THAT(error_code<InvalidMeshError>(m), Catch::StartsWith("non_finite"));
  }
}

TEST_CASE("a model far from the origin keeps its small faces", "[repair]") {
  // spot scaled to a millimetre and moved a kilometre out: the faces' areas
  // summed from the coordinates themselves cancelled to noise, and ten of its
  // faces came out as zero-area, leaving nine holes.
  PolyMesh m = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/spot.obj").mesh;
  PolyMesh at_origin = m;
  for (Vec3& p : m.positions) p = p * 1e-3 + Vec3{1000, 1000, 1000};
  const RepairReport near = repair_mesh(at_origin);
  const RepairReport r = repair_mesh(m);
  CHECK(r.zero_area_faces == near.zero_area_faces);
  CHECK(r.zero_area_faces == 0);
  CHECK(m.num_faces() == at_origin.num_faces());
  const TopologyReport t = analyze_topology(m);
  CHECK(t.boundary_loops == 0);
}
