#include <catch2/catch.hpp>
#include <cmath>

#include "mesh_builders.h"
#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/errors.h"
#include "qmap/keyframe_map.h"
#include "qmap/map_untangle.h"
#include "qmap/topology.h"
#include "qmap/uv_atlas.h"

using namespace qmap;

TEST_CASE("sub-triangle coordinates invert each other", "[base_grid]") {
  for (double u = 0; u <= 1.0001; u += 0.125)
    for (double v = 0; v <= 1.0001; v += 0.125) {
      const SubTriangle s = base_subtriangle(u, v);
      CHECK(s.w0 >= -1e-12);
      CHECK(s.w1 >= -1e-12);
      CHECK(s.wc >= -1e-12);
      const Vec2 back = subtriangle_uv(s.k, s.w0, s.w1, s.wc);
      CHECK(back.u == Approx(u).margin(1e-12));
      CHECK(back.v == Approx(v).margin(1e-12));
    }
}

TEST_CASE("R^0 of a cube is conforming, quad-only and keeps the topology", "[base_grid]") {
  const PolyMesh base = test::cube(2.0);
  for (std::size_t n : {1u, 2u, 5u}) {
    const BaseGrid g = refine_base_domain(base, n);
    // V + E (n-1) + F (n-1)^2 vertices, F n^2 quads.
    CHECK(g.mesh.num_vertices() == 8 + 12 * (n - 1) + 6 * (n - 1) * (n - 1));
    CHECK(g.mesh.num_faces() == 6 * n * n);
    const TopologyReport t = analyze_topology(g.mesh);
    CHECK(t.manifold());
    CHECK(t.consistently_oriented());
    CHECK(t.closed());
    CHECK(t.genus == 0);
    CHECK(t.components == 1);
    // Every grid vertex lies on the cube's surface (|max coordinate| = 1).
    for (const Vec3& p : g.mesh.positions)
      CHECK(std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)}) == Approx(1.0));
    // Irregular vertices are exactly the 8 base corners (valence 3).
    const VertexValences val = vertex_valences(g.mesh);
    std::size_t irregular = 0;
    for (std::size_t v = 0; v < val.valence.size(); ++v) irregular += val.valence[v] != 4;
    CHECK(irregular == (n == 1 ? 8u : 8u));
  }
}

TEST_CASE("R^0 of an open grid keeps its boundary", "[base_grid]") {
  const BaseGrid g = refine_base_domain(test::grid(2), 3);
  const TopologyReport t = analyze_topology(g.mesh);
  CHECK(t.boundary_loops == 1);
  CHECK(t.boundary_edges == 4 * 2 * 3);
  CHECK(g.mesh.num_faces() == 4 * 9);
}

namespace {

// Valences of a grid: every vertex but the base vertices regular (4 inside,
// 3 on the boundary), and counts as refine_base_domain promises.
void check_per_chord_grid(const PolyMesh& base, const std::vector<std::size_t>& cells) {
  const BaseChords ch = base_chords(base);
  const BaseGrid g = refine_base_domain(base, cells);
  CHECK(g.mesh.num_vertices() == grid_vertex_count(base, ch, cells));
  std::size_t faces = 0;
  for (std::size_t f = 0; f < base.num_faces(); ++f)
    faces += g.quad_cells[f][0] * g.quad_cells[f][1];
  CHECK(g.mesh.num_faces() == faces);
  const TopologyReport tb = analyze_topology(base), tg = analyze_topology(g.mesh);
  CHECK(tg.manifold());
  CHECK(tg.consistently_oriented());
  CHECK(tg.genus == tb.genus);
  CHECK(tg.boundary_loops == tb.boundary_loops);
  const VertexValences val = vertex_valences(g.mesh);
  for (std::size_t v = base.num_vertices(); v < g.mesh.num_vertices(); ++v)
    CHECK(val.valence[v] == (val.on_boundary[v] ? 3u : 4u));
  // Opposite edges of every base quad have the same number of cells, and
  // each edge the number of its chord.
  for (std::size_t e = 0; e < g.base_edges.size(); ++e)
    CHECK(g.edge_cells[e] == cells[ch.chord[e]]);
  // Cell (i, j) of a quad is the face at cell_face, with the corner
  // coordinates of that cell.
  for (std::size_t f = 0; f < base.num_faces(); ++f) {
    const std::size_t nu = g.quad_cells[f][0], nv = g.quad_cells[f][1];
    const Index face = g.cell_face(Index(f), nu - 1, nv - 1);
    CHECK(g.face_quad[face] == Index(f));
    CHECK(g.corner_uv[4 * face + 2].u == Approx(1.0));
    CHECK(g.corner_uv[4 * face + 2].v == Approx(1.0));
    CHECK(g.corner_uv[4 * face].u == Approx(double(nu - 1) / double(nu)));
  }
}

}  // namespace

