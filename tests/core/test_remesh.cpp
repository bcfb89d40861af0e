// The whole pipeline (qmap::remesh) on real models: the guarantees that hold
// by construction, and floors under the quality figures so that a change that
// makes them worse shows up. The targets (median scaled Jacobian
// >= 0.95, no inverted quad, Hausdorff/d_B <= 1%, at most 100 extraordinary
// vertices) are not all met yet; README "Benchmark" has the figures.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "mesh_builders.h"
#include "qmap/base_charts.h"
#include "qmap/io/read_mesh.h"
#include "qmap/map_untangle.h"
#include "qmap/mesh_repair.h"
#include "qmap/polygon_triangulate.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/remesh.h"
#include "qmap/surface_distance.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {

// A shipped model as read.
PolyMesh model(const std::string& name) {
  return read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/" + name).mesh;
}

void check_guarantees(const PolyMesh& input, const RemeshResult& r) {
  PolyMesh original = input;
  repair_mesh(original);
  const TopologyReport a = analyze_topology(original), b = analyze_topology(r.remesh);
  CHECK(r.remesh.is_quad_only());
  CHECK(b.manifold());
  CHECK(b.consistently_oriented());
  CHECK(b.genus == a.genus);
  CHECK(b.boundary_loops == a.boundary_loops);
  CHECK(b.components == a.components);
  // Every extraordinary vertex of the remesh is a base-domain vertex.
  CHECK(r.metrics.quality.extraordinary.total() == r.base_extraordinary);
  CHECK(r.uv.flipped_faces == 0);
  CHECK(r.uv.overlapping_faces == 0);
  CHECK(r.uv.charts == r.base_quads);
  CHECK(r.remesh.corner_uv.size() == r.remesh.num_corners());
  // Exact backward projection: every vertex lies on the input surface (its
  // non-convex polygons as triangles: a fan would cover an L's notch).
  const TriangleBvh surface(triangulate_nonconvex_polygons(original));
  double worst = 0;
  for (const Vec3& p : r.remesh.positions)
    worst = std::max(worst, surface.closest_point(p).distance());
  CHECK(worst <= 1e-9 * r.metrics.diagonal);
  // No quad with two corners all but merged: its shortest edge is not under
  // 1/2000 of its longest (camelhead's remesh had edges of 1e-9 of the
  // mean, between grid vertices the relaxation had moved together, before
  // the relaxation counted such quads as degenerate).
  double thinnest = 1;
  for (std::size_t f = 0; f < r.remesh.num_faces(); ++f) {
    const Index* q = r.remesh.face_vertices(f);
    double lo = HUGE_VAL, hi = 0;
    for (int k = 0; k < 4; ++k) {
      const double l = norm(r.remesh.positions[q[(k + 1) % 4]] - r.remesh.positions[q[k]]);
      lo = std::min(lo, l);
      hi = std::max(hi, l);
    }
    thinnest = std::min(thinnest, hi > 0 ? lo / hi : 0.0);
  }
  CHECK(thinnest >= 5e-4);
  // approximate means inverted quads are left, and a warning says so.
  CHECK(r.approximate == (r.metrics.quality.inverted > 0));
}

// A model's floor under its median scaled Jacobian: current figures less
// a margin, a regression guard.
struct Floor {
  const char* file;
  double sj_median;
};

}  // namespace

TEST_CASE("remesh: a cube with its edges as features becomes a grid on its faces", "[remesh]") {
  const PolyMesh cube = test::cube(1.0);
  RemeshOptions o;
  o.target_vertices = 600;
  o.feature_angle = 40;
  const RemeshResult r = remesh(cube, o);
  check_guarantees(cube, r);
  // The base domain is the cube, its corners the 8 extraordinary vertices;
  // grid vertices on its edges slide along them, so the remesh is the cube.
  CHECK(r.base_quads == 6);
  CHECK(r.base_extraordinary == 8);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(r.metrics.quality.scaled_jacobian.min > 0.99);
  CHECK(r.metrics.hausdorff_over_diag < 1e-6);
  CHECK(r.remesh.num_vertices() > 300);
  CHECK(r.remesh.num_vertices() < 1200);
}

TEST_CASE("remesh: suzanne's big faces are covered inside, not only at their corners", "[remesh]") {
  // The last cover's targets include points inside the input's faces. With
  // the input's vertices alone, a point inside a face of an ear stayed 2.4%
  // of d_B from the remesh (the input-to-remesh side of the Hausdorff
  // distance; 0.94% with them).
  const PolyMesh suzanne = model("suzanne.obj");
  const RemeshResult r = remesh(suzanne, RemeshOptions{});
  check_guarantees(suzanne, r);
  const SurfaceDistance d = surface_distance(suzanne, r.remesh);
  CHECK(d.a_to_b_max / bounding_box(suzanne).diagonal() < 0.015);
}

