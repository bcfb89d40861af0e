// The layout map (core/src/mapping/layout_map.cpp): where a layout is found,
// the map is checked bijective independently of the layout's own count:
// every sub-triangle has positive area in a base quad's square that holds
// its three images, and the areas in each square add up to the square's
// (a covering of degree one, so no overlap and no gap).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <string_view>

#include "mesh_builders.h"
#include "qmap/base_charts.h"
#include "qmap/io/read_mesh.h"
#include "qmap/layout_map.h"
#include "qmap/map_untangle.h"
#include "qmap/remesh.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {

PolyMesh model(const std::string& name) {
  return read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/" + name).mesh;
}

double area2(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

struct Cover {
  std::size_t placed = 0, unplaced = 0, non_positive = 0;
  double worst_total_error = 0;  // |sum of areas in a square - 1|, worst square
};

// Each triangle in the first square (among its nodes' quads_holding) that
// holds all three images read without unfolding around a base vertex: each
// image in that quad, in a quad sharing an edge with it, or a corner of it
// (unfolded around a base vertex of more than four quads, a neighbour's
// square overlaps another's, so a triangle near such a vertex would be
// counted twice); its signed area there, summed per square.
Cover cover(const BaseMap& m) {
  const PolyMesh& base = m.simplified.base;
  const BaseCharts charts(base);
  std::vector<double> total(base.num_faces(), 0.0);
  auto shared = [&](Index a, Index b) {
    int n = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) n += base.face_vertices(a)[i] == base.face_vertices(b)[j];
    return n;
  };
  auto readable = [&](Index q, const BasePoint& p) {
    if (p.quad == q || shared(p.quad, q) == 2) return true;
    if ((p.u != 0 && p.u != 1) || (p.v != 0 && p.v != 1)) return false;
    const int k = p.v == 0 ? (p.u == 0 ? 0 : 1) : (p.u == 1 ? 2 : 3);  // corner k of its quad
    const Index v = base.face_vertices(p.quad)[k];
    for (int i = 0; i < 4; ++i)
      if (base.face_vertices(q)[i] == v) return true;
    return false;
  };
  Cover c;
  for (const auto& t : m.triangles) {
    bool done = false;
    for (int j = 0; j < 3 && !done; ++j)
      for (Index q : charts.quads_holding(m.node_base[t[j]])) {
        Vec2 p[3];
        bool inside = true;
        for (int k = 0; k < 3 && inside; ++k) {
          const std::optional<Vec2> x = charts.to_chart(q, m.node_base[t[k]]);
          inside = x && square_distance2(*x) == 0 && readable(q, m.node_base[t[k]]);
          if (inside) p[k] = *x;
        }
        if (!inside) continue;
        const double a = 0.5 * area2(p[0], p[1], p[2]);
        c.non_positive += !(a > 0);
        total[q] += a;
        done = true;
        break;
      }
    c.placed += done;
    c.unplaced += !done;
  }
  for (double x : total) c.worst_total_error = std::max(c.worst_total_error, std::fabs(x - 1));
  return c;
}

double surface_area(const BaseMap& m) {
  double a = 0;
  for (const auto& t : m.triangles) {
    const Vec3* P = m.node_position.data();
    a += 0.5 * norm(cross(P[t[1]] - P[t[0]], P[t[2]] - P[t[0]]));
  }
  return a;
}

double quad_area(const PolyMesh& quads) {
  double a = 0;
  for (std::size_t f = 0; f < quads.num_faces(); ++f) {
    const Index* q = quads.face_vertices(f);
    const Vec3* P = quads.positions.data();
    const Vec3 c = (P[q[0]] + P[q[1]] + P[q[2]] + P[q[3]]) * 0.25;
    for (int k = 0; k < 4; ++k) a += 0.5 * norm(cross(P[q[(k + 1) % 4]] - P[q[k]], c - P[q[k]]));
  }
  return a;
}

}  // namespace

TEST_CASE("layout map: spot at default options is bijective, every node once",
          "[layout_map][map]") {
  const BaseMap m = map_to_base_domain(model("spot.obj"));
  REQUIRE(m.layout.failure.empty());
  CHECK(m.layout.bijective);
  CHECK(m.layout.flipped == 0);
  CHECK(m.layout.degenerate == 0);
  CHECK(m.layout.regions == m.simplified.base_quads);
  CHECK(m.flips.flipped == 0);
  const std::size_t nv = m.quads.num_vertices(), nf = m.quads.num_faces();
  // M's nodes keep their numbers; splits for room only add nodes on M.
  REQUIRE(m.node_base.size() == nv + nf + m.layout.nodes_added);
  REQUIRE(m.node_position.size() == m.node_base.size());
  for (std::size_t v = 0; v < nv; ++v) REQUIRE(m.node_position[v] == m.quads.positions[v]);
  CHECK(surface_area(m) == Approx(quad_area(m.quads)).epsilon(1e-9));
  for (const BasePoint& p : m.node_base) {
    REQUIRE(p.quad < m.simplified.base_quads);
    REQUIRE((p.u >= 0 && p.u <= 1 && p.v >= 0 && p.v <= 1));
  }
  // Independently of the layout's count: a covering of every square, once.
  const Cover c = cover(m);
  CHECK(c.unplaced == 0);
  CHECK(c.non_positive == 0);
  CHECK(c.worst_total_error < 1e-9);
  // The recount agrees, and no warning says the map folds.
  const MapFlips recount = count_map_flips(BaseCharts(m.simplified.base), m.triangles, m.node_base);
  CHECK(recount.flipped == 0);
  CHECK(recount.unchecked == 0);
  for (const std::string& w : m.warnings) CHECK(w.find("no fold-free map") == std::string::npos);
}