TEST_CASE("the chords of a base domain are its strips of quads", "[base_grid]") {
  // A 2 x 2 grid: two strips each way, of three edges each.
  const BaseChords g = base_chords(test::grid(2));
  CHECK(g.count == 4);
  std::vector<int> edges(g.count, 0);
  for (Index c : g.chord) ++edges[c];
  for (int n : edges) CHECK(n == 3);
  // A cube: three rings of four quads, each crossing four edges.
  const BaseChords c = base_chords(test::cube(2.0));
  CHECK(c.count == 3);
  std::vector<int> ring(c.count, 0);
  for (Index k : c.chord) ++ring[k];
  for (int n : ring) CHECK(n == 4);
}

TEST_CASE("R^0 with cells per chord is conforming and regular away from base vertices",
          "[base_grid]") {
  check_per_chord_grid(test::grid(2), {1, 2, 3, 4});
  check_per_chord_grid(test::cube(2.0), {2, 3, 5});
  check_per_chord_grid(test::cube(2.0), {1, 1, 7});
  CHECK_THROWS_AS(refine_base_domain(test::cube(2.0), std::vector<std::size_t>{2, 3}), OptionError);
}

TEST_CASE("cells per chord follow the edge lengths and the target", "[base_grid]") {
  // One 4 x 1 quad: the chord of its long edges gets about four times the
  // cells of the other, for about the target number of vertices.
  PolyMesh strip;
  strip.positions = {{0, 0, 0}, {4, 0, 0}, {4, 1, 0}, {0, 1, 0}};
  strip.add_face({0, 1, 2, 3});
  const BaseChords ch = base_chords(strip);
  REQUIRE(ch.count == 2);
  const std::vector<std::size_t> cells = chord_cells_for_vertices(strip, ch, {}, 500);
  const std::size_t along = cells[ch.chord[0]], across = cells[ch.chord[1]];
  const std::size_t lng = std::max(along, across), shrt = std::min(along, across);
  CHECK(double(lng) / double(shrt) == Approx(4.0).epsilon(0.1));
  CHECK(double(grid_vertex_count(strip, ch, cells)) == Approx(500).epsilon(0.1));
  // A scale on the quad changes sizes, not the proportions.
  const std::vector<std::size_t> scaled = chord_cells_for_vertices(strip, ch, {3.0}, 500);
  CHECK(scaled == cells);
  // Fewer vertices than the base has: one cell per chord.
  CHECK(chord_cells_for_vertices(strip, ch, {}, 2) == std::vector<std::size_t>{1, 1});
  // A cube of three rings of equal edges: the same count on each.
  const BaseChords cube = base_chords(test::cube(2.0));
  const std::vector<std::size_t> c = chord_cells_for_vertices(test::cube(2.0), cube, {}, 10000);
  CHECK(c[0] == c[1]);
  CHECK(c[1] == c[2]);
  // V = 8 + 12 (n - 1) + 6 (n - 1)^2: 9,602 at n = 40, 10,088 at n = 41.
  CHECK(c[0] == 41);
}

TEST_CASE("refining a non-quad base is an error", "[base_grid]") {
  CHECK_THROWS_AS(refine_base_domain(test::tetrahedron(), 2), InvalidMeshError);
}

TEST_CASE("base charts unfold neighbours consistently with the surface", "[base_charts]") {
  // On a cube every unfolding across an edge is an isometry of the surface:
  // a point of a neighbouring square, unfolded, is as far from the chart's
  // square as it is, on the surface, from the shared edge.
  const PolyMesh base = test::cube(1.0);
  const BaseCharts charts(base);
  std::size_t checked = 0;
  for (Index b = 0; b < 6; ++b)
    for (double u : {0.05, 0.5, 0.95})
      for (double v : {0.05, 0.5, 0.95}) {
        const BasePoint p{b, u, v};
        const Vec3 x = base_position(base, p);
        for (Index a = 0; a < 6; ++a) {
          if (a == b) continue;
          const auto uv = charts.to_chart(a, p);
          if (!uv) continue;
          ++checked;
          const double outside = std::sqrt(square_distance2(*uv));
          const BasePoint clamped{a, std::clamp(uv->u, 0.0, 1.0), std::clamp(uv->v, 0.0, 1.0)};
          if (outside < 0.3) CHECK(norm(base_position(base, clamped) - x) == Approx(outside));
          // Back to the point itself.
          const BasePoint back = charts.from_chart(a, *uv);
          CHECK(norm(base_position(base, back) - x) < 1e-9);
        }
      }
  // Opposite faces do not touch: each face sees 4 of the 5 others.
  CHECK(checked == 6 * 9 * 4);
  // A quad that does not touch the chart has no coordinates there.
  CHECK_FALSE(charts.to_chart(0, BasePoint{1, 0.5, 0.5}).has_value());
}

