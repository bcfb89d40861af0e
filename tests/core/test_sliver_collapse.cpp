// Collapse of slivers' short edges where the surface stays (sliver_collapse.h).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <set>
#include <tuple>
#include <vector>

#include "mesh_builders.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/sliver_collapse.h"
#include "qmap/topology.h"
#include "surface_checks.h"

using namespace qmap;

namespace {

// Signed volume (closed meshes).
double volume(const PolyMesh& m) {
  double v = 0;
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* q = m.face_vertices(f);
    v += dot(m.positions[q[0]], cross(m.positions[q[1]], m.positions[q[2]])) / 6;
  }
  return v;
}

std::set<std::tuple<double, double, double>> point_set(const PolyMesh& m) {
  std::set<std::tuple<double, double, double>> s;
  for (const Vec3& p : m.positions) s.insert({p.x, p.y, p.z});
  return s;
}

// The same surface both ways: every vertex of each on the other, the same
// area, topology and orientation, and no vertex that was not one before.
void check_same_surface(const PolyMesh& before, const PolyMesh& after) {
  test::check_same_topology_and_area(before, after);
  const auto old_points = point_set(before);
  for (const Vec3& p : after.positions) REQUIRE(old_points.count({p.x, p.y, p.z}) == 1);
  const TriangleBvh on_before(before), on_after(after);
  double worst = 0;
  for (const Vec3& p : before.positions)
    worst = std::max(worst, on_after.closest_point(p).distance());
  for (const Vec3& p : after.positions)
    worst = std::max(worst, on_before.closest_point(p).distance());
  CHECK(worst < 1e-12);
}

}  // namespace

TEST_CASE("collapse_slivers: a thin-scaled subdivided box loses its rim's slivers", "[slivers]") {
  // 10 x 10 x 0.2, each face 10 x 10 cells: the rim's cells are 1 by 0.02,
  // 800 slivers. Their short edges collapse inside the rim's planes (and
  // along its straight edges).
  const PolyMesh plate = test::grid_box(10, 10, 10, 0.2);
  SliverCollapseOptions o;
  o.max_length = 0.3;
  SliverCollapseStats st;
  const PolyMesh r = collapse_slivers(plate, o, &st);
  CHECK(st.thin_faces_before == 800);
  CHECK(st.collapsed_edges > 0);
  // The rim is one row of triangles high (1 by 0.2 each; 80 of them, still
  // thin by the count, but as high as the rim).
  for (const Vec3& p : r.positions) CHECK((p.z == 0.0 || p.z == 0.2));
  CHECK(st.thin_faces_after == 80);
  check_same_surface(plate, r);
  CHECK(volume(r) == Approx(volume(plate)).epsilon(1e-9));
  CHECK(r.num_faces() < plate.num_faces());
  // The box's corners stay (three planes meet there).
  const auto points = point_set(r);
  for (double x : {0.0, 10.0})
    for (double y : {0.0, 10.0})
      for (double z : {0.0, 0.2}) CHECK(points.count({x, y, z}) == 1);
  // The same result every run.
  const PolyMesh again = collapse_slivers(plate, o);
  CHECK(again.corner_vertex == r.corner_vertex);
  CHECK(again.positions == r.positions);
}

TEST_CASE("collapse_slivers: an open strip keeps its boundary and its corners", "[slivers]") {
  // 10 x 0.1 in 20 x 10 cells: 0.5 by 0.01, every triangle a sliver; the
  // boundary's vertices slide only along its straight sides.
  const PolyMesh strip = test::tri_grid(20, 10, 10, 0.1);
  SliverCollapseOptions o;
  o.max_length = 0.3;
  SliverCollapseStats st;
  const PolyMesh r = collapse_slivers(strip, o, &st);
  CHECK(st.thin_faces_before == strip.num_faces());
  CHECK(st.collapsed_edges > 0);
  CHECK(st.thin_faces_after < st.thin_faces_before / 4);
  check_same_surface(strip, r);
  const auto points = point_set(r);
  for (double x : {0.0, 10.0})
    for (double y : {0.0, 0.1}) CHECK(points.count({x, y, 0.0}) == 1);
}

TEST_CASE("collapse_slivers leaves curved slivers, polygons and short-edge bounds alone",
          "[slivers]") {
  // A cone's slivers (the faces round a tip) are not in one plane: kept.
  PolyMesh cone;
  const int n = 64;
  cone.positions.push_back({0, 0, 1});  // tip
  cone.positions.push_back({0, 0, 0});  // base centre
  for (int i = 0; i < n; ++i) {
    const double t = 2 * 3.14159265358979323846 * i / n;
    cone.positions.push_back({0.05 * std::cos(t), 0.05 * std::sin(t), 0});
  }
  for (int i = 0; i < n; ++i) {
    const Index a = Index(2 + i), b = Index(2 + (i + 1) % n);
    cone.add_face({0, a, b});
    cone.add_face({1, b, a});
  }
  SliverCollapseOptions o;
  o.max_length = 0.3;
  SliverCollapseStats st;
  PolyMesh r = collapse_slivers(cone, o, &st);
  CHECK(st.thin_faces_before >= std::size_t(n));
  CHECK(st.collapsed_edges == 0);
  CHECK(r.corner_vertex == cone.corner_vertex);
  CHECK(r.positions == cone.positions);
  // A mesh with a polygon comes back as it was (OpenMesh's triangle mesh
  // holds triangles only).
  // (The strip below with its last cell's two triangles as one quad.)
  const PolyMesh tris = test::tri_grid(20, 10, 10, 0.1);
  PolyMesh mixed;
  mixed.positions = tris.positions;
  for (std::size_t f = 0; f + 2 < tris.num_faces(); ++f) {
    const Index* v = tris.face_vertices(f);
    mixed.add_face({v[0], v[1], v[2]});
  }
  const Index* t0 = tris.face_vertices(tris.num_faces() - 2);
  const Index* t1 = tris.face_vertices(tris.num_faces() - 1);
  mixed.add_face({t0[0], t0[1], t0[2], t1[2]});
  r = collapse_slivers(mixed, o, &st);
  CHECK(st.collapsed_edges == 0);
  CHECK(r.corner_vertex == mixed.corner_vertex);
  // No bound, nothing to collapse.
  o.max_length = 0;
  const PolyMesh strip = test::tri_grid(20, 10, 10, 0.1);
  r = collapse_slivers(strip, o, &st);
  CHECK(st.collapsed_edges == 0);
  CHECK(r.positions == strip.positions);
}
