#include "qmap/keyframe_map.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <string>
#include <cstdlib>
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
  std::vector<bool> on_boundary;  // per vertex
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
    L.node_pos[L.nv + f] = (mesh.positions[q[0]] + mesh.positions[q[1]] +
                            mesh.positions[q[2]] + mesh.positions[q[3]]) *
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

// One region of changed quads: its quads on the finer keyframe S and on the
// coarser T, their Tutte embeddings and a point locator on T's.
struct Region {
  std::vector<Index> s_quads, t_quads;
  bool alive = true;
  bool disk = false;  // embedded; otherwise the closest-point fallback
  // Embeddings: node -> position in the unit disk (nodes local to the region).
  std::unordered_map<Index, Vec2> s_pos, t_pos;
  std::unordered_map<Index, double> s_angle, t_angle;  // cycle vertices
  std::vector<Index> t_cycle;  // T's boundary cycle (vertices of T), in order
  std::unordered_map<std::uint64_t, Index> t_edge_tri;  // directed T cycle edge -> sub-triangle
  // Locator over T's sub-triangles.
  std::vector<Index> t_tris;
  std::vector<std::array<Vec2, 3>> t_tri_uv;
  int grid = 1;
  std::vector<Index> cell_start, cell_items;
};

std::uint64_t edge_key(Index a, Index b) { return (std::uint64_t(a) << 32) | b; }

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

namespace {

class Mapper {
 public:
  Mapper(const std::vector<PolyMesh>& keyframes, const std::vector<std::vector<Index>>& ids,
         const MapOptions& options, const std::atomic<bool>* cancel)
      : keyframes_(keyframes), ids_(ids), opt_(options), cancel_(cancel) {}

  // Pushes every node of K^M down to K^0; returns the sub-triangle locations
  // on the base.
  std::vector<Point> run(std::vector<MapLevelStats>& stats, const ProgressFn& progress) {
    const PolyMesh& top = keyframes_.front();
    Level S = build_level(top);
    std::vector<Point> pts(S.nv + S.nf);
    boundary_point_.assign(pts.size(), false);
    for (std::size_t v = 0; v < S.nv; ++v) {
      if (S.vq_start[v] == S.vq_start[v + 1]) continue;  // unreferenced
      const Index f = S.vq[S.vq_start[v]];
      const Index* q = top.face_vertices(f);
      int k = 0;
      while (q[k] != v) ++k;
      pts[v] = {Index(4 * f + k), 1, 0};
      boundary_point_[v] = S.on_boundary[v];
    }
    for (std::size_t f = 0; f < S.nf; ++f) pts[S.nv + f] = {Index(4 * f), 0, 0};

    max_id_ = 0;
    for (const auto& level_ids : ids_)
      for (Index v : level_ids) max_id_ = std::max<std::size_t>(max_id_, v);
    uf_.assign(max_id_ + 1, kInvalidIndex);
    for (std::size_t i = 0; i + 1 < keyframes_.size(); ++i) {
      check_cancel(cancel_);
      Level T = build_level(keyframes_[i + 1]);
      MapLevelStats st;
      st.quads = S.nf;
      step(S, T, ids_[i], ids_[i + 1], pts, st);
      stats.push_back(st);
      S = std::move(T);
      if (progress) progress("map", double(i + 1) / double(keyframes_.size() - 1));
    }
    return pts;
  }

 private:
  Index find(Index x) {
    while (uf_[x] != x) x = uf_[x] = uf_[uf_[x]];
    return x;
  }
  void touch(Index x) {
    if (uf_[x] == kInvalidIndex) {
      uf_[x] = x;
      touched_.push_back(x);
    }
  }
  void unite(Index a, Index b) {
    touch(a);
    touch(b);
    a = find(a);
    b = find(b);
    if (a != b) uf_[std::max(a, b)] = std::min(a, b);
  }