TEST_CASE("keyframe map of an unchanged stack is the identity", "[keyframe_map]") {
  const PolyMesh base = test::cube(1.0);
  const BaseCharts charts(base);
  const std::vector<Index> ids = {0, 1, 2, 3, 4, 5, 6, 7};
  const KeyframeMap m = map_keyframes({base, base}, {ids, ids}, charts);
  REQUIRE(m.vertex.size() == 8);
  REQUIRE(m.centroid.size() == 6);
  for (std::size_t v = 0; v < 8; ++v)
    CHECK(norm(base_position(base, m.vertex[v]) - base.positions[v]) < 1e-9);
  for (std::size_t f = 0; f < 6; ++f) {
    CHECK(m.centroid[f].quad == f);
    CHECK(m.centroid[f].u == Approx(0.5));
    CHECK(m.centroid[f].v == Approx(0.5));
  }
  REQUIRE(m.levels.size() == 1);
  CHECK(m.levels[0].changed_quads == 0);
  CHECK(m.folded_triangles == 0);
  // 6 unit squares covered once.
  CHECK(m.image_area == Approx(6.0));
}

TEST_CASE("charts pack without overlap inside the unit square", "[uv_atlas]") {
  const std::vector<double> areas = {4, 1, 1, 0.25, 9, 0.01, 2, 2, 2};
  auto check_disjoint = [](const std::vector<ChartRect>& r) {
    for (std::size_t i = 0; i < r.size(); ++i) {
      CHECK(r[i].u0 >= 0);
      CHECK(r[i].v0 >= 0);
      CHECK(r[i].u0 + r[i].width <= 1 + 1e-12);
      CHECK(r[i].v0 + r[i].height <= 1 + 1e-12);
      for (std::size_t j = i + 1; j < r.size(); ++j) {
        const bool apart = r[i].u0 + r[i].width < r[j].u0 || r[j].u0 + r[j].width < r[i].u0 ||
                           r[i].v0 + r[i].height < r[j].v0 || r[j].v0 + r[j].height < r[i].v0;
        CHECK(apart);
      }
    }
  };
  const std::vector<ChartRect> r = pack_square_charts(areas);
  REQUIRE(r.size() == areas.size());
  check_disjoint(r);
  // Sides follow sqrt(area) (above the 1/8 floor), squares stay square;
  // the smallest (0.01: side 0.1, under 3 / 8) is scaled up to the floor.
  CHECK(r[4].width / r[0].width == Approx(1.5));
  for (const ChartRect& c : r) CHECK(c.width == Approx(c.height));
  CHECK(r[5].width / r[4].width == Approx(1.0 / 8));
  // Rectangles keep their proportions and sizes relative to one another;
  // a small one is scaled up in proportion, a sliver's short side floored.
  const std::vector<std::array<double, 2>> sizes = {{4, 1}, {1, 4}, {2, 2},
                                                    {8, 1}, {1, 1}, {3, 1.5}};
  const std::vector<ChartRect> q = pack_charts(sizes);
  REQUIRE(q.size() == sizes.size());
  check_disjoint(q);
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    CHECK(q[i].width / q[i].height == Approx(sizes[i][0] / sizes[i][1]));
    CHECK(q[i].width / q[0].width == Approx(sizes[i][0] / sizes[0][0]));
  }
  // (0.5, 0.1) next to (8, 1): longer side 0.5 < 1 -> scaled by 2 to (1, 0.2);
  // (8, 0.01): its short side floored at 8/64.
  const std::vector<ChartRect> f = pack_charts({{8, 1}, {0.5, 0.1}, {8, 0.01}});
  check_disjoint(f);
  CHECK(f[1].width / f[0].width == Approx(1.0 / 8));
  CHECK(f[1].height / f[0].width == Approx(0.2 / 8));
  CHECK(f[2].height / f[0].width == Approx(1.0 / 64));
}

