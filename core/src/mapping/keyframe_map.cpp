#include "qmap/keyframe_map.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "../parallel.h"
#include "qmap/errors.h"
#include "qmap/raycast/embree_scene.h"

namespace qmap {

namespace {

// Where a node of K^m landed on K^{m-1}: sub-triangle 4q+k (corners q_k,
// q_k+1 and the centroid of q) and the weights of those three nodes.
struct Location {
  Index tri = kInvalidIndex;
  double w0 = 0, w1 = 0;
};

// The nodes of a keyframe and their neighbourhoods in the four-triangle split.
struct Level {
  const PolyMesh* mesh = nullptr;
  std::size_t nv = 0, nf = 0;
  std::vector<Vec3> node_pos;      // vertices, then centroids
  std::vector<bool> on_boundary;   // per vertex
  std::vector<Index> ring_start;   // CSR node -> neighbour nodes
  std::vector<Index> ring;
  std::vector<Index> tri_start;    // CSR node -> incident sub-triangles (4f+k)
  std::vector<Index> tris;

  Index centroid_node(Index f) const { return Index(nv + f); }
  // Nodes of sub-triangle t = 4f + k.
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
  const std::size_t nn = L.nv + L.nf;
  L.node_pos.resize(nn);
  for (std::size_t v = 0; v < L.nv; ++v) L.node_pos[v] = mesh.positions[v];
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    L.node_pos[L.nv + f] = (mesh.positions[q[0]] + mesh.positions[q[1]] +
                            mesh.positions[q[2]] + mesh.positions[q[3]]) *
                           0.25;
  }
  // Boundary: an edge used once. Count directed edges by (min,max) pairs.
  std::vector<std::pair<std::uint64_t, Index>> e;
  e.reserve(4 * L.nf);
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    for (int k = 0; k < 4; ++k) {
      const Index a = q[k], b = q[(k + 1) % 4];
      e.push_back({(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), Index(4 * f + k)});
    }
  }
  std::sort(e.begin(), e.end());
  L.on_boundary.assign(L.nv, false);
  for (std::size_t i = 0; i < e.size();) {
    std::size_t j = i;
    while (j < e.size() && e[j].first == e[i].first) ++j;
    if (j - i == 1) {
      L.on_boundary[e[i].first >> 32] = true;
      L.on_boundary[e[i].first & 0xffffffffu] = true;
    }
    i = j;
  }
  // Incident sub-triangles and neighbours of every node.
  std::vector<Index> count(nn + 1, 0);
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    for (int k = 0; k < 4; ++k) count[q[k]] += 2;  // two sub-triangles per corner
    count[L.nv + f] += 4;
  }
  L.tri_start.assign(nn + 1, 0);
  for (std::size_t i = 0; i < nn; ++i) L.tri_start[i + 1] = L.tri_start[i] + count[i];
  L.tris.resize(L.tri_start[nn]);
  std::vector<Index> fill(L.tri_start.begin(), L.tri_start.end() - 1);
  for (std::size_t f = 0; f < L.nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    for (int k = 0; k < 4; ++k) {
      const Index t = Index(4 * f + k);
      L.tris[fill[q[k]]++] = t;
      L.tris[fill[q[(k + 1) % 4]]++] = t;
      L.tris[fill[L.nv + f]++] = t;
    }
  }
  // Neighbours: the other two nodes of every incident sub-triangle, unique.
  L.ring_start.assign(nn + 1, 0);
  std::vector<Index> tmp;
  for (std::size_t i = 0; i < nn; ++i) {
    tmp.clear();
    for (Index p = L.tri_start[i]; p < L.tri_start[i + 1]; ++p)
      for (Index n : L.tri_nodes(L.tris[p]))
        if (n != i) tmp.push_back(n);
    std::sort(tmp.begin(), tmp.end());
    tmp.erase(std::unique(tmp.begin(), tmp.end()), tmp.end());
    L.ring.insert(L.ring.end(), tmp.begin(), tmp.end());
    L.ring_start[i + 1] = Index(L.ring.size());
  }
  return L;
}

// Boundary edges of a level as segments (sub-triangle 4f+k has them as its
// first two nodes), in a uniform grid for nearest-segment queries.
struct BoundarySegments {
  std::vector<Index> tri;  // 4f + k
  std::vector<Vec3> a, b;
  // Uniform grid over the segments' bounding box.
  BoundingBox box;
  double cell = 0;
  int dims[3] = {1, 1, 1};
  std::vector<Index> cell_start, items;

