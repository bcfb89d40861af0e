#include <catch2/catch.hpp>

#include "mesh_builders.h"
#include "qmap/topology.h"

using namespace qmap;

TEST_CASE("topology of a cube", "[topology]") {
  const TopologyReport t = analyze_topology(test::cube());
  CHECK(t.vertices == 8);
  CHECK(t.edges == 12);
  CHECK(t.faces == 6);
  CHECK(t.faces_by_size.at(4) == 6);
  CHECK(t.components == 1);
  CHECK(t.boundary_loops == 0);
  CHECK(t.euler_characteristic == 2);
  CHECK(t.genus == 0);
  CHECK(t.manifold());
  CHECK(t.consistently_oriented());
  CHECK(t.closed());
}

TEST_CASE("topology of open and multi-component meshes", "[topology]") {
  SECTION("grid is a disk") {
    const TopologyReport t = analyze_topology(test::grid(4));
    CHECK(t.boundary_loops == 1);
    CHECK(t.boundary_edges == 16);
    CHECK(t.euler_characteristic == 1);
    CHECK(t.genus == 0);
  }
  SECTION("grid with a hole is an annulus") {
    const TopologyReport t = analyze_topology(test::grid_with_hole());
    CHECK(t.boundary_loops == 2);
    CHECK(t.euler_characteristic == 0);
    CHECK(t.genus == 0);
  }
  SECTION("two cubes are two components") {
    PolyMesh m = test::cube();
    const PolyMesh b = test::cube();
    const Index off = Index(m.num_vertices());
    for (Vec3 p : b.positions) m.positions.push_back(p + Vec3{3, 0, 0});
    for (std::size_t f = 0; f < b.num_faces(); ++f) {
      const Index* v = b.face_vertices(f);
      m.add_face({v[0] + off, v[1] + off, v[2] + off, v[3] + off});
    }
    m.positions.push_back({9, 9, 9});  // isolated
    const TopologyReport t = analyze_topology(m);
    CHECK(t.components == 2);
    CHECK(t.per_component.size() == 2);
    CHECK(t.per_component[1].euler_characteristic == 2);
    CHECK(t.isolated_vertices == 1);
    CHECK(t.euler_characteristic == 4);
    CHECK(t.genus == 0);
  }
}

TEST_CASE("a torus has genus 1", "[topology]") {
  // 4 x 4 quad torus.
  PolyMesh m;
  const int n = 4;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) m.positions.push_back({double(i), double(j), double(i * j)});
  auto id = [](int i, int j) { return Index(((j + n) % n) * n + (i + n) % n); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  const TopologyReport t = analyze_topology(m);
  CHECK(t.euler_characteristic == 0);
  CHECK(t.genus == 1);
  CHECK(t.boundary_loops == 0);
}

TEST_CASE("non-manifold elements are detected", "[topology]") {
  SECTION("three faces on one edge") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
    m.add_face({0, 1, 2});
    m.add_face({1, 0, 3});
    m.add_face({0, 1, 4});
    CHECK(analyze_topology(m).non_manifold_edges == 1);
  }
  SECTION("two fans at one vertex") {
    PolyMesh m;
    m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
    m.add_face({0, 1, 2});
    m.add_face({0, 3, 4});
    const TopologyReport t = analyze_topology(m);
    CHECK(t.non_manifold_vertices == 1);
    CHECK_FALSE(t.manifold());
  }
}

TEST_CASE("valences", "[topology]") {
  const VertexValences v = vertex_valences(test::grid(2));
  CHECK(v.valence[4] == 4);  // centre
  CHECK_FALSE(v.on_boundary[4]);
  CHECK(v.valence[0] == 2);  // corner
  CHECK(v.valence[1] == 3);  // edge
  CHECK(v.on_boundary[1]);
}
