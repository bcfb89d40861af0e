#include "qmap/keyframe_map.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <numeric>
#include <optional>
#include <string>
#include <unordered_map>

#include "../parallel.h"
#include "qmap/errors.h"
#include "qmap/raycast/embree_scene.h"

namespace qmap {

namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

// The nodes of a keyframe (vertices, then quad centroids) and the incidence
// of its four-triangle split: sub-triangle 4f+k has the nodes f_k, f_k+1 and
// the centroid of f.
struct Level {
  const PolyMesh* mesh = nullptr;
  std::size_t nv = 0, nf = 0;
  std::vector<Vec3> node_pos;
  std::vector<bool> on_boundary;    // per vertex
  std::vector<Index> vq_start, vq;  // CSR vertex -> incident quads

  Index centroid_node(Index f) const { return Index(nv + f); }
  std::array<Index, 3> tri_nodes(Index t) const {
    const Index f = t / 4;
    const int k = int(t % 4);
    const Index* q = mesh->face_vertices(f);
    return {q[k], q[(k + 1) % 4], centroid_node(f)};
  }
};

Level build_level(const PolyMesh& mesh) {
  Level L;
  L.mesh = &mesh;
  L.nv = mesh.num_vertices();
  L.nf = mesh.num_faces();
  L.node_pos.resize(L.nv + L.nf);
  for (std::size_t v = 0; v < L.nv; ++v) L.node_pos[v] = mesh.positions[v];
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    L.node_pos[L.nv + f] = (mesh.positions[q[0]] + mesh.positions[q[1]] + mesh.positions[q[2]] +
                            mesh.positions[q[3]]) *
                           0.25;
  }
  std::vector<Index> count(L.nv + 1, 0);
  for (Index c : mesh.corner_vertex) ++count[c];
  L.vq_start.assign(L.nv + 1, 0);
  for (std::size_t v = 0; v < L.nv; ++v) L.vq_start[v + 1] = L.vq_start[v] + count[v];
  L.vq.resize(L.vq_start[L.nv]);
  std::vector<Index> fill(L.vq_start.begin(), L.vq_start.end() - 1);
  for (std::size_t f = 0; f < L.nf; ++f)
    for (int k = 0; k < 4; ++k) L.vq[fill[mesh.face_vertices(f)[k]]++] = Index(f);
  // A vertex is on the boundary when one of its quad edges has no twin.
  L.on_boundary.assign(L.nv, false);
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    for (int k = 0; k < 4; ++k) {
      const Index a = q[k], b = q[(k + 1) % 4];
      bool twin = false;
      for (Index p = L.vq_start[b]; p < L.vq_start[b + 1] && !twin; ++p) {
        const Index* r = mesh.face_vertices(L.vq[p]);
        for (int j = 0; j < 4; ++j)
          if (r[j] == b && r[(j + 1) % 4] == a) twin = true;
      }
      if (!twin) L.on_boundary[a] = L.on_boundary[b] = true;
    }
  }
  return L;
}