TEST_CASE("layout map: a flat grid and an open surface map one-to-one onto their base",
          "[layout_map][map]") {
  // The grid's base has boundary edges: their paths run along M's boundary.
  const BaseMap m = map_to_base_domain(test::grid(16));
  REQUIRE(m.layout.failure.empty());
  CHECK(m.layout.bijective);
  const Cover c = cover(m);
  CHECK(c.unplaced == 0);
  CHECK(c.non_positive == 0);
  CHECK(c.worst_total_error < 1e-9);
  // M's boundary nodes stay on the base's boundary: on a square's side
  // that no other square shares.
  const BaseCharts charts(m.simplified.base);
  const VertexValences val = vertex_valences(m.quads);
  for (std::size_t v = 0; v < m.quads.num_vertices(); ++v) {
    if (!val.on_boundary[v]) continue;
    const BasePoint& p = m.node_base[v];
    const bool on_side = p.u == 0 || p.u == 1 || p.v == 0 || p.v == 1;
    REQUIRE(on_side);
  }
}

TEST_CASE("layout map: when no layout is found, M and the tracked map come back as they were",
          "[layout_map][map]") {
  // The knight's M has about 15 nodes per base quad at default options:
  // with no splits for room and one round of routing, its paths share nodes.
  // (The relaxed tracked map, without a layout; the warning a failed layout
  // leaves in map_to_base_domain is checked by the slow test below.)
  const BaseMap m = map_to_base_domain(model("decimated-knight.off"), {}, {}, nullptr,
                                       /*layout=*/false);
  const std::size_t nv = m.quads.num_vertices(), nf = m.quads.num_faces();
  REQUIRE(m.node_base.size() == nv);  // (M's vertices, each quad's two halves)
  REQUIRE(m.triangles.size() == 2 * nf);
  CHECK(m.flips.flipped > 0);
  std::vector<Vec3> pos = m.node_position;
  std::vector<BasePoint> nodes = m.node_base;
  std::vector<std::array<Index, 3>> tris = m.triangles;
  LayoutMapOptions lo;
  lo.max_rounds = 1;
  lo.max_refinements = 0;
  lo.min_nodes_per_quad = 0;
  std::vector<double> seen;
  bool other_stage = false;
  const LayoutMapStats st =
      layout_map(m.simplified.base, BaseCharts(m.simplified.base), pos, nodes, tris, {}, lo,
                 nullptr, [&](std::string_view stage, double f) {
                   other_stage = other_stage || stage != "layout";
                   seen.push_back(f);
                 });
  // Progress after each try and at the end, never going back.
  CHECK_FALSE(other_stage);
  REQUIRE(seen.size() >= 2);
  CHECK(seen.front() == 0);
  CHECK(seen.back() == 1);
  CHECK(std::is_sorted(seen.begin(), seen.end()));
  REQUIRE_FALSE(st.failure.empty());
  CHECK_FALSE(st.bijective);
  CHECK(st.nodes_added == 0);
  CHECK(pos == m.node_position);
  CHECK(tris == m.triangles);
  bool same = nodes.size() == m.node_base.size();
  for (std::size_t i = 0; same && i < nodes.size(); ++i)
    same = nodes[i].quad == m.node_base[i].quad && nodes[i].u == m.node_base[i].u &&
           nodes[i].v == m.node_base[i].v;
  CHECK(same);
}

TEST_CASE("layout map: feature vertices map onto the base's feature edges", "[layout_map][map]") {
  // A cube with its edges as features: every vertex of M on a feature edge
  // lands on a feature edge of the base (the paths of feature base edges
  // follow M's feature edges).
  RemeshOptions o;
  o.feature_angle = 40;
  const BaseMap m = map_to_base_domain(test::cube(1.0), o);
  REQUIRE(m.layout.failure.empty());
  REQUIRE(m.layout.bijective);
  REQUIRE(!m.simplified.input_feature_edges.empty());
  std::vector<std::array<Index, 2>> base_features = m.simplified.base_feature_edges;
  std::sort(base_features.begin(), base_features.end());
  REQUIRE(base_features.size() == 12);
  const PolyMesh& base = m.simplified.base;
  auto on_feature_edge = [&](const BasePoint& p) {
    const bool side[4] = {p.v == 0, p.u == 1, p.v == 1, p.u == 0};
    for (int k = 0; k < 4; ++k) {
      if (!side[k]) continue;
      const Index a = base.face_vertices(p.quad)[k], b = base.face_vertices(p.quad)[(k + 1) % 4];
      if (std::binary_search(base_features.begin(), base_features.end(),
                             std::array<Index, 2>{std::min(a, b), std::max(a, b)}))
        return true;
    }
    return false;
  };
  std::size_t off = 0;
  for (const auto& [a, b] : m.simplified.input_feature_edges)
    off += !on_feature_edge(m.node_base[a]) + !on_feature_edge(m.node_base[b]);
  CHECK(off == 0);
}

