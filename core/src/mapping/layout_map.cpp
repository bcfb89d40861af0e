#include "qmap/layout_map.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <queue>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "../parallel.h"
#include "laplacian_solver.h"
#include "qmap/progress.h"

namespace qmap {

namespace {

constexpr Vec2 kCorner[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};

Vec2 lerp(const Vec2& a, const Vec2& b, double t) {
  return {a.u + t * (b.u - a.u), a.v + t * (b.v - a.v)};
}

double segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const double dx = b.u - a.u, dy = b.v - a.v;
  const double len2 = dx * dx + dy * dy;
  double t = len2 > 0 ? ((p.u - a.u) * dx + (p.v - a.v) * dy) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  const double ex = p.u - (a.u + t * dx), ey = p.v - (a.v + t * dy);
  return std::sqrt(ex * ex + ey * ey);
}

double signed_area(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

// M's sub-triangles as a graph: undirected edges with their (one or two)
// triangles, and each node's neighbours with the edge to them.
struct TriangleGraph {
  std::vector<std::array<Index, 2>> edge_nodes;   // (low, high)
  std::vector<std::array<Index, 2>> edge_tris;    // second kInvalidIndex on M's boundary
  std::vector<std::array<Index, 3>> tri_edges;    // edge k: tris[t][k] -> tris[t][k+1]
  std::vector<Index> start;                       // CSR over nodes
  std::vector<std::pair<Index, Index>> adjacent;  // (neighbour, edge)
  bool manifold = true;

  bool boundary_edge(Index e) const { return edge_tris[e][1] == kInvalidIndex; }
  Index edge_between(Index a, Index b) const {
    for (Index k = start[a]; k < start[a + 1]; ++k)
      if (adjacent[k].first == b) return adjacent[k].second;
    return kInvalidIndex;
  }
};

TriangleGraph build_graph(std::size_t nodes, const std::vector<std::array<Index, 3>>& tris) {
  TriangleGraph g;
  struct Key {
    Index lo, hi, corner;
  };
  std::vector<Key> keys;
  keys.reserve(3 * tris.size());
  for (std::size_t t = 0; t < tris.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Index a = tris[t][k], b = tris[t][(k + 1) % 3];
      keys.push_back({std::min(a, b), std::max(a, b), Index(3 * t + k)});
    }
  std::sort(keys.begin(), keys.end(), [](const Key& x, const Key& y) {
    return x.lo != y.lo ? x.lo < y.lo : x.hi != y.hi ? x.hi < y.hi : x.corner < y.corner;
  });
  g.tri_edges.assign(tris.size(), {kInvalidIndex, kInvalidIndex, kInvalidIndex});
  for (std::size_t i = 0; i < keys.size();) {
    std::size_t j = i;
    while (j < keys.size() && keys[j].lo == keys[i].lo && keys[j].hi == keys[i].hi) ++j;
    const Index e = Index(g.edge_nodes.size());
    g.edge_nodes.push_back({keys[i].lo, keys[i].hi});
    g.edge_tris.push_back({keys[i].corner / 3, j - i > 1 ? keys[i + 1].corner / 3 : kInvalidIndex});
    if (j - i > 2) g.manifold = false;
    for (std::size_t m = i; m < j; ++m) g.tri_edges[keys[m].corner / 3][keys[m].corner % 3] = e;
    i = j;
  }
  g.start.assign(nodes + 1, 0);
  for (const auto& e : g.edge_nodes) {
    ++g.start[e[0] + 1];
    ++g.start[e[1] + 1];
  }
  for (std::size_t v = 0; v < nodes; ++v) g.start[v + 1] += g.start[v];
  g.adjacent.resize(g.start.back());
  std::vector<Index> fill(g.start.begin(), g.start.end() - 1);
  for (std::size_t e = 0; e < g.edge_nodes.size(); ++e) {
    const auto [a, b] = g.edge_nodes[e];
    g.adjacent[fill[a]++] = {b, Index(e)};
    g.adjacent[fill[b]++] = {a, Index(e)};
  }
  return g;
}

// The base domain's edges with the quads on either side.
struct BaseEdge {
  Index a = kInvalidIndex, b = kInvalidIndex;  // low, high vertex
  std::array<Index, 2> quad{kInvalidIndex, kInvalidIndex};
  std::array<int, 2> side{0, 0};  // edge index (corner k to k+1) in each quad
  bool boundary() const { return quad[1] == kInvalidIndex; }
};

// The order of a chain or cycle given as (item, next item) links: from the
// item no link leads to (a chain's start) or else the first link's, on
// until the chain ends or comes round.
std::vector<Index> chain_order(const std::vector<std::pair<Index, Index>>& links) {
  std::vector<Index> out;
  if (links.empty()) return out;
  Index first = links[0].first;
  for (const auto& l : links) {
    bool has_prev = false;
    for (const auto& m : links) has_prev = has_prev || m.second == l.first;
    if (!has_prev) first = l.first;
  }
  for (Index x = first; x != kInvalidIndex && out.size() <= links.size();) {
    out.push_back(x);
    Index next = kInvalidIndex;
    for (const auto& l : links)
      if (l.first == x) next = l.second;
    if (next == first) break;
    x = next;
  }
  return out;
}

// Symmetrised mean-value weight of an interior edge (Floater's weight at
// either end, averaged): positive for any triangles, clamped against
// degenerate ones.
double edge_weight(const TriangleGraph& g, const std::vector<std::array<Index, 3>>& tris,
                   const std::vector<Vec3>& x, Index e, double min_length) {
  const auto [i, j] = g.edge_nodes[e];
  auto third = [&](Index t) {
    for (Index v : tris[t])
      if (v != i && v != j) return v;
    return i;
  };
  const Index k1 = third(g.edge_tris[e][0]), k2 = third(g.edge_tris[e][1]);
  auto tan_half = [&](Index at, Index to, Index k) {
    const Vec3 a = x[to] - x[at], b = x[k] - x[at];
    const double s = norm(cross(a, b)), c = norm(a) * norm(b) + dot(a, b);
    if (!(c > 1e-300)) return 1e6;
    return std::clamp(s / c, 1e-6, 1e6);
  };
  const double len = std::max(norm(x[j] - x[i]), min_length);
  const double wi = (tan_half(i, j, k1) + tan_half(i, j, k2)) / len;
  const double wj = (tan_half(j, i, k1) + tan_half(j, i, k2)) / len;
  return 0.5 * (wi + wj);
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// One try at the layout and the embedding on the given triangles; on a
// failure, `trouble` gets the nodes where more room would help (the
// corners of a path that found no way, two base vertices on one node).
LayoutMapStats layout_attempt(const PolyMesh& base, const BaseCharts& charts,
                              const std::vector<Vec3>& node_position,
                              const std::vector<std::array<Index, 3>>& tris,
                              std::vector<BasePoint>& node_base, const LayoutFeatures& features,
                              const LayoutMapOptions& options, double guide_weight,
                              double corner_direction_weight, const std::atomic<bool>* cancel,
                              std::vector<Index>& trouble, const LayoutPaths* given = nullptr,
                              LayoutPaths* out = nullptr) {
  LayoutMapStats st;
  const auto t_start = std::chrono::steady_clock::now();
  auto t_embed = t_start;  // (set when the paths are done)
  bool embedding = false;
  const std::size_t n = node_base.size(), nq = base.num_faces(), nbv = base.num_vertices();
  auto fail = [&](std::string why) {
    st.failure = std::move(why);
    (embedding ? st.embed_seconds : st.route_seconds) =
        seconds_since(embedding ? t_embed : t_start);
    return st;
  };
  if (node_position.size() != n) return fail("node positions and base points differ in number");
  for (std::size_t q = 0; q < nq; ++q)
    if (base.face_size(q) != 4) return fail("the base domain is not quad-only");

  const TriangleGraph g = build_graph(n, tris);
  if (!g.manifold) return fail("M's sub-triangles share an edge three times or more");
  std::vector<char> on_boundary(n, 0);
  for (std::size_t e = 0; e < g.edge_nodes.size(); ++e)
    if (g.boundary_edge(Index(e)))
      on_boundary[g.edge_nodes[e][0]] = on_boundary[g.edge_nodes[e][1]] = 1;
  // next_boundary[v]: M's boundary continues from v to it, the triangle on
  // its left.
  std::vector<Index> next_boundary(n, kInvalidIndex);
  for (std::size_t t = 0; t < tris.size(); ++t)
    for (int k = 0; k < 3; ++k)
      if (g.boundary_edge(g.tri_edges[t][k])) {
        Index& next = next_boundary[tris[t][k]];
        if (next != kInvalidIndex) return fail("M's boundary touches itself at a vertex");
        next = tris[t][(k + 1) % 3];
      }

  // Base edges.
  std::vector<BaseEdge> bedges;
  std::vector<Index> quad_edge(4 * nq);
  {
    struct Key {
      Index lo, hi, q;
      int k;
    };
    std::vector<Key> keys;
    for (std::size_t q = 0; q < nq; ++q)
      for (int k = 0; k < 4; ++k) {
        const Index a = base.face_vertices(q)[k], b = base.face_vertices(q)[(k + 1) % 4];
        keys.push_back({std::min(a, b), std::max(a, b), Index(q), k});
      }
    std::sort(keys.begin(), keys.end(), [](const Key& x, const Key& y) {
      return x.lo != y.lo ? x.lo < y.lo : x.hi != y.hi ? x.hi < y.hi : x.q < y.q;
    });
    for (std::size_t i = 0; i < keys.size();) {
      std::size_t j = i;
      while (j < keys.size() && keys[j].lo == keys[i].lo && keys[j].hi == keys[i].hi) ++j;
      if (j - i > 2) return fail("a base edge has more than two quads");
      BaseEdge be;
      be.a = keys[i].lo;
      be.b = keys[i].hi;
      for (std::size_t m = i; m < j; ++m) {
        be.quad[m - i] = keys[m].q;
        be.side[m - i] = keys[m].k;
        quad_edge[4 * keys[m].q + keys[m].k] = Index(bedges.size());
      }
      bedges.push_back(be);
      i = j;
    }
  }
  auto corner = [&](Index q, int k) { return base.face_vertices(q)[k & 3]; };
  std::vector<char> base_vertex_on_boundary(nbv, 0);
  for (const BaseEdge& e : bedges)
    if (e.boundary()) base_vertex_on_boundary[e.a] = base_vertex_on_boundary[e.b] = 1;

  BoundingBox box;
  for (const Vec3& p : node_position) box.extend(p);
  const double min_length = 1e-12 * std::max(box.diagonal(), 1e-300);
  // How far a node's tracked image lies from base edge e, in the frame of
  // either quad on it (1 when neither frame reaches it).
  auto guide_of = [&](Index e, Index v) {
    const BaseEdge& be = bedges[e];
    for (int s = 0; s < 2; ++s) {
      if (be.quad[s] == kInvalidIndex) continue;
      const std::optional<Vec2> c = charts.to_chart(be.quad[s], node_base[v]);
      if (c) return segment_distance(*c, kCorner[be.side[s]], kCorner[(be.side[s] + 1) % 4]);
    }
    return 1.0;
  };

  // Feature curves: M's feature edges (as sub-triangle edges) and the base
  // edges on feature curves, whose paths follow M's.
  std::vector<char> feature_edge(g.edge_nodes.size(), 0), base_feature(bedges.size(), 0);
  for (const auto& [a, b] : features.nodes)
    if (a < n && b < n) {
      const Index ge = g.edge_between(a, b);
      if (ge != kInvalidIndex) feature_edge[ge] = 1;
    }
  for (const auto& f : features.base) {
    const auto at =
        std::lower_bound(bedges.begin(), bedges.end(),
                         std::array<Index, 2>{std::min(f[0], f[1]), std::max(f[0], f[1])},
                         [](const BaseEdge& x, const std::array<Index, 2>& y) {
                           return x.a != y[0] ? x.a < y[0] : x.b < y[1];
                         });
    if (at != bedges.end() && at->a == std::min(f[0], f[1]) && at->b == std::max(f[0], f[1]))
      base_feature[std::size_t(at - bedges.begin())] = 1;
  }

  // The corners and paths: routed (1. and 2.), or given (a layout made by
  // replaying the simplification, see layout_by_replay).
  std::vector<Index> corner_node(nbv, kInvalidIndex);
  // mark: -1 free, -2 a corner, else the base edge whose path runs through.
  std::vector<long> mark(n, -1);
  std::vector<std::vector<Index>> path(bedges.size());
  std::vector<Index> order;  // the interior edges
  for (std::size_t e = 0; e < bedges.size(); ++e)
    if (!bedges[e].boundary()) order.push_back(Index(e));
  std::vector<std::vector<Index>> route(bedges.size());  // (the inside nodes)
  std::vector<Index> pos_stamp(n, 0), pos(n);
  Index run = 0;
  if (given) {
    if (given->corner.size() != nbv) return fail("the given layout has another base domain");
    for (std::size_t bv = 0; bv < nbv; ++bv) {
      corner_node[bv] = given->corner[bv];
      if (corner_node[bv] >= n) return fail("the given layout has a corner off M");
      mark[corner_node[bv]] = -2;
    }
    if (given->edges.size() != bedges.size())
      return fail("the given layout has another base domain");
    for (std::size_t i = 0; i < given->edges.size(); ++i) {
      const auto at = std::lower_bound(bedges.begin(), bedges.end(), given->edges[i],
                                       [](const BaseEdge& x, const std::array<Index, 2>& y) {
                                         return x.a != y[0] ? x.a < y[0] : x.b < y[1];
                                       });
      if (at == bedges.end() || at->a != given->edges[i][0] || at->b != given->edges[i][1])
        return fail("the given layout has another base domain");
      const std::size_t e = std::size_t(at - bedges.begin());
      const std::vector<Index>& p = given->path[i];
      if (p.size() < 2 || p.front() != corner_node[at->a] || p.back() != corner_node[at->b])
        return fail("a given path does not join its corners");
      if (at->boundary()) {
        path[e] = p;
        ++st.paths;
      } else {
        route[e].assign(p.begin() + 1, p.end() - 1);
      }
      for (std::size_t j = 1; j + 1 < p.size(); ++j) {
        if (p[j] >= n || mark[p[j]] != -1) return fail("the given paths share a node");
        mark[p[j]] = long(e);
      }
    }
    for (Index e : order)
      for (Index x : route[e]) mark[x] = -1;  // (the cut below marks them again)
  } else {
    // 1. Corners: for each base vertex, a node whose tracked image lies near
    // it (on M's boundary exactly for a base vertex on the base's boundary)
    // with more edges than the vertex has quads; no two corners within two
    // edges of each other, so that their rings of neighbours are apart.
    std::vector<Index> quads_at(nbv, 0);
    for (std::size_t q = 0; q < nq; ++q)
      for (int k = 0; k < 4; ++k) ++quads_at[corner(Index(q), k)];
    constexpr std::size_t kCandidates = 24;
    std::vector<std::vector<std::pair<double, Index>>> candidates(nbv);
    // Node i as a candidate for base vertex bv, kept among its nearest in
    // space: the base vertices lie on M where the simplifier left them, and
    // there the tracked images are least reliable (a corner chosen by its
    // image, in a fold, sits where the base's layout cannot be drawn without
    // crossings).
    auto offer = [&](Index bv, std::size_t i) {
      if (bool(on_boundary[i]) != bool(base_vertex_on_boundary[bv])) return;
      if (g.start[i + 1] - g.start[i] < quads_at[bv] + 1) return;  // no room
      auto& list = candidates[bv];
      const Vec3 dx = node_position[i] - base.positions[bv];
      const std::pair<double, Index> c{dot(dx, dx), Index(i)};
      if (list.size() == kCandidates && !(c < list.back())) return;
      list.insert(std::upper_bound(list.begin(), list.end(), c), c);
      if (list.size() > kCandidates) list.pop_back();
    };
    for (std::size_t i = 0; i < n; ++i) {
      const BasePoint& p = node_base[i];
      if (p.quad == kInvalidIndex || p.quad >= nq) continue;
      for (int k = 0; k < 4; ++k) offer(corner(p.quad, k), i);
    }
    {
      std::vector<Index> by_fit;
      for (std::size_t bv = 0; bv < nbv; ++bv)
        if (quads_at[bv] > 0) {
          if (candidates[bv].empty()) {
            // No node mapped into its quads (the tracked map lost them): the
            // nearest in space of all.
            for (std::size_t i = 0; i < n; ++i) offer(Index(bv), i);
          }
          if (candidates[bv].empty())
            return fail("no node of M with room for its paths lies near base vertex " +
                        std::to_string(bv));
          by_fit.push_back(Index(bv));
        }
      std::stable_sort(by_fit.begin(), by_fit.end(), [&](Index x, Index y) {
        return candidates[x][0].first < candidates[y][0].first;
      });
      std::vector<char> taken(n, 0);  // within two edges of a corner
      std::size_t crowded = 0;
      for (Index bv : by_fit) {
        for (const auto& [d, node] : candidates[bv])
          if (!taken[node]) {
            corner_node[bv] = node;
            break;
          }
        const Index c = corner_node[bv];
        if (c == kInvalidIndex) {
          trouble.push_back(candidates[bv][0].second);
          ++crowded;
          continue;
        }
        taken[c] = 1;
        for (Index k = g.start[c]; k < g.start[c + 1]; ++k) {
          const Index w = g.adjacent[k].first;
          taken[w] = 1;
          for (Index j = g.start[w]; j < g.start[w + 1]; ++j) taken[g.adjacent[j].first] = 1;
        }
      }
      if (crowded > 0)
        return fail(std::to_string(crowded) +
                    " base vertices lie too close on M to others to get a node of their own");
    }
    // mark: -1 free, -2 a corner, else the base edge whose path runs through.
    for (std::size_t bv = 0; bv < nbv; ++bv)
      if (corner_node[bv] != kInvalidIndex) mark[corner_node[bv]] = -2;

    // Cyclic orders, counter-clockwise: of the base edges around each base
    // vertex, and of the neighbours around each corner node.
    std::vector<std::vector<Index>> edges_around(nbv);
    {
      // In quad q at corner k, edge k leaves v and edge k-1 comes next.
      std::vector<std::vector<std::pair<Index, Index>>> next_at(nbv);
      for (std::size_t q = 0; q < nq; ++q)
        for (int k = 0; k < 4; ++k)
          next_at[corner(Index(q), k)].push_back(
              {quad_edge[4 * q + k], quad_edge[4 * q + ((k + 3) & 3)]});
      // (A boundary vertex's chain starts at the edge no quad leads to.)
      for (std::size_t v = 0; v < nbv; ++v) edges_around[v] = chain_order(next_at[v]);
    }
    auto ring_of = [&](Index c) {
      // Triangle (c, x, y), counter-clockwise: y follows x around c.
      std::vector<std::pair<Index, Index>> links;
      for (Index k = g.start[c]; k < g.start[c + 1]; ++k)
        for (Index t : g.edge_tris[g.adjacent[k].second]) {
          if (t == kInvalidIndex) continue;
          for (int j = 0; j < 3; ++j)
            if (tris[t][j] == c && tris[t][(j + 1) % 3] == g.adjacent[k].first)
              links.push_back({tris[t][(j + 1) % 3], tris[t][(j + 2) % 3]});
        }
      return chain_order(links);
    };

    // 2. Paths, from e.a's node to e.b's. Boundary edges: along M's boundary,
    // in the direction of the quad's edge.
    for (std::size_t e = 0; e < bedges.size(); ++e) {
      const BaseEdge& be = bedges[e];
      if (!be.boundary()) continue;
      const Index from = corner(be.quad[0], be.side[0]), to = corner(be.quad[0], be.side[0] + 1);
      std::vector<Index> p{corner_node[from]};
      for (Index x = next_boundary[p.back()];; x = next_boundary[x]) {
        if (x == kInvalidIndex || p.size() > n)
          return fail("M's boundary breaks off between base vertices " + std::to_string(from) +
                      " and " + std::to_string(to));
        p.push_back(x);
        if (mark[x] == -2) break;
        if (mark[x] != -1) return fail("two base boundary edges run over one part of M's boundary");
        mark[x] = long(e);
      }
      if (p.back() != corner_node[to]) {
        trouble.push_back(corner_node[from]);
        trouble.push_back(corner_node[to]);
      }
      if (p.back() != corner_node[to])
        return fail("M's boundary from base vertex " + std::to_string(from) +
                    " meets another base vertex before " + std::to_string(to) +
                    " (the base domain's boundary does not follow M's)");
      if (from != be.a) std::reverse(p.begin(), p.end());
      path[e] = std::move(p);
      ++st.paths;
    }
    // Each path's first and last steps, chosen before any is traced: the
    // corner's ring of neighbours dealt out to its edges in their cyclic
    // order, spread evenly, turned to fit best the tracked images and (with
    // corner_direction_weight > 0) the directions toward the edges' other
    // corners. Paths that keep to their steps leave every corner in the
    // base's order.
    std::vector<std::array<Index, 2>> step(bedges.size(), {kInvalidIndex, kInvalidIndex});
    std::vector<long> reserved(n, -1);  // ring node -> the edge stepping through it
    for (std::size_t v = 0; v < nbv; ++v) {
      const Index c = corner_node[v];
      if (c == kInvalidIndex) continue;
      const std::vector<Index> ring = ring_of(c);
      const std::vector<Index>& around = edges_around[v];
      const std::size_t k = around.size(), r = ring.size();
      if (r < k + (base_vertex_on_boundary[v] ? 0 : 1) || k == 0)
        return fail("the corner node of base vertex " + std::to_string(v) +
                    " has too few neighbours");
      std::vector<std::size_t> at(k);
      if (base_vertex_on_boundary[v]) {
        // The chain of quads: its two boundary edges at the ring's two ends.
        if (k < 2 || !bedges[around.front()].boundary() || !bedges[around.back()].boundary())
          return fail("the base edges around boundary vertex " + std::to_string(v) +
                      " are out of order");
        for (std::size_t i = 0; i < k; ++i) at[i] = (i * (r - 1) + (k - 1) / 2) / (k - 1);
      } else {
        double best = HUGE_VAL;
        for (std::size_t o = 0; o < r; ++o) {
          double cost = 0;
          for (std::size_t i = 0; i < k; ++i) {
            const Index x = ring[(o + i * r / k) % r];
            cost += guide_of(around[i], x);
            if (corner_direction_weight > 0) {
              // (1 - the cosine of the angle at the corner between the ring
              // node and the other corner.)
              const BaseEdge& be = bedges[around[i]];
              const Vec3 to =
                  node_position[corner_node[be.a == v ? be.b : be.a]] - node_position[c];
              const Vec3 at_x = node_position[x] - node_position[c];
              const double lengths = norm(to) * norm(at_x);
              if (lengths > 0) cost += corner_direction_weight * (1 - dot(to, at_x) / lengths);
            }
          }
          if (cost < best) {
            best = cost;
            for (std::size_t i = 0; i < k; ++i) at[i] = (o + i * r / k) % r;
          }
        }
      }
      for (std::size_t i = 0; i < k; ++i) {
        const Index e = around[i], x = ring[at[i]];
        const int end = bedges[e].a == v ? 0 : 1;
        if (bedges[e].boundary()) {
          const std::vector<Index>& p = path[e];
          if ((end == 0 ? p[1] : p[p.size() - 2]) != x)
            return fail("M's boundary leaves base vertex " + std::to_string(v) +
                        " where its base edges do not");
          continue;
        }
        step[e][end] = x;
        reserved[x] = long(e);
      }
    }

    // Interior edges: routed by negotiation (McMurchie and Ebeling's
    // PathFinder): every path takes its cheapest way from step to step,
    // sharing nodes at a price that rises round after round on the nodes
    // that stay shared, until no two paths share a node. Vertex-disjoint
    // paths on a triangulated surface cannot cross.
    std::vector<double> dist(n), guide(n);
    std::vector<Index> prev(n), stamp(n, 0), guide_stamp(n, 0);
    std::vector<Index> use(n, 0);
    std::vector<float> history(n, 0.0f);
    const std::size_t search_limit =
        std::max<std::size_t>(20000, 30 * n / std::max<std::size_t>(nq, 1));
    std::vector<Index> todo = order;
    double present = 0.5;
    std::vector<Index> shared;
    std::size_t fewest_shared = SIZE_MAX;
    int best_round = 0;
    // One path's way from step to step at the current prices; `strict`: only
    // over nodes no other path uses. False when none is within reach (the
    // way before is kept).
    bool lost = false;
    auto reroute = [&](Index e, bool strict) {
      check_cancel(cancel);
      for (Index x : route[e]) --use[x];
      std::vector<Index> before = std::move(route[e]);
      const Index source = step[e][0], target = step[e][1];
      ++run;
      using Item = std::pair<double, Index>;
      std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
      auto guide_at = [&](Index v) {
        if (guide_stamp[v] != run) {
          guide_stamp[v] = run;
          guide[v] = guide_of(e, v);
        }
        return guide[v];
      };
      // A*: every edge costs at least its length (times the feature weight
      // on a feature edge's path), so the straight distance never
      // overestimates what is left.
      const Vec3 goal = node_position[target];
      const double least = base_feature[e] ? std::min(1.0, options.feature_weight) : 1.0;
      auto ahead = [&](Index v) { return least * norm(node_position[v] - goal); };
      stamp[source] = run;
      dist[source] = 0;
      prev[source] = kInvalidIndex;
      heap.push({ahead(source), source});
      bool found = false;
      std::size_t settled = 0;
      while (!heap.empty() && settled < search_limit) {
        const auto [key, u] = heap.top();
        heap.pop();
        const double d = dist[u];
        if (key > d + ahead(u) * (1 + 1e-12) + 1e-300) continue;  // (stale)
        ++settled;
        if (u == target) {
          found = true;
          break;
        }
        const double gu = guide_at(u);
        for (Index k = g.start[u]; k < g.start[u + 1]; ++k) {
          const Index w = g.adjacent[k].first;
          if (mark[w] != -1 || on_boundary[w] || (reserved[w] != -1 && reserved[w] != long(e)))
            continue;
          if (strict && use[w] > 0) continue;
          const double len = std::max(norm(node_position[w] - node_position[u]), min_length);
          // (Along M's feature edges a feature base edge's path costs little.)
          const double way = base_feature[e] && feature_edge[g.adjacent[k].second]
                                 ? options.feature_weight
                                 : 1 + guide_weight * 0.5 * (gu + guide_at(w));
          const double nd =
              d + len * way * (1 + double(history[w])) * (1 + present * double(use[w]));
          if (stamp[w] != run || nd < dist[w]) {
            stamp[w] = run;
            dist[w] = nd;
            prev[w] = u;
            heap.push({nd + ahead(w), w});
          }
        }
      }
      if (found) {
        for (Index x = target; x != kInvalidIndex; x = prev[x]) route[e].push_back(x);
        std::reverse(route[e].begin(), route[e].end());
      } else {
        route[e] = std::move(before);
        lost = lost || route[e].empty();
      }
      for (Index x : route[e])
        if (++use[x] == 2) shared.push_back(x);
      return found;
    };
    for (int round = 0;; ++round) {
      for (Index e : todo) {
        reroute(e, false);
        if (lost) {
          trouble.push_back(corner_node[bedges[e].a]);
          trouble.push_back(corner_node[bedges[e].b]);
          return fail("no way for the path of base edge " + std::to_string(bedges[e].a) + "-" +
                      std::to_string(bedges[e].b) + " between the corners and M's boundary");
        }
      }
      st.rounds = round + 1;
      std::erase_if(shared, [&](Index x) { return use[x] < 2; });
      if (shared.empty()) break;
      if (shared.size() < fewest_shared) {
        fewest_shared = shared.size();
        best_round = round;
      }
      // (Rounds that no longer lower the sharing are not worth their time.)
      if (round + 1 >= options.max_rounds || round - best_round >= 8) {
        // Last, the paths through shared nodes one after the other, each
        // over nodes no other path uses (in both orders).
        ++run;
        for (Index x : shared) stamp[x] = run;
        std::vector<Index> conflicted;
        for (Index e : order)
          for (Index x : route[e])
            if (stamp[x] == run) {
              conflicted.push_back(e);
              break;
            }
        for (int pass = 0; pass < 2 && !shared.empty(); ++pass) {
          for (Index e : conflicted) reroute(e, true);
          std::erase_if(shared, [&](Index x) { return use[x] < 2; });
          std::reverse(conflicted.begin(), conflicted.end());
        }
        if (shared.empty()) break;
        // More room at the shared nodes and at the corners of the paths
        // through them (a corner a few edges off its place can force two
        // paths across each other).
        ++run;
        for (Index x : shared) {
          trouble.push_back(x);
          stamp[x] = run;
        }
        for (Index e : order)
          for (Index x : route[e])
            if (stamp[x] == run) {
              trouble.push_back(corner_node[bedges[e].a]);
              trouble.push_back(corner_node[bedges[e].b]);
              break;
            }
        return fail("the paths of the base edges still share " + std::to_string(shared.size()) +
                    " nodes after " + std::to_string(round + 1) + " rounds of routing");
      }
      // Reroute the paths through shared nodes, at a higher price.
      for (Index x : shared) history[x] += 1.0f;
      present = std::min(present * 1.5, 1e4);
      ++run;
      for (Index x : shared) stamp[x] = run;
      todo.clear();
      for (Index e : order)
        for (Index x : route[e])
          if (stamp[x] == run) {
            todo.push_back(e);
            break;
          }
    }
  }
  for (Index e : order) {
    std::vector<Index> p{corner_node[bedges[e].a]};
    p.insert(p.end(), route[e].begin(), route[e].end());
    p.push_back(corner_node[bedges[e].b]);
    // Cut chords short: from each node, jump to the furthest later node of
    // the path it has an edge to.
    ++run;
    for (std::size_t i = 0; i < p.size(); ++i) {
      pos_stamp[p[i]] = run;
      pos[p[i]] = Index(i);
    }
    std::vector<Index> cut{p[0]};
    for (std::size_t i = 0; i + 1 < p.size();) {
      std::size_t next = i + 1;
      for (Index k = g.start[p[i]]; k < g.start[p[i] + 1]; ++k) {
        const Index w = g.adjacent[k].first;
        if (pos_stamp[w] == run && pos[w] > next) next = pos[w];
      }
      st.shortcuts += next > i + 1;
      cut.push_back(p[next]);
      i = next;
    }
    for (std::size_t i = 1; i + 1 < cut.size(); ++i) mark[cut[i]] = long(e);
    path[e] = std::move(cut);
    ++st.paths;
  }

  st.route_seconds = seconds_since(t_start);
  t_embed = std::chrono::steady_clock::now();
  embedding = true;
  // 3. Regions: the triangles between the paths.
  std::vector<Index> cut_edge(g.edge_nodes.size(), kInvalidIndex);  // -> base edge
  std::vector<std::vector<double>> arc(bedges.size());
  for (std::size_t e = 0; e < bedges.size(); ++e) {
    const std::vector<Index>& p = path[e];
    if (p.size() < 2) return fail("base edge " + std::to_string(e) + " has no path");
    std::vector<double>& s = arc[e];
    s.assign(p.size(), 0.0);
    for (std::size_t i = 0; i + 1 < p.size(); ++i) {
      const Index ge = g.edge_between(p[i], p[i + 1]);
      if (ge == kInvalidIndex) return fail("a path steps between nodes without an edge");
      cut_edge[ge] = Index(e);
      s[i + 1] = s[i] + std::max(norm(node_position[p[i + 1]] - node_position[p[i]]), min_length);
    }
    for (double& x : s) x /= s.back();
    s.back() = 1.0;
  }
  for (std::size_t ge = 0; ge < g.edge_nodes.size(); ++ge)
    if (g.boundary_edge(Index(ge)) && cut_edge[ge] == kInvalidIndex)
      return fail("a boundary loop of M is not on the base domain's boundary");
  std::vector<Index> region_of_tri(tris.size(), kInvalidIndex);
  std::vector<Index> region_quad;               // per region
  std::vector<std::vector<Index>> region_tris;  // per region
  std::vector<Index> quad_region(nq, kInvalidIndex);
  {
    std::vector<Index> node_seen(n, kInvalidIndex), edge_seen(g.edge_nodes.size(), kInvalidIndex);
    for (std::size_t t0 = 0; t0 < tris.size(); ++t0) {
      if (region_of_tri[t0] != kInvalidIndex) continue;
      check_cancel(cancel);
      const Index r = Index(region_tris.size());
      std::vector<Index> list{Index(t0)};
      region_of_tri[t0] = r;
      std::vector<Index> sides;  // base edges around
      std::size_t nodes = 0, edges = 0;
      for (std::size_t i = 0; i < list.size(); ++i) {
        const Index t = list[i];
        for (int k = 0; k < 3; ++k) {
          const Index v = tris[t][k], ge = g.tri_edges[t][k];
          if (node_seen[v] != r) {
            node_seen[v] = r;
            ++nodes;
          }
          if (edge_seen[ge] != r) {
            edge_seen[ge] = r;
            ++edges;
          }
          if (cut_edge[ge] != kInvalidIndex) {
            if (std::find(sides.begin(), sides.end(), cut_edge[ge]) == sides.end())
              sides.push_back(cut_edge[ge]);
            continue;
          }
          const Index other = g.edge_tris[ge][0] == t ? g.edge_tris[ge][1] : g.edge_tris[ge][0];
          if (other != kInvalidIndex && region_of_tri[other] == kInvalidIndex) {
            region_of_tri[other] = r;
            list.push_back(other);
          }
        }
      }
      const long euler = long(nodes) - long(edges) + long(list.size());
      if (euler != 1)
        return fail("a region of " + std::to_string(list.size()) +
                    " triangles between the paths is not a disk (Euler characteristic " +
                    std::to_string(euler) + ")");
      if (sides.size() != 4)
        return fail("a region of " + std::to_string(list.size()) + " triangles is bounded by " +
                    std::to_string(sides.size()) + " base edges' paths, not a quad's four");
      Index quad = kInvalidIndex;
      for (int s = 0; s < 2; ++s) {
        const Index q = bedges[sides[0]].quad[s];
        if (q == kInvalidIndex) continue;
        bool all = true;
        for (Index e : sides)
          all = all &&
                std::find(&quad_edge[4 * q], &quad_edge[4 * q] + 4, e) != &quad_edge[4 * q] + 4;
        if (all) quad = q;
      }
      if (quad == kInvalidIndex)
        return fail("a region is bounded by the paths of four base edges of no one quad");
      if (quad_region[quad] != kInvalidIndex)
        return fail("base quad " + std::to_string(quad) + " has two regions");
      // On the quad's side of its paths: a triangle on a path keeps the
      // path's direction when the quad runs the edge from e.a to e.b.
      for (Index t : list) {
        bool checked = false;
        for (int k = 0; k < 3 && !checked; ++k) {
          const Index e = cut_edge[g.tri_edges[t][k]];
          if (e == kInvalidIndex) continue;
          int side = -1;
          for (int s = 0; s < 2; ++s)
            if (bedges[e].quad[s] == quad) side = bedges[e].side[s];
          const bool quad_forward = corner(quad, side) == bedges[e].a;
          const std::vector<Index>& p = path[e];
          const auto at = std::find(p.begin(), p.end(), tris[t][k]);
          const bool path_forward = at + 1 < p.end() && *(at + 1) == tris[t][(k + 1) % 3];
          if (quad_forward != path_forward)
            return fail("the region of base quad " + std::to_string(quad) +
                        " lies on the wrong side of its paths");
          checked = true;
        }
        if (checked) break;
      }
      quad_region[quad] = r;
      region_quad.push_back(quad);
      region_tris.push_back(std::move(list));
    }
  }
  st.regions = region_tris.size();
  for (std::size_t q = 0; q < nq; ++q)
    if (quad_region[q] == kInvalidIndex)
      return fail("base quad " + std::to_string(q) + " has no region of M");

  // 4. Embedding, region by region.
  std::vector<double> weight(g.edge_nodes.size(), 0.0);
  for (std::size_t ge = 0; ge < g.edge_nodes.size(); ++ge)
    if (!g.boundary_edge(Index(ge)))
      weight[ge] = edge_weight(g, tris, node_position, Index(ge), min_length);
  std::vector<BasePoint> result = node_base;
  std::vector<Index> local(n, kInvalidIndex);
  std::vector<std::size_t> flipped(region_tris.size(), 0), degenerate(region_tris.size(), 0);
  std::vector<int> iterations(region_tris.size(), 0);
  std::vector<char> converged(region_tris.size(), 1);
  auto border_uv = [&](Index quad, std::unordered_map<Index, Vec2>& out) {
    for (int k = 0; k < 4; ++k) {
      const Index e = quad_edge[4 * quad + k];
      const bool forward = corner(quad, k) == bedges[e].a;
      const std::vector<Index>& p = path[e];
      for (std::size_t i = 0; i < p.size(); ++i) {
        const double s = forward ? arc[e][i] : 1 - arc[e][i];
        out[p[i]] = lerp(kCorner[k], kCorner[(k + 1) % 4], s);
      }
    }
  };
  // (Largest regions first: they bound the time the threads take.)
  std::vector<std::size_t> by_size(region_tris.size());
  for (std::size_t r = 0; r < by_size.size(); ++r) by_size[r] = r;
  std::stable_sort(by_size.begin(), by_size.end(), [&](std::size_t a, std::size_t b) {
    return region_tris[a].size() > region_tris[b].size();
  });
  detail::parallel_chunks(
      region_tris.size(), 1, options.threads, [&](std::size_t r0, std::size_t r1) {
        for (std::size_t ri = r0; ri < r1; ++ri) {
          const std::size_t r = by_size[ri];
          check_cancel(cancel);
          const Index quad = region_quad[r];
          std::unordered_map<Index, Vec2> border;
          border_uv(quad, border);
          std::vector<Index> inner;
          for (Index t : region_tris[r])
            for (Index v : tris[t])
              if (local[v] == kInvalidIndex && !border.count(v)) {
                local[v] = Index(inner.size());
                inner.push_back(v);
              }
          const std::size_t m = inner.size();
          // Rows of the system: diag_i x_i - sum_j w_ij x_j = sum_border w_ij b_j.
          detail::LaplacianMatrix a;
          a.row.assign(m + 1, 0);
          a.diag.assign(m, 0.0);
          std::vector<double> bu(m, 0.0), bv(m, 0.0);
          for (std::size_t i = 0; i < m; ++i) {
            const Index v = inner[i];
            for (Index k = g.start[v]; k < g.start[v + 1]; ++k) {
              const auto [w, ge] = g.adjacent[k];
              const double wt = weight[ge];
              a.diag[i] += wt;
              const auto b = border.find(w);
              if (b != border.end()) {
                bu[i] += wt * b->second.u;
                bv[i] += wt * b->second.v;
              } else {
                a.col.push_back(local[w]);
                a.val.push_back(wt);
              }
            }
            a.row[i + 1] = Index(a.col.size());
          }
          std::vector<double> xu(m), xv(m);
          std::vector<char> tracked(m, 0);
          for (std::size_t i = 0; i < m; ++i) {
            const std::optional<Vec2> c = charts.to_chart(quad, node_base[inner[i]]);
            xu[i] = c ? std::clamp(c->u, 0.0, 1.0) : 0.5;
            xv[i] = c ? std::clamp(c->v, 0.0, 1.0) : 0.5;
            tracked[i] = c.has_value();
          }
          const std::vector<double> guide_u = xu, guide_v = xv;
          // Conjugate gradients, multigrid-preconditioned (the matrix is
          // symmetric and, with the border fixed, positive definite).
          const detail::LaplacianSolver solver(std::move(a));
          auto solve = [&](std::vector<double>& x, const std::vector<double>& b) {
            return solver.solve(x, b, options.cg_tolerance, options.cg_max_iterations, cancel);
          };
          // (u and v side by side: one region can hold most of M.)
          int iu = 0, iv = 0;
          detail::parallel_chunks(
              2, 1, m > 20000 ? options.threads : 1, [&](std::size_t k0, std::size_t k1) {
                for (std::size_t k = k0; k < k1; ++k)
                  (k == 0 ? iu : iv) = m == 0 ? 0 : k == 0 ? solve(xu, bu) : solve(xv, bv);
              });
          iterations[r] = std::max(std::abs(iu), std::abs(iv));
          converged[r] = iu >= 0 && iv >= 0;
          auto uv_of = [&](Index v) {
            // (Inside nodes have a local index, border nodes never do.)
            const Index i = local[v];
            return i != kInvalidIndex ? Vec2{xu[i], xv[i]} : border.find(v)->second;
          };
          auto count = [&] {
            flipped[r] = degenerate[r] = 0;
            for (Index t : region_tris[r]) {
              const double a = signed_area(uv_of(tris[t][0]), uv_of(tris[t][1]), uv_of(tris[t][2]));
              flipped[r] += a < 0;
              degenerate[r] += a == 0;
            }
          };
          count();
          // Back toward the tracked map, as far as every triangle around a node
          // stays the right way up: the embedding keeps its border and its
          // orientation (so it stays one-to-one), and takes the tracked map's
          // distribution of M where that is not folded (Tutte's spreads area
          // unevenly over a curved region).
          if (flipped[r] == 0 && degenerate[r] == 0 && options.pull_sweeps > 0 && m > 0) {
            std::vector<Index> start(m + 1, 0), items;
            for (Index t : region_tris[r])
              for (Index v : tris[t])
                if (local[v] != kInvalidIndex) ++start[local[v] + 1];
            for (std::size_t i = 0; i < m; ++i) start[i + 1] += start[i];
            items.resize(start[m]);
            std::vector<Index> fill(start.begin(), start.end() - 1);
            for (Index t : region_tris[r])
              for (Index v : tris[t])
                if (local[v] != kInvalidIndex) items[fill[local[v]]++] = t;
            const double min_area = 1e-14;
            for (int sweep = 0; sweep < options.pull_sweeps; ++sweep) {
              std::size_t moved = 0;
              for (std::size_t i = 0; i < m; ++i) {
                if (!tracked[i]) continue;
                const double u0 = xu[i], v0 = xv[i];
                const double du = guide_u[i] - u0, dv = guide_v[i] - v0;
                if (du * du + dv * dv < 1e-24) continue;
                for (double step : {1.0, 0.5, 0.25, 0.125}) {
                  xu[i] = u0 + step * du;
                  xv[i] = v0 + step * dv;
                  bool ok = true;
                  for (Index k = start[i]; k < start[i + 1] && ok; ++k) {
                    const auto& t = tris[items[k]];
                    ok = signed_area(uv_of(t[0]), uv_of(t[1]), uv_of(t[2])) > min_area;
                  }
                  if (ok) {
                    ++moved;
                    break;
                  }
                  xu[i] = u0;
                  xv[i] = v0;
                }
              }
              if (moved == 0) break;
            }
            count();
          }
          for (std::size_t i = 0; i < m; ++i)
            result[inner[i]] = {quad, std::clamp(xu[i], 0.0, 1.0), std::clamp(xv[i], 0.0, 1.0)};
        }
      });
  // The border nodes, in the frame of one quad on their edge.
  for (std::size_t e = 0; e < bedges.size(); ++e) {
    const Index quad = bedges[e].quad[0];
    const int k = bedges[e].side[0];
    const bool forward = corner(quad, k) == bedges[e].a;
    for (std::size_t i = 0; i < path[e].size(); ++i) {
      const double s = forward ? arc[e][i] : 1 - arc[e][i];
      const Vec2 uv = lerp(kCorner[k], kCorner[(k + 1) % 4], s);
      result[path[e][i]] = {quad, uv.u, uv.v};
    }
  }
  for (std::size_t r = 0; r < region_tris.size(); ++r) {
    st.flipped += flipped[r];
    st.degenerate += degenerate[r];
    st.cg_iterations = std::max(st.cg_iterations, iterations[r]);
    st.cg_unconverged += !converged[r];
  }
  st.bijective = st.flipped == 0 && st.degenerate == 0;
  if (out && st.bijective) {
    out->corner = corner_node;
    out->edges.clear();
    out->path.clear();
    for (std::size_t e = 0; e < bedges.size(); ++e) {
      out->edges.push_back({bedges[e].a, bedges[e].b});
      out->path.push_back(path[e]);
    }
  }
  node_base = std::move(result);
  st.embed_seconds = seconds_since(t_embed);
  return st;
}

// Splits the marked triangles 1-to-4 at their edges' midpoints, and as many
// more as keep the triangulation conforming (a triangle with two split edges
// is split 1-to-4 too, one with one split edge 1-to-2). A new node lies at
// its edge's midpoint on M, and its base point halfway between its ends'
// (in the first end's frame): only the layout's guide.
void refine_triangles(const BaseCharts& charts, const std::vector<char>& marked,
                      std::vector<Vec3>& node_position, std::vector<BasePoint>& node_base,
                      std::vector<std::array<Index, 3>>& tris,
                      std::vector<std::array<Index, 2>>& feature_nodes,
                      std::unordered_map<std::uint64_t, Index>* midpoints = nullptr,
                      const std::vector<char>* split_edges = nullptr) {
  const TriangleGraph g = build_graph(node_base.size(), tris);
  std::vector<char> split(g.edge_nodes.size(), 0);
  for (std::size_t t = 0; t < tris.size(); ++t)
    if (marked[t])
      for (Index e : g.tri_edges[t]) split[e] = 1;
  // (Edges to split besides, by build_graph's numbering.)
  if (split_edges)
    for (std::size_t e = 0; e < split.size() && e < split_edges->size(); ++e)
      split[e] = split[e] || (*split_edges)[e];
  for (bool changed = true; changed;) {
    changed = false;
    for (std::size_t t = 0; t < tris.size(); ++t) {
      const auto& te = g.tri_edges[t];
      const int count = split[te[0]] + split[te[1]] + split[te[2]];
      if (count == 2) {
        split[te[0]] = split[te[1]] = split[te[2]] = 1;
        changed = true;
      }
    }
  }
  std::vector<Index> mid(g.edge_nodes.size(), kInvalidIndex);
  for (std::size_t e = 0; e < g.edge_nodes.size(); ++e) {
    if (!split[e]) continue;
    const auto [a, b] = g.edge_nodes[e];
    mid[e] = Index(node_position.size());
    if (midpoints) (*midpoints)[(std::uint64_t(a) << 32) | b] = mid[e];
    node_position.push_back((node_position[a] + node_position[b]) * 0.5);
    BasePoint p = node_base[a];
    if (p.quad != kInvalidIndex) {
      const std::optional<Vec2> c = charts.to_chart(p.quad, node_base[b]);
      if (c) p = charts.from_chart(p.quad, lerp(Vec2{p.u, p.v}, *c, 0.5));
    }
    node_base.push_back(p);
  }
  // A split feature edge goes on as its two halves.
  std::vector<std::array<Index, 2>> halves;
  for (const auto& [a, b] : feature_nodes) {
    const Index ge =
        a < node_base.size() && b < node_base.size() ? g.edge_between(a, b) : kInvalidIndex;
    if (ge != kInvalidIndex && mid[ge] != kInvalidIndex) {
      halves.push_back({a, mid[ge]});
      halves.push_back({mid[ge], b});
    } else {
      halves.push_back({a, b});
    }
  }
  feature_nodes = std::move(halves);
  std::vector<std::array<Index, 3>> out;
  out.reserve(tris.size() + 3 * std::size_t(std::count(marked.begin(), marked.end(), 1)));
  for (std::size_t t = 0; t < tris.size(); ++t) {
    const auto& v = tris[t];
    const auto& te = g.tri_edges[t];
    const Index m0 = mid[te[0]], m1 = mid[te[1]], m2 = mid[te[2]];  // on v0v1, v1v2, v2v0
    const int count = (m0 != kInvalidIndex) + (m1 != kInvalidIndex) + (m2 != kInvalidIndex);
    if (count == 0) {
      out.push_back(v);
    } else if (count == 3) {
      out.push_back({v[0], m0, m2});
      out.push_back({m0, v[1], m1});
      out.push_back({m2, m1, v[2]});
      out.push_back({m0, m1, m2});
    } else {
      for (int k = 0; k < 3; ++k) {
        const Index m = mid[te[k]];
        if (m == kInvalidIndex) continue;
        out.push_back({v[k], m, v[(k + 2) % 3]});
        out.push_back({m, v[(k + 1) % 3], v[(k + 2) % 3]});
      }
    }
  }
  tris = std::move(out);
}

std::uint64_t pair_key(Index a, Index b) {
  return (std::uint64_t(a) << 32) | b;
}

// The layout of a finer domain carried down to a coarser one step by step
// (see layout_by_replay): the current domain's corners and paths on M, by
// the simplifier's vertex ids.
class Replayer {
 public:
  Replayer(const BaseCharts& charts, std::vector<Vec3>& x, std::vector<BasePoint>& base_points,
           std::vector<std::array<Index, 3>>& tris)
      : charts_(charts), x_(x), base_points_(base_points), tris_(tris) {
    BoundingBox box;
    for (const Vec3& p : x_) box.extend(p);
    min_length_ = 1e-12 * std::max(box.diagonal(), 1e-300);
  }

  std::string failure;
  std::size_t steps = 0, refinements = 0, nodes_added = 0;

  // The steps that change the domain's quads (not smoothing moves).
  static std::size_t total_steps(const std::vector<DomainStep>& list) {
    std::size_t count = 0;
    for (const DomainStep& step : list) count += !step.moves_only();
    return count;
  }

  bool start(const PolyMesh& fine, const std::vector<Index>& vertex_ids,
             const std::vector<Index>& quad_ids, const LayoutPaths& layout) {
    if (vertex_ids.size() != fine.num_vertices() || quad_ids.size() != fine.num_faces() ||
        layout.corner.size() != fine.num_vertices() || layout.edges.size() != layout.path.size())
      return fail("the finer level's layout does not fit its domain");
    for (std::size_t v = 0; v < vertex_ids.size(); ++v) corner_[vertex_ids[v]] = layout.corner[v];
    for (std::size_t i = 0; i < layout.edges.size(); ++i) {
      const Index a = vertex_ids[layout.edges[i][0]], b = vertex_ids[layout.edges[i][1]];
      std::vector<Index> p = layout.path[i];
      if (a > b) std::reverse(p.begin(), p.end());
      path_[{std::min(a, b), std::max(a, b)}] = std::move(p);
    }
    for (std::size_t f = 0; f < fine.num_faces(); ++f) {
      if (fine.face_size(f) != 4) return fail("the finer level is not quad-only");
      std::array<Index, 4> q;
      for (int k = 0; k < 4; ++k) q[k] = vertex_ids[fine.face_vertices(f)[k]];
      quad_[quad_ids[f]] = q;
    }
    rebuild();
    return true;
  }

  // One step of the simplification: B's quads replaced by A's over the same
  // rim. B's region of M (the triangles inside its rim's paths) loses B's
  // inside paths and corners, and gets A's, drawn into it as straight
  // lines (cut_inside). The paths of a straight-line drawing do not cross,
  // so the layout after the step is the new domain's, a region for each
  // quad, as it was before it.
  bool apply(const DomainStep& step) {
    if (step.moves_only()) return true;
    ++steps;
    for (const DomainStepQuad& q : step.before) {
      const auto it = quad_.find(q.id);
      if (it == quad_.end() || it->second != q.v)
        return fail("a replayed step removes a quad the domain does not have");
    }
    const Sides b = sides(step.before), a = sides(step.after);
    if (b.rim != a.rim) return fail("a replayed step changes its region's rim");
    if (a.rim.empty()) return fail("a replayed step has no rim");
    for (const auto& e : b.inside_edges)
      if (!path_.count(e)) return fail("a replayed step removes an edge without a path");
    for (Index v : b.inside_vertices)
      if (!corner_.count(v)) return fail("a replayed step removes a vertex without a corner");
    for (const auto& e : b.inside_edges) path_.erase(e);
    for (Index v : b.inside_vertices) corner_.erase(v);
    if (!cut_inside(step.after, a)) return false;
    for (const DomainStepQuad& q : step.before) quad_.erase(q.id);
    for (const DomainStepQuad& q : step.after) quad_[q.id] = q.v;
    return true;
  }
  // The layout of `base` (vertex ids per base vertex), if the replay ended on it.
  bool finish(const PolyMesh& base, const std::vector<Index>& vertex_ids,
              const std::vector<Index>& quad_ids, LayoutPaths& out) {
    if (quad_ids.size() != base.num_faces() || quad_.size() != base.num_faces())
      return fail("the replay did not end on the base domain");
    for (std::size_t f = 0; f < base.num_faces(); ++f) {
      const auto it = quad_.find(quad_ids[f]);
      bool same = it != quad_.end();
      for (int k = 0; k < 4 && same; ++k)
        same = it->second[k] == vertex_ids[base.face_vertices(f)[k]];
      if (!same) return fail("the replay did not end on the base domain");
    }
    out.corner.assign(base.num_vertices(), kInvalidIndex);
    for (std::size_t v = 0; v < base.num_vertices(); ++v) {
      const auto it = corner_.find(vertex_ids[v]);
      if (it == corner_.end()) return fail("a base vertex has no corner after the replay");
      out.corner[v] = it->second;
    }
    out.edges.clear();
    out.path.clear();
    for (std::size_t f = 0; f < base.num_faces(); ++f)
      for (int k = 0; k < 4; ++k) {
        const Index u = base.face_vertices(f)[k], w = base.face_vertices(f)[(k + 1) % 4];
        if (u > w) continue;  // (each edge once, from its lower vertex)
        std::vector<Index> p = oriented(vertex_ids[u], vertex_ids[w]);
        if (p.empty()) return fail("a base edge has no path after the replay");
        out.edges.push_back({u, w});
        out.path.push_back(std::move(p));
      }
    // (Boundary edges are found once only above; the other half of the
    // quads' edges comes from the neighbour's side.)
    for (std::size_t f = 0; f < base.num_faces(); ++f)
      for (int k = 0; k < 4; ++k) {
        const Index u = base.face_vertices(f)[k], w = base.face_vertices(f)[(k + 1) % 4];
        if (u < w) continue;
        const std::array<Index, 2> e{w, u};
        if (std::find(out.edges.begin(), out.edges.end(), e) != out.edges.end()) continue;
        std::vector<Index> p = oriented(vertex_ids[w], vertex_ids[u]);
        if (p.empty()) return fail("a base edge has no path after the replay");
        out.edges.push_back(e);
        out.path.push_back(std::move(p));
      }
    return true;
  }

 private:
  using Edge = std::array<Index, 2>;  // (low, high) vertex ids
  struct Sides {
    std::vector<Edge> rim;           // directed, sorted
    std::vector<Edge> inside_edges;  // undirected (low, high), sorted
    std::vector<Index> inside_vertices;
    std::vector<Index> rim_vertices;
  };
  static Sides sides(const std::vector<DomainStepQuad>& quads) {
    std::vector<Edge> directed;
    for (const DomainStepQuad& q : quads)
      for (int k = 0; k < 4; ++k) directed.push_back({q.v[k], q.v[(k + 1) % 4]});
    std::sort(directed.begin(), directed.end());
    Sides s;
    std::vector<Index> all;
    for (const Edge& e : directed) {
      all.push_back(e[0]);
      if (std::binary_search(directed.begin(), directed.end(), Edge{e[1], e[0]})) {
        if (e[0] < e[1]) s.inside_edges.push_back(e);
      } else {
        s.rim.push_back(e);
        s.rim_vertices.push_back(e[0]);
        s.rim_vertices.push_back(e[1]);
      }
    }
    auto unique_sorted = [](std::vector<Index>& v) {
      std::sort(v.begin(), v.end());
      v.erase(std::unique(v.begin(), v.end()), v.end());
    };
    unique_sorted(all);
    unique_sorted(s.rim_vertices);
    for (Index v : all)
      if (!std::binary_search(s.rim_vertices.begin(), s.rim_vertices.end(), v))
        s.inside_vertices.push_back(v);
    return s;
  }

  bool fail(std::string why) {
    if (failure.empty()) failure = std::move(why);
    return false;
  }

  // The path of edge (u, w) from u's corner to w's (empty if none).
  std::vector<Index> oriented(Index u, Index w) const {
    const auto it = path_.find({std::min(u, w), std::max(u, w)});
    if (it == path_.end()) return {};
    std::vector<Index> p = it->second;
    if (u > w) std::reverse(p.begin(), p.end());
    return p;
  }
  // The graph anew (after splits).
  void rebuild() { g_ = build_graph(x_.size(), tris_); }
  // The triangles inside the rim's paths (the region on their left).
  std::vector<Index> region(const std::vector<Edge>& rim) {
    std::vector<char> cut(g_.edge_nodes.size(), 0);
    Index seed = kInvalidIndex;
    for (const Edge& e : rim) {
      const std::vector<Index> p = oriented(e[0], e[1]);
      for (std::size_t i = 0; i + 1 < p.size(); ++i) {
        const Index ge = g_.edge_between(p[i], p[i + 1]);
        if (ge == kInvalidIndex) return {};
        cut[ge] = 1;
        if (seed == kInvalidIndex)
          for (Index t : g_.edge_tris[ge])
            if (t != kInvalidIndex)
              for (int k = 0; k < 3; ++k)
                if (tris_[t][k] == p[i] && tris_[t][(k + 1) % 3] == p[i + 1]) seed = t;
      }
    }
    if (seed == kInvalidIndex) return {};
    std::vector<char> in(tris_.size(), 0);
    std::vector<Index> list{seed};
    in[seed] = 1;
    for (std::size_t i = 0; i < list.size(); ++i)
      for (Index ge : g_.tri_edges[list[i]]) {
        if (cut[ge]) continue;
        for (Index t : g_.edge_tris[ge])
          if (t != kInvalidIndex && !in[t]) {
            in[t] = 1;
            list.push_back(t);
          }
      }
    return list;
  }

  // Splits the marked triangles 1-to-4 and the flagged edges at their
  // midpoints (refine_triangles), the paths carried over the midpoints.
  void refine(const std::vector<char>& marked, const std::vector<char>& split) {
    const std::size_t before = x_.size();
    std::unordered_map<std::uint64_t, Index> mid;
    std::vector<std::array<Index, 2>> no_features;
    refine_triangles(charts_, marked, x_, base_points_, tris_, no_features, &mid, &split);
    for (auto& [e, p] : path_) {
      std::vector<Index> q{p[0]};
      for (std::size_t i = 0; i + 1 < p.size(); ++i) {
        const auto it = mid.find(pair_key(std::min(p[i], p[i + 1]), std::max(p[i], p[i + 1])));
        if (it != mid.end()) q.push_back(it->second);
        q.push_back(p[i + 1]);
      }
      p = std::move(q);
    }
    ++refinements;
    nodes_added += x_.size() - before;
    rebuild();
  }

  // A's inside drawn into B's region as straight lines: the region's
  // triangles embedded in the plane with the rim's corners on a circle
  // (Tutte's embedding with mean-value weights, one-to-one for a disk on a
  // convex polygon without chords, Floater 2003), A's quads drawn inside
  // the same polygon (Tutte's embedding of the quads, each split along a
  // diagonal), and each inside edge of A cut into the region's triangles
  // along its segment: the triangles it crosses are split where it crosses
  // their edges. The segments of a straight-line drawing do not cross, so
  // the paths do not either, and each leaves and enters its corners in the
  // drawing's order round them; no search, no room to find. A rim that
  // passes a vertex twice (pinched) has a polygon corner for each passage,
  // the region cut open there. False (nothing changed but chord splits)
  // where the rim is not one loop or the embedding folds in rounding.
  bool cut_inside(const std::vector<DomainStepQuad>& quads, const Sides& a) {
    Passages rim;
    Plane plane;
    Drawing drawing;
    if (!rim_passages(quads, a, rim) || !lay_out_region(a, rim, plane) ||
        !draw_quads(quads, a, rim, plane, drawing))
      return false;
    CutMesh mesh(plane);
    // A's inside vertices: a node each, in the triangle under its drawing.
    const std::size_t k = rim.vertex.size(), n_draw = drawing.pos.size();
    std::vector<Index> node_of(n_draw, kInvalidIndex);  // drawing node -> local node
    for (std::size_t j = 0; j < k; ++j) node_of[j] = Index(plane.corner_at[j]);
    for (std::size_t v = k; v < n_draw; ++v)
      if ((node_of[v] = mesh.insert(drawing.pos[v])) == kInvalidIndex)
        return fail("a new vertex falls outside the region");
    if (!drawing.holds()) return fail("the new quads' drawing folds once its vertices are placed");
    // Each inside edge of A, from one end's node to the other's.
    std::vector<std::pair<Edge, std::vector<Index>>> made;
    for (const Edge& e : a.inside_edges) {
      const auto i0 = drawing.end.find(pair_key(e[0], e[1]));
      const auto i1 = drawing.end.find(pair_key(e[1], e[0]));
      if (i0 == drawing.end.end() || i1 == drawing.end.end())
        return fail("an inside edge has no quad");
      std::vector<Index> p;
      std::string why = mesh.cut(node_of[i0->second], node_of[i1->second], p);
      if (!why.empty()) return fail(std::move(why));
      made.push_back({e, std::move(p)});
    }
    // Written back: new nodes, the region's triangles, corners and paths.
    const std::size_t nodes_before = x_.size();
    std::vector<Index>& gid = plane.gid;
    for (std::size_t i = 0; i < gid.size(); ++i)
      if (gid[i] == kInvalidIndex) {
        gid[i] = Index(x_.size());
        x_.push_back(plane.x[i]);
        base_points_.push_back(BasePoint{});
      }
    for (std::size_t i = 0; i < plane.tris.size(); ++i) {
      const auto& l = plane.tris[i];
      const std::array<Index, 3> t{gid[l[0]], gid[l[1]], gid[l[2]]};
      if (i < plane.region.size())
        tris_[plane.region[i]] = t;
      else
        tris_.push_back(t);
    }
    for (std::size_t v = k; v < n_draw; ++v) corner_[a.inside_vertices[v - k]] = gid[node_of[v]];
    for (auto& [e, p] : made) {
      for (Index& x : p) x = gid[x];
      if (e[0] > e[1]) std::reverse(p.begin(), p.end());  // (stored from the lower id's corner)
      path_[{std::min(e[0], e[1]), std::max(e[0], e[1])}] = std::move(p);
    }
    nodes_added += x_.size() - nodes_before;
    rebuild();
    return true;
  }

  // The rim of a step in order, as passages: from an edge into u, round u
  // through A's quads to the rim edge out of it. A vertex the rim passes
  // twice has two passages, each with its wedge of A's quads' corners.
  struct Passages {
    std::vector<Index> vertex;                          // per passage, in the rim's order
    std::unordered_map<std::uint64_t, std::size_t> of;  // (u, next corner in a quad) -> passage
  };
  bool rim_passages(const std::vector<DomainStepQuad>& quads, const Sides& a, Passages& out) {
    const std::size_t k = a.rim.size();
    // A's quads by their directed edges: (quad, corner of the edge's start).
    std::unordered_map<std::uint64_t, std::pair<std::size_t, int>> quad_edge;
    for (std::size_t qi = 0; qi < quads.size(); ++qi)
      for (int c = 0; c < 4; ++c)
        quad_edge[pair_key(quads[qi].v[c], quads[qi].v[(c + 1) % 4])] = {qi, c};
    auto is_rim = [&](Index p, Index q) { return !quad_edge.count(pair_key(q, p)); };
    Index p = a.rim[0][0], u = a.rim[0][1];
    for (std::size_t j = 0; j < k; ++j) {
      // (Passage j + 1 mod k is u's, arriving from p.)
      auto it = quad_edge.find(pair_key(p, u));
      if (it == quad_edge.end()) return fail("a rim edge has no quad");
      Index x = kInvalidIndex;
      for (int guard = 0; guard < 64; ++guard) {
        const auto& q = quads[it->second.first];
        const int c = (it->second.second + 1) % 4;  // u's corner
        x = q.v[(c + 1) % 4];
        out.of[pair_key(u, x)] = (j + 1) % k;
        if (is_rim(u, x)) break;
        it = quad_edge.find(pair_key(x, u));
        x = kInvalidIndex;
      }
      if (x == kInvalidIndex) return fail("no way round a rim vertex");
      out.vertex.push_back(u);
      p = u;
      u = x;
    }
    if (p != a.rim[0][0] || u != a.rim[0][1]) return fail("the rim is not one loop");
    // (vertex[j] is passage j + 1's: rotated so that it is j's.)
    std::rotate(out.vertex.begin(), out.vertex.end() - 1, out.vertex.end());
    return true;
  }

  // A step's region of M in the plane: local nodes (the rim's nodes first,
  // one per passage, then the inside's), their ids in M (kInvalidIndex for
  // nodes the cuts make), positions on M and in the plane, the triangles
  // over local nodes (the first `region.size()` replace M's triangles
  // `region`, the rest are added), and the rim's corners.
  struct Plane {
    std::vector<Index> gid, region;
    std::vector<Vec3> x;
    std::vector<Vec2> uv;
    std::vector<std::array<Index, 3>> tris;
    std::size_t ring = 0;                // local nodes below this are the rim's
    std::vector<std::size_t> corner_at;  // per passage, its local node
    std::vector<Vec2> corner_uv;         // per passage, on the unit circle
  };
  bool lay_out_region(const Sides& a, const Passages& rim, Plane& out) {
    const std::size_t k = rim.vertex.size();
    // The rim's nodes in order (a node twice on a pinched rim), each with
    // the side it is on (a corner: the side it starts); chords (edges of
    // the region between two nodes of one side, not along it) split until
    // there are none.
    std::vector<Index> ring;
    std::vector<std::size_t> side, corner_at(k);
    std::vector<Index> tri_list;
    std::unordered_map<Index, std::vector<std::size_t>> at_ring;
    for (int round = 0;; ++round) {
      ring.clear();
      side.clear();
      at_ring.clear();
      for (std::size_t j = 0; j < k; ++j) {
        const std::vector<Index> p = oriented(rim.vertex[j], rim.vertex[(j + 1) % k]);
        if (p.size() < 2) return fail("a rim edge has no path");
        corner_at[j] = ring.size();
        for (std::size_t i = 0; i + 1 < p.size(); ++i) {
          auto& list = at_ring[p[i]];
          if (!list.empty() && i > 0) return fail("the rim's paths pass a node twice");
          list.push_back(ring.size());
          ring.push_back(p[i]);
          side.push_back(j);
        }
      }
      tri_list = region(a.rim);
      if (tri_list.empty()) return fail("the rim's region is empty");
      const std::size_t n_ring = ring.size();
      auto on_side = [&](std::size_t i, std::size_t j) {
        return side[i] == j || i == (corner_at[(j + 1) % k]);
      };
      std::vector<char> split(g_.edge_nodes.size(), 0);
      std::size_t chords = 0;
      for (Index t : tri_list)
        for (int c = 0; c < 3; ++c) {
          const auto i0 = at_ring.find(tris_[t][c]), i1 = at_ring.find(tris_[t][(c + 1) % 3]);
          if (i0 == at_ring.end() || i1 == at_ring.end()) continue;
          bool along = false, common = false;
          for (std::size_t x : i0->second)
            for (std::size_t y : i1->second) {
              along = along || (x + 1) % n_ring == y || (y + 1) % n_ring == x;
              for (std::size_t j : {side[x], side[y]})
                common = common || (on_side(x, j) && on_side(y, j));
            }
          if (along || !common) continue;
          const Index ge = g_.tri_edges[t][c];
          chords += !split[ge];
          split[ge] = 1;
        }
      if (chords == 0) break;
      if (round >= 6) return fail("chords left after six rounds of splits");
      refine(std::vector<char>(tris_.size(), 0), split);
    }
    const std::size_t n_ring = ring.size();
    // Each triangle's corners on the rim by the fan of the passage they
    // are in (from the rim's edge out of the node, counter-clockwise to its
    // edge in).
    std::vector<Index> gid(ring.begin(), ring.end());
    std::unordered_map<std::uint64_t, Index> fan;  // (triangle, node) -> local id
    auto corner_of = [&](Index t, Index v) {
      return tris_[t][0] == v ? 0 : tris_[t][1] == v ? 1 : 2;
    };
    for (std::size_t i = 0; i < n_ring; ++i) {
      const Index c = ring[i], next = ring[(i + 1) % n_ring];
      const Index before = ring[(i + n_ring - 1) % n_ring];
      const Index ge = g_.edge_between(c, next);
      if (ge == kInvalidIndex) return fail("a rim path steps without an edge");
      Index t = kInvalidIndex;
      for (Index tt : g_.edge_tris[ge])
        if (tt != kInvalidIndex && tris_[tt][(corner_of(tt, c) + 1) % 3] == next) t = tt;
      for (std::size_t guard = 0;; ++guard) {
        if (t == kInvalidIndex || guard > 4096) return fail("a rim node's fan does not close");
        fan[pair_key(t, c)] = Index(i);
        const Index y = tris_[t][(corner_of(t, c) + 2) % 3];
        if (y == before) break;
        const Index e = g_.edge_between(c, y);
        t = g_.edge_tris[e][0] == t ? g_.edge_tris[e][1] : g_.edge_tris[e][0];
      }
    }
    std::unordered_map<Index, Index> inner_local;
    std::vector<std::array<Index, 3>> lt;
    lt.reserve(tri_list.size() * 2);
    for (Index t : tri_list) {
      std::array<Index, 3> l;
      for (int c = 0; c < 3; ++c) {
        const Index v = tris_[t][c];
        if (at_ring.count(v)) {
          const auto it = fan.find(pair_key(t, v));
          if (it == fan.end()) return fail("the region is not a disk at a rim node");
          l[c] = it->second;
        } else {
          const auto [it, added] = inner_local.emplace(v, Index(gid.size()));
          if (added) gid.push_back(v);
          l[c] = it->second;
        }
      }
      lt.push_back(l);
    }
    out.gid = std::move(gid);
    out.region = std::move(tri_list);
    out.tris = std::move(lt);
    out.ring = n_ring;
    out.corner_at = std::move(corner_at);
    out.x.resize(out.gid.size());
    for (std::size_t i = 0; i < out.gid.size(); ++i) out.x[i] = x_[out.gid[i]];
    return embed_region(out);
  }

  // The plane's positions: the corners on the unit circle, spaced half
  // evenly, half by their paths' lengths, the rim's other nodes on the
  // chords by length, the inside by Tutte's embedding with symmetrised
  // mean-value weights; false if it folds in rounding.
  bool embed_region(Plane& pl) {
    const std::size_t k = pl.corner_at.size(), n_ring = pl.ring, n_local = pl.gid.size();
    const std::vector<Vec3>& x3 = pl.x;
    std::vector<double> cum(n_ring + 1, 0.0);
    for (std::size_t i = 0; i < n_ring; ++i)
      cum[i + 1] = cum[i] + std::max(norm(x3[(i + 1) % n_ring] - x3[i]), min_length_);
    const double two_pi = 2 * std::acos(-1.0);
    pl.corner_uv.resize(k);
    for (std::size_t j = 0; j < k; ++j) {
      const double th =
          two_pi * (0.5 * double(j) / double(k) + 0.5 * cum[pl.corner_at[j]] / cum[n_ring]);
      pl.corner_uv[j] = {std::cos(th), std::sin(th)};
    }
    std::vector<Vec2>& uv = pl.uv;
    uv.assign(n_local, Vec2{});
    for (std::size_t j = 0; j < k; ++j) {
      const std::size_t i0 = pl.corner_at[j], i1 = j + 1 < k ? pl.corner_at[j + 1] : n_ring;
      for (std::size_t i = i0; i < i1; ++i) {
        const double s = (cum[i] - cum[i0]) / std::max(cum[i1] - cum[i0], 1e-300);
        uv[i] = lerp(pl.corner_uv[j], pl.corner_uv[(j + 1) % k], s);
      }
    }
    std::unordered_map<std::uint64_t, double> w;
    auto tan_half = [&](Index at, Index to, Index other) {
      const Vec3 p = x3[to] - x3[at], q = x3[other] - x3[at];
      const double s = norm(cross(p, q)), c = norm(p) * norm(q) + dot(p, q);
      if (!(c > 1e-300)) return 1e6;
      return std::clamp(s / c, 1e-6, 1e6);
    };
    for (const auto& t : pl.tris)
      for (int c = 0; c < 3; ++c) {
        const Index i = t[c], j = t[(c + 1) % 3], o = t[(c + 2) % 3];
        const double len = std::max(norm(x3[j] - x3[i]), min_length_);
        w[pair_key(std::min(i, j), std::max(i, j))] +=
            (tan_half(i, j, o) + tan_half(j, i, o)) / (2 * len);
      }
    const std::size_t m = n_local - n_ring;
    std::vector<std::vector<std::pair<Index, double>>> rows(m);
    for (const auto& [key, wt] : w) {
      const Index i = Index(key >> 32), j = Index(key & 0xffffffffu);
      if (i >= n_ring) rows[i - n_ring].push_back({j, wt});
      if (j >= n_ring) rows[j - n_ring].push_back({i, wt});
    }
    detail::LaplacianMatrix lm;
    lm.row.assign(m + 1, 0);
    lm.diag.assign(m, 0.0);
    std::vector<double> bu(m, 0.0), bv(m, 0.0), xu(m, 0.0), xv(m, 0.0);
    for (std::size_t r = 0; r < m; ++r) {
      std::sort(rows[r].begin(), rows[r].end());  // (a fixed order: the same sums every run)
      for (const auto& [j, wt] : rows[r]) {
        lm.diag[r] += wt;
        if (j < n_ring) {
          bu[r] += wt * uv[j].u;
          bv[r] += wt * uv[j].v;
        } else {
          lm.col.push_back(j - Index(n_ring));
          lm.val.push_back(wt);
        }
      }
      lm.row[r + 1] = Index(lm.col.size());
    }
    if (m > 0) {
      const detail::LaplacianSolver solver(std::move(lm));
      if (solver.solve(xu, bu, 1e-13, 20000) < 0 || solver.solve(xv, bv, 1e-13, 20000) < 0)
        return fail("the region's embedding did not converge");
    }
    for (std::size_t r = 0; r < m; ++r) uv[n_ring + r] = {xu[r], xv[r]};
    for (const auto& t : pl.tris)
      if (!(signed_area(uv[t[0]], uv[t[1]], uv[t[2]]) > 0))
        return fail("the region's embedding folds in rounding");
    return true;
  }

  // A's quads drawn in the region's polygon. Drawing nodes are the rim's
  // passages (0 .. k-1, at the polygon's corners) and A's inside vertices
  // (k + their index in Sides::inside_vertices), each at the mean of its
  // neighbours over the quads' edges and one diagonal of each quad (the
  // one with fewer inside vertices): a triangulation of a strictly convex
  // polygon, so a straight-line drawing.
  struct Drawing {
    std::vector<std::array<std::size_t, 4>> quad;        // per quad, its corners' drawing nodes
    std::vector<int> diagonal;                           // 0: corners 0-2, 1: corners 1-3
    std::vector<Vec2> pos;                               // per drawing node
    std::unordered_map<std::uint64_t, std::size_t> end;  // (vertex, other end) -> drawing node
    // Every quad's two triangles (across its diagonal) the right way up.
    bool holds() const {
      for (std::size_t qi = 0; qi < quad.size(); ++qi) {
        const auto& d = quad[qi];
        const int s = diagonal[qi];
        const Vec2 p0 = pos[d[s]], p1 = pos[d[s + 1]], p2 = pos[d[(s + 2) % 4]],
                   p3 = pos[d[(s + 3) % 4]];
        if (!(signed_area(p0, p1, p2) > 1e-9 && signed_area(p0, p2, p3) > 1e-9)) return false;
      }
      return true;
    }
  };
  bool draw_quads(const std::vector<DomainStepQuad>& quads, const Sides& a, const Passages& rim,
                  const Plane& plane, Drawing& out) {
    const std::size_t k = rim.vertex.size(), n_draw = k + a.inside_vertices.size();
    out.quad.resize(quads.size());
    for (std::size_t qi = 0; qi < quads.size(); ++qi)
      for (int c = 0; c < 4; ++c) {
        const Index v = quads[qi].v[c];
        const auto in = std::lower_bound(a.inside_vertices.begin(), a.inside_vertices.end(), v);
        if (in != a.inside_vertices.end() && *in == v) {
          out.quad[qi][c] = k + std::size_t(in - a.inside_vertices.begin());
        } else {
          const auto it = rim.of.find(pair_key(v, quads[qi].v[(c + 1) % 4]));
          if (it == rim.of.end()) return fail("a rim vertex's corner is in no wedge");
          out.quad[qi][c] = it->second;
        }
        out.end[pair_key(v, quads[qi].v[(c + 1) % 4])] = out.quad[qi][c];
        out.end[pair_key(v, quads[qi].v[(c + 3) % 4])] = out.quad[qi][c];
      }
    out.pos.assign(n_draw, Vec2{0, 0});
    for (std::size_t j = 0; j < k; ++j) out.pos[j] = plane.corner_uv[j];
    std::vector<std::vector<std::size_t>> nbrs(n_draw);
    out.diagonal.resize(quads.size());
    for (std::size_t qi = 0; qi < quads.size(); ++qi) {
      const auto& d = out.quad[qi];
      const int d0 = (d[0] >= k) + (d[2] >= k), d1 = (d[1] >= k) + (d[3] >= k);
      const int s = out.diagonal[qi] = d0 <= d1 ? 0 : 1;
      for (int c = 0; c < 4; ++c) {
        nbrs[d[c]].push_back(d[(c + 1) % 4]);
        nbrs[d[(c + 1) % 4]].push_back(d[c]);
      }
      nbrs[d[s]].push_back(d[s + 2]);
      nbrs[d[s + 2]].push_back(d[s]);
    }
    for (int sweep = 0; sweep < 10000; ++sweep) {  // (Gauss-Seidel: a few nodes)
      double change = 0;
      for (std::size_t v = k; v < n_draw; ++v) {
        Vec2 sum{0, 0};
        for (std::size_t w : nbrs[v]) {
          sum.u += out.pos[w].u;
          sum.v += out.pos[w].v;
        }
        const double cnt = double(nbrs[v].size());
        const Vec2 p{sum.u / cnt, sum.v / cnt};
        change = std::max(change, std::abs(p.u - out.pos[v].u) + std::abs(p.v - out.pos[v].v));
        out.pos[v] = p;
      }
      if (change < 1e-15) break;
    }
    if (!out.holds()) return fail("the new quads' drawing folds");
    return true;
  }

  // The region's triangles as the cuts change them: nodes inserted in
  // triangles, segments cut along, over local node ids (new nodes appended
  // to the plane, with kInvalidIndex ids).
  class CutMesh {
   public:
    explicit CutMesh(Plane& pl) : pl_(pl), some_tri_(pl.gid.size(), kInvalidIndex) {
      for (Index i = 0; i < pl_.tris.size(); ++i) set(i, pl_.tris[i]);
    }

    // A node at plane point p, splitting the triangle under it in three
    // (moved toward that triangle's centre when near its edges, and the
    // point with it); kInvalidIndex when p is in none.
    Index insert(Vec2& p) {
      auto& tris = pl_.tris;
      const auto& uv = pl_.uv;
      Index best = kInvalidIndex;
      double best_min = -HUGE_VAL;
      std::array<double, 3> l{};
      for (Index i = 0; i < tris.size(); ++i) {
        const Vec2 q0 = uv[tris[i][0]], q1 = uv[tris[i][1]], q2 = uv[tris[i][2]];
        const double area = signed_area(q0, q1, q2);
        const std::array<double, 3> b{signed_area(p, q1, q2) / area, signed_area(q0, p, q2) / area,
                                      signed_area(q0, q1, p) / area};
        const double mn = std::min({b[0], b[1], b[2]});
        if (mn > best_min) {
          best_min = mn;
          best = i;
          l = b;
        }
      }
      if (best == kInvalidIndex || best_min < -1e-9) return kInvalidIndex;
      if (best_min < 0.1)
        for (double& x : l) x = 0.7 * std::max(x, 0.0) + 0.1;
      const double sum = l[0] + l[1] + l[2];
      for (double& x : l) x /= sum;
      const auto t = tris[best];
      p = {l[0] * uv[t[0]].u + l[1] * uv[t[1]].u + l[2] * uv[t[2]].u,
           l[0] * uv[t[0]].v + l[1] * uv[t[1]].v + l[2] * uv[t[2]].v};
      const Index id = add_node(pl_.x[t[0]] * l[0] + pl_.x[t[1]] * l[1] + pl_.x[t[2]] * l[2], p);
      set(best, {t[0], t[1], id});
      set(Index(tris.size()), {t[1], t[2], id});
      set(Index(tris.size()), {t[2], t[0], id});
      return id;
    }

    // The segment from node `from` to node `to`, cut in: from each node on
    // it, the triangle round it whose far edge the segment crosses (its
    // ends on either side of the line) is split there, until `to` is a
    // neighbour. `path` gets the nodes; a reason when it cannot be done.
    std::string cut(Index from, Index to, std::vector<Index>& path) {
      const Vec2 P = pl_.uv[from], Q = pl_.uv[to];
      const double dx = Q.u - P.u, dy = Q.v - P.v;
      std::vector<char> on_line(pl_.gid.size(), 0);
      on_line[from] = on_line[to] = 1;
      auto s = [&](Index v) { return dx * (pl_.uv[v].v - P.v) - dy * (pl_.uv[v].u - P.u); };
      auto sgn = [&](Index v) { return on_line[v] ? 0 : s(v) >= 0 ? 1 : -1; };
      path.assign(1, from);
      for (std::size_t guard = 0; guard < 4 * pl_.tris.size() + 16; ++guard) {
        const Index cur = path.back();
        Index cross = kInvalidIndex, na = kInvalidIndex, nb = kInvalidIndex;
        for (Index t : star(cur)) {
          const int c = corner_of(t, cur);
          const Index x = pl_.tris[t][(c + 1) % 3], y = pl_.tris[t][(c + 2) % 3];
          if (x == to || y == to) {
            // (Along an edge to the end: not one of the rim's.)
            if (tri_of(cur, to) == kInvalidIndex || tri_of(to, cur) == kInvalidIndex)
              return "a segment runs along the rim";
            path.push_back(to);
            for (std::size_t i = 0; i + 1 < path.size(); ++i)
              path_edges_.insert(undirected(path[i], path[i + 1]));
            return {};
          }
          if (sgn(x) < 0 && sgn(y) > 0) {
            cross = t;
            na = x;
            nb = y;
          }
        }
        if (cross == kInvalidIndex) return "a segment finds no way on from a node";
        if (path_edges_.count(undirected(na, nb))) return "a segment crosses another";
        const Index other = tri_of(nb, na);
        if (other == kInvalidIndex) return "a segment leaves the region";
        const double sa = s(na), sb = s(nb);
        const double t = std::clamp(sa / (sa - sb), 1e-3, 1 - 1e-3);
        path.push_back(split(cross, other, na, nb, t));
        on_line.push_back(1);
      }
      return "a segment does not arrive";
    }

   private:
    static std::uint64_t undirected(Index p, Index q) {
      return pair_key(std::min(p, q), std::max(p, q));
    }
    int corner_of(Index t, Index v) const {
      return pl_.tris[t][0] == v ? 0 : pl_.tris[t][1] == v ? 1 : 2;
    }
    Index tri_of(Index p, Index q) const {
      const auto it = half_.find(pair_key(p, q));
      return it == half_.end() ? kInvalidIndex : it->second;
    }
    void set(Index i, std::array<Index, 3> t) {
      if (i == pl_.tris.size()) pl_.tris.push_back(t);
      pl_.tris[i] = t;
      for (int c = 0; c < 3; ++c) {
        half_[pair_key(t[c], t[(c + 1) % 3])] = i;
        some_tri_[t[c]] = i;
      }
    }
    Index add_node(const Vec3& p, const Vec2& q) {
      pl_.x.push_back(p);
      pl_.uv.push_back(q);
      pl_.gid.push_back(kInvalidIndex);
      some_tri_.push_back(kInvalidIndex);
      return Index(pl_.gid.size() - 1);
    }
    // The triangles round v: counter-clockwise from one of them, then
    // clockwise from it too when v is on the rim.
    std::vector<Index> star(Index v) const {
      std::vector<Index> out;
      const Index t0 = some_tri_[v];
      if (t0 == kInvalidIndex) return out;
      for (Index t = t0; out.size() < 4096;) {
        out.push_back(t);
        const Index next = tri_of(v, pl_.tris[t][(corner_of(t, v) + 2) % 3]);
        if (next == t0) return out;
        if (next == kInvalidIndex) break;
        t = next;
      }
      for (Index t = t0; out.size() < 4096;) {
        const Index prev = tri_of(pl_.tris[t][(corner_of(t, v) + 1) % 3], v);
        if (prev == kInvalidIndex) break;
        out.push_back(prev);
        t = prev;
      }
      return out;
    }
    // Edge (na, nb) of triangles `t1` (na -> nb) and `t2` (nb -> na) split
    // at t from na: the new node, each triangle in two.
    Index split(Index t1, Index t2, Index na, Index nb, double t) {
      const Index x =
          add_node(pl_.x[na] * (1 - t) + pl_.x[nb] * t, lerp(pl_.uv[na], pl_.uv[nb], t));
      auto third = [&](Index tri) {
        for (Index z : pl_.tris[tri])
          if (z != na && z != nb) return z;
        return kInvalidIndex;
      };
      const Index c1 = third(t1), c2 = third(t2);
      half_.erase(pair_key(na, nb));
      half_.erase(pair_key(nb, na));
      set(t1, {na, x, c1});
      set(Index(pl_.tris.size()), {x, nb, c1});
      set(t2, {nb, x, c2});
      set(Index(pl_.tris.size()), {x, na, c2});
      some_tri_[na] = t1;
      some_tri_[nb] = t2;
      return x;
    }

    Plane& pl_;
    std::unordered_map<std::uint64_t, Index> half_;  // directed edge -> its triangle
    std::vector<Index> some_tri_;                    // per node, a triangle round it
    std::unordered_set<std::uint64_t> path_edges_;   // undirected, of the segments cut
  };

  const BaseCharts& charts_;
  std::vector<Vec3>& x_;
  std::vector<BasePoint>& base_points_;
  std::vector<std::array<Index, 3>>& tris_;
  double min_length_ = 0;
  TriangleGraph g_;
  std::unordered_map<Index, Index> corner_;  // vertex id -> node
  std::map<Edge, std::vector<Index>> path_;  // (low, high) ids -> low's corner .. high's
  std::unordered_map<Index, std::array<Index, 4>> quad_;
};

}  // namespace

LayoutMapStats layout_map(const PolyMesh& base, const BaseCharts& charts,
                          std::vector<Vec3>& node_position, std::vector<BasePoint>& node_base,
                          std::vector<std::array<Index, 3>>& tris,
                          const LayoutFeatures& features_in, const LayoutMapOptions& options,
                          const std::atomic<bool>* cancel, const ProgressFn& progress,
                          LayoutPaths* paths) {
  LayoutMapStats st;
  LayoutFeatures features = features_in;
  int uniform_splits = 0;
  const std::size_t original_nodes = node_base.size();
  std::vector<std::array<Index, 3>> original_tris = tris;
  // A coarse M (a few nodes per base quad) has no room for the paths:
  // split every sub-triangle first, until there are enough.
  const auto t_uniform = std::chrono::steady_clock::now();
  for (int level = 0;
       level < 3 && base.num_faces() > 0 &&
       double(node_base.size()) < options.min_nodes_per_quad * double(base.num_faces());
       ++level) {
    refine_triangles(charts, std::vector<char>(tris.size(), 1), node_position, node_base, tris,
                     features.nodes);
    ++uniform_splits;
  }
  double route_seconds = 0, embed_seconds = 0, refine_seconds = seconds_since(t_uniform);
  constexpr std::size_t kCloseTrouble = 128;
  // Each guide weight in turn, from M as split so far, until a layout holds.
  const std::vector<double> guides =
      options.guide_weights.empty() ? std::vector<double>{0} : options.guide_weights;
  const std::size_t uniform_nodes = node_base.size();
  const LayoutFeatures uniform_features = features;
  const std::vector<std::array<Index, 3>> uniform_tris =
      guides.size() > 1 ? tris : std::vector<std::array<Index, 3>>{};
  // (Progress: each weight's share of the way, split into its rounds.)
  auto report = [&](double f) {
    if (progress) progress("layout", std::min(f, 1.0));
  };
  // One guide weight's schedule: tries on M, split for room around the
  // places in trouble between them, until a layout holds (true) or the
  // splits stop paying. `closest`: the fewest places in trouble of a try
  // that got as far as routing.
  auto schedule = [&](double guide, std::size_t& closest, double from, double share) -> bool {
    std::size_t fewest_trouble = SIZE_MAX;
    int since_fewest = 0;
    for (int round = 0;; ++round) {
      report(from + share * round / (options.max_refinements + 1.0));
      std::vector<Index> trouble;
      std::vector<BasePoint> attempt;
      // Each deal at the corners in turn, on the same M, until one lets the
      // paths through (which one does differs from case to case, see
      // corner_direction_weights); a try that fails before routing fails so
      // whatever the deal. Splits for room go where any deal was in trouble.
      const std::vector<double> deals = options.corner_direction_weights.empty()
                                            ? std::vector<double>{0}
                                            : options.corner_direction_weights;
      std::vector<Index> all_trouble;
      for (double deal : deals) {
        attempt = node_base;
        trouble.clear();
        st = layout_attempt(base, charts, node_position, tris, attempt, features, options, guide,
                            deal, cancel, trouble, nullptr, paths);
        st.guide_weight = guide;
        st.corner_direction_weight = deal;
        route_seconds += st.route_seconds;
        embed_seconds += st.embed_seconds;
        all_trouble.insert(all_trouble.end(), trouble.begin(), trouble.end());
        if (st.rounds > 0) closest = std::min(closest, trouble.size());
        if (st.failure.empty() || st.rounds == 0) break;
      }
      if (!st.failure.empty()) trouble = std::move(all_trouble);
      st.refinements = round;
      st.uniform_splits = uniform_splits;
      if (st.failure.empty()) {
        node_base = std::move(attempt);
        return true;
      }
      // (Past the third split, go on only while the routing is close, a few
      // places in trouble, and they keep getting fewer than the fewest yet,
      // allowing one try that does not: far from a layout, more splits only
      // cost time. Only tries that got as far as routing count: the first
      // ones can fail on a corner too close to another, one place in
      // trouble, and the routing their splits make room for has more: spot's
      // coarsest domain was given up after 1, 1, 37, 32 places, and its sixth
      // try holds.)
      const bool routed = st.rounds > 0;
      if (routed && trouble.size() < fewest_trouble) {
        fewest_trouble = trouble.size();
        since_fewest = 0;
      } else if (routed) {
        ++since_fewest;
      }
      const bool stalled =
          routed && round >= 3 && (since_fewest >= 2 || trouble.size() > kCloseTrouble);
      if (trouble.empty() || round >= options.max_refinements || stalled) return false;
      // Room where the layout ran out of it: the triangles within two rings
      // of the trouble nodes, split.
      check_cancel(cancel);
      const auto t_refine = std::chrono::steady_clock::now();
      const TriangleGraph g = build_graph(node_base.size(), tris);
      std::vector<char> near(node_base.size(), 0);
      std::vector<Index> ring = trouble;
      for (Index v : ring) near[v] = 1;
      for (int r = 0; r < options.refine_rings; ++r) {
        std::vector<Index> next;
        for (Index v : ring)
          for (Index k = g.start[v]; k < g.start[v + 1]; ++k)
            if (!near[g.adjacent[k].first]) {
              near[g.adjacent[k].first] = 1;
              next.push_back(g.adjacent[k].first);
            }
        ring = std::move(next);
      }
      std::vector<char> marked(tris.size(), 0);
      for (std::size_t t = 0; t < tris.size(); ++t)
        marked[t] = near[tris[t][0]] || near[tris[t][1]] || near[tris[t][2]];
      refine_triangles(charts, marked, node_position, node_base, tris, features.nodes);
      refine_seconds += seconds_since(t_refine);
    }
  };
  bool held = false;
  std::size_t closest = SIZE_MAX;
  for (std::size_t gi = 0; gi < guides.size() && !held; ++gi) {
    if (gi > 0) {
      // (The next weight only where some try at the one before came close,
      // at most kCloseTrouble places in trouble: fertility's coarsest
      // domain is never near at either weight, and trying both took 331 s
      // instead of 190.)
      if (closest > kCloseTrouble) break;
      tris = uniform_tris;
      node_position.resize(uniform_nodes);
      node_base.resize(uniform_nodes);
      features = uniform_features;
    }
    closest = SIZE_MAX;
    held = schedule(guides[gi], closest, double(gi) / double(guides.size()),
                    1.0 / double(guides.size()));
  }
  report(1);
  if (!held) {
    // No layout: M and the tracked map as they came.
    tris = std::move(original_tris);
    node_position.resize(original_nodes);
    node_base.resize(original_nodes);
  }
  st.route_seconds = route_seconds;
  st.embed_seconds = embed_seconds;
  st.refine_seconds = refine_seconds;
  st.nodes_added = node_base.size() - original_nodes;
  if (!st.failure.empty()) st.refinements = st.uniform_splits = 0;
  return st;
}

LayoutMapStats layout_by_replay(const PolyMesh& base, const BaseCharts& charts,
                                const LayoutReplay& replay, std::vector<Vec3>& node_position,
                                std::vector<BasePoint>& node_base,
                                std::vector<std::array<Index, 3>>& tris,
                                const LayoutMapOptions& options, const std::atomic<bool>* cancel) {
  LayoutMapStats st;
  const auto t_start = std::chrono::steady_clock::now();
  if (!replay.fine) {
    st.failure = "no finer level to replay from";
    return st;
  }
  const std::size_t original_nodes = node_base.size();
  const std::vector<std::array<Index, 3>> original_tris = tris;
  auto restore = [&] {
    tris = original_tris;
    node_position.resize(original_nodes);
  };
  // (The cuts' and splits' new nodes need no base point: the map is made
  // anew.)
  std::vector<BasePoint> scratch(node_base.size(), BasePoint{});
  Replayer r(charts, node_position, scratch, tris);
  bool ok = r.start(*replay.fine, replay.fine_vertex_ids, replay.fine_quad_ids, replay.fine_layout);
  for (std::size_t i = 0; ok && i < replay.steps.size(); ++i) {
    if (i % 64 == 0) check_cancel(cancel);
    ok = r.apply(replay.steps[i]);
  }
  LayoutPaths paths;
  ok = ok && r.finish(base, replay.base_vertex_ids, replay.base_quad_ids, paths);
  st.route_seconds = seconds_since(t_start);
  if (!ok) {
    st.failure = r.failure + " (at step " + std::to_string(r.steps) + " of " +
                 std::to_string(r.total_steps(replay.steps)) + " replayed)";
    st.replayed_steps = r.steps;
    restore();
    return st;
  }
  // The regions and the embedding, as for a routed layout (the tracked
  // map onto the base, which the replay is for, guides nothing).
  LayoutMapOptions o = options;
  o.pull_sweeps = 0;
  std::vector<BasePoint> embedded(scratch.size(), BasePoint{});
  std::vector<Index> trouble;
  const double routing = st.route_seconds;
  st = layout_attempt(base, charts, node_position, tris, embedded, {}, o, 0, 0, cancel, trouble,
                      &paths);
  st.route_seconds += routing;
  st.refinements = int(r.refinements);
  st.nodes_added = embedded.size() - original_nodes;
  st.replayed_steps = r.steps;
  if (!st.failure.empty() || !st.bijective) {
    if (st.failure.empty()) st.failure = "the replayed layout's embedding folds";
    restore();
    return st;
  }
  node_base = std::move(embedded);
  return st;
}

}  // namespace qmap
