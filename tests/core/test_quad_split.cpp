#include <catch2/catch.hpp>

#include "mesh_builders.h"
#include "qmap/quad_split.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {
void check_same_topology(const PolyMesh& a, const PolyMesh& b) {
  const TopologyReport ta = analyze_topology(a), tb = analyze_topology(b);
  CHECK(ta.genus == tb.genus);
  CHECK(ta.boundary_loops == tb.boundary_loops);
  CHECK(ta.components == tb.components);
  CHECK(ta.euler_characteristic == tb.euler_characteristic);
  CHECK(tb.manifold());
  CHECK(tb.consistently_oriented());
}
}  // namespace

TEST_CASE("split of a cube gives 24 quads", "[split]") {
  const PolyMesh cube = test::cube();
  const PolyMesh m = catmull_clark_split(cube);
  CHECK(m.num_faces() == 24);
  CHECK(m.is_quad_only());
  CHECK(m.num_vertices() == 8 + 12 + 6);
  check_same_topology(cube, m);
  // Positions are linear: edge midpoints and face centroids lie on the cube.
  for (const Vec3& p : m.positions) {
    const double mx = std::max({std::abs(p.x), std::abs(p.y), std::abs(p.z)});
    CHECK(mx == Approx(0.5));
  }
  // Original vertices keep their indices and positions.
  for (std::size_t v = 0; v < cube.num_vertices(); ++v) CHECK(m.positions[v] == cube.positions[v]);
}

TEST_CASE("split of a tetrahedron gives 3F quads", "[split]") {
  const PolyMesh t = test::tetrahedron();
  const PolyMesh m = catmull_clark_split(t);
  CHECK(m.num_faces() == 12);
  CHECK(m.num_vertices() == 4 + 6 + 4);
  CHECK(m.is_quad_only());
  check_same_topology(t, m);
  // The centroid vertices have valence 3 (the face size), midpoints valence 4.
  const VertexValences val = vertex_valences(m);
  for (std::size_t v = 4; v < 10; ++v) CHECK(val.valence[v] == 4);
  for (std::size_t v = 10; v < 14; ++v) CHECK(val.valence[v] == 3);
}

TEST_CASE("split of a quad mesh with a T-junction is conforming", "[split]") {
  const PolyMesh t = test::quad_with_t_junction();
  const PolyMesh m = catmull_clark_split(t);
  CHECK(m.num_faces() == 5 + 4 + 4);
  CHECK(m.is_quad_only());
  check_same_topology(t, m);
  CHECK(analyze_topology(m).boundary_edges == 2 * analyze_topology(t).boundary_edges);
}

TEST_CASE("split keeps holes and orientation", "[split]") {
  const PolyMesh h = test::grid_with_hole();
  const PolyMesh m = catmull_clark_split(h);
  CHECK(m.num_faces() == 32);
  check_same_topology(h, m);
  CHECK(analyze_topology(m).boundary_loops == 2);
  // Every quad of the planar grid still faces +z.
  for (std::size_t f = 0; f < m.num_faces(); ++f) CHECK(face_vector_area(m, f).z > 0);
}

TEST_CASE("split carries texture coordinates across seams", "[split]") {
  PolyMesh m = test::grid(1);  // one quad
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  m.corner_uv = {0, 1, 2, 3};
  const PolyMesh s = catmull_clark_split(m);
  REQUIRE(s.has_uvs());
  REQUIRE(s.corner_uv.size() == s.corner_vertex.size());
  // The uv of every corner equals the xy position (the grid is the unit square).
  for (std::size_t c = 0; c < s.num_corners(); ++c) {
    const Vec3 p = s.positions[s.corner_vertex[c]];
    const Vec2 uv = s.uvs[s.corner_uv[c]];
    CHECK(uv.u == Approx(p.x));
    CHECK(uv.v == Approx(p.y));
  }
}
