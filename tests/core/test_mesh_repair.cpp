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

namespace {
// Two unit cubes side by side along x (offset by `shift`), each with its own
// vertices: the repair's weld joins what coincides.
PolyMesh two_cubes(const Vec3& shift) {
  PolyMesh m = test::cube();
  const PolyMesh c = test::cube();
  for (const Vec3& p : c.positions) m.positions.push_back(p + shift);
  for (std::size_t f = 0; f < c.num_faces(); ++f) {
    std::vector<Index> q(c.face_vertices(f), c.face_vertices(f) + c.face_size(f));
    for (Index& v : q) v += 8;
    m.add_face(q);
  }
  return m;
}
}  // namespace

TEST_CASE("non-manifold edges are cut apart", "[repair]") {
  SECTION("a fin standing on a sheet is detached from it") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
    m.add_face({0, 1, 2});
    m.add_face({1, 0, 3});
    m.add_face({0, 1, 4});  // the fin
    const RepairReport r = repair_mesh(m);
    CHECK(r.cut_edges == 1);
    CHECK(r.bridging_faces == 0);
    CHECK(r.split_vertices == 2);
    const TopologyReport t = analyze_topology(m);
    CHECK(t.manifold());
    CHECK(t.components == 2);
    // The sheet's two triangles still share their edge; the fin has copies.
    const Index* a = m.face_vertices(0);
    const Index* b = m.face_vertices(1);
    const Index* fin = m.face_vertices(2);
    CHECK(a[0] == b[1]);
    CHECK(a[1] == b[0]);
    CHECK(fin[0] != a[0]);
    CHECK(fin[1] != a[1]);
    CHECK(m.positions[fin[0]].x == 0);
    CHECK(m.positions[fin[1]].x == 1);
  }
  SECTION("two cubes touching along an edge come apart closed") {
    PolyMesh m = two_cubes({1, 1, 0});
    const RepairReport r = repair_mesh(m);
    CHECK(r.welded_vertices == 2);
    CHECK(r.cut_edges == 1);
    CHECK(r.bridging_faces == 0);
    const TopologyReport t = analyze_topology(m);
    CHECK(t.manifold());
    REQUIRE(t.components == 2);
    CHECK(t.closed());
    CHECK(t.genus == 0);
    CHECK(m.num_faces() == 12);
  }
  SECTION("a wall inside a box is left over and the box stays closed") {
    // Two cubes sharing a face: the face's second copy is a duplicate, and
    // the one left stands on the box's four middle edges, three faces each.
    PolyMesh m = two_cubes({1, 0, 0});
    const RepairReport r = repair_mesh(m);
    CHECK(r.duplicate_faces == 1);
    CHECK(r.cut_edges == 4);
    const TopologyReport t = analyze_topology(m);
    CHECK(t.manifold());
    REQUIRE(t.components == 2);
    // The box of ten faces is closed; the wall is a loose quad.
    std::size_t closed_faces = 0;
    for (const ComponentTopology& c : t.per_component)
      if (c.boundary_loops == 0) closed_faces += c.faces;
    CHECK(closed_faces == 10);
    CHECK(t.boundary_loops == 1);
  }
}

TEST_CASE("what cannot be repaired is refused with a message", "[repair]") {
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