TEST_CASE("remesh: the cow at default options keeps its ears and horns, with no inverted quad",
          "[remesh]") {
  // Its quads at the head and tail bent over thin flaps were left folded
  // (27 over qmap_bench --sweep's eleven sizes, at least one at each; two
  // here) until mend_folds moved two corners of a folded quad at once.
  // Its ears and horns, thinner than the tolerance, were flattened into the
  // head by the base domain and covered by a few long quads (Hausdorff/d_B
  // 0.032, on the input's side): the remesh is made again at half the
  // tolerance with the first domain's extraordinary count as the goal, which
  // keeps them (RemeshOptions::retry_missed), and says so.
  const PolyMesh cow = model("cow.obj");
  const RemeshResult r = remesh(cow, RemeshOptions{});
  check_guarantees(cow, r);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(!r.approximate);
  CHECK(r.metrics.hausdorff_over_diag <= 0.01);
  CHECK(r.metrics.quality.scaled_jacobian.median >= 0.93);
  REQUIRE_FALSE(r.warnings.empty());
  CHECK(r.warnings.front().find("missed a part of the input") != std::string::npos);
  CHECK(r.warnings.front().find("kept the second") != std::string::npos);
  // Without the retry, the first remesh as it was.
  RemeshOptions once;
  once.retry_missed = 0;
  const RemeshResult first = remesh(cow, once);
  CHECK(first.metrics.hausdorff_over_diag > 0.02);
  CHECK(first.metrics.quality.inverted == 0);
}

TEST_CASE("map_to_base_domain: every node of M mapped once, the relaxation's figures its own",
          "[remesh][map]") {
  // The first half of remesh(), which `qmap map` shows: at about 100 base
  // quads (one of issue 4's sizes) on the knight.
  const PolyMesh knight = model("decimated-knight.off");
  RemeshOptions o;
  o.base_quads = 100;
  const BaseMap m = map_to_base_domain(knight, o);
  const std::size_t nv = m.quads.num_vertices(), nf = m.quads.num_faces();
  // (Splits for the layout's room add nodes after M's own, on M.)
  REQUIRE(m.node_base.size() == nv + nf + m.layout.nodes_added);
  REQUIRE(m.node_position.size() == m.node_base.size());
  REQUIRE(m.tracked.size() == nv + nf);
  if (m.layout.nodes_added == 0) REQUIRE(m.triangles.size() == 4 * nf);
  CHECK(m.simplified.base_quads <= 100);
  for (const BasePoint& p : m.node_base) {
    REQUIRE(p.quad < m.simplified.base_quads);
    REQUIRE((p.u >= 0 && p.u <= 1 && p.v >= 0 && p.v <= 1));
  }
  for (std::size_t v = 0; v < nv; ++v) REQUIRE(m.node_position[v] == m.quads.positions[v]);
  // The counts reported are the map's: a recount gives them, and the
  // relaxation removed folds (it cannot yet remove them all: issue 4).
  const BaseCharts charts(m.simplified.base);
  std::vector<std::array<Index, 3>> own;  // M's sub-triangles over its own nodes
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = m.quads.face_vertices(f);
    for (int k = 0; k < 4; ++k) own.push_back({q[k], q[(k + 1) % 4], Index(nv + f)});
  }
  const MapFlips tracked = count_map_flips(charts, own, m.tracked);
  CHECK(tracked.flipped == m.relaxation.after.flipped);
  CHECK(tracked.unchecked == m.relaxation.after.unchecked);
  CHECK(m.relaxation.after.flipped < m.relaxation.before.flipped);
  // The map kept: the layout's (no fold) or, without a layout, the tracked one.
  const MapFlips now = count_map_flips(charts, m.triangles, m.node_base);
  if (m.layout.bijective) {
    CHECK(now.flipped == 0);
    CHECK(m.flips.flipped == 0);
  } else {
    CHECK(now.flipped == m.flips.flipped);
    CHECK(now.flipped == tracked.flipped);
  }
  // Deterministic.
  const BaseMap again = map_to_base_domain(knight, o);
  bool same = again.node_base.size() == m.node_base.size();
  for (std::size_t i = 0; same && i < m.node_base.size(); ++i)
    same = again.node_base[i].quad == m.node_base[i].quad &&
           again.node_base[i].u == m.node_base[i].u && again.node_base[i].v == m.node_base[i].v;
  CHECK(same);
}