  void build(const Level& L) {
    const PolyMesh& m = *L.mesh;
    std::vector<std::pair<std::uint64_t, Index>> e;
    for (std::size_t f = 0; f < L.nf; ++f) {
      const Index* q = m.face_vertices(f);
      for (int k = 0; k < 4; ++k) {
        const Index u = q[k], w = q[(k + 1) % 4];
        e.push_back({(std::uint64_t(std::min(u, w)) << 32) | std::max(u, w), Index(4 * f + k)});
      }
    }
    std::sort(e.begin(), e.end());
    for (std::size_t i = 0; i < e.size();) {
      std::size_t j = i;
      while (j < e.size() && e[j].first == e[i].first) ++j;
      if (j - i == 1) {
        const auto n = L.tri_nodes(e[i].second);
        tri.push_back(e[i].second);
        a.push_back(L.node_pos[n[0]]);
        b.push_back(L.node_pos[n[1]]);
        box.extend(a.back());
        box.extend(b.back());
      }
      i = j;
    }
    if (tri.empty()) return;
    const Vec3 ext = box.max - box.min;
    const double vol = std::max(ext.x, 1e-30) * std::max(ext.y, 1e-30) * std::max(ext.z, 1e-30);
    cell = std::cbrt(vol / double(tri.size()));
    double longest = 0;
    for (std::size_t s = 0; s < tri.size(); ++s) longest = std::max(longest, norm(b[s] - a[s]));
    cell = std::max({cell, longest, box.diagonal() * 1e-6});
    for (int d = 0; d < 3; ++d)
      dims[d] = std::clamp(int(std::ceil(ext[d] / cell)), 1, 512);
    const std::size_t cells = std::size_t(dims[0]) * dims[1] * dims[2];
    std::vector<Index> count(cells + 1, 0);
    auto for_cells = [&](std::size_t s, auto&& fn) {
      int lo[3], hi[3];
      for (int d = 0; d < 3; ++d) {
        lo[d] = coord(std::min(a[s][d], b[s][d]), d);
        hi[d] = coord(std::max(a[s][d], b[s][d]), d);
      }
      for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
          for (int x = lo[0]; x <= hi[0]; ++x) fn((std::size_t(z) * dims[1] + y) * dims[0] + x);
    };
    for (std::size_t s = 0; s < tri.size(); ++s) for_cells(s, [&](std::size_t c) { ++count[c]; });
    cell_start.assign(cells + 1, 0);
    for (std::size_t c = 0; c < cells; ++c) cell_start[c + 1] = cell_start[c] + count[c];
    items.resize(cell_start[cells]);
    std::vector<Index> fill(cell_start.begin(), cell_start.end() - 1);
    for (std::size_t s = 0; s < tri.size(); ++s)
      for_cells(s, [&](std::size_t c) { items[fill[c]++] = Index(s); });
  }

  int coord(double x, int d) const {
    return std::clamp(int((x - box.min[d]) / cell * (1 - 1e-12)), 0, dims[d] - 1);
  }

  // Nearest segment: its index and the parameter t along a -> b.
  bool nearest(const Vec3& p, std::size_t& seg, double& t) const {
    if (tri.empty()) return false;
    double best = HUGE_VAL;
    auto test = [&](std::size_t s) {
      const Vec3 d = b[s] - a[s];
      const double len2 = sqr_norm(d);
      double u = len2 > 0 ? dot(p - a[s], d) / len2 : 0;
      u = std::clamp(u, 0.0, 1.0);
      const double dist = sqr_norm(a[s] + d * u - p);
      if (dist < best) {
        best = dist;
        seg = s;
        t = u;
      }
    };
    // Rings of cells around p's cell until the ring is farther than the best.
    int c[3];
    for (int d = 0; d < 3; ++d) c[d] = coord(p[d], d);
    const int max_r = std::max({dims[0], dims[1], dims[2]});
    for (int r = 0; r <= max_r; ++r) {
      for (int z = c[2] - r; z <= c[2] + r; ++z)
        for (int y = c[1] - r; y <= c[1] + r; ++y)
          for (int x = c[0] - r; x <= c[0] + r; ++x) {
            if (std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}) != r)
              continue;
            if (x < 0 || y < 0 || z < 0 || x >= dims[0] || y >= dims[1] || z >= dims[2]) continue;
            const std::size_t cc = (std::size_t(z) * dims[1] + y) * dims[0] + x;
            for (Index i = cell_start[cc]; i < cell_start[cc + 1]; ++i) test(items[i]);
          }
      // Every point outside the cells searched so far is at least
      // (r + outside distance) cells away from p's cell border.
      double gap = HUGE_VAL;
      for (int d = 0; d < 3; ++d) {
        const double lo = box.min[d] + (c[d] - r) * cell, hi = box.min[d] + (c[d] + r + 1) * cell;
        gap = std::min({gap, p[d] - lo, hi - p[d]});
      }
      if (best <= gap * gap) break;
    }
    return best < HUGE_VAL;
  }
};