double cross2(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

// A location on a keyframe: sub-triangle and the weights of its first two
// nodes (the centroid's is 1 - w0 - w1).
struct Point {
  Index tri = kInvalidIndex;
  double w0 = 0, w1 = 0;
};

// A quad by its corners' simplifier ids, rotated so the smallest comes first
// (orientation kept).
struct QuadKey {
  std::uint64_t lo = 0, hi = 0;
  bool operator==(const QuadKey& o) const { return lo == o.lo && hi == o.hi; }
};
struct QuadKeyHash {
  std::size_t operator()(const QuadKey& k) const {
    return std::size_t(k.lo * 0x9E3779B97F4A7C15ull ^ (k.hi + 0x632BE59BD9B4E019ull));
  }
};
QuadKey quad_key(const Index id[4], int& start) {
  start = 0;
  for (int k = 1; k < 4; ++k)
    if (id[k] < id[start]) start = k;
  const Index a = id[start], b = id[(start + 1) % 4], c = id[(start + 2) % 4],
              d = id[(start + 3) % 4];
  return {(std::uint64_t(a) << 32) | b, (std::uint64_t(c) << 32) | d};
}

std::uint64_t edge_key(Index a, Index b) {
  return (std::uint64_t(a) << 32) | b;
}

// Oriented boundary cycle of a set of quads (the region on its left) when the
// set is a topological disk: Euler characteristic 1 and one simple cycle.
bool disk_cycle(const Level& L, const std::vector<Index>& quads, std::vector<Index>& cycle) {
  cycle.clear();
  std::unordered_map<std::uint64_t, char> directed;
  directed.reserve(quads.size() * 8);
  for (Index f : quads) {
    const Index* q = L.mesh->face_vertices(f);
    for (int k = 0; k < 4; ++k) directed[edge_key(q[k], q[(k + 1) % 4])] = 1;
  }
  std::unordered_map<Index, Index> next;
  std::unordered_map<Index, char> verts;
  std::size_t boundary_edges = 0;
  for (Index f : quads) {
    const Index* q = L.mesh->face_vertices(f);
    for (int k = 0; k < 4; ++k) {
      const Index a = q[k], b = q[(k + 1) % 4];
      verts[a] = 1;
      if (directed.count(edge_key(b, a))) continue;
      ++boundary_edges;
      if (!next.emplace(a, b).second) return false;  // a pinch: two boundary edges leave a
    }
  }
  const std::size_t F = quads.size(), E = (4 * F + boundary_edges) / 2, V = verts.size();
  if (long(V) - long(E) + long(F) != 1 || boundary_edges == 0) return false;
  Index start = next.begin()->first, v = start;
  do {
    cycle.push_back(v);
    const auto it = next.find(v);
    if (it == next.end()) return false;
    v = it->second;
    if (cycle.size() > boundary_edges) return false;
  } while (v != start);
  return cycle.size() == boundary_edges;
}

// Barycentric (Tutte-Floater) embedding of the sub-triangle mesh of `quads`
// with the cycle vertices fixed at `fixed`: every other node a convex
// combination of its neighbours. Returns the solver iterations.
std::size_t tutte_embed(const Level& L, const std::vector<Index>& quads,
                        const std::unordered_map<Index, Vec2>& fixed, double tolerance,
                        std::unordered_map<Index, Vec2>& pos) {
  // Local numbering of the free nodes.
  std::unordered_map<Index, Index> local;
  std::vector<Index> nodes;
  auto add = [&](Index n) {
    if (fixed.count(n) || local.count(n)) return;
    local.emplace(n, Index(nodes.size()));
    nodes.push_back(n);
  };
  for (Index f : quads) {
    const Index* q = L.mesh->face_vertices(f);
    for (int k = 0; k < 4; ++k) add(q[k]);
    add(L.centroid_node(f));
  }
  const std::size_t n = nodes.size();
  pos = fixed;
  if (n == 0) return 0;
  // Mean value weights (Floater 2003) on the region's sub-triangles, from the
  // 3D geometry: w_ij = (tan(a/2) + tan(b/2)) / |x_i - x_j| with a, b the
  // angles at i of the two triangles on edge ij. They are positive, so with
  // the boundary on a circle the embedding is bijective (Floater), and they
  // reproduce planar geometry, so two regions that differ little embed alike.
  std::vector<std::unordered_map<Index, double>> w(n);  // free row -> node -> weight
  auto tan_half = [](const Vec3& u, const Vec3& v) {
    const double c = norm(cross(u, v)), d = norm(u) * norm(v) + dot(u, v);
    return d > 1e-300 ? c / d : 1e3;  // a straight angle: a large, finite weight
  };
  for (Index f : quads) {
    const Index* q = L.mesh->face_vertices(f);
    for (int k = 0; k < 4; ++k) {
      const Index tri[3] = {q[k], q[(k + 1) % 4], L.centroid_node(f)};
      for (int a = 0; a < 3; ++a) {
        const auto it = local.find(tri[a]);
        if (it == local.end()) continue;
        const Index b = tri[(a + 1) % 3], c = tri[(a + 2) % 3];
        const Vec3 xa = L.node_pos[tri[a]], eb = L.node_pos[b] - xa, ec = L.node_pos[c] - xa;
        const double t = tan_half(eb, ec);
        w[it->second][b] += t / std::max(norm(eb), 1e-300);
        w[it->second][c] += t / std::max(norm(ec), 1e-300);
      }
    }
  }
  // Rows: diag x_i - sum_j (w_ij / W_i) x_j = rhs_i (normalised rows).
  std::vector<Index> start(n + 1, 0), col;
  std::vector<double> val;
  std::vector<Vec2> rhs(n, Vec2{0, 0});
  for (std::size_t i = 0; i < n; ++i) {
    double total = 0;
    for (const auto& [j, x] : w[i]) total += x;
    for (const auto& [j, x] : w[i]) {
      const double c = x / total;
      const auto jt = local.find(j);
      if (jt != local.end()) {
        col.push_back(jt->second);
        val.push_back(c);
      } else {
        const Vec2 p = fixed.at(j);
        rhs[i].u += c * p.u;
        rhs[i].v += c * p.v;
      }
    }
    start[i + 1] = Index(col.size());
  }
  auto apply = [&](const std::vector<double>& in, std::vector<double>& out) {
    for (std::size_t i = 0; i < n; ++i) {
      double s = in[i];
      for (Index p = start[i]; p < start[i + 1]; ++p) s -= val[p] * in[col[p]];
      out[i] = s;
    }
  };
  auto dotv = [n](const std::vector<double>& a, const std::vector<double>& b) {
    double s = 0;
    for (std::size_t i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
  };
  // BiCGSTAB (the matrix is not symmetric), started from the centre.
  std::size_t iterations = 0;
  std::vector<double> sol[2];
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<double> b(n), x(n, 0.0), r(n), r0(n), p(n, 0.0), v(n, 0.0), s(n), t(n);
    for (std::size_t i = 0; i < n; ++i) b[i] = axis == 0 ? rhs[i].u : rhs[i].v;
    apply(x, r);
    for (std::size_t i = 0; i < n; ++i) r[i] = b[i] - r[i];
    r0 = r;
    const double bnorm = std::sqrt(std::max(dotv(b, b), 1e-300));
    double rho = 1, alpha = 1, omega = 1;
    for (std::size_t it = 0; it < 10 * n + 200; ++it) {
      if (std::sqrt(dotv(r, r)) <= tolerance * bnorm) break;
      ++iterations;
      const double rho1 = dotv(r0, r);
      if (rho1 == 0) break;
      const double beta = (rho1 / rho) * (alpha / omega);
      rho = rho1;
      for (std::size_t i = 0; i < n; ++i) p[i] = r[i] + beta * (p[i] - omega * v[i]);
      apply(p, v);
      const double r0v = dotv(r0, v);
      if (r0v == 0) break;
      alpha = rho / r0v;
      for (std::size_t i = 0; i < n; ++i) s[i] = r[i] - alpha * v[i];
      if (std::sqrt(dotv(s, s)) <= tolerance * bnorm) {
        for (std::size_t i = 0; i < n; ++i) x[i] += alpha * p[i];
        r = s;
        break;
      }
      apply(s, t);
      const double tt = dotv(t, t);
      omega = tt > 0 ? dotv(t, s) / tt : 0;
      for (std::size_t i = 0; i < n; ++i) {
        x[i] += alpha * p[i] + omega * s[i];
        r[i] = s[i] - omega * t[i];
      }
      if (omega == 0) break;
    }
    sol[axis] = std::move(x);
  }
  for (std::size_t i = 0; i < n; ++i) pos[nodes[i]] = {sol[0][i], sol[1][i]};
  return iterations;
}

// Barycentric weights of p in triangle (a, b, c).
std::array<double, 3> barycentric(const Vec2& p, const Vec2& a, const Vec2& b, const Vec2& c) {
  const double d = cross2(a, b, c);
  if (d == 0) return {-1, -1, -1};
  const double wa = cross2(p, b, c) / d, wb = cross2(a, p, c) / d;
  return {wa, wb, 1 - wa - wb};
}

}  // namespace

std::vector<bool> flat_base_vertices(const PolyMesh& base) {
  const Level L = build_level(base);
  std::vector<bool> flat(L.nv, false);
  for (std::size_t v = 0; v < L.nv; ++v)
    flat[v] = L.on_boundary[v] || (L.vq_start[v + 1] - L.vq_start[v]) == 4;
  return flat;
}

std::optional<std::array<Vec2, 3>> unfold_triangle(const PolyMesh& base, const BaseCharts& charts,
                                                   const std::vector<bool>& flat_vertex,
                                                   const BasePoint& p0, const BasePoint& p1,
                                                   const BasePoint& p2) {
  const BasePoint* p[3] = {&p0, &p1, &p2};
  const Index chart = p2.quad;
  std::array<Vec2, 3> uv;
  Index qs[3];
  for (int j = 0; j < 3; ++j) {
    const auto x = charts.to_chart(chart, *p[j]);
    if (!x) return std::nullopt;
    uv[j] = *x;
    // A node on the border of the chart's square counts as inside it.
    qs[j] = square_distance2(*x) <= 1e-24 ? chart : p[j]->quad;
  }
  std::sort(qs, qs + 3);
  const std::size_t distinct = std::size_t(std::unique(qs, qs + 3) - qs);
  if (distinct == 1) return uv;
  auto has = [&](Index q, Index v) {
    const Index* f = base.face_vertices(q);
    return f[0] == v || f[1] == v || f[2] == v || f[3] == v;
  };
  bool ok = false;
  if (distinct == 2) {
    int common = 0;
    for (int k = 0; k < 4; ++k) common += has(qs[1], base.face_vertices(qs[0])[k]);
    ok = common >= 2;
  }
  for (int k = 0; k < 4 && !ok; ++k) {
    const Index v = base.face_vertices(qs[0])[k];
    if (!flat_vertex[v]) continue;
    bool all = true;
    for (std::size_t j = 1; j < distinct && all; ++j) all = has(qs[j], v);
    ok = all;
  }
  if (!ok) return std::nullopt;
  for (int j = 0; j < 3; ++j) {
    const Vec2 &a = uv[j], &b = uv[(j + 1) % 3];
    if ((a.u - b.u) * (a.u - b.u) + (a.v - b.v) * (a.v - b.v) > 0.25) return std::nullopt;
  }
  return uv;
}

