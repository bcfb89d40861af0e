// Refinement of long edges before the quad split (edge_refine.h).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "mesh_builders.h"
#include "qmap/edge_refine.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/topology.h"
#include "surface_checks.h"

using namespace qmap;

namespace {

double longest_edge(const PolyMesh& m) {
  double l = 0;
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* v = m.face_vertices(f);
    const Index n = m.face_size(f);
    for (Index i = 0; i < n; ++i)
      l = std::max(l, norm(m.positions[v[(i + 1) % n]] - m.positions[v[i]]));
  }
  return l;
}

// Median over the faces of the longest edge squared over the area (a
// right isosceles triangle: 4; a 64th of a unit disc's fan: 20).
double median_slenderness(const PolyMesh& m) {
  std::vector<double> r;
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* v = m.face_vertices(f);
    const Index n = m.face_size(f);
    double l2 = 0;
    for (Index i = 0; i < n; ++i)
      l2 = std::max(l2, sqr_norm(m.positions[v[(i + 1) % n]] - m.positions[v[i]]));
    r.push_back(l2 / norm(face_vector_area(m, f)));
  }
  std::nth_element(r.begin(), r.begin() + long(r.size() / 2), r.end());
  return r[r.size() / 2];
}

void check_same_surface(const PolyMesh& before, const PolyMesh& after) {
  test::check_same_topology_and_area(before, after);
  // The input's vertices stay where they were, the new ones lie on it.
  for (std::size_t v = 0; v < before.num_vertices(); ++v)
    REQUIRE(after.positions[v] == before.positions[v]);
  const TriangleBvh surface(before);
  double worst = 0;
  for (std::size_t v = before.num_vertices(); v < after.num_vertices(); ++v)
    worst = std::max(worst, surface.closest_point(after.positions[v]).distance());
  CHECK(worst < 1e-12);
}

}  // namespace

TEST_CASE("refine_long_edges: a CAD-style cylinder gets no edge longer than the bound",
          "[refine]") {
  const PolyMesh cyl = test::cad_cylinder(64, 3.0);
  const double before = median_slenderness(cyl);
  EdgeRefineOptions o;
  o.max_length = 0.1;
  o.min_thin_fraction = 0.1;
  EdgeRefineStats st;
  const PolyMesh r = refine_long_edges(cyl, o, &st);
  CHECK(st.thin_fraction == Approx(1.0));
  CHECK(st.split_edges > 0);
  CHECK(longest_edge(r) <= 0.1);
  check_same_surface(cyl, r);
  // Longest-edge bisection and flips inside the planes: far less slender
  // triangles (the side's facets 61, the caps' fan triangles 20; what stays
  // slender are the fans' centres, whose 5.6-degree angles no split removes).
  INFO("median slenderness " << before << " -> " << median_slenderness(r));
  CHECK(median_slenderness(r) < before / 2);
  // The same result every run.
  const PolyMesh again = refine_long_edges(cyl, o);
  CHECK(again.corner_vertex == r.corner_vertex);
  CHECK(again.positions == r.positions);
}

TEST_CASE("refine_long_edges: thin faces count by number too, when splitting mends them",
          "[refine]") {
  // A CAD plate, 10 x 10 x 0.2, two triangles a face: the rim's 8 triangles
  // are thin and two thirds of the faces, but 4% of the area.
  const PolyMesh plate = test::cad_box(10, 10, 0.2);
  EdgeRefineOptions o;
  o.max_length = 0.43;
  o.min_thin_fraction = 0.1;
  EdgeRefineStats st;
  const PolyMesh r = refine_long_edges(plate, o, &st);
  CHECK(st.thin_fraction < 0.05);
  CHECK(st.thin_face_fraction == Approx(8.0 / 12.0));
  CHECK(st.split_edges > 0);
  CHECK(longest_edge(r) <= 0.43);
  check_same_surface(plate, r);
  // A rim 0.002 high (under an eighth of the split length): splitting would
  // only make more slivers, so those faces do not count and nothing changes.
  const PolyMesh sheet = test::cad_box(10, 10, 0.002);
  const PolyMesh s = refine_long_edges(sheet, o, &st);
  CHECK(st.thin_face_fraction == 0);
  CHECK(st.split_edges == 0);
  CHECK(s.corner_vertex == sheet.corner_vertex);
}

TEST_CASE("refine_long_edges leaves well-shaped or short-edged meshes alone", "[refine]") {
  // No edge above the bound: the mesh comes back as it was.
  const PolyMesh sphere = test::uv_sphere(16, 8);
  EdgeRefineOptions o;
  o.max_length = 10;
  EdgeRefineStats st;
  PolyMesh r = refine_long_edges(sphere, o, &st);
  CHECK(st.split_edges == 0);
  CHECK(r.corner_vertex == sphere.corner_vertex);
  CHECK(r.positions == sphere.positions);
  // Long edges, but no thin face: left alone under a thin-area threshold,
  // refined without one.
  const PolyMesh grid = test::grid(4);
  o.max_length = 0.3;
  o.min_thin_fraction = 0.1;
  r = refine_long_edges(grid, o, &st);
  CHECK(st.thin_fraction == 0);
  CHECK(st.split_edges == 0);
  CHECK(r.corner_vertex == grid.corner_vertex);
  o.min_thin_fraction = 0;
  r = refine_long_edges(grid, o, &st);
  CHECK(st.triangulated_faces == grid.num_faces());
  CHECK(longest_edge(r) <= 0.3);
  check_same_surface(grid, r);
}

TEST_CASE("refine_long_edges keeps polygons, pillows and mixed meshes manifold", "[refine]") {
  // A long thin quad strip beside short quads: the long quads are cut into
  // triangles around their centres (a fan's diagonal could repeat an edge).
  PolyMesh strip;
  for (int i = 0; i <= 4; ++i) {
    strip.positions.push_back({double(i), 0, 0});
    strip.positions.push_back({double(i), 0.1, 0});
  }
  for (int i = 0; i < 4; ++i) {
    const Index a = Index(2 * i);
    strip.add_face({a, a + 2, a + 3, a + 1});
  }
  EdgeRefineOptions o;
  o.max_length = 0.25;
  EdgeRefineStats st;
  const PolyMesh r = refine_long_edges(strip, o, &st);
  CHECK(st.triangulated_faces == 4);
  CHECK(longest_edge(r) <= 0.25);
  check_same_surface(strip, r);
  // A two-face pillow (the same triangle both ways round) next to a long
  // edge: a split of its edges would give both faces one new edge (this
  // made non-manifold edges on suzanne's eyes before the check).
  PolyMesh pillow;
  pillow.positions = {{0, 0, 0}, {1, 0, 0}, {0, 0.05, 0}};
  pillow.add_face({0, 1, 2});
  pillow.add_face({1, 0, 2});
  o.max_length = 0.2;
  const PolyMesh p = refine_long_edges(pillow, o, &st);
  CHECK(analyze_topology(p).manifold());
  CHECK(analyze_topology(p).non_manifold_edges == 0);
}