// The four-triangle split of a level as raw triangles for the BVH.
TriangleBvh split_bvh(const Level& L) {
  std::vector<std::array<Index, 3>> t(4 * L.nf);
  for (std::size_t i = 0; i < t.size(); ++i) t[i] = L.tri_nodes(Index(i));
  return TriangleBvh(L.node_pos, std::move(t));
}


double cross2(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

class Mapper {
 public:
  Mapper(const std::vector<PolyMesh>& keyframes, const BaseCharts& charts,
         const MapOptions& options, const std::atomic<bool>* cancel)
      : keyframes_(keyframes), charts_(charts), opt_(options), cancel_(cancel) {}

  // The corners of a triangle whose nodes have base points p[0..2], in one
  // flat frame (the chart of p[2]), when that unfolding is exact: the nodes'
  // quads are one, two sharing an edge, or all around one base vertex that is
  // not a cone (valence 4, or on the boundary); and the triangle is small
  // against the chart. Otherwise nullopt: the triangle is handled in 3D.
  std::optional<std::array<Vec2, 3>> unfold(const BasePoint* const p[3]) const {
    const Index chart = p[2]->quad;
    std::array<Vec2, 3> uv;
    // Nodes on the border of the chart's square (a base vertex, a point of
    // a base edge) count as inside it whatever quad they are stored with.
    Index qs[3];
    std::size_t distinct = 0;
    for (int j = 0; j < 3; ++j) {
      const auto x = charts_.to_chart(chart, *p[j]);
      if (!x) return std::nullopt;
      uv[j] = *x;
      qs[distinct++] = square_distance2(*x) <= 1e-24 ? chart : p[j]->quad;
    }
    std::sort(qs, qs + 3);
    distinct = std::size_t(std::unique(qs, qs + 3) - qs);
    if (distinct > 1) {
      bool ok = distinct == 2 && shares_edge(qs[0], qs[1]);
      if (!ok) {
        // A common flat vertex of all distinct quads.
        const Index* a = keyframes_.back().face_vertices(qs[0]);
        for (int k = 0; k < 4 && !ok; ++k) {
          if (!flat_vertex_[a[k]]) continue;
          bool all = true;
          for (std::size_t j = 1; j < distinct && all; ++j) {
            const Index* b = keyframes_.back().face_vertices(qs[j]);
            all = b[0] == a[k] || b[1] == a[k] || b[2] == a[k] || b[3] == a[k];
          }
          ok = all;
        }
      }
      if (!ok) return std::nullopt;
      // Across charts, only triangles small against a chart.
      for (int j = 0; j < 3; ++j) {
        const Vec2 &a = uv[j], &b = uv[(j + 1) % 3];
        if ((a.u - b.u) * (a.u - b.u) + (a.v - b.v) * (a.v - b.v) > 0.25) return std::nullopt;
      }
    }
    return uv;
  }

  bool shares_edge(Index a, Index b) const {
    const Index* x = keyframes_.back().face_vertices(a);
    const Index* y = keyframes_.back().face_vertices(b);
    int common = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) common += x[i] == y[j];
    return common >= 2;
  }

  // Signed (u, v) area of sub-triangle t of level L when it unfolds flat.
  std::optional<double> chart_area(const Level& L, const std::vector<BasePoint>& bp,
                                   Index t) const {
    const auto n = L.tri_nodes(t);
    const BasePoint* p[3] = {&bp[n[0]], &bp[n[1]], &bp[n[2]]};
    const auto uv = unfold(p);
    if (!uv) return std::nullopt;
    return 0.5 * cross2((*uv)[0], (*uv)[1], (*uv)[2]);
  }

  // Flipped in the base chart, or, for a triangle that does not unfold, in
  // 3D against the normal of the base quad under its centroid node.
  bool flipped(const Level& L, const std::vector<BasePoint>& bp, Index t) const {
    if (const auto a = chart_area(L, bp, t)) return *a <= 0;
    const auto n = L.tri_nodes(t);
    const PolyMesh& base = keyframes_.back();
    const Vec3 x0 = base_position(base, bp[n[0]]), x1 = base_position(base, bp[n[1]]),
               xc = base_position(base, bp[n[2]]);
    return dot(cross(x1 - x0, xc - x0), base_normal_[bp[n[2]].quad]) <= 0;
  }

  KeyframeMap run(const ProgressFn& progress) {
    const std::size_t levels = keyframes_.size();
    if (levels == 0) throw InvalidMeshError("no_keyframes", "the keyframe stack is empty");
    const PolyMesh& base = keyframes_.back();
    base_level_ = build_level(base);
    base_bvh_.emplace(split_bvh(base_level_));
    base_boundary_.build(base_level_);
    base_normal_.resize(base_level_.nf);
    for (std::size_t f = 0; f < base_level_.nf; ++f) base_normal_[f] = face_vector_area(base, f);
    {
      std::vector<int> valence(base_level_.nv, 0);
      for (Index c : base.corner_vertex) ++valence[c];
      flat_vertex_.assign(base_level_.nv, false);
      for (std::size_t v = 0; v < base_level_.nv; ++v)
        flat_vertex_[v] = base_level_.on_boundary[v] || valence[v] == 4;
    }

    // K^0: vertices at their corners, centroids at the square's centre.
    std::vector<BasePoint> bp(base_level_.nv + base_level_.nf);
    for (std::size_t f = 0; f < base_level_.nf; ++f) {
      const Index* q = base.face_vertices(f);
      constexpr double cu[4] = {0, 1, 1, 0}, cv[4] = {0, 0, 1, 1};
      for (int k = 0; k < 4; ++k)
        if (bp[q[k]].quad == kInvalidIndex) bp[q[k]] = {Index(f), cu[k], cv[k]};
      bp[base_level_.nv + f] = {Index(f), 0.5, 0.5};
    }

    KeyframeMap out;
    // From K^1 up to K^M: levels - 2 down to 0.
    Level target = build_level(base);
    for (std::size_t step = 0; step + 1 < levels; ++step) {
      const std::size_t i = levels - 2 - step;
      check_cancel(cancel_);
      Level source = build_level(keyframes_[i]);
      MapLevelStats st;
      st.quads = source.nf;
      std::vector<BasePoint> sp = push_down(source, target, bp, st);
      relax(source, sp, st);
      if (st.flips_after > 0 && i == 0)
        throw Error("mapping_failed",
                    "keyframe mapping failed: keyframe level " + std::to_string(i) + " of " +
                        std::to_string(levels - 1) + " (" + std::to_string(source.nf) +
                        " quads) keeps " + std::to_string(st.flips_after) +
                        " folded triangles after relaxation");
      out.levels.push_back(st);
      out.worst_flips = std::max(out.worst_flips, st.flips_before);
      out.relax_iterations += st.iterations;
      bp = std::move(sp);
      target = std::move(source);
      if (progress) progress("map", double(step + 1) / double(levels - 1));
    }
    std::reverse(out.levels.begin(), out.levels.end());
    // bp now holds the nodes of K^M (or of the base itself with one keyframe).
    const Level& top = target;
    out.vertex.assign(bp.begin(), bp.begin() + long(top.nv));
    out.centroid.assign(bp.begin() + long(top.nv), bp.end());
    for (Index t = 0; t < 4 * top.nf; ++t)
      if (const auto a = chart_area(top, bp, t)) out.image_area += *a;
    return out;
  }

 private:
  // Closest-point projection of every node of `s` onto `t`, then the base
  // coordinates by composition with t's (section 3.4).
  std::vector<BasePoint> push_down(const Level& s, const Level& t,
                                   const std::vector<BasePoint>& tbp, MapLevelStats& st) {
    const TriangleBvh bvh = split_bvh(t);
    BoundarySegments segs;
    segs.build(t);
    const std::size_t nn = s.nv + s.nf;
    std::vector<BasePoint> out(nn);
    std::atomic<std::size_t> pushed{0};
    detail::parallel_chunks(nn, 2048, opt_.threads, [&](std::size_t b, std::size_t e) {
      check_cancel(cancel_);
      ScopedFlushDenormals ftz;
      std::size_t local_pushed = 0;
      for (std::size_t x = b; x < e; ++x) {
        Location loc;
        const bool boundary = x < s.nv && s.on_boundary[x];
        std::size_t seg;
        double u;
        if (boundary && segs.nearest(s.node_pos[x], seg, u)) {
          loc = {segs.tri[seg], 1 - u, u};
        } else {
          const ClosestHit h = bvh.closest_point(s.node_pos[x]);
          if (!h.found())
            throw Error("mapping_failed", "keyframe mapping failed: a node has no closest point");
          loc = {h.triangle, h.barycentric[0], h.barycentric[1]};
        }
        bool used_3d = false;
        out[x] = compose(t, tbp, loc, boundary, used_3d);
        if (used_3d) ++local_pushed;
      }
      pushed += local_pushed;
    });
    st.pushed_3d = pushed;
    return out;
  }

  BasePoint compose(const Level& t, const std::vector<BasePoint>& tbp, const Location& loc,
                    bool boundary, bool& used_3d) const {
    const auto n = t.tri_nodes(loc.tri);
    const double w[3] = {loc.w0, loc.w1, 1 - loc.w0 - loc.w1};
    const BasePoint* b[3] = {&tbp[n[0]], &tbp[n[1]], &tbp[n[2]]};
    BasePoint r;
    bool done = false;
    if (const auto uv = unfold(b)) {
      const Vec2 x{w[0] * (*uv)[0].u + w[1] * (*uv)[1].u + w[2] * (*uv)[2].u,
                   w[0] * (*uv)[0].v + w[1] * (*uv)[1].v + w[2] * (*uv)[2].v};
      r = charts_.from_chart(b[2]->quad, x);
      done = true;
    }
    if (!done) {
      // The ray-cast case: the 3D image of the point, projected onto the base.
      used_3d = true;
      Vec3 x;
      for (int j = 0; j < 3; ++j) x += base_position(keyframes_.back(), *b[j]) * w[j];
      r = base_point_of(x);
    }
    if (boundary && !on_base_boundary(r)) r = base_boundary_point_of(base_position(keyframes_.back(), r));
    return r;
  }

  BasePoint base_point_of(const Vec3& x) const {
    const ClosestHit h = base_bvh_->closest_point(x);
    const Index q = h.triangle / 4;
    const int k = int(h.triangle % 4);
    const Vec2 uv = subtriangle_uv(k, h.barycentric[0], h.barycentric[1], h.barycentric[2]);
    return {q, uv.u, uv.v};
  }

  BasePoint base_boundary_point_of(const Vec3& x) const {
    std::size_t seg;
    double u;
    if (!base_boundary_.nearest(x, seg, u)) return base_point_of(x);
    const Index q = base_boundary_.tri[seg] / 4;
    const int k = int(base_boundary_.tri[seg] % 4);
    const Vec2 uv = subtriangle_uv(k, 1 - u, u, 0);
    return {q, uv.u, uv.v};
  }

  bool on_base_boundary(const BasePoint& p) const {
    constexpr double eps = 1e-12;
    // Edge k of the unit square: 0 bottom (v=0), 1 right (u=1), 2 top (v=1), 3 left (u=0).
    return (p.v <= eps && charts_.boundary_edge(p.quad, 0)) ||
           (p.u >= 1 - eps && charts_.boundary_edge(p.quad, 1)) ||
           (p.v >= 1 - eps && charts_.boundary_edge(p.quad, 2)) ||
           (p.u <= eps && charts_.boundary_edge(p.quad, 3));
  }

  // Resolves flipped sub-triangles of level s in the base charts: the nodes
  // of flipped triangles (boundary vertices stay) move half way toward the
  // centroid of their neighbours; the region grows by one ring per round.
  void relax(const Level& s, std::vector<BasePoint>& bp, MapLevelStats& st) {
    std::vector<Index> bad;
    for (Index t = 0; t < 4 * s.nf; ++t)
      if (flipped(s, bp, t)) bad.push_back(t);
    st.flips_before = bad.size();
    if (bad.empty()) return;
    const std::size_t nn = s.nv + s.nf;
    std::vector<char> active(nn, 0);
    std::vector<Index> nodes;
    auto activate = [&](Index x) {
      if (active[x] || (x < s.nv && s.on_boundary[x])) return;
      active[x] = 1;
      nodes.push_back(x);
    };
    for (Index t : bad)
      for (Index x : s.tri_nodes(t)) activate(x);
    for (int round = 0; round < opt_.relax_rounds && !bad.empty(); ++round) {
      for (int it = 0; it < opt_.relax_iterations && !bad.empty(); ++it) {
        check_cancel(cancel_);
        ++st.iterations;
        const PolyMesh& base = keyframes_.back();
        for (Index x : nodes) {
          // In x's chart when every neighbour unfolds there (exact and
          // tangential), else in 3D followed by reprojection onto the base.
          const Index chart = bp[x].quad;
          Vec2 sum2{0, 0};
          int count = 0;
          bool flat = true;
          for (Index p = s.ring_start[x]; p < s.ring_start[x + 1] && flat; ++p) {
            const auto uv = charts_.to_chart(chart, bp[s.ring[p]]);
            if (!uv || square_distance2(*uv) > 0.25) {
              flat = false;
              break;
            }
            sum2.u += uv->u;
            sum2.v += uv->v;
            ++count;
          }
          if (count == 0) continue;
          if (flat) {
            const Vec2 target{sum2.u / count, sum2.v / count};
            bp[x] = charts_.from_chart(chart, {bp[x].u + opt_.alpha * (target.u - bp[x].u),
                                               bp[x].v + opt_.alpha * (target.v - bp[x].v)});
            continue;
          }
          Vec3 sum;
          count = 0;
          for (Index p = s.ring_start[x]; p < s.ring_start[x + 1]; ++p) {
            sum += base_position(base, bp[s.ring[p]]);
            ++count;
          }
          const Vec3 here = base_position(base, bp[x]);
          bp[x] = base_point_of(here + (sum / count - here) * opt_.alpha);
        }
        // Re-check the triangles around the relaxed region.
        bad.clear();
        for (Index x : nodes)
          for (Index p = s.tri_start[x]; p < s.tri_start[x + 1]; ++p)
            if (flipped(s, bp, s.tris[p])) bad.push_back(s.tris[p]);
        std::sort(bad.begin(), bad.end());
        bad.erase(std::unique(bad.begin(), bad.end()), bad.end());
      }
      if (bad.empty()) break;
      // Grow: every neighbour of the region joins it, as long as the region
      // keeps a fixed rim (a region covering everything would only shrink).
      if (nodes.size() * 4 > nn) break;
      const std::vector<Index> current = nodes;
      for (Index x : current)
        for (Index p = s.ring_start[x]; p < s.ring_start[x + 1]; ++p) activate(s.ring[p]);
      for (Index t : bad)
        for (Index x : s.tri_nodes(t)) activate(x);
    }
    // Final count over the whole level.
    st.flips_after = 0;
    for (Index t = 0; t < 4 * s.nf; ++t)
      if (flipped(s, bp, t)) ++st.flips_after;
  }

  const std::vector<PolyMesh>& keyframes_;
  const BaseCharts& charts_;
  MapOptions opt_;
  const std::atomic<bool>* cancel_;
  Level base_level_;
  std::optional<TriangleBvh> base_bvh_;
  BoundarySegments base_boundary_;
  std::vector<Vec3> base_normal_;
  std::vector<bool> flat_vertex_;
};

}  // namespace

KeyframeMap map_keyframes(const std::vector<PolyMesh>& keyframes, const BaseCharts& charts,
                          const MapOptions& options, const ProgressFn& progress,
                          const std::atomic<bool>* cancel) {
  for (const PolyMesh& k : keyframes)
    if (!k.is_quad_only())
      throw InvalidMeshError("not_quad_only", "every keyframe must be quad-only");
  Mapper m(keyframes, charts, options, cancel);
  return m.run(progress);
}

}  // namespace qmap
