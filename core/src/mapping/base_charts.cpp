#include "qmap/base_charts.h"

#include <algorithm>
#include <cmath>

#include "../edge_index.h"
#include "qmap/errors.h"

namespace qmap {

namespace {

constexpr Vec2 kCorner[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};

Vec2 rotate(int rot, const Vec2& p) {
  switch (rot & 3) {
    case 0:
      return p;
    case 1:
      return {-p.v, p.u};
    case 2:
      return {-p.u, -p.v};
    default:
      return {p.v, -p.u};
  }
}

// The rotation taking axis direction d to axis direction e.
int rotation_between(const Vec2& d, const Vec2& e) {
  for (int r = 0; r < 4; ++r) {
    const Vec2 x = rotate(r, d);
    if (std::fabs(x.u - e.u) < 1e-9 && std::fabs(x.v - e.v) < 1e-9) return r;
  }
  return 0;
}

}  // namespace

Vec2 ChartTransform::apply(const Vec2& p) const {
  const Vec2 r = rotate(rot, p);
  return {r.u + t.u, r.v + t.v};
}

ChartTransform ChartTransform::inverse() const {
  // p = R^-rot (q - t)
  const Vec2 mt = rotate(-rot, t);
  return {(4 - (rot & 3)) & 3, {-mt.u, -mt.v}};
}

ChartTransform ChartTransform::then(const ChartTransform& outer) const {
  const Vec2 tt = outer.apply(t);
  return {(rot + outer.rot) & 3, tt};
}

double square_distance2(const Vec2& uv) {
  const double du = uv.u < 0 ? -uv.u : (uv.u > 1 ? uv.u - 1 : 0);
  const double dv = uv.v < 0 ? -uv.v : (uv.v > 1 ? uv.v - 1 : 0);
  return du * du + dv * dv;
}

BaseCharts::BaseCharts(const PolyMesh& base) {
  if (!base.is_quad_only())
    throw InvalidMeshError("not_quad_only", "the base domain must be quad-only");
  const std::size_t nf = base.num_faces();
  const detail::EdgeIndex edges = detail::build_edge_index(base);
  // Across edge k of quad q: the quad and its local edge index, or none.
  std::vector<Index> opp(4 * nf, kInvalidIndex);
  boundary_.assign(4 * nf, true);
  for (std::size_t e = 0; e < edges.num_edges(); ++e) {
    if (edges.face_count(e) != 2) continue;
    const Index c0 = edges.corners(e)[0], c1 = edges.corners(e)[1];
    opp[c0] = c1;
    opp[c1] = c0;
    boundary_[c0] = boundary_[c1] = false;
  }
  // Corner c is quad c/4, local edge c%4 (faces are quads, face_start = 4f).
  auto step = [&](Index q, int k, const ChartTransform& to_a, Index& nq, int& nk,
                  ChartTransform& n_to_a) {
    const Index c = opp[4 * q + k];
    if (c == kInvalidIndex) return false;
    nq = c / 4;
    nk = int(c % 4);
    // Neighbour edge nk runs nq_k -> nq_k+1 = q_k+1 -> q_k.
    const Vec2 dn = {kCorner[(nk + 1) % 4].u - kCorner[nk].u,
                     kCorner[(nk + 1) % 4].v - kCorner[nk].v};
    const Vec2 dq = {kCorner[k].u - kCorner[(k + 1) % 4].u, kCorner[k].v - kCorner[(k + 1) % 4].v};
    ChartTransform s;
    s.rot = rotation_between(dn, dq);
    const Vec2 r = rotate(s.rot, kCorner[nk]);
    s.t = {kCorner[(k + 1) % 4].u - r.u, kCorner[(k + 1) % 4].v - r.v};
    n_to_a = s.then(to_a);
    return true;
  };

  corners_.assign(base.corner_vertex.begin(), base.corner_vertex.end());
  neighbors_.assign(nf, {});
  for (Index a = 0; a < nf; ++a) {
    auto& list = neighbors_[a];
    for (int k = 0; k < 4; ++k) {
      // Count the quads around corner k (walking one way; stop at a boundary).
      // Walking "forward" crosses the edge that enters corner k of the
      // current quad (edge k-1 ... ) and "backward" the one leaving it.
      int valence = 1;
      bool closed = true;
      {
        Index q = a;
        int corner = k;
        ChartTransform tr;
        for (int guard = 0; guard < 64; ++guard) {
          Index nq;
          int nk;
          ChartTransform nt;
          if (!step(q, (corner + 3) % 4, tr, nq, nk, nt)) {
            closed = false;
            break;
          }
          // The shared vertex (corner of q) is corner nk of the neighbour
          // (its edge nk starts at q's edge end).
          q = nq;
          corner = nk;
          tr = nt;
          if (q == a && corner == k) break;
          ++valence;
        }
      }
      int forward_steps = 64, backward_steps = 64;
      if (closed) {
        forward_steps = valence / 2;
        backward_steps = valence - 1 - forward_steps;
      }
      // Forward: cross edge (corner-1) of the current quad.
      {
        Index q = a;
        int corner = k;
        ChartTransform tr;
        for (int s = 0; s < forward_steps; ++s) {
          Index nq;
          int nk;
          ChartTransform nt;
          if (!step(q, (corner + 3) % 4, tr, nq, nk, nt)) break;
          q = nq;
          corner = nk;
          tr = nt;
          if (q == a && tr.rot == 0 && tr.t.u == 0 && tr.t.v == 0) break;
          list.push_back({q, tr});
        }
      }
      // Backward: cross edge (corner) of the current quad; the shared vertex
      // becomes corner nk+1 of the neighbour.
      {
        Index q = a;
        int corner = k;
        ChartTransform tr;
        for (int s = 0; s < backward_steps; ++s) {
          Index nq;
          int nk;
          ChartTransform nt;
          if (!step(q, corner, tr, nq, nk, nt)) break;
          q = nq;
          corner = (nk + 1) % 4;
          tr = nt;
          if (q == a && tr.rot == 0 && tr.t.u == 0 && tr.t.v == 0) break;
          list.push_back({q, tr});
        }
      }
    }
  }
}

std::vector<Index> BaseCharts::quads_holding(const BasePoint& p) const {
  std::vector<Index> out{p.quad};
  constexpr double eps = 1e-12;
  const bool u0 = p.u <= eps, u1 = p.u >= 1 - eps, v0 = p.v <= eps, v1 = p.v >= 1 - eps;
  if (!(u0 || u1 || v0 || v1)) return out;
  const Index* qb = &corners_[4 * p.quad];
  // The base vertices p lies on: one at a corner, two on an edge.
  Index first, second = kInvalidIndex;
  if ((u0 || u1) && (v0 || v1)) {
    first = qb[u0 ? (v0 ? 0 : 3) : (v0 ? 1 : 2)];
  } else {
    const int k = v0 ? 0 : u1 ? 1 : v1 ? 2 : 3;
    first = qb[k];
    second = qb[(k + 1) % 4];
  }
  for (const Neighbor& n : neighbors_[p.quad]) {
    const Index* qn = &corners_[4 * n.quad];
    bool has_first = false, has_second = second == kInvalidIndex;
    for (int k = 0; k < 4; ++k) {
      has_first = has_first || qn[k] == first;
      has_second = has_second || qn[k] == second;
    }
    if (has_first && has_second && std::find(out.begin(), out.end(), n.quad) == out.end())
      out.push_back(n.quad);
  }
  return out;
}

std::optional<Vec2> BaseCharts::to_chart(Index a, const BasePoint& p) const {
  if (p.quad == a) return Vec2{p.u, p.v};
  if (p.quad == kInvalidIndex || std::size_t(p.quad) >= corners_.size() / 4)
    return std::nullopt;  // (no place on the base: a node made after the map)
  // A point on a corner or an edge of its quad is placed by the base
  // vertices it lies on when `a` has them: exact, and unambiguous where two
  // quads touch in more than one way (coarse domains).
  constexpr double eps = 1e-12;
  const bool u0 = p.u <= eps, u1 = p.u >= 1 - eps, v0 = p.v <= eps, v1 = p.v >= 1 - eps;
  const Index* qb = &corners_[4 * p.quad];
  const Index* qa = &corners_[4 * a];
  auto corner_of = [&](Index vertex) {
    for (int k = 0; k < 4; ++k)
      if (qa[k] == vertex) return k;
    return -1;
  };
  if ((u0 || u1) && (v0 || v1)) {
    const int kb = u0 ? (v0 ? 0 : 3) : (v0 ? 1 : 2);
    const int ka = corner_of(qb[kb]);
    if (ka >= 0) return kCorner[ka];
  } else if (u0 || u1 || v0 || v1) {
    // Edge k of b from corner k to k+1, at parameter t.
    int kb;
    double t;
    if (v0) {
      kb = 0;
      t = p.u;
    } else if (u1) {
      kb = 1;
      t = p.v;
    } else if (v1) {
      kb = 2;
      t = 1 - p.u;
    } else {
      kb = 3;
      t = 1 - p.v;
    }
    const int a0 = corner_of(qb[kb]), a1 = corner_of(qb[(kb + 1) % 4]);
    if (a0 >= 0 && a1 >= 0 && (a1 == (a0 + 1) % 4 || a0 == (a1 + 1) % 4)) {
      const Vec2 x = kCorner[a0], y = kCorner[a1];
      return Vec2{x.u + t * (y.u - x.u), x.v + t * (y.v - x.v)};
    }
  }
  // Inside its quad: the unfolding that lands nearest to a's square, never
  // one that overlaps it (that would be a path the wrong way round a vertex).
  const bool inside = !(u0 || u1 || v0 || v1);
  std::optional<Vec2> best;
  double best_d = HUGE_VAL;
  for (const Neighbor& n : neighbors_[a]) {
    if (n.quad != p.quad) continue;
    const Vec2 x = n.to_a.apply({p.u, p.v});
    const double d = square_distance2(x);
    if (inside && d == 0) continue;
    if (d < best_d) {
      best_d = d;
      best = x;
    }
  }
  return best;
}

BasePoint BaseCharts::from_chart(Index a, const Vec2& uv) const {
  auto clamp01 = [](double x) { return std::min(1.0, std::max(0.0, x)); };
  if (square_distance2(uv) == 0) return {a, uv.u, uv.v};
  BasePoint best{a, clamp01(uv.u), clamp01(uv.v)};
  double best_d = square_distance2(uv);
  for (const Neighbor& n : neighbors_[a]) {
    const Vec2 x = n.to_a.inverse().apply(uv);
    const double d = square_distance2(x);
    if (d < best_d) {
      best_d = d;
      best = {n.quad, clamp01(x.u), clamp01(x.v)};
      if (d == 0) break;
    }
  }
  return best;
}

}  // namespace qmap