namespace {

// Per-corner UVs (x, y) * scale of a mesh in the plane z = 0.
void set_planar_uvs(PolyMesh& m, double scale) {
  m.uvs.clear();
  m.corner_uv.clear();
  for (std::size_t c = 0; c < m.num_corners(); ++c) {
    const Vec3& p = m.positions[m.corner_vertex[c]];
    m.uvs.push_back({p.x * scale, p.y * scale});
    m.corner_uv.push_back(Index(c));
  }
}

}  // namespace

TEST_CASE("texel anisotropy: 1 for square texels, the stretch otherwise", "[uv_atlas]") {
  PolyMesh m = test::grid(3);
  set_planar_uvs(m, 1.0 / 3);
  CHECK(texel_anisotropy(m).median == Approx(1.0));
  CHECK(texel_anisotropy(m).p95 == Approx(1.0));
  // Stretched twice as much along v in UV: 2 everywhere.
  for (Vec2& t : m.uvs) t.v *= 2;
  CHECK(texel_anisotropy(m).median == Approx(2.0));
  // No UVs: nothing to measure.
  CHECK(texel_anisotropy(test::grid(2)).median == 0.0);
}

TEST_CASE("UV checks find flipped and misplaced faces", "[uv_atlas]") {
  PolyMesh m = test::grid(2);
  const std::vector<ChartRect> charts = {{0, 0, 0.5, 0.5}, {0.5, 0.5, 0.5, 0.5}};
  const std::vector<Index> face_chart = {0, 0, 0, 0};
  set_planar_uvs(m, 1.0 / 4);
  UvCheck ok = check_uvs(m, face_chart, charts);
  CHECK(ok.flipped_faces == 0);
  CHECK(ok.overlapping_faces == 0);
  // Mirror one face's UVs: it flips; move another out of its chart.
  for (Index c = m.face_start[1]; c < m.face_start[2]; ++c) m.uvs[c].u = 0.5 - m.uvs[c].u;
  for (Index c = m.face_start[3]; c < m.face_start[4]; ++c) m.uvs[c].u += 0.6;
  const UvCheck bad = check_uvs(m, face_chart, charts);
  CHECK(bad.flipped_faces == 1);
  CHECK(bad.overlapping_faces >= 1);
}

#include <cstdlib>
#include <string>

#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/quad_split.h"
#include "qmap/simplify.h"

TEST_CASE("keyframe map of a real stack inverts exactly at M's vertices", "[keyframe_map]") {
  ReadResult in = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/decimated-knight.off");
  repair_mesh(in.mesh);
  const PolyMesh m = catmull_clark_split(in.mesh);
  // At about 100 base quads (one of issue 4's two sizes), on the stack with
  // edge rotations at the finest levels too (the remesh's setting). At the
  // coarsest domain (12 quads, star-shaped ones among them), and on the
  // default stack (no rotations at the finest levels) even at 100 quads, the
  // round trip is off by 0.8-1.5% of d_B: the keyframe map is not finished
  // (README, "Mapping").
  SimplifyOptions o;
  o.base_quads = 100;
  o.fine_level_rotations = true;
  const SimplifyResult s = simplify_to_base_domain(m, o);
  REQUIRE(s.keyframe_ids.size() == s.keyframes.size());
  for (std::size_t i = 0; i < s.keyframes.size(); ++i)
    REQUIRE(s.keyframe_ids[i].size() == s.keyframes[i].num_vertices());
  const BaseCharts charts(s.base);
  const KeyframeMap km = map_keyframes(s.keyframes, s.keyframe_ids, charts);
  REQUIRE(km.vertex.size() == m.num_vertices());
  CHECK(km.levels.size() == s.keyframes.size() - 1);
  CHECK(km.fallback_regions == 0);
  // Down to the base and back up lands on the same point of M.
  const double diag = bounding_box(m).diagonal();
  double worst = 0;
  for (std::size_t v = 0; v < m.num_vertices(); ++v)
    worst = std::max(worst, norm(km.position_on_top(km.vertex[v]) - m.positions[v]) / diag);
  CHECK(worst < 1e-4);
  // Base points are valid.
  for (const BasePoint& p : km.vertex) {
    CHECK(p.quad < s.base.num_faces());
    CHECK(p.u >= 0);
    CHECK(p.u <= 1);
  }
}

#include <random>

#include "qmap/backproject.h"