namespace detail {

// One side (finer S or coarser T) of a region: its quads, their embedding in
// the unit disk and a point locator over it.
struct Side {
  std::vector<Index> quads;
  std::unordered_map<Index, Vec2> pos;      // node -> position in the disk
  std::unordered_map<Index, double> angle;  // cycle vertex -> angle on the circle
  std::vector<Index> cycle;
  std::unordered_map<std::uint64_t, Index> edge_tri;  // directed cycle edge -> sub-triangle
  std::vector<Index> tris;
  std::vector<std::array<Vec2, 3>> uv;
  int grid = 1;
  std::vector<Index> cell_start, cell_items;

  void build_locator(const Level& L, bool embedded) {
    tris.clear();
    uv.clear();
    edge_tri.clear();
    for (Index g : quads)
      for (int k = 0; k < 4; ++k) {
        const Index t = 4 * g + Index(k);
        tris.push_back(t);
        if (embedded) {
          const auto n = L.tri_nodes(t);
          uv.push_back({pos.at(n[0]), pos.at(n[1]), pos.at(n[2])});
        }
      }
    if (!embedded) return;
    for (std::size_t j = 0; j < cycle.size(); ++j) {
      const Index a = cycle[j], b = cycle[(j + 1) % cycle.size()];
      for (Index t : tris) {
        const auto n = L.tri_nodes(t);
        if (n[0] == a && n[1] == b) edge_tri[edge_key(a, b)] = t;
      }
    }
    grid = std::max(1, int(std::sqrt(double(tris.size()) / 2)));
    const int G = grid;
    auto cell = [G](double x) { return std::clamp(int((x + 1) * 0.5 * G), 0, G - 1); };
    std::vector<Index> count(std::size_t(G) * G + 1, 0);
    auto for_cells = [&](std::size_t i, auto&& fn) {
      const auto& t = uv[i];
      const int x0 = cell(std::min({t[0].u, t[1].u, t[2].u})),
                x1 = cell(std::max({t[0].u, t[1].u, t[2].u}));
      const int y0 = cell(std::min({t[0].v, t[1].v, t[2].v})),
                y1 = cell(std::max({t[0].v, t[1].v, t[2].v}));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) fn(std::size_t(y) * G + x);
    };
    for (std::size_t i = 0; i < tris.size(); ++i) for_cells(i, [&](std::size_t c) { ++count[c]; });
    cell_start.assign(std::size_t(G) * G + 1, 0);
    for (std::size_t c = 0; c < std::size_t(G) * G; ++c)
      cell_start[c + 1] = cell_start[c] + count[c];
    cell_items.resize(cell_start.back());
    std::vector<Index> fill(cell_start.begin(), cell_start.end() - 1);
    for (std::size_t i = 0; i < tris.size(); ++i)
      for_cells(i, [&](std::size_t c) { cell_items[fill[c]++] = Index(i); });
  }

  // The sub-triangle holding x (the most inside one, so that points on edges
  // and rounding just outside still land), weights clamped onto it.
  Point locate(const Vec2& x) const {
    const int G = grid;
    const int cx = std::clamp(int((x.u + 1) * 0.5 * G), 0, G - 1);
    const int cy = std::clamp(int((x.v + 1) * 0.5 * G), 0, G - 1);
    double best = -HUGE_VAL;
    std::size_t best_i = 0;
    std::array<double, 3> best_w{1, 0, 0};
    auto test = [&](std::size_t i) {
      const auto& t = uv[i];
      const auto w = barycentric(x, t[0], t[1], t[2]);
      const double m = std::min({w[0], w[1], w[2]});
      if (m > best) {
        best = m;
        best_i = i;
        best_w = w;
      }
    };
    const std::size_t cc = std::size_t(cy) * G + cx;
    for (Index k = cell_start[cc]; k < cell_start[cc + 1]; ++k) test(cell_items[k]);
    if (best < -1e-9)
      for (std::size_t i = 0; i < tris.size(); ++i) test(i);
    double w0 = std::max(0.0, best_w[0]), w1 = std::max(0.0, best_w[1]);
    const double w2 = std::max(0.0, best_w[2]), sum = w0 + w1 + w2;
    if (sum > 0) {
      w0 /= sum;
      w1 /= sum;
    } else {
      w0 = 1;
      w1 = 0;
    }
    return {tris[best_i], w0, w1};
  }

  // The point of the cycle at angle th.
  bool along_cycle(double th, Point& out) const {
    const std::size_t m = cycle.size();
    for (std::size_t j = 0; j < m; ++j) {
      const Index c = cycle[j], d = cycle[(j + 1) % m];
      const double b0 = angle.at(c);
      double b1 = angle.at(d);
      if (b1 <= b0) b1 += kTwoPi;
      double x = th;
      if (x < b0) x += kTwoPi;
      if (x >= b0 && x <= b1) {
        const auto it = edge_tri.find(edge_key(c, d));
        if (it == edge_tri.end()) return false;
        const double u = b1 > b0 ? (x - b0) / (b1 - b0) : 0;
        out = {it->second, 1 - u, u};
        return true;
      }
    }
    return false;
  }
};

struct Region {
  Side s, t;
  bool alive = true;
  bool disk = false;  // embedded; otherwise the closest-point fallback
};

// The map between two consecutive keyframes, S = K^m and T = K^{m-1}, kept
// so that points go down (S to T) and up (T to S).
struct LevelMap {
  std::vector<Index> match;       // S quad -> T quad with the same corners, or none
  std::vector<std::uint8_t> rot;  // S corner k is T corner (k + rot) % 4
  std::vector<Index> t_match;     // T quad -> S quad
  std::vector<Index> s_region, t_region;
  std::vector<Region> regions;
};

}  // namespace detail

namespace {

using detail::LevelMap;
using detail::Region;
using detail::Side;

// A point from one side of a region to the other.
Point transfer(const Level& from_level, const Side& from, const Level& to_level, const Side& to,
               bool disk, const Point& p) {
  const auto n = from_level.tri_nodes(p.tri);
  const double wc = 1 - p.w0 - p.w1;
  if (!disk) {
    // Fallback: closest point on the other side's sub-triangles.
    const Vec3 x = from_level.node_pos[n[0]] * p.w0 + from_level.node_pos[n[1]] * p.w1 +
                   from_level.node_pos[n[2]] * wc;
    double best = HUGE_VAL;
    Point out = p;
    for (Index t : to.tris) {
      const auto m = to_level.tri_nodes(t);
      const TrianglePoint c = closest_point_on_triangle(
          x, to_level.node_pos[m[0]], to_level.node_pos[m[1]], to_level.node_pos[m[2]]);
      if (c.sq_distance < best) {
        best = c.sq_distance;
        out = {t, c.barycentric[0], c.barycentric[1]};
      }
    }
    return out;
  }
  // On the region's cycle (a rim edge, or the surface boundary): along the
  // circle, so that the boundary stays the boundary and both sides agree.
  if (wc <= 1e-12 && from.edge_tri.count(edge_key(n[0], n[1]))) {
    const double a0 = from.angle.at(n[0]);
    double a1 = from.angle.at(n[1]);
    if (a1 <= a0) a1 += kTwoPi;
    const double s = p.w0 + p.w1 > 0 ? p.w1 / (p.w0 + p.w1) : 0;
    Point out;
    if (to.along_cycle(std::fmod(a0 + s * (a1 - a0), kTwoPi), out)) return out;
  }
  const Vec2 a = from.pos.at(n[0]), b = from.pos.at(n[1]), c = from.pos.at(n[2]);
  return to.locate({p.w0 * a.u + p.w1 * b.u + wc * c.u, p.w0 * a.v + p.w1 * b.v + wc * c.v});
}

class Builder {
 public:
  Builder(const MapOptions& options, const std::atomic<bool>* cancel)
      : opt_(options), cancel_(cancel) {}