TEST_CASE("map_to_base_domain: the tracked map level by level, without changing it",
          "[remesh][map]") {
  const PolyMesh knight = model("decimated-knight.off");
  RemeshOptions o;
  o.base_quads = 20;
  const BaseMap plain = map_to_base_domain(knight, o, {}, nullptr, /*layout=*/false);
  const BaseMap m = map_to_base_domain(knight, o, {}, nullptr, /*layout=*/false, {}, true);
  CHECK(plain.levels.empty());
  // Waiting for the tracking at each level changes nothing of the map.
  REQUIRE(m.node_base.size() == plain.node_base.size());
  bool same = true;
  for (std::size_t i = 0; same && i < m.node_base.size(); ++i)
    same = m.node_base[i].quad == plain.node_base[i].quad &&
           m.node_base[i].u == plain.node_base[i].u && m.node_base[i].v == plain.node_base[i].v;
  CHECK(same);
  CHECK(m.simplified.base_quads == plain.simplified.base_quads);
  // Each level at most half the quads of the one before (M first), then
  // the base domain, whose folds are the relaxation's "before".
  REQUIRE(m.levels.size() >= 3);
  std::size_t before = m.quads.num_faces();
  for (std::size_t i = 0; i < m.levels.size(); ++i) {
    const MapLevel& l = m.levels[i];
    CHECK(l.quads < before);
    if (i + 1 < m.levels.size()) CHECK(2 * l.quads <= before + 1);
    CHECK(l.flips.flipped + l.flips.unchecked <= m.triangles.size());
    before = l.quads;
  }
  CHECK(m.levels.back().quads == m.simplified.base_quads);
  CHECK(m.levels.back().extraordinary == m.simplified.extraordinary);
  CHECK(m.levels.back().flips.flipped == m.relaxation.before.flipped);
  CHECK(m.levels.back().flips.unchecked == m.relaxation.before.unchecked);
  // Folds come in as the domain gets coarse: the base has more than the
  // first level (the knight: a few at half of M's quads, hundreds at 20).
  CHECK(m.levels.back().flips.flipped > m.levels.front().flips.flipped);
}

TEST_CASE("map_to_base_domain: on a flat grid the tracked map is the identity but near its folds",
          "[remesh][map]") {
  // Tracking keeps every node where it is in space when the surface is
  // flat, so each node's base point is its own position on the base domain
  // (which lies in the same plane). The straight triangles between those
  // images can still fold where a base quad is badly shaped (its four
  // sub-triangles then parameterise it very unevenly), before the
  // relaxation, which moves only the nodes around them.
  // (The tracked map and its relaxation, without the layout: M's vertices,
  // each quad's two halves.)
  const BaseMap m = map_to_base_domain(test::grid(16), {}, {}, nullptr, /*layout=*/false);
  CHECK(m.relaxation.after.flipped < m.relaxation.before.flipped);
  std::size_t identical = 0;
  REQUIRE(m.tracked.size() == m.quads.num_vertices());
  REQUIRE(m.triangles.size() == 2 * m.quads.num_faces());
  for (std::size_t i = 0; i < m.tracked.size(); ++i) {
    const Vec3 x = base_position(m.simplified.base, m.tracked[i]);
    REQUIRE(std::fabs(x.z) < 1e-12);
    REQUIRE((x.x > -1e-9 && x.x < 16 + 1e-9 && x.y > -1e-9 && x.y < 16 + 1e-9));
    identical += norm(x - m.node_position[i]) < 1e-9;
  }
  CHECK(identical >= m.tracked.size() * 9 / 10);
}

TEST_CASE("remesh: a flat rectangle keeps its corners", "[remesh]") {
  // A triangulated 4 x 1 rectangle. Wherever the simplifier puts the base
  // domain's outline, the remesh's boundary runs through the input's four
  // corners (grid vertices pinned there, or base corners moved onto them),
  // so it covers the rectangle exactly.
  PolyMesh rect;
  const int nx = 40, ny = 10;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) rect.positions.push_back({4.0 * i / nx, 1.0 * j / ny, 0});
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const Index a = Index(j * (nx + 1) + i), b = a + 1, c = a + nx + 2, d = a + nx + 1;
      rect.add_face({a, b, c});
      rect.add_face({a, c, d});
    }
  RemeshOptions o;
  o.target_vertices = 2000;
  const RemeshResult r = remesh(rect, o);
  check_guarantees(rect, r);
  for (const Vec3 corner : {Vec3{0, 0, 0}, Vec3{4, 0, 0}, Vec3{4, 1, 0}, Vec3{0, 1, 0}}) {
    double nearest = HUGE_VAL;
    for (const Vec3& p : r.remesh.positions) nearest = std::min(nearest, norm(p - corner));
    CHECK(nearest < 1e-9);
  }
  CHECK(r.metrics.hausdorff_over_diag < 1e-6);
}

