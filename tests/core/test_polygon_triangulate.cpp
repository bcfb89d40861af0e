// Triangulation of non-convex polygons before the quad split
// (polygon_triangulate.h).
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "qmap/polygon_triangulate.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "surface_checks.h"

using namespace qmap;

namespace {

PolyMesh polygon(const std::vector<Vec3>& corners) {
  PolyMesh m;
  std::vector<Index> face;
  for (const Vec3& p : corners) {
    face.push_back(Index(m.positions.size()));
    m.positions.push_back(p);
  }
  m.add_face(face);
  return m;
}

// Every triangle turns the polygon's way (`up`) with a positive area.
void check_triangles_up(const PolyMesh& m, const Vec3& up = {0, 0, 1}) {
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    REQUIRE(m.face_size(f) == 3);
    CHECK(dot(face_vector_area(m, f), up) > 1e-6);
  }
}

}  // namespace

TEST_CASE("polygon_triangulate: L, U and star shapes become triangles that tile them",
          "[polygon_triangulate]") {
  const std::vector<std::vector<Vec3>> shapes = {
      {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}},
      {{0, 0, 0}, {3, 0, 0}, {3, 2, 0}, {2, 2, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}},
      [] {
        std::vector<Vec3> star;
        for (int k = 0; k < 10; ++k) {
          const double r = k % 2 ? 0.4 : 1.0, a = 2 * M_PI * k / 10;
          star.push_back({r * std::cos(a), r * std::sin(a), 0});
        }
        return star;
      }()};
  for (const auto& corners : shapes) {
    INFO(corners.size() << " corners");
    const PolyMesh m = polygon(corners);
    // Its quad split round the vertex average folds: that is why.
    CHECK(mesh_quality(catmull_clark_split(m)).inverted > 0);
    PolygonTriangulateStats st;
    const PolyMesh t = triangulate_nonconvex_polygons(m, &st);
    CHECK(st.nonconvex_polygons == 1);
    CHECK(st.triangulated == 1);
    CHECK(t.num_faces() == corners.size() - 2);
    CHECK(t.positions == m.positions);  // no new vertex
    check_triangles_up(t);
    test::check_same_topology_and_area(m, t);
    CHECK(mesh_quality(catmull_clark_split(t)).inverted == 0);
  }
}

TEST_CASE("polygon_triangulate: convex polygons and triangles are kept, uvs with them",
          "[polygon_triangulate]") {
  PolyMesh m = polygon({{0, 0, 0}, {1, 0, 0}, {1.5, 0.5, 0}, {1, 1, 0}, {0, 1, 0}});
  // A straight corner (a vertex on an edge) is not reflex.
  const Index a = Index(m.positions.size());
  m.positions.push_back({3, 0, 0});
  m.positions.push_back({4, 0, 0});
  m.positions.push_back({5, 0, 0});
  m.positions.push_back({4, 1, 0});
  m.add_face({a, a + 1, a + 2, a + 3});
  m.uvs = {{0, 0}};
  m.corner_uv.assign(m.num_corners(), 0);
  PolygonTriangulateStats st;
  const PolyMesh t = triangulate_nonconvex_polygons(m, &st);
  CHECK(st.nonconvex_polygons == 0);
  CHECK(t.face_start == m.face_start);
  CHECK(t.corner_vertex == m.corner_vertex);
  CHECK(t.corner_uv == m.corner_uv);
}

TEST_CASE("polygon_triangulate: a polygon that is not simple in its plane is left and counted",
          "[polygon_triangulate]") {
  // A hexagon whose boundary crosses itself (a bow tie with extra corners):
  // no ear clipping cuts it; it stays as it was.
  const PolyMesh m = polygon({{0, 0, 0}, {2, 2, 0}, {3, 2, 0}, {3, 0, 0}, {2, 0, 0}, {0, 2, 0}});
  PolygonTriangulateStats st;
  const PolyMesh t = triangulate_nonconvex_polygons(m, &st);
  CHECK(st.nonconvex_polygons == 1);
  CHECK(st.triangulated == 0);
  CHECK(t.corner_vertex == m.corner_vertex);
}

TEST_CASE("polygon_triangulate: a non-planar polygon is cut along its Newell normal",
          "[polygon_triangulate]") {
  // An L-shaped hexagon lifted into a gentle saddle: reflex seen along its
  // normal, cut into four triangles over its own corners, each facing up.
  const PolyMesh m =
      polygon({{0, 0, 0}, {2, 0, 0.2}, {2, 1, 0}, {1, 1, 0.1}, {1, 2, 0}, {0, 2, -0.2}});
  PolygonTriangulateStats st;
  const PolyMesh t = triangulate_nonconvex_polygons(m, &st);
  CHECK(st.triangulated == 1);
  CHECK(t.num_faces() == 4);
  check_triangles_up(t, face_vector_area(m, 0));
}