  LevelMap build(const Level& S, const Level& T, const std::vector<Index>& sid,
                 const std::vector<Index>& tid, std::size_t max_id, MapLevelStats& st) {
    if (uf_.size() < max_id + 1) uf_.resize(max_id + 1, kInvalidIndex);
    LevelMap lm;
    // 1. Unchanged quads: same corner ids in the same cyclic order.
    std::unordered_map<QuadKey, std::pair<Index, int>, QuadKeyHash> tkeys;
    tkeys.reserve(T.nf * 2);
    for (std::size_t g = 0; g < T.nf; ++g) {
      const Index* q = T.mesh->face_vertices(g);
      const Index id[4] = {tid[q[0]], tid[q[1]], tid[q[2]], tid[q[3]]};
      int start = 0;
      const QuadKey key = quad_key(id, start);  // sets start
      tkeys.emplace(key, std::make_pair(Index(g), start));
    }
    lm.match.assign(S.nf, kInvalidIndex);
    lm.rot.assign(S.nf, 0);
    lm.t_match.assign(T.nf, kInvalidIndex);
    for (std::size_t f = 0; f < S.nf; ++f) {
      const Index* q = S.mesh->face_vertices(f);
      const Index id[4] = {sid[q[0]], sid[q[1]], sid[q[2]], sid[q[3]]};
      int start = 0;
      const QuadKey key = quad_key(id, start);
      const auto it = tkeys.find(key);
      if (it == tkeys.end()) continue;
      const int rot = (it->second.second - start + 4) % 4;
      if (std::isfinite(opt_.drift)) {
        // Moved by smoothing more than a part of its size: changed too, so
        // that the map follows the geometry instead of dragging points along
        // with the quad.
        const Index* r = T.mesh->face_vertices(it->second.first);
        const double size2 = sqr_norm(S.node_pos[q[2]] - S.node_pos[q[0]]) +
                             sqr_norm(S.node_pos[q[3]] - S.node_pos[q[1]]);
        double moved2 = 0;
        for (int k = 0; k < 4; ++k)
          moved2 = std::max(moved2, sqr_norm(S.node_pos[q[k]] - T.node_pos[r[(k + rot) % 4]]));
        if (moved2 > opt_.drift * opt_.drift * 0.5 * size2) continue;
      }
      lm.match[f] = it->second.first;
      lm.rot[f] = std::uint8_t(rot);
      lm.t_match[it->second.first] = Index(f);
    }
    // 2. Regions: changed quads of both keyframes, joined through shared
    // simplifier vertices.
    for (Index x : touched_) uf_[x] = kInvalidIndex;
    touched_.clear();
    for (std::size_t f = 0; f < S.nf; ++f) {
      if (lm.match[f] != kInvalidIndex) continue;
      ++st.changed_quads;
      const Index* q = S.mesh->face_vertices(f);
      for (int k = 1; k < 4; ++k) unite(sid[q[0]], sid[q[k]]);
    }
    for (std::size_t g = 0; g < T.nf; ++g) {
      if (lm.t_match[g] != kInvalidIndex) continue;
      const Index* q = T.mesh->face_vertices(g);
      for (int k = 1; k < 4; ++k) unite(tid[q[0]], tid[q[k]]);
    }
    std::unordered_map<Index, Index> region_of_root;
    lm.s_region.assign(S.nf, kInvalidIndex);
    lm.t_region.assign(T.nf, kInvalidIndex);
    auto region_for = [&](Index root) {
      const auto it = region_of_root.find(root);
      if (it != region_of_root.end()) return it->second;
      region_of_root.emplace(root, Index(lm.regions.size()));
      lm.regions.emplace_back();
      return Index(lm.regions.size() - 1);
    };
    for (std::size_t f = 0; f < S.nf; ++f) {
      if (lm.match[f] != kInvalidIndex) continue;
      const Index r = region_for(find(sid[S.mesh->face_vertices(f)[0]]));
      lm.regions[r].s.quads.push_back(Index(f));
      lm.s_region[f] = r;
    }
    for (std::size_t g = 0; g < T.nf; ++g) {
      if (lm.t_match[g] != kInvalidIndex) continue;
      const Index r = region_for(find(tid[T.mesh->face_vertices(g)[0]]));
      lm.regions[r].t.quads.push_back(Index(g));
      lm.t_region[g] = r;
    }
    // 3. Grow every region until both sides are disks with matching cycles.
    for (Index r = 0; r < lm.regions.size(); ++r) {
      if (!lm.regions[r].alive) continue;
      for (int round = 0;; ++round) {
        check_cancel(cancel_);
        if (try_embed(S, T, sid, tid, lm.regions[r], st)) {
          lm.regions[r].disk = true;
          ++st.regions;
          st.largest_region = std::max(st.largest_region, lm.regions[r].s.quads.size());
          break;
        }
        const bool too_big = lm.regions[r].s.quads.size() > std::max<std::size_t>(16, S.nf * 3 / 4);
        if (round >= opt_.max_growth || too_big || !grow(S, T, lm, r)) {
          ++st.fallback_regions;
          lm.regions[r].s.build_locator(S, false);
          lm.regions[r].t.build_locator(T, false);
          break;
        }
      }
    }
    return lm;
  }

 private:
  Index find(Index x) {
    while (uf_[x] != x) x = uf_[x] = uf_[uf_[x]];
    return x;
  }
  void unite(Index a, Index b) {
    for (Index x : {a, b})
      if (uf_[x] == kInvalidIndex) {
        uf_[x] = x;
        touched_.push_back(x);
      }
    a = find(a);
    b = find(b);
    if (a != b) uf_[std::max(a, b)] = std::min(a, b);
  }