TEST_CASE("remesh: a disc that is one polygon coarsens and comes out sound", "[remesh]") {
  // A flat 64-gon: its split is a fan of 64 thin quads round a vertex of
  // valence 64, every boundary vertex of the split a domain corner on a
  // smooth boundary. With corners allowed only at the boundary's corners
  // no operation applied and the fan was the base domain (median scaled
  // Jacobian 0.167, 3 inverted quads); the corners may move along the
  // boundary once nothing else applies, as long as no more are made.
  PolyMesh disc;
  const int n = 64;
  std::vector<Index> ring;
  for (int k = 0; k < n; ++k) {
    disc.positions.push_back({std::cos(2 * M_PI * k / n), std::sin(2 * M_PI * k / n), 0});
    ring.push_back(Index(k));
  }
  disc.add_face(ring);
  RemeshOptions o;
  o.target_vertices = 2000;
  const RemeshResult r = remesh(disc, o);
  check_guarantees(disc, r);
  CHECK(r.base_quads < 16);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.7);
  CHECK_FALSE(r.approximate);
  CHECK(r.metrics.hausdorff_over_diag < 0.01);
}

TEST_CASE("remesh: an L-shaped polygon is cut into triangles, not folded by the split",
          "[remesh]") {
  // One L-shaped hexagon: split round its vertex average, its reflex
  // corner's quad is a dart and the remesh had an inverted quad (marked
  // approximate); cut into triangles first (polygon_triangulate.h) it comes
  // out sound and covers the L exactly.
  PolyMesh ell;
  for (const Vec3& p :
       {Vec3{3, 0, 0}, Vec3{5, 0, 0}, Vec3{5, 1, 0}, Vec3{4, 1, 0}, Vec3{4, 2, 0}, Vec3{3, 2, 0}})
    ell.positions.push_back(p);
  ell.add_face({0, 1, 2, 3, 4, 5});
  RemeshOptions o;
  o.target_vertices = 2000;
  const RemeshResult r = remesh(ell, o);
  check_guarantees(ell, r);
  CHECK(r.polygons.nonconvex_polygons == 1);
  CHECK(r.polygons.triangulated == 1);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK_FALSE(r.approximate);
  CHECK(r.metrics.hausdorff_over_diag < 1e-6);
}

TEST_CASE("remesh: an L-shaped prism's remesh stays on its faces, not over the notch", "[remesh]") {
  // A bracket: the L extruded, its two caps L-shaped hexagons. The remesh's
  // vertices were put on the input read with each cap as a fan from its
  // first corner, which covers the notch: 23 of them landed there, in the
  // cap's plane (Hausdorff/d_B 0.092), and a flat U-shaped plate came out
  // with 144 inverted quads.
  PolyMesh prism;
  const Vec3 ell[6] = {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}};
  for (double z : {0.0, 0.5})
    for (const Vec3& p : ell) prism.positions.push_back({p.x, p.y, z});
  prism.add_face({5, 4, 3, 2, 1, 0});
  prism.add_face({6, 7, 8, 9, 10, 11});
  for (Index i = 0; i < 6; ++i) prism.add_face({i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i});
  RemeshOptions o;
  o.target_vertices = 4000;
  const RemeshResult r = remesh(prism, o);
  check_guarantees(prism, r);
  CHECK(r.polygons.triangulated == 2);
  std::size_t over_notch = 0;
  for (const Vec3& p : r.remesh.positions) over_notch += p.x > 1 + 1e-6 && p.y > 1 + 1e-6;
  CHECK(over_notch == 0);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(r.metrics.hausdorff_over_diag <= 0.01);
}

TEST_CASE("remesh: a plate with small square holes keeps the holes' corners", "[remesh]") {
  // A flat 9 x 9 plate of unit quads cut four a unit, with a 1 x 1 hole in
  // the middle of each 3 x 3 block. Each hole is shorter than 40% of d_B,
  // where corners were not looked for (a scan's small hole has none): the
  // simplifier merged their corners away, the base domain covered the holes
  // and the remesh bent round their corners (Hausdorff/d_B 0.039, 3
  // inverted quads). Their sides run straight between the corners, so they
  // are corners.
  constexpr int n = 4, side = 9 * n;
  PolyMesh plate;
  for (int j = 0; j <= side; ++j)
    for (int i = 0; i <= side; ++i) plate.positions.push_back({double(i) / n, double(j) / n, 0});
  const auto id = [&](int i, int j) { return Index(j * (side + 1) + i); };
  for (int j = 0; j < side; ++j)
    for (int i = 0; i < side; ++i)
      if ((i / n) % 3 != 1 || (j / n) % 3 != 1)
        plate.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  repair_mesh(plate);  // drops the holes' inner vertices
  RemeshOptions o;
  o.target_vertices = 3000;
  const RemeshResult r = remesh(plate, o);
  check_guarantees(plate, r);
  CHECK(r.metrics.remesh_topology.boundary_loops == 10);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(r.metrics.hausdorff_over_diag < 1e-9);
  // Each hole corner is a vertex of the remesh.
  std::size_t corners = 0;
  for (const Vec3& p : r.remesh.positions)
    for (double x : {1.0, 2.0, 4.0, 5.0, 7.0, 8.0})
      for (double y : {1.0, 2.0, 4.0, 5.0, 7.0, 8.0})
        corners += std::fabs(p.x - x) < 1e-9 && std::fabs(p.y - y) < 1e-9;
  CHECK(corners == 36);
}