  void step(const Level& S, const Level& T, const std::vector<Index>& sid,
            const std::vector<Index>& tid, std::vector<Point>& pts, MapLevelStats& st) {
    // 1. Unchanged quads: same corner ids in the same cyclic order.
    std::unordered_map<QuadKey, std::pair<Index, int>, QuadKeyHash> tkeys;
    tkeys.reserve(T.nf * 2);
    for (std::size_t g = 0; g < T.nf; ++g) {
      const Index* q = T.mesh->face_vertices(g);
      const Index id[4] = {tid[q[0]], tid[q[1]], tid[q[2]], tid[q[3]]};
      int start = 0;
      tkeys.emplace(quad_key(id, start), std::make_pair(Index(g), start));
    }
    match_.assign(S.nf, kInvalidIndex);
    rot_.assign(S.nf, 0);
    std::vector<Index> t_to_s(T.nf, kInvalidIndex);
    for (std::size_t f = 0; f < S.nf; ++f) {
      const Index* q = S.mesh->face_vertices(f);
      const Index id[4] = {sid[q[0]], sid[q[1]], sid[q[2]], sid[q[3]]};
      int start = 0;
      const auto it = tkeys.find(quad_key(id, start));
      if (it == tkeys.end()) continue;
      match_[f] = it->second.first;
      rot_[f] = (it->second.second - start + 4) % 4;
      t_to_s[it->second.first] = Index(f);
    }
    // 2. Regions: changed quads of both keyframes, joined through shared
    // simplifier vertices.
    for (Index x : touched_) uf_[x] = kInvalidIndex;
    touched_.clear();
    for (std::size_t f = 0; f < S.nf; ++f) {
      if (match_[f] != kInvalidIndex) continue;
      ++st.changed_quads;
      const Index* q = S.mesh->face_vertices(f);
      for (int k = 1; k < 4; ++k) unite(sid[q[0]], sid[q[k]]);
    }
    for (std::size_t g = 0; g < T.nf; ++g) {
      if (t_to_s[g] != kInvalidIndex) continue;
      const Index* q = T.mesh->face_vertices(g);
      for (int k = 1; k < 4; ++k) unite(tid[q[0]], tid[q[k]]);
    }
    if (st.changed_quads == 0 && touched_.empty()) {
      carry_over(pts);
      return;
    }
    std::unordered_map<Index, Index> region_of_root;
    regions_.clear();
    s_region_.assign(S.nf, kInvalidIndex);
    t_region_.assign(T.nf, kInvalidIndex);
    auto region_for = [&](Index root) {
      const auto it = region_of_root.find(root);
      if (it != region_of_root.end()) return it->second;
      region_of_root.emplace(root, Index(regions_.size()));
      regions_.emplace_back();
      return Index(regions_.size() - 1);
    };
    for (std::size_t f = 0; f < S.nf; ++f) {
      if (match_[f] != kInvalidIndex) continue;
      const Index r = region_for(find(sid[S.mesh->face_vertices(f)[0]]));
      regions_[r].s_quads.push_back(Index(f));
      s_region_[f] = r;
    }
    for (std::size_t g = 0; g < T.nf; ++g) {
      if (t_to_s[g] != kInvalidIndex) continue;
      const Index r = region_for(find(tid[T.mesh->face_vertices(g)[0]]));
      regions_[r].t_quads.push_back(Index(g));
      t_region_[g] = r;
    }
    // 3. Grow every region until both sides are disks with matching cycles.
    for (Index r = 0; r < regions_.size(); ++r) {
      if (!regions_[r].alive) continue;
      for (int round = 0;; ++round) {
        if (try_embed(S, T, sid, tid, regions_[r], st)) {
          regions_[r].disk = true;
          ++st.regions;
          break;
        }
        if (round >= opt_.max_growth || !grow(S, T, t_to_s, r)) {
          ++st.fallback_regions;
          build_locator(T, regions_[r], /*embedded=*/false);
          break;
        }
      }
    }
    // 4. Push the points down.
    detail::parallel_chunks(pts.size(), 4096, opt_.threads, [&](std::size_t b, std::size_t e) {
      check_cancel(cancel_);
      for (std::size_t i = b; i < e; ++i) push(S, T, pts[i], boundary_point_[i]);
    });
  }