  // Vertices that keep a set of quads from being a disk: pinches (two
  // boundary edges leave the vertex) and, without pinches, the vertices of
  // every boundary cycle but the longest (holes).
  static std::vector<Index> defects(const Level& L, const std::vector<Index>& quads) {
    std::unordered_map<std::uint64_t, char> directed;
    for (Index f : quads) {
      const Index* q = L.mesh->face_vertices(f);
      for (int k = 0; k < 4; ++k) directed[edge_key(q[k], q[(k + 1) % 4])] = 1;
    }
    std::unordered_map<Index, std::vector<Index>> out;
    for (Index f : quads) {
      const Index* q = L.mesh->face_vertices(f);
      for (int k = 0; k < 4; ++k) {
        const Index a = q[k], b = q[(k + 1) % 4];
        if (!directed.count(edge_key(b, a))) out[a].push_back(b);
      }
    }
    std::vector<Index> bad;
    for (const auto& [v, next] : out)
      if (next.size() > 1) bad.push_back(v);
    if (!bad.empty()) return bad;
    std::unordered_map<Index, char> seen;
    std::vector<std::vector<Index>> cycles;
    for (const auto& [v0, next] : out) {
      if (seen.count(v0)) continue;
      std::vector<Index> c;
      Index v = v0;
      while (!seen.count(v)) {
        seen[v] = 1;
        c.push_back(v);
        const auto it = out.find(v);
        if (it == out.end()) break;
        v = it->second.front();
      }
      cycles.push_back(std::move(c));
    }
    if (cycles.size() <= 1) return bad;
    std::size_t longest = 0;
    for (std::size_t i = 1; i < cycles.size(); ++i)
      if (cycles[i].size() > cycles[longest].size()) longest = i;
    for (std::size_t i = 0; i < cycles.size(); ++i)
      if (i != longest) bad.insert(bad.end(), cycles[i].begin(), cycles[i].end());
    return bad;
  }

  // Adds quads around region r on both keyframes (unchanged quads with their
  // counterparts; regions met on the way are merged): around the defects
  // when there are any, else one full ring.
  bool grow(const Level& S, const Level& T, LevelMap& lm, Index r) {
    bool changed = false;
    auto take_s = [&](Index f) {
      if (lm.s_region[f] == r) return;
      changed = true;
      if (lm.s_region[f] != kInvalidIndex) {
        merge(lm, lm.s_region[f], r);
        return;
      }
      lm.s_region[f] = r;
      lm.regions[r].s.quads.push_back(f);
      const Index g = lm.match[f];
      if (g != kInvalidIndex) {
        if (lm.t_region[g] == kInvalidIndex) {
          lm.t_region[g] = r;
          lm.regions[r].t.quads.push_back(g);
        } else if (lm.t_region[g] != r) {
          merge(lm, lm.t_region[g], r);
        }
      }
    };
    auto take_t = [&](Index g) {
      if (lm.t_region[g] == r) return;
      changed = true;
      if (lm.t_region[g] != kInvalidIndex) {
        merge(lm, lm.t_region[g], r);
        return;
      }
      lm.t_region[g] = r;
      lm.regions[r].t.quads.push_back(g);
      const Index f = lm.t_match[g];
      if (f != kInvalidIndex) {
        if (lm.s_region[f] == kInvalidIndex) {
          lm.s_region[f] = r;
          lm.regions[r].s.quads.push_back(f);
        } else if (lm.s_region[f] != r) {
          merge(lm, lm.s_region[f], r);
        }
      }
    };
    const std::vector<Index> s_bad = defects(S, lm.regions[r].s.quads);
    const std::vector<Index> t_bad = defects(T, lm.regions[r].t.quads);
    if (!s_bad.empty() && !has_pinch(S, lm.regions[r].s.quads)) {
      // An annulus (or worse): on a sphere its complement falls apart into
      // pieces; all but the largest join, which makes the region a disk.
      const std::vector<std::vector<Index>> parts = complement_parts(S, lm.s_region, r);
      if (parts.size() >= 2) {
        std::size_t largest = 0;
        for (std::size_t i = 1; i < parts.size(); ++i)
          if (parts[i].size() > parts[largest].size()) largest = i;
        for (std::size_t i = 0; i < parts.size(); ++i)
          if (i != largest)
            for (Index f : parts[i]) take_s(f);
        return changed;
      }
    }
    std::vector<Index> s_verts = s_bad, t_verts = t_bad;
    if (s_bad.empty() && t_bad.empty()) {
      for (Index f : lm.regions[r].s.quads)
        for (int k = 0; k < 4; ++k) s_verts.push_back(S.mesh->face_vertices(f)[k]);
      for (Index g : lm.regions[r].t.quads)
        for (int k = 0; k < 4; ++k) t_verts.push_back(T.mesh->face_vertices(g)[k]);
    }
    for (Index v : s_verts)
      for (Index p = S.vq_start[v]; p < S.vq_start[v + 1]; ++p) take_s(S.vq[p]);
    for (Index v : t_verts)
      for (Index p = T.vq_start[v]; p < T.vq_start[v + 1]; ++p) take_t(T.vq[p]);
    return changed;
  }

  static bool has_pinch(const Level& L, const std::vector<Index>& quads) {
    std::unordered_map<std::uint64_t, char> directed;
    for (Index f : quads) {
      const Index* q = L.mesh->face_vertices(f);
      for (int k = 0; k < 4; ++k) directed[edge_key(q[k], q[(k + 1) % 4])] = 1;
    }
    std::unordered_map<Index, int> out;
    for (Index f : quads) {
      const Index* q = L.mesh->face_vertices(f);
      for (int k = 0; k < 4; ++k)
        if (!directed.count(edge_key(q[(k + 1) % 4], q[k])) && ++out[q[k]] > 1) return true;
    }
    return false;
  }

  // Connected pieces (through shared vertices) of the quads outside region r.
  static std::vector<std::vector<Index>> complement_parts(const Level& L,
                                                          const std::vector<Index>& region_of,
                                                          Index r) {
    std::vector<std::vector<Index>> parts;
    std::vector<char> seen(L.nf, 0);
    for (std::size_t f0 = 0; f0 < L.nf; ++f0) {
      if (seen[f0] || region_of[f0] == r) continue;
      std::vector<Index> part{Index(f0)}, stack{Index(f0)};
      seen[f0] = 1;
      while (!stack.empty()) {
        const Index f = stack.back();
        stack.pop_back();
        for (int k = 0; k < 4; ++k) {
          const Index v = L.mesh->face_vertices(f)[k];
          for (Index p = L.vq_start[v]; p < L.vq_start[v + 1]; ++p) {
            const Index g = L.vq[p];
            if (seen[g] || region_of[g] == r) continue;
            seen[g] = 1;
            part.push_back(g);
            stack.push_back(g);
          }
        }
      }
      parts.push_back(std::move(part));
    }
    return parts;
  }

  static void merge(LevelMap& lm, Index from, Index into) {
    if (from == into) return;
    Region& F = lm.regions[from];
    Region& I = lm.regions[into];
    for (Index f : F.s.quads) lm.s_region[f] = into;
    for (Index g : F.t.quads) lm.t_region[g] = into;
    I.s.quads.insert(I.s.quads.end(), F.s.quads.begin(), F.s.quads.end());
    I.t.quads.insert(I.t.quads.end(), F.t.quads.begin(), F.t.quads.end());
    F.s.quads.clear();
    F.t.quads.clear();
    F.alive = false;
  }

