#include <algorithm>
#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <vector>

#include "mesh_builders.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"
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

namespace {
// The triangle's corners rotated so that the smallest comes first.
std::array<Index, 3> canonical(std::array<Index, 3> t) {
  while (t[0] > t[1] || t[0] > t[2]) t = {t[1], t[2], t[0]};
  return t;
}
}  // namespace

TEST_CASE("a triangle mesh's split is searched as its triangles", "[split]") {
  const PolyMesh t = test::tetrahedron();
  const PolyMesh m = catmull_clark_split(t);
  const std::vector<std::array<Index, 3>> tris = split_surface_triangles(m).triangles;
  // One triangle per input face, with its corners in its order.
  std::vector<std::array<Index, 3>> got, want;
  for (const auto& x : tris) got.push_back(canonical(x));
  for (std::size_t f = 0; f < t.num_faces(); ++f) {
    const Index* v = t.face_vertices(f);
    want.push_back(canonical({v[0], v[1], v[2]}));
  }
  std::sort(got.begin(), got.end());
  std::sort(want.begin(), want.end());
  CHECK(got == want);
}

TEST_CASE("split faces that do not tile a triangle stay as two triangles each", "[split]") {
  SECTION("a quad mesh: no fan of three quads tiles a triangle") {
    // The cube's corners have three quads each, whose far corners are face
    // centres, not a triangle the edge points halve.
    const PolyMesh m = catmull_clark_split(test::cube());
    CHECK(split_surface_triangles(m).triangles.size() == 2 * m.num_faces());
  }
  SECTION("a centre moved off its triangle's plane, or out of it") {
    const PolyMesh t = test::tetrahedron();
    PolyMesh m = catmull_clark_split(t);
    // Face centroids come last, one per face: move the first face's.
    const Index c = Index(t.num_vertices() + 6);
    REQUIRE(m.num_vertices() == c + 4);
    const Vec3 n =
        normalized(cross(t.positions[1] - t.positions[0], t.positions[2] - t.positions[0]));
    SECTION("off the plane") {
      m.positions[c] += n * 1e-6;
      CHECK(split_surface_triangles(m).triangles.size() == 3 + 6);
    }
    SECTION("in the plane, beyond an edge") {
      m.positions[c] = (t.positions[0] + t.positions[1]) * 0.6 - t.positions[2] * 0.2;
      CHECK(split_surface_triangles(m).triangles.size() == 3 + 6);
    }
    SECTION("in the plane, inside: still the same triangle") {
      m.positions[c] = t.positions[0] * 0.5 + t.positions[1] * 0.3 + t.positions[2] * 0.2;
      CHECK(split_surface_triangles(m).triangles.size() == 4);
    }
  }
}

TEST_CASE("the split's triangles are the same surface as its quads", "[split]") {
  // Triangle fans at the poles (merged) and quads between (kept as pairs).
  const PolyMesh m = catmull_clark_split(test::uv_sphere(12, 8));
  const SplitSurface s = split_surface_triangles(m);
  CHECK(s.triangles.size() == 2 * 12 + 2 * 4 * 12 * 6);
  const TriangleBvh coarse(m.positions, s.triangles), fine(m);
  std::uint32_t state = 12345;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return double(state >> 8) / double(1u << 24) * 3.0 - 1.5;
  };
  for (int i = 0; i < 500; ++i) {
    const Vec3 p{next(), next(), next()};
    const ClosestHit a = coarse.closest_point(p), b = fine.closest_point(p);
    REQUIRE(a.found());
    REQUIRE(b.found());
    CHECK(std::sqrt(a.sq_distance) == Approx(std::sqrt(b.sq_distance)).margin(1e-12));
    // The same point of the fine triangulation: the same barycentric
    // combination of the split's vertices.
    const SplitSurface::Fine f = s.fine(a.triangle, a.barycentric);
    Vec3 x;
    for (int k = 0; k < 3; ++k) x += m.positions[f.corners[k]] * f.weights[k];
    CHECK(norm(x - a.point) < 1e-12);
    for (int k = 0; k < 3; ++k) CHECK(f.weights[k] >= -1e-12);
    const auto& t = fine.triangle(b.triangle);
    if (std::abs(a.sq_distance - b.sq_distance) < 1e-15 && norm(a.point - b.point) < 1e-9) {
      // Interior hits of one fine triangle: the same corners.
      const bool interior = std::min({b.barycentric[0], b.barycentric[1], b.barycentric[2]}) > 1e-6;
      if (interior) {
        std::array<Index, 3> fc = f.corners, bc = t;
        std::sort(fc.begin(), fc.end());
        std::sort(bc.begin(), bc.end());
        CHECK(fc == bc);
      }
    }
  }
}