TEST_CASE("remesh: a UV sphere's 128-valent poles get a coarse base domain", "[remesh]") {
  // Its pole fans were kept (valence above 64 refused; then every collapse
  // next to a split triangle's centre judged on the doublet it leaves): the
  // default remesh stopped at 718 base quads with a median scaled Jacobian
  // of 0.23.
  const PolyMesh sphere = test::uv_sphere(128, 64);
  RemeshOptions o;
  o.target_vertices = 4000;
  const RemeshResult r = remesh(sphere, o);
  check_guarantees(sphere, r);
  CHECK(r.base_quads <= 60);
  CHECK(r.metrics.quality.max_valence <= 6);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.95);
  CHECK(r.metrics.hausdorff_over_diag < 0.01);
}

TEST_CASE("remesh: a CAD-style cylinder (long facets, fan caps) gets a sound grid", "[remesh]") {
  // One row of 64 long facets and two 64-triangle fans: every face thin.
  // Without the refinement of long edges the quad split's slivers stayed in
  // the base domain (its median scaled Jacobian 0.07) and the remesh came
  // out at median 0.11, Hausdorff/d_B 0.034 (default options, measured).
  const PolyMesh cyl = test::cad_cylinder(64, 3.0);
  RemeshOptions o;
  o.target_vertices = 3000;
  const RemeshResult r = remesh(cyl, o);
  check_guarantees(cyl, r);
  CHECK(r.refinement.thin_fraction == Approx(1.0));
  CHECK(r.refinement.split_edges > 0);
  CHECK(r.metrics.quality.inverted <= 5);  // (none here; few and chaotic elsewhere)
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.9);
  CHECK(r.metrics.hausdorff_over_diag < 0.02);
  // A mesh without thin faces is left as it is.
  const PolyMesh sphere = test::uv_sphere(24, 12);
  const RemeshResult s = remesh(sphere, o);
  CHECK(s.refinement.split_edges == 0);
}

TEST_CASE("remesh: a CAD-style thin plate (two triangles a face) gets a sound grid", "[remesh]") {
  // 10 x 10 x 0.2: the rim's eight triangles are thin but hold 4% of the
  // area, so the area alone did not call for the refinement; by count they
  // are two thirds of the faces. Unrefined, the remesh came out at median
  // scaled Jacobian 0.54 with 33 inverted quads and Hausdorff/d_B 0.035 at
  // default options, 0.89 / 5 / 0.070 at these (0.96 / 17 / 0.011 and
  // 0.94 / 3 / 0.020 refined; measured).
  const PolyMesh plate = test::cad_box(10, 10, 0.2);
  RemeshOptions o;
  o.target_vertices = 3000;
  const RemeshResult r = remesh(plate, o);
  check_guarantees(plate, r);
  CHECK(r.refinement.thin_fraction < 0.1);
  CHECK(r.refinement.thin_face_fraction == Approx(8.0 / 12.0));
  CHECK(r.refinement.split_edges > 0);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.9);
  CHECK(r.metrics.hausdorff_over_diag < 0.03);
  // The rim is thinner than the tolerance: quads of the base domain turn
  // round it and leave folded cells, so the remesh is made again at half
  // the tolerance, and the better kept.
  RemeshOptions once = o;
  once.retry_inverted = false;
  const RemeshResult first = remesh(plate, once);
  REQUIRE(first.metrics.quality.inverted > 0);
  REQUIRE_FALSE(r.warnings.empty());
  CHECK(r.warnings.front().find("inverted quads left: made again at 0.05") != std::string::npos);
  CHECK(r.metrics.quality.inverted < first.metrics.quality.inverted);
}

TEST_CASE("remesh: a subdivided box scaled thin (slivers round its rim) gets a sound grid",
          "[remesh]") {
  // 10 x 10 x 0.2, each face 20 x 20 cells: the rim's 3,200 triangles are
  // 0.5 by 0.01, too low for splitting to mend. Their quad split's slivers
  // stayed in the base domain (at these options 9,545 quads after four
  // retries at half the tolerance, the remesh's median scaled Jacobian
  // 0.044); collapsed inside the rim's planes first, they leave a rim one
  // triangle high (612 base quads, no thin-quad retry, 0.937, Hausdorff/d_B
  // 0.020 and 7 inverted quads, measured before the retry on inverted
  // quads, which may now make it again at half the tolerance).
  const PolyMesh plate = test::grid_box(20, 10, 10, 0.2);
  RemeshOptions o;
  o.target_vertices = 3000;
  const RemeshResult r = remesh(plate, o);
  check_guarantees(plate, r);
  CHECK(r.slivers.thin_faces_before == 3200);
  CHECK(r.slivers.collapsed_edges > 0);
  CHECK(r.base_retries == 0);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.9);
  CHECK(r.metrics.hausdorff_over_diag < 0.03);
}