  bool try_embed(const Level& S, const Level& T, const std::vector<Index>& sid,
                 const std::vector<Index>& tid, Region& R, MapLevelStats& st) {
    if (R.s.quads.empty() || R.t.quads.empty()) return false;
    std::vector<Index> sc, tc;
    if (!disk_cycle(S, R.s.quads, sc) || !disk_cycle(T, R.t.quads, tc)) return false;
    // Anchors: cycle vertices present on both sides, in the same cyclic order.
    std::unordered_map<Index, std::size_t> t_at;
    for (std::size_t j = 0; j < tc.size(); ++j) t_at.emplace(tid[tc[j]], j);
    std::vector<std::size_t> s_anchor, t_anchor;
    for (std::size_t j = 0; j < sc.size(); ++j) {
      const auto it = t_at.find(sid[sc[j]]);
      if (it == t_at.end()) continue;
      s_anchor.push_back(j);
      t_anchor.push_back(it->second);
    }
    if (s_anchor.empty()) return false;
    const std::size_t na = s_anchor.size();
    if (na >= 3)
      for (std::size_t a = 0; a < na; ++a) {
        const std::size_t t0 = t_anchor[a], t1 = t_anchor[(a + 1) % na],
                          t2 = t_anchor[(a + 2) % na];
        const std::size_t d01 = (t1 + tc.size() - t0) % tc.size();
        const std::size_t d02 = (t2 + tc.size() - t0) % tc.size();
        if (d01 == 0 || d01 >= d02) return false;
      }
    // Angles: anchors by S's arc length; free vertices between two anchors
    // by each side's own arc length.
    auto arc = [](const Level& L, const std::vector<Index>& c, std::vector<double>& cum) {
      cum.assign(c.size() + 1, 0);
      for (std::size_t j = 0; j < c.size(); ++j)
        cum[j + 1] =
            cum[j] + std::max(norm(L.node_pos[c[(j + 1) % c.size()]] - L.node_pos[c[j]]), 1e-300);
    };
    std::vector<double> scum, tcum;
    arc(S, sc, scum);
    arc(T, tc, tcum);
    std::vector<double> anchor_angle(na);
    for (std::size_t a = 0; a < na; ++a)
      anchor_angle[a] = kTwoPi * (scum[s_anchor[a]] - scum[s_anchor[0]]) / scum.back();
    auto place = [&](const std::vector<Index>& c, const std::vector<double>& cum,
                     const std::vector<std::size_t>& anchors,
                     std::unordered_map<Index, Vec2>& fixed,
                     std::unordered_map<Index, double>& angle) {
      const std::size_t n = c.size();
      for (std::size_t a = 0; a < na; ++a) {
        const std::size_t j0 = anchors[a], j1 = anchors[(a + 1) % na];
        const double th0 = anchor_angle[a];
        const double th1 = a + 1 < na ? anchor_angle[a + 1] : kTwoPi;
        const std::size_t steps = (j1 + n - j0) % n == 0 ? n : (j1 + n - j0) % n;
        auto cum_at = [&](std::size_t k) {
          const std::size_t j = j0 + k;
          return j <= n ? cum[j] - cum[j0] : cum[n] - cum[j0] + cum[j - n];
        };
        const double len = cum_at(steps);
        for (std::size_t k = 0; k < steps; ++k) {
          const double th = th0 + (th1 - th0) * (len > 0 ? cum_at(k) / len : double(k) / steps);
          const Index v = c[(j0 + k) % n];
          fixed[v] = {std::cos(th), std::sin(th)};
          angle[v] = th;
        }
      }
    };
    std::unordered_map<Index, Vec2> s_fixed, t_fixed;
    R.s.angle.clear();
    R.t.angle.clear();
    place(sc, scum, s_anchor, s_fixed, R.s.angle);
    place(tc, tcum, t_anchor, t_fixed, R.t.angle);
    // First choice: the region flattened onto its own plane (rim projected,
    // interior by mean value weights), which is nearly isometric for the small,
    // nearly flat regions most operations leave, so the map bends little.
    // Taken only if neither side flips; a curved region gets the circle,
    // where the embedding is always valid (Floater).
    if (opt_.planar && planar_embedding(S, T, sid, tid, sc, tc, R, st)) {
      ++st.planar_regions;
    } else {
      st.solver_iterations += tutte_embed(S, R.s.quads, s_fixed, opt_.tolerance, R.s.pos);
      // T's interior follows the geometry: every free node of T goes where
      // its closest point on S's region sits in S's embedding (two
      // embeddings solved apart agree only on the rim). Accepted when no
      // triangle of T flips; otherwise T gets its own barycentric embedding.
      if (!opt_.geometric || !geometric_embedding(S, T, R, t_fixed)) {
        st.solver_iterations += tutte_embed(T, R.t.quads, t_fixed, opt_.tolerance, R.t.pos);
        ++st.solved_t_sides;
      }
    }
    R.s.cycle = std::move(sc);
    R.t.cycle = std::move(tc);
    R.s.build_locator(S, true);
    R.t.build_locator(T, true);
    return true;
  }

  static bool embedding_valid(const Level& L, const Side& side) {
    for (Index g : side.quads)
      for (int k = 0; k < 4; ++k) {
        const auto n = L.tri_nodes(4 * g + Index(k));
        const Vec2 a = side.pos.at(n[0]), b = side.pos.at(n[1]), c = side.pos.at(n[2]);
        const double scale = std::max({sqr_dist(a, b), sqr_dist(b, c), sqr_dist(c, a)});
        if (!(cross2(a, b, c) > 1e-6 * scale)) return false;
      }
    return true;
  }