  void carry_over(std::vector<Point>& pts) const {
    for (Point& p : pts) {
      const Index f = p.tri / 4;
      p.tri = 4 * match_[f] + Index((p.tri % 4 + rot_[f]) % 4);
    }
  }

  // Adds one ring of quads around region r on both keyframes (unchanged
  // quads with their counterparts; regions met on the way are merged).
  bool grow(const Level& S, const Level& T, const std::vector<Index>& t_to_s, Index r) {
    Region& R = regions_[r];
    std::vector<Index> add_s, add_t;
    auto take_s = [&](Index f) {
      if (s_region_[f] == r) return;
      if (s_region_[f] != kInvalidIndex) {
        merge(s_region_[f], r);
        return;
      }
      s_region_[f] = r;
      add_s.push_back(f);
      const Index g = match_[f];
      if (g != kInvalidIndex && t_region_[g] == kInvalidIndex) {
        t_region_[g] = r;
        add_t.push_back(g);
      }
    };
    auto take_t = [&](Index g) {
      if (t_region_[g] == r) return;
      if (t_region_[g] != kInvalidIndex) {
        merge(t_region_[g], r);
        return;
      }
      t_region_[g] = r;
      add_t.push_back(g);
      const Index f = t_to_s[g];
      if (f != kInvalidIndex && s_region_[f] == kInvalidIndex) {
        s_region_[f] = r;
        add_s.push_back(f);
      }
    };
    const std::vector<Index> s_now = R.s_quads, t_now = R.t_quads;
    for (Index f : s_now)
      for (int k = 0; k < 4; ++k) {
        const Index v = S.mesh->face_vertices(f)[k];
        for (Index p = S.vq_start[v]; p < S.vq_start[v + 1]; ++p) take_s(S.vq[p]);
      }
    for (Index g : t_now)
      for (int k = 0; k < 4; ++k) {
        const Index v = T.mesh->face_vertices(g)[k];
        for (Index p = T.vq_start[v]; p < T.vq_start[v + 1]; ++p) take_t(T.vq[p]);
      }
    Region& R2 = regions_[r];  // merge() may have appended quads
    R2.s_quads.insert(R2.s_quads.end(), add_s.begin(), add_s.end());
    R2.t_quads.insert(R2.t_quads.end(), add_t.begin(), add_t.end());
    return !add_s.empty() || !add_t.empty() || merged_;
  }

  void merge(Index from, Index into) {
    if (from == into) return;
    Region& F = regions_[from];
    Region& I = regions_[into];
    for (Index f : F.s_quads) s_region_[f] = into;
    for (Index g : F.t_quads) t_region_[g] = into;
    I.s_quads.insert(I.s_quads.end(), F.s_quads.begin(), F.s_quads.end());
    I.t_quads.insert(I.t_quads.end(), F.t_quads.begin(), F.t_quads.end());
    F.s_quads.clear();
    F.t_quads.clear();
    F.alive = false;
    merged_ = true;
  }