TEST_CASE("layout map carried down the simplification's steps is bijective", "[layout_map][map]") {
  // layout_by_replay on its own (carry_down first): a torus and spot at
  // their coarsest domains, the layout of a finer level changed step by
  // step as the simplifier changed the domain, each step's new edges drawn
  // straight in an embedding of the step's region. The result is checked
  // as any layout: every square covered once.
  for (const PolyMesh& input : {test::quad_torus(2.0, 0.7, 40, 16), model("spot.obj")}) {
    RemeshOptions o;
    o.base_quads = 1;
    LayoutMapOptions lo;
    lo.carry_down = LayoutMapOptions::CarryDown::kFirst;
    const BaseMap m = map_to_base_domain(input, o, {}, nullptr, true, lo);
    INFO(m.simplified.base.num_faces() << " base quads; " << m.layout.failure);
    REQUIRE(m.layout.bijective);
    CHECK(m.layout.replayed_from_quads >= 3 * m.simplified.base.num_faces());
    CHECK(m.layout.replayed_steps > 0);
    const Cover c = cover(m);
    CHECK(c.unplaced == 0);
    CHECK(c.non_positive == 0);
    CHECK(c.worst_total_error < 1e-9);
    for (const BasePoint& p : m.node_base) {
      REQUIRE(p.quad < m.simplified.base.num_faces());
      REQUIRE((p.u >= 0 && p.u <= 1 && p.v >= 0 && p.v <= 1));
    }
  }
  // At default options it is the last resort: on this torus's coarsest
  // domain the base's own layouts do not get their paths apart (both
  // guides), and the map is the one carried down.
  RemeshOptions o;
  o.base_quads = 1;
  const BaseMap m = map_to_base_domain(test::quad_torus(2.0, 0.7, 32, 12), o);
  INFO(m.layout.failure);
  REQUIRE(m.layout.bijective);
  CHECK(m.layout.replayed_steps > 0);
  const Cover c = cover(m);
  CHECK(c.unplaced == 0);
  CHECK(c.non_positive == 0);
  CHECK(c.worst_total_error < 1e-9);
}

TEST_CASE("layout map on every model at its coarsest domain and at 100 base quads",
          "[layout_map][map][slow]") {
  // Issue 4's checks. Every node of M gets one base point in the unit square
  // of a base quad; where the layout says bijective, the covering check
  // above confirms it independently; where it fails, the failure has a
  // reason and the warnings say the map kept folds. All 20 hold
  // (qmap_bench --map; fertility at its coarsest with the layout carried
  // down from a finer level, the knight at 100 quads with the second guide
  // weight).
  const char* models[] = {"decimated-knight.off",
                          "suzanne.obj",
                          "horse_quad.obj",
                          "cow.obj",
                          "spot.obj",
                          "3holes.off",
                          "fertility.off",
                          "fandisk.obj",
                          "camelhead.off",
                          "stanford-bunny.obj"};
  std::size_t bijective = 0, cases = 0;
  for (const char* name : models)
    for (const std::size_t quads : {std::size_t(1), std::size_t(100)}) {
      INFO(name << " at base_quads " << quads);
      RemeshOptions o;
      o.base_quads = quads;
      const BaseMap m = map_to_base_domain(model(name), o);
      ++cases;
      REQUIRE(m.node_base.size() == m.node_position.size());
      const std::size_t nq = m.simplified.base.num_faces();
      for (const BasePoint& p : m.node_base) {
        REQUIRE(p.quad < nq);
        REQUIRE((p.u >= 0 && p.u <= 1 && p.v >= 0 && p.v <= 1));
      }
      bool warned = false;
      for (const std::string& w : m.warnings) warned = warned || w.find("no fold-free map") == 0;
      if (m.layout.bijective) {
        ++bijective;
        const Cover c = cover(m);
        CHECK(c.unplaced == 0);
        CHECK(c.non_positive == 0);
        CHECK(c.worst_total_error < 1e-9);
        CHECK(m.flips.flipped == 0);
        CHECK(!warned);
      } else {
        CHECK((!m.layout.failure.empty() || m.layout.flipped + m.layout.degenerate > 0));
        CHECK(warned);
      }
    }
  CHECK(cases == 20);
  CHECK(bijective == 20);
}