TEST_CASE("remesh: a thin torus is not cut across its hole", "[remesh]") {
  // Tube radius 0.1 on a ring of radius 2: 10% of d_B is wider than the tube,
  // so at the default tolerance the base domain's quads spanned the hole
  // (base median scaled Jacobian 0.33; remesh 0.56 with 29 inverted quads,
  // Hausdorff 0.033 d_B). The domain is made again at half the tolerance
  // while its quads are that thin.
  const PolyMesh torus = test::quad_torus(2.0, 0.1, 120, 12);
  RemeshOptions o;
  double last = 0;
  bool backwards = false;
  const RemeshResult r = remesh(torus, o, [&](std::string_view stage, double f) {
    if (stage != "simplify") return;
    backwards = backwards || f < last;
    last = f;
  });
  CHECK_FALSE(backwards);  // the retries' progress holds, never goes back
  check_guarantees(torus, r);
  CHECK(r.base_retries >= 1);
  CHECK(r.base_tolerance < o.base_tolerance);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.9);
  // (Few, and chaotic: 1 before the relaxation's chord weighting, 5 with it
  // on this mesh; the same torus read from an OBJ at five grid sizes had 4
  // over the five before and none with it.)
  CHECK(r.metrics.quality.inverted <= 6);
  CHECK(r.metrics.hausdorff_over_diag < 0.03);
  bool said = false;
  for (const std::string& w : r.warnings)
    said = said || w.find("simplified again") != std::string::npos;
  CHECK(said);
  // A torus of ordinary proportions is made once, at the tolerance asked for.
  const RemeshResult plain = remesh(test::quad_torus(2.0, 0.5, 48, 16), o);
  CHECK(plain.base_retries == 0);
  CHECK(plain.base_tolerance == o.base_tolerance);
}

TEST_CASE("remesh: a remesh far off the input is made again at half the tolerance", "[remesh]") {
  // (A torus of 3,072 triangles, tube radius 0.5 on a ring of radius 2, read
  // from an OBJ, ended at 0.069 of d_B with 5 inverted quads at the default
  // tolerance and at 0.0013 with none at half of it; the same torus built
  // here in double precision does not end far off, so the bound is lowered
  // to make every remesh "far off".)
  const PolyMesh sphere = test::uv_sphere(32, 16);
  RemeshOptions o;
  o.target_vertices = 1500;
  o.retry_hausdorff = 1e-9;
  std::vector<std::string> stages;
  const RemeshResult r = remesh(sphere, o, [&](std::string_view stage, double) {
    if (stages.empty() || stages.back() != stage) stages.emplace_back(stage);
  });
  check_guarantees(sphere, r);
  REQUIRE_FALSE(r.warnings.empty());
  const std::string& said = r.warnings.front();
  CHECK(said.find("made again at 0.05") != std::string::npos);
  // The kept one is the one the warning names, and it is the better one.
  const bool second = said.find("kept the second") != std::string::npos;
  CHECK((second || said.find("kept the first") != std::string::npos));
  CHECK(r.base_tolerance == Approx(second ? 0.05 : 0.1));
  RemeshOptions plain = o;
  plain.retry_hausdorff = 0;
  plain.retry_inverted = false;
  plain.base_tolerance = second ? 0.1 : 0.05;  // the other one
  const RemeshResult other = remesh(sphere, plain);
  CHECK(other.warnings.size() + 1 == r.warnings.size());  // no retry without the bound
  CHECK((r.metrics.quality.inverted < other.metrics.quality.inverted ||
         (r.metrics.quality.inverted == other.metrics.quality.inverted &&
          r.metrics.hausdorff_over_diag <= other.metrics.hausdorff_over_diag)));
  // The second attempt's stages are reported as such, and "done" once, last.
  CHECK(std::count(stages.begin(), stages.end(), "done") == 1);
  CHECK(stages.back() == "done");
  CHECK(std::find(stages.begin(), stages.end(), "retry: resample") != stages.end());
  // Not with an explicit target.
  RemeshOptions sized = o;
  sized.base_quads = 24;
  const RemeshResult fixed = remesh(sphere, sized);
  CHECK(fixed.base_tolerance == 0);
  for (const std::string& w : fixed.warnings) CHECK(w.find("made again") == std::string::npos);
  RemeshOptions bad;
  bad.retry_hausdorff = -1;
  CHECK_THROWS_AS(validate(bad), OptionError);
}