  bool try_embed(const Level& S, const Level& T, const std::vector<Index>& sid,
                 const std::vector<Index>& tid, Region& R, MapLevelStats& st) {
    merged_ = false;
    if (R.s_quads.empty() || R.t_quads.empty()) return false;
    std::vector<Index> sc, tc;
    if (!disk_cycle(S, R.s_quads, sc) || !disk_cycle(T, R.t_quads, tc)) return false;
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
    // T positions must increase cyclically along S's order.
    const std::size_t na = s_anchor.size();
    for (std::size_t a = 0; a < na; ++a) {
      const std::size_t t0 = t_anchor[a], t1 = t_anchor[(a + 1) % na];
      const std::size_t t2 = t_anchor[(a + 2) % na];
      if (na >= 3) {
        const std::size_t d01 = (t1 + tc.size() - t0) % tc.size();
        const std::size_t d02 = (t2 + tc.size() - t0) % tc.size();
        if (d01 == 0 || d01 >= d02) return false;
      }
    }
    // Angles: anchors by S's arc length; free vertices between two anchors
    // by each side's own arc length.
    auto arc = [](const Level& L, const std::vector<Index>& c, std::vector<double>& cum) {
      cum.assign(c.size() + 1, 0);
      for (std::size_t j = 0; j < c.size(); ++j)
        cum[j + 1] = cum[j] + std::max(norm(L.node_pos[c[(j + 1) % c.size()]] - L.node_pos[c[j]]),
                                       1e-300);
    };
    std::vector<double> scum, tcum;
    arc(S, sc, scum);
    arc(T, tc, tcum);
    const double s_total = scum.back();
    std::vector<double> anchor_angle(na);
    for (std::size_t a = 0; a < na; ++a)
      anchor_angle[a] = kTwoPi * (scum[s_anchor[a]] - scum[s_anchor[0]]) / s_total;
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
        auto cum_at = [&](std::size_t k) {  // arc length from j0 to j0 + k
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
    R.s_angle.clear();
    R.t_angle.clear();
    place(sc, scum, s_anchor, s_fixed, R.s_angle);
    place(tc, tcum, t_anchor, t_fixed, R.t_angle);
    st.solver_iterations += tutte_embed(S, R.s_quads, s_fixed, opt_.tolerance, R.s_pos);
    st.solver_iterations += tutte_embed(T, R.t_quads, t_fixed, opt_.tolerance, R.t_pos);
    R.t_cycle = tc;
    build_locator(T, R, /*embedded=*/true);
    return true;
  }

  void build_locator(const Level& T, Region& R, bool embedded) {
    R.t_tris.clear();
    R.t_tri_uv.clear();
    R.t_edge_tri.clear();
    for (Index g : R.t_quads)
      for (int k = 0; k < 4; ++k) {
        const Index t = 4 * g + Index(k);
        R.t_tris.push_back(t);
        const auto n = T.tri_nodes(t);
        if (embedded) {
          R.t_tri_uv.push_back({R.t_pos.at(n[0]), R.t_pos.at(n[1]), R.t_pos.at(n[2])});
          R.t_edge_tri[edge_key(n[0], n[1])] = t;
        }
      }
    if (!embedded) return;
    // A uniform grid over [-1, 1]^2.
    R.grid = std::max(1, int(std::sqrt(double(R.t_tris.size()) / 2)));
    const int G = R.grid;
    auto cell = [G](double x) { return std::clamp(int((x + 1) * 0.5 * G), 0, G - 1); };
    std::vector<Index> count(std::size_t(G) * G + 1, 0);
    auto for_cells = [&](std::size_t i, auto&& fn) {
      const auto& t = R.t_tri_uv[i];
      const int x0 = cell(std::min({t[0].u, t[1].u, t[2].u})),
                x1 = cell(std::max({t[0].u, t[1].u, t[2].u}));
      const int y0 = cell(std::min({t[0].v, t[1].v, t[2].v})),
                y1 = cell(std::max({t[0].v, t[1].v, t[2].v}));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) fn(std::size_t(y) * G + x);
    };
    for (std::size_t i = 0; i < R.t_tris.size(); ++i) for_cells(i, [&](std::size_t c) { ++count[c]; });
    R.cell_start.assign(std::size_t(G) * G + 1, 0);
    for (std::size_t c = 0; c < std::size_t(G) * G; ++c) R.cell_start[c + 1] = R.cell_start[c] + count[c];
    R.cell_items.resize(R.cell_start.back());
    std::vector<Index> fill(R.cell_start.begin(), R.cell_start.end() - 1);
    for (std::size_t i = 0; i < R.t_tris.size(); ++i)
      for_cells(i, [&](std::size_t c) { R.cell_items[fill[c]++] = Index(i); });
  }