  bool planar_embedding(const Level& S, const Level& T, const std::vector<Index>& sid,
                        const std::vector<Index>& tid, const std::vector<Index>& sc,
                        const std::vector<Index>& tc, Region& R, MapLevelStats& st) const {
    Vec3 normal, centre;
    for (Index f : R.s.quads) normal += face_vector_area(*S.mesh, f);
    for (Index v : sc) centre += S.node_pos[v];
    centre = centre / double(sc.size());
    normal = normalized(normal);
    if (sqr_norm(normal) == 0) return false;
    const Vec3 helper = std::fabs(normal.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    const Vec3 e1 = normalized(cross(normal, helper)), e2 = cross(normal, e1);
    double radius = 0;
    for (Index v : sc) radius = std::max(radius, norm(S.node_pos[v] - centre));
    if (!(radius > 0)) return false;
    auto flat = [&](const Vec3& x) {
      const Vec3 d = (x - centre) / radius;
      return Vec2{dot(d, e1), dot(d, e2)};
    };
    std::unordered_map<Index, Vec2> s_fixed, t_fixed;
    std::unordered_map<Index, Vec2> by_id;
    for (Index v : sc) {
      s_fixed[v] = flat(S.node_pos[v]);
      by_id[sid[v]] = s_fixed[v];
    }
    for (Index v : tc) {
      const auto it = by_id.find(tid[v]);
      t_fixed[v] = it != by_id.end() ? it->second : flat(T.node_pos[v]);
    }
    // S itself projected onto the plane when that keeps every triangle
    // (an exact, smooth flattening); mean value weights inside otherwise.
    R.s.pos = s_fixed;
    for (Index f : R.s.quads) {
      const Index* q = S.mesh->face_vertices(f);
      for (int k = 0; k < 4; ++k)
        if (!R.s.pos.count(q[k])) R.s.pos[q[k]] = flat(S.node_pos[q[k]]);
      R.s.pos[S.centroid_node(f)] = flat(S.node_pos[S.centroid_node(f)]);
    }
    if (!embedding_valid(S, R.s)) {
      st.solver_iterations += tutte_embed(S, R.s.quads, s_fixed, opt_.tolerance, R.s.pos);
      if (!embedding_valid(S, R.s)) return false;
    }
    if (geometric_embedding(S, T, R, t_fixed)) return true;
    st.solver_iterations += tutte_embed(T, R.t.quads, t_fixed, opt_.tolerance, R.t.pos);
    return embedding_valid(T, R.t);
  }

  bool geometric_embedding(const Level& S, const Level& T, Region& R,
                           const std::unordered_map<Index, Vec2>& t_fixed) const {
    R.t.pos = t_fixed;
    for (Index g : R.t.quads) {
      const Index* q = T.mesh->face_vertices(g);
      const Index nodes[5] = {q[0], q[1], q[2], q[3], T.centroid_node(g)};
      for (Index n : nodes) {
        if (R.t.pos.count(n)) continue;
        const Vec3& x = T.node_pos[n];
        double best = HUGE_VAL;
        Vec2 at{0, 0};
        for (Index f : R.s.quads)
          for (int k = 0; k < 4; ++k) {
            const auto m = S.tri_nodes(4 * f + Index(k));
            const TrianglePoint c =
                closest_point_on_triangle(x, S.node_pos[m[0]], S.node_pos[m[1]], S.node_pos[m[2]]);
            if (c.sq_distance < best) {
              best = c.sq_distance;
              const Vec2 a = R.s.pos.at(m[0]), b = R.s.pos.at(m[1]), e = R.s.pos.at(m[2]);
              const auto& w = c.barycentric;
              at = {w[0] * a.u + w[1] * b.u + w[2] * e.u, w[0] * a.v + w[1] * b.v + w[2] * e.v};
            }
          }
        R.t.pos[n] = at;
      }
    }
    // Valid when every sub-triangle keeps its orientation with some margin
    // (a sliver would make the point location ill-conditioned). Flipped
    // spots are first relaxed locally: their free nodes move to the mean
    // value combination of their neighbours, the spot growing by a ring per
    // round.
    auto bad_triangles = [&](std::vector<Index>& bad) {
      bad.clear();
      for (Index g : R.t.quads)
        for (int k = 0; k < 4; ++k) {
          const Index t = 4 * g + Index(k);
          const auto n = T.tri_nodes(t);
          const Vec2 a = R.t.pos.at(n[0]), b = R.t.pos.at(n[1]), c = R.t.pos.at(n[2]);
          const double area = cross2(a, b, c);
          const double scale = std::max({sqr_dist(a, b), sqr_dist(b, c), sqr_dist(c, a)});
          if (!(area > 1e-6 * scale)) bad.push_back(t);
        }
      return bad.empty();
    };
    std::vector<Index> bad;
    if (bad_triangles(bad)) return true;
    // Mean value weights of the free nodes (T's geometry).
    std::unordered_map<Index, std::unordered_map<Index, double>> w;
    auto tan_half = [](const Vec3& u, const Vec3& v) {
      const double c = norm(cross(u, v)), d = norm(u) * norm(v) + dot(u, v);
      return d > 1e-300 ? c / d : 1e3;
    };
    for (Index g : R.t.quads)
      for (int k = 0; k < 4; ++k) {
        const auto tri = T.tri_nodes(4 * g + Index(k));
        for (int a = 0; a < 3; ++a) {
          if (t_fixed.count(tri[a])) continue;
          const Index b = tri[(a + 1) % 3], c = tri[(a + 2) % 3];
          const Vec3 xa = T.node_pos[tri[a]], eb = T.node_pos[b] - xa, ec = T.node_pos[c] - xa;
          const double tw = tan_half(eb, ec);
          w[tri[a]][b] += tw / std::max(norm(eb), 1e-300);
          w[tri[a]][c] += tw / std::max(norm(ec), 1e-300);
        }
      }
    std::unordered_map<Index, char> active;
    for (Index t : bad)
      for (Index n : T.tri_nodes(t))
        if (!t_fixed.count(n)) active[n] = 1;
    for (int round = 0; round < 4; ++round) {
      for (int sweep = 0; sweep < 40; ++sweep)
        for (const auto& [n, unused] : active) {
          (void)unused;
          double total = 0;
          Vec2 x{0, 0};
          for (const auto& [j, wt] : w.at(n)) {
            const Vec2 p = R.t.pos.at(j);
            x.u += wt * p.u;
            x.v += wt * p.v;
            total += wt;
          }
          if (total > 0) R.t.pos[n] = {x.u / total, x.v / total};
        }
      if (bad_triangles(bad)) return true;
      // Grow the spot by a ring.
      std::vector<Index> ring;
      for (const auto& [n, unused] : active) {
        (void)unused;
        for (const auto& [j, wt] : w.at(n)) {
          (void)wt;
          if (!t_fixed.count(j) && !active.count(j)) ring.push_back(j);
        }
      }
      for (Index t : bad)
        for (Index n : T.tri_nodes(t))
          if (!t_fixed.count(n)) ring.push_back(n);
      for (Index n : ring) active[n] = 1;
    }
    return false;
  }

  static double sqr_dist(const Vec2& a, const Vec2& b) {
    return (a.u - b.u) * (a.u - b.u) + (a.v - b.v) * (a.v - b.v);
  }

  MapOptions opt_;
  const std::atomic<bool>* cancel_;
  std::vector<Index> uf_, touched_;
};

}  // namespace

namespace detail {

struct MapLevels {
  std::vector<Level> levels;           // one per keyframe, K^M first
  std::vector<LevelMap> maps;          // maps[i]: levels[i] -> levels[i + 1]
  std::optional<TriangleBvh> top_bvh;  // M's four-triangle split
};

}  // namespace detail

namespace {

Point push_down(const detail::MapLevels& m, std::size_t i, const Point& p) {
  const LevelMap& lm = m.maps[i];
  const Index f = p.tri / 4;
  const Index r = lm.s_region[f];
  if (r == kInvalidIndex) return {4 * lm.match[f] + Index((p.tri % 4 + lm.rot[f]) % 4), p.w0, p.w1};
  const Region& R = lm.regions[r];
  return transfer(m.levels[i], R.s, m.levels[i + 1], R.t, R.disk, p);
}

Point pull_up(const detail::MapLevels& m, std::size_t i, const Point& p) {
  const LevelMap& lm = m.maps[i];
  const Index g = p.tri / 4;
  const Index r = lm.t_region[g];
  if (r == kInvalidIndex) {
    const Index f = lm.t_match[g];
    return {4 * f + Index((p.tri % 4 + 4 - lm.rot[f]) % 4), p.w0, p.w1};
  }
  const Region& R = lm.regions[r];
  return transfer(m.levels[i + 1], R.t, m.levels[i], R.s, R.disk, p);
}

}  // namespace

KeyframeMap::TopLocation KeyframeMap::locate_on_top(const BasePoint& b,
                                                    std::size_t* region_steps) const {
  const SubTriangle s = base_subtriangle(b.u, b.v);
  Point p{4 * b.quad + Index(s.k), s.w0, s.w1};
  for (std::size_t i = impl->maps.size(); i-- > 0;) {
    if (region_steps && impl->maps[i].t_region[p.tri / 4] != kInvalidIndex) ++*region_steps;
    p = pull_up(*impl, i, p);
  }
  return {p.tri / 4, int(p.tri % 4), p.w0, p.w1};
}

BasePoint KeyframeMap::base_of_top(const TopLocation& t) const {
  Point p{4 * t.face + Index(t.k), t.w0, t.w1};
  for (std::size_t i = 0; i < impl->maps.size(); ++i) p = push_down(*impl, i, p);
  const Vec2 uv = subtriangle_uv(int(p.tri % 4), p.w0, p.w1, 1 - p.w0 - p.w1);
  return {p.tri / 4, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
}

KeyframeMap::TopLocation KeyframeMap::closest_on_top(const Vec3& x) const {
  const ClosestHit h = impl->top_bvh->closest_point(x);
  if (!h.found()) return {};
  return {h.triangle / 4, int(h.triangle % 4), h.barycentric[0], h.barycentric[1]};
}

Vec3 KeyframeMap::position_on_top(const BasePoint& b) const {
  const TopLocation t = locate_on_top(b);
  const Level& L = impl->levels.front();
  const auto n = L.tri_nodes(4 * t.face + Index(t.k));
  return L.node_pos[n[0]] * t.w0 + L.node_pos[n[1]] * t.w1 + L.node_pos[n[2]] * (1 - t.w0 - t.w1);
}

KeyframeMap map_keyframes(const std::vector<PolyMesh>& keyframes,
                          const std::vector<std::vector<Index>>& ids, const BaseCharts& charts,
                          const MapOptions& options, const ProgressFn& progress,
                          const std::atomic<bool>* cancel) {
  if (keyframes.empty()) throw InvalidMeshError("no_keyframes", "the keyframe stack is empty");
  for (const PolyMesh& k : keyframes)
    if (!k.is_quad_only())
      throw InvalidMeshError("not_quad_only", "every keyframe must be quad-only");
  if (ids.size() != keyframes.size())
    throw InvalidMeshError("bad_keyframe_ids", "one id list per keyframe is needed");
  std::size_t max_id = 0;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i].size() != keyframes[i].num_vertices())
      throw InvalidMeshError("bad_keyframe_ids", "keyframe " + std::to_string(i) + " has " +
                                                     std::to_string(keyframes[i].num_vertices()) +
                                                     " vertices but " +
                                                     std::to_string(ids[i].size()) + " ids");
    for (Index v : ids[i]) max_id = std::max<std::size_t>(max_id, v);
  }
  const PolyMesh& base = keyframes.back();
  if (charts.num_quads() != base.num_faces())
    throw InvalidMeshError("bad_charts", "the charts are not those of the last keyframe");

  KeyframeMap out;
  auto impl = std::make_shared<detail::MapLevels>();
  impl->levels.reserve(keyframes.size());
  for (const PolyMesh& k : keyframes) impl->levels.push_back(build_level(k));
  Builder builder(options, cancel);
  for (std::size_t i = 0; i + 1 < keyframes.size(); ++i) {
    MapLevelStats st;
    st.quads = keyframes[i].num_faces();
    impl->maps.push_back(
        builder.build(impl->levels[i], impl->levels[i + 1], ids[i], ids[i + 1], max_id, st));
    out.levels.push_back(st);
    out.fallback_regions += st.fallback_regions;
    if (progress) progress("map", 0.8 * double(i + 1) / double(keyframes.size() - 1));
  }
  {
    const Level& L = impl->levels.front();
    std::vector<std::array<Index, 3>> tris(4 * L.nf);
    for (std::size_t t = 0; t < tris.size(); ++t) tris[t] = L.tri_nodes(Index(t));
    impl->top_bvh.emplace(L.node_pos, std::move(tris));
  }
  out.impl = impl;

  // Every node of M pushed down to the base.
  const Level& top = impl->levels.front();
  const std::size_t nv = top.nv, nf = top.nf;
  std::vector<Point> pts(nv + nf);
  for (std::size_t v = 0; v < nv; ++v) {
    if (top.vq_start[v] == top.vq_start[v + 1]) continue;  // unreferenced
    const Index f = top.vq[top.vq_start[v]];
    const Index* q = top.mesh->face_vertices(f);
    int k = 0;
    while (q[k] != v) ++k;
    pts[v] = {Index(4 * f + k), 1, 0};
  }
  for (std::size_t f = 0; f < nf; ++f) pts[nv + f] = {Index(4 * f), 0, 0};
  ::qmap::detail::parallel_chunks(pts.size(), 2048, options.threads,
                                  [&](std::size_t b, std::size_t e) {
                                    check_cancel(cancel);
                                    for (std::size_t j = b; j < e; ++j) {
                                      if (pts[j].tri == kInvalidIndex) continue;
                                      for (std::size_t i = 0; i < impl->maps.size(); ++i)
                                        pts[j] = push_down(*impl, i, pts[j]);
                                    }
                                  });
  if (progress) progress("map", 0.9);
  std::vector<BasePoint> bp(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Point& p = pts[i];
    if (p.tri == kInvalidIndex) continue;
    const Vec2 uv = subtriangle_uv(int(p.tri % 4), p.w0, p.w1, 1 - p.w0 - p.w1);
    bp[i] = {p.tri / 4, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
  }
  // The straight-line image of M's triangles in the base charts (the map
  // itself is piecewise linear on finer pieces than these triangles, so this
  // measures distortion as much as folds).
  const std::vector<bool> flat = flat_base_vertices(base);
  std::vector<Vec3> normal(base.num_faces());
  for (std::size_t f = 0; f < base.num_faces(); ++f) normal[f] = face_vector_area(base, f);
  const PolyMesh& m0 = keyframes.front();
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = m0.face_vertices(f);
    const BasePoint& c = bp[nv + f];
    for (int k = 0; k < 4; ++k) {
      const BasePoint& a = bp[q[k]];
      const BasePoint& b = bp[q[(k + 1) % 4]];
      if (const auto uv = unfold_triangle(base, charts, flat, a, b, c)) {
        const double area = 0.5 * cross2((*uv)[0], (*uv)[1], (*uv)[2]);
        out.image_area += area;
        ++out.unfolded_triangles;
        if (area <= 0) ++out.folded_triangles;
      } else {
        ++out.cone_triangles;
        const Vec3 x0 = base_position(base, a), x1 = base_position(base, b),
                   xc = base_position(base, c);
        if (dot(cross(x1 - x0, xc - x0), normal[c.quad]) <= 0) {
          ++out.folded_triangles;
          ++out.folded_cone_triangles;
        }
      }
    }
  }
  out.vertex.assign(bp.begin(), bp.begin() + long(nv));
  out.centroid.assign(bp.begin() + long(nv), bp.end());
  if (progress) progress("map", 1.0);
  return out;
}

}  // namespace qmap