TEST_CASE("remesh: a model far from the origin is remeshed in place, as near it", "[remesh]") {
  // spot scaled to a tenth of a millimetre 20 km out (a detail of a scan
  // in site coordinates), where coordinates are 3.6e-12 apart and their
  // products cancel to noise. Before the repair summed face areas relative
  // to a corner and Embree got points less the box centre, this remesh had
  // 881 boundary and 526 interior extraordinary vertices (faces dropped as
  // zero-area), median scaled Jacobian 0.42, 132 inverted quads,
  // Hausdorff/d_B 0.13. (Moving the model to the origin for the whole
  // pipeline as well changed nothing measurable, so it is not done.)
  PolyMesh far = model("spot.obj");
  const Vec3 offset{10000, -20000, 5000};
  for (Vec3& p : far.positions) p = p * 1e-4 + offset;
  RemeshOptions o;
  o.target_vertices = 3000;
  const RemeshResult r = remesh(far, o);
  // (check_guarantees but for the distance to the surface: coordinates near
  // 2e4 are 3.6e-12 apart, 2e-8 of this model's diagonal.)
  PolyMesh original = far;
  repair_mesh(original);
  const TopologyReport a = analyze_topology(original), b = analyze_topology(r.remesh);
  CHECK(r.remesh.is_quad_only());
  CHECK(b.manifold());
  CHECK(b.genus == a.genus);
  CHECK(b.boundary_loops == 0);
  CHECK(r.metrics.quality.extraordinary.total() == r.base_extraordinary);
  CHECK(r.base_extraordinary <= 100);
  CHECK(r.uv.flipped_faces == 0);
  const TriangleBvh surface(original);
  double worst = 0;
  for (const Vec3& p : r.remesh.positions)
    worst = std::max(worst, surface.closest_point(p).distance());
  CHECK(worst <= 1e-6 * r.metrics.diagonal);
  CHECK(r.repairs.zero_area_faces == 0);
  CHECK(r.metrics.quality.inverted == 0);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.9);
  CHECK(r.metrics.hausdorff_over_diag < 0.05);
  BoundingBox in = bounding_box(far), out = bounding_box(r.remesh), base = bounding_box(r.base);
  const double slack = 1e-6 * in.diagonal();
  for (const BoundingBox* box : {&out, &base})
    for (int k = 0; k < 3; ++k) {
      CHECK(box->min[k] >= in.min[k] - slack);
      CHECK(box->max[k] <= in.max[k] + slack);
    }
  CHECK(norm(out.center() - in.center()) < 0.05 * in.diagonal());
}

TEST_CASE("remesh: far-off debris does not loosen the tolerance for the main part", "[remesh]") {
  // The Bunny and a speck (a sphere of radius 0.005) one unit away: d_B is
  // 4.5 times the Bunny's diagonal, and at 10% of d_B this remesh kept 12
  // inverted quads, median scaled Jacobian 0.84, Hausdorff 13% of the
  // Bunny's diagonal (checked with the old tolerance). The tolerance is
  // measured against the largest part's diagonal instead.
  PolyMesh m = model("stanford-bunny.obj");
  const double bunny = bounding_box(m).diagonal();
  const PolyMesh speck = test::uv_sphere(8, 4);
  const Index offset = Index(m.num_vertices());
  for (const Vec3& p : speck.positions) m.positions.push_back(p * 0.005 + Vec3{1, 0, 0});
  for (std::size_t f = 0; f < speck.num_faces(); ++f) {
    std::vector<Index> face;
    for (Index k = 0; k < speck.face_size(f); ++k)
      face.push_back(speck.face_vertices(f)[k] + offset);
    m.add_face(face);
  }
  const double whole = bounding_box(m).diagonal();
  REQUIRE(whole > 4 * bunny);
  const RemeshResult r = remesh(m);
  check_guarantees(m, r);
  CHECK(r.base_tolerance == Approx(0.1 * bunny / whole).epsilon(1e-6));
  CHECK(r.metrics.quality.inverted <= 3);
  CHECK(r.metrics.quality.scaled_jacobian.median > 0.95);
  // On the Bunny's scale, as close as the Bunny's own remesh.
  CHECK(r.metrics.hausdorff_over_diag * whole / bunny < 0.1);
}

TEST_CASE("remesh: a real asset with non-manifold edges is cut apart and remeshed", "[remesh]") {
  // beetle.obj: a car body whose fenders and trim stand on it along edges
  // of three faces (refused before the repair cut them apart).
  const PolyMesh input = model("assets/beetle.obj");
  RemeshOptions o;
  o.target_vertices = 4000;
  const RemeshResult r = remesh(input, o);
  CHECK(r.repairs.cut_edges == 47);
  check_guarantees(input, r);
  // A thin shell of long slivers: its base domains come out thin and are
  // made again at smaller tolerances (README "Validation and repair").
  // Floors under this version's figures (median 0.879, Hausdorff/d_B
  // 0.0096, 3,108 base quads).
  CHECK(r.metrics.quality.scaled_jacobian.median >= 0.8);
  CHECK(r.metrics.hausdorff_over_diag <= 0.05);
  // Its retry on an inverted quad came out as near with 10,723 base quads
  // (11,181 vertices): the first attempt is kept unless the second is
  // clearly nearer.
  CHECK(r.remesh.num_vertices() <= 6000);
}