  void push(const Level& S, const Level& T, Point& p, bool on_boundary) const {
    const Index f = p.tri / 4;
    const Index r = s_region_[f];
    if (r == kInvalidIndex) {
      p.tri = 4 * match_[f] + Index((p.tri % 4 + rot_[f]) % 4);
      return;
    }
    const Region& R = regions_[r];
    const auto n = S.tri_nodes(p.tri);
    const double wc = 1 - p.w0 - p.w1;
    if (!R.disk) {
      // Fallback: closest point on the coarser side of the region.
      const Vec3 x = S.node_pos[n[0]] * p.w0 + S.node_pos[n[1]] * p.w1 + S.node_pos[n[2]] * wc;
      double best = HUGE_VAL;
      for (Index t : R.t_tris) {
        const auto m = T.tri_nodes(t);
        const TrianglePointLite c = closest(x, T.node_pos[m[0]], T.node_pos[m[1]], T.node_pos[m[2]]);
        if (c.d2 < best) {
          best = c.d2;
          p = {t, c.w0, c.w1};
        }
      }
      return;
    }
    if (on_boundary && wc <= 1e-12 && R.s_angle.count(n[0]) && R.s_angle.count(n[1])) {
      // Along the circle: the boundary stays the boundary.
      const double a0 = R.s_angle.at(n[0]);
      double a1 = R.s_angle.at(n[1]);
      if (a1 < a0) a1 += kTwoPi;
      const double s = p.w0 + p.w1 > 0 ? p.w1 / (p.w0 + p.w1) : 0;
      double th = std::fmod(a0 + s * (a1 - a0), kTwoPi);
      const std::size_t m = R.t_cycle.size();
      for (std::size_t j = 0; j < m; ++j) {
        const Index c = R.t_cycle[j], d = R.t_cycle[(j + 1) % m];
        const double b0 = R.t_angle.at(c);
        double b1 = R.t_angle.at(d);
        if (b1 <= b0) b1 += kTwoPi;
        double x = th;
        if (x < b0) x += kTwoPi;
        if (x >= b0 && x <= b1) {
          const auto it = R.t_edge_tri.find(edge_key(c, d));
          if (it == R.t_edge_tri.end()) break;
          const double u = b1 > b0 ? (x - b0) / (b1 - b0) : 0;
          p = {it->second, 1 - u, u};
          return;
        }
      }
    }
    const Vec2 a = R.s_pos.at(n[0]), b = R.s_pos.at(n[1]), c = R.s_pos.at(n[2]);
    const Vec2 x{p.w0 * a.u + p.w1 * b.u + wc * c.u, p.w0 * a.v + p.w1 * b.v + wc * c.v};
    // The sub-triangle of T's embedding holding x (the most inside one, so
    // points on edges and rounding just outside still land).
    const int G = R.grid;
    const int cx = std::clamp(int((x.u + 1) * 0.5 * G), 0, G - 1);
    const int cy = std::clamp(int((x.v + 1) * 0.5 * G), 0, G - 1);
    double best = -HUGE_VAL;
    std::size_t best_i = 0;
    std::array<double, 3> best_w{1, 0, 0};
    auto test = [&](std::size_t i) {
      const auto& t = R.t_tri_uv[i];
      const auto w = barycentric(x, t[0], t[1], t[2]);
      const double m = std::min({w[0], w[1], w[2]});
      if (m > best) {
        best = m;
        best_i = i;
        best_w = w;
      }
    };
    const std::size_t cc = std::size_t(cy) * G + cx;
    for (Index k = R.cell_start[cc]; k < R.cell_start[cc + 1]; ++k) test(R.cell_items[k]);
    if (best < -1e-9)
      for (std::size_t i = 0; i < R.t_tris.size(); ++i) test(i);
    // Clamp onto the triangle.
    double w0 = std::max(0.0, best_w[0]), w1 = std::max(0.0, best_w[1]),
           w2 = std::max(0.0, best_w[2]);
    const double sum = w0 + w1 + w2;
    if (sum > 0) {
      w0 /= sum;
      w1 /= sum;
    } else {
      w0 = 1;
      w1 = 0;
    }
    (void)w2;
    p = {R.t_tris[best_i], w0, w1};
  }