TEST_CASE("points tracked through simplification of a flat grid stay in place",
          "[simplify][tracking]") {
  // On a plane every operation's map is the identity, so each node of M
  // must land on the base domain exactly where it is.
  PolyMesh m = test::grid(24);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> jitter(-0.2, 0.2);
  for (Vec3& p : m.positions)
    if (p.x > 0 && p.y > 0 && p.x < 24 && p.y < 24) {
      p.x += jitter(rng);
      p.y += jitter(rng);
    }
  SimplifyOptions so;
  so.keep_keyframes = false;
  so.track_points = true;
  so.base_quads = 150;
  const SimplifyResult s = simplify_to_base_domain(m, so);
  REQUIRE(s.point_map.size() == m.num_vertices() + m.num_faces());
  CHECK(s.tracked_transfers > 0);
  CHECK(s.tracked_fallbacks == 0);
  double worst = 0;
  for (std::size_t v = 0; v < m.num_vertices(); ++v) {
    const SimplifyResult::BaseLocation& l = s.point_map[v];
    REQUIRE(l.face < s.base.num_faces());
    const Vec2 uv = subtriangle_uv(l.k, l.w0, l.w1, 1 - l.w0 - l.w1);
    worst = std::max(worst, norm(base_position(s.base, {l.face, uv.u, uv.v}) - m.positions[v]));
  }
  CHECK(worst < 1e-9);
}

TEST_CASE("backward projection locates base points in the image of M", "[backproject]") {
  // M = the cube split into quads; its nodes mapped onto the cube (the base)
  // by their own positions: every base point comes back to itself.
  const PolyMesh base = test::cube(2.0);
  const BaseCharts charts(base);
  const BaseGrid m = refine_base_domain(base, 3);
  std::vector<Vec3> node_pos = m.mesh.positions;
  std::vector<BasePoint> node_base = m.point;
  std::vector<std::array<Index, 3>> tris;
  const std::size_t nv = m.mesh.num_vertices();
  for (std::size_t f = 0; f < m.mesh.num_faces(); ++f) {
    const Index* q = m.mesh.face_vertices(f);
    Vec3 c;
    double u = 0, v = 0;
    for (int k = 0; k < 4; ++k) {
      c += m.mesh.positions[q[k]] * 0.25;
      u += m.corner_uv[4 * f + k].u * 0.25;
      v += m.corner_uv[4 * f + k].v * 0.25;
    }
    node_pos.push_back(c);
    node_base.push_back({m.face_quad[f], u, v});
    for (int k = 0; k < 4; ++k) tris.push_back({q[k], q[(k + 1) % 4], Index(nv + f)});
  }
  const BaseLocator locator(base, charts, node_pos, node_base, tris);
  for (Index q = 0; q < 6; ++q)
    for (double u : {0.0, 0.1, 0.5, 0.77, 1.0})
      for (double v : {0.0, 0.33, 0.5, 0.9, 1.0}) {
        const BasePoint p{q, u, v};
        const BaseLocator::Hit h = locator.locate(p);
        CHECK(h.inside);
        CHECK(norm(h.position - base_position(base, p)) < 1e-9);
      }
}

TEST_CASE("untangle_map removes the folds of a map in the base charts", "[map_untangle]") {
  const PolyMesh base = test::grid(2);
  const BaseCharts charts(base);
  // A 5 x 5 lattice of nodes over base quad 0, two triangles per cell.
  std::vector<BasePoint> nodes;
  std::vector<char> fixed;
  for (int j = 0; j <= 4; ++j)
    for (int i = 0; i <= 4; ++i) {
      nodes.push_back({0, i / 4.0, j / 4.0});
      fixed.push_back(i == 0 || j == 0 || i == 4 || j == 4);
    }
  std::vector<std::array<Index, 3>> tris;
  auto id = [](int i, int j) { return Index(j * 5 + i); };
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) {
      tris.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      tris.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  REQUIRE(count_map_flips(charts, tris, nodes).flipped == 0);
  nodes[id(2, 2)] = {0, 0.9, 0.85};  // past its neighbours: a fold
  REQUIRE(count_map_flips(charts, tris, nodes).flipped > 0);
  const MapUntangleStats s = untangle_map(charts, tris, nodes, fixed);
  CHECK(s.before.flipped > 0);
  CHECK(s.after.flipped == 0);
  CHECK(count_map_flips(charts, tris, nodes).flipped == 0);
  for (int j = 0; j <= 4; ++j)  // the fixed outline did not move
    for (int i = 0; i <= 4; ++i)
      if (fixed[id(i, j)]) {
        CHECK(nodes[id(i, j)].u == Approx(i / 4.0));
        CHECK(nodes[id(i, j)].v == Approx(j / 4.0));
      }
}