TEST_CASE("remesh: the retry kept is the better of the two attempts", "[remesh]") {
  auto attempt = [](double hausdorff, std::size_t inverted) {
    RemeshResult r;
    r.metrics.hausdorff_over_diag = hausdorff;
    r.metrics.quality.inverted = inverted;
    return r;
  };
  const double far = 0.05;
  // Within the far-off bound beats beyond it, inverted quads or not.
  CHECK(retry_is_better(attempt(0.142, 0), attempt(0.0496, 1), far));
  CHECK_FALSE(retry_is_better(attempt(0.03, 1), attempt(0.07, 0), far));
  // Fewer inverted quads ...
  CHECK(retry_is_better(attempt(0.01, 17), attempt(0.012, 0), far));
  CHECK_FALSE(retry_is_better(attempt(0.01, 0), attempt(0.002, 1), far));
  CHECK_FALSE(retry_is_better(attempt(0.02, 3), attempt(0.015, 6), far));
  // ... unless both have some and one is nearer by half with at most
  // twice as many, and two.
  CHECK(retry_is_better(attempt(0.0374, 3), attempt(0.0083, 6), far));
  CHECK_FALSE(retry_is_better(attempt(0.0374, 3), attempt(0.0083, 9), far));
  CHECK_FALSE(retry_is_better(attempt(0.008, 6), attempt(0.03, 3), far));
  // As many: nearer by a tenth, else the first.
  CHECK(retry_is_better(attempt(0.01, 1), attempt(0.0089, 1), far));
  CHECK_FALSE(retry_is_better(attempt(0.00958, 1), attempt(0.00949, 1), far));
}

TEST_CASE("remesh: a base domain finer than the target says so", "[remesh]") {
  RemeshOptions o;
  o.target_vertices = 100;  // the knight's base domain has hundreds of quads
  const RemeshResult r = remesh(model("decimated-knight.off"), o);
  REQUIRE(r.remesh.num_vertices() > 150);
  bool said = false;
  for (const std::string& w : r.warnings)
    said = said || w.find("for a target of 100") != std::string::npos;
  CHECK(said);
  // Within the target's reach, no such warning.
  o.target_vertices = 10000;
  for (const std::string& w : remesh(model("decimated-knight.off"), o).warnings)
    CHECK(w.find("for a target of") == std::string::npos);
}

TEST_CASE("remesh: every model at default options keeps its guarantees", "[remesh][slow]") {
  // camelhead's base domain keeps a band of thin quads along its long
  // boundary; cells per chord keep its grid from skewing there (its median
  // was 0.59 with one size for every base quad).
  const Floor models[] = {
      {"stanford-bunny.obj", 0.9}, {"fertility.off", 0.9},
      {"3holes.off", 0.9},         {"fandisk.obj", 0.9},
      {"camelhead.off", 0.85},     {"cow.obj", 0.85},
      {"spot.obj", 0.9},           {"horse_quad.obj", 0.85},
      {"suzanne.obj", 0.9},        {"decimated-knight.off", 0.9},
  };
  for (const Floor& m : models) {
    INFO(m.file);
    const PolyMesh input = model(m.file);
    const RemeshResult r = remesh(input);
    check_guarantees(input, r);
    CHECK(r.metrics.quality.scaled_jacobian.median >= m.sj_median);
    CHECK(double(r.metrics.quality.inverted) <= 0.015 * double(r.remesh.num_faces()));
    CHECK(r.metrics.hausdorff_over_diag <= 0.06);
    CHECK(r.remesh.num_vertices() >= 6000);
    CHECK(r.remesh.num_vertices() <= 14000);
  }
}

TEST_CASE("remesh: real assets beyond the shipped models keep their guarantees", "[remesh]") {
  // tests/data/assets (README "Beyond the shipped models"): floors under
  // this version's figures.
  struct Asset {
    Floor floor;
    double hausdorff;  // at most this over d_B
  };
  const Asset models[] = {
      {{"assets/homer.obj", 0.95}, 0.02},        // 0.986, 0.0080
      {{"assets/cheburashka.obj", 0.93}, 0.02},  // 0.970, 0.0093, after a retry
      {{"assets/woody.obj", 0.9}, 0.02},         // 0.940, 0.0052, flat
      {{"assets/rocker-arm.obj", 0.93}, 0.05},   // 0.969, 0.0286: quads span its slot
  };
  for (const Asset& m : models) {
    INFO(m.floor.file);
    const PolyMesh input = model(m.floor.file);
    const RemeshResult r = remesh(input);
    check_guarantees(input, r);
    CHECK(r.metrics.quality.scaled_jacobian.median >= m.floor.sj_median);
    CHECK(r.metrics.quality.inverted == 0);
    CHECK(r.metrics.hausdorff_over_diag <= m.hausdorff);
  }
}