  struct TrianglePointLite {
    double d2, w0, w1;
  };
  static TrianglePointLite closest(const Vec3& x, const Vec3& a, const Vec3& b, const Vec3& c);

  const std::vector<PolyMesh>& keyframes_;
  const std::vector<std::vector<Index>>& ids_;
  MapOptions opt_;
  const std::atomic<bool>* cancel_;
  std::vector<bool> boundary_point_;
  std::size_t max_id_ = 0;
  std::vector<Index> uf_, touched_;
  std::vector<Index> match_;
  std::vector<int> rot_;
  std::vector<Region> regions_;
  std::vector<Index> s_region_, t_region_;
  bool merged_ = false;
};

}  // namespace

Mapper::TrianglePointLite Mapper::closest(const Vec3& x, const Vec3& a, const Vec3& b,
                                          const Vec3& c) {
  const TrianglePoint t = closest_point_on_triangle(x, a, b, c);
  return {t.sq_distance, t.barycentric[0], t.barycentric[1]};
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
  for (std::size_t i = 0; i < ids.size(); ++i)
    if (ids[i].size() != keyframes[i].num_vertices())
      throw InvalidMeshError("bad_keyframe_ids",
                             "keyframe " + std::to_string(i) + " has " +
                                 std::to_string(keyframes[i].num_vertices()) + " vertices but " +
                                 std::to_string(ids[i].size()) + " ids");
  const PolyMesh& base = keyframes.back();
  if (charts.num_quads() != base.num_faces())
    throw InvalidMeshError("bad_charts", "the charts are not those of the last keyframe");

  KeyframeMap out;
  Mapper mapper(keyframes, ids, options, cancel);
  const std::vector<Point> pts = mapper.run(out.levels, progress);
  for (const MapLevelStats& l : out.levels) out.fallback_regions += l.fallback_regions;

  const PolyMesh& top = keyframes.front();
  const std::size_t nv = top.num_vertices(), nf = top.num_faces();
  std::vector<BasePoint> bp(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Point& p = pts[i];
    if (p.tri == kInvalidIndex) continue;  // an unreferenced vertex of M
    const Vec2 uv = subtriangle_uv(int(p.tri % 4), p.w0, p.w1, 1 - p.w0 - p.w1);
    bp[i] = {p.tri / 4, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
  }
  // Folds: M's triangles in the base charts (in 3D against the base quad's
  // normal for the few around cone vertices that do not unfold).
  const std::vector<bool> flat = flat_base_vertices(base);
  std::vector<Vec3> normal(base.num_faces());
  for (std::size_t f = 0; f < base.num_faces(); ++f) normal[f] = face_vector_area(base, f);
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = top.face_vertices(f);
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
        const Vec3 x0 = base_position(base, a), x1 = base_position(base, b),
                   xc = base_position(base, c);
        ++out.cone_triangles;
        if (dot(cross(x1 - x0, xc - x0), normal[c.quad]) <= 0) {
          ++out.folded_triangles;
          ++out.folded_cone_triangles;
        }
      }
    }
  }
  out.vertex.assign(bp.begin(), bp.begin() + long(nv));
  out.centroid.assign(bp.begin() + long(nv), bp.end());
  if (out.folded_triangles > 0 && !std::getenv("QMAP_MAP_NO_THROW"))
    throw Error("mapping_failed",
                "keyframe mapping failed: " + std::to_string(out.folded_triangles) + " of " +
                    std::to_string(4 * nf) + " triangles of M fold over the base domain (" +
                    std::to_string(out.fallback_regions) +
                    " regions could not be embedded as disks and were projected instead)");
  return out;
}

}  // namespace qmap
