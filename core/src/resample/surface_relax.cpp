#include "qmap/surface_relax.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <numbers>
#include <unordered_map>

#include "../edge_index.h"
#include "../incidence.h"
#include "../parallel.h"
#include "../point_grid.h"
#include "qmap/polyline_corners.h"
#include "qmap/progress.h"
#include "qmap/quad_quality.h"

namespace qmap {

namespace {

// The shortest edge of a quad over its longest, squared, below which the
// quad counts as degenerate (see SurfaceRelaxer::quality).
constexpr double kMinEdgeRatio2 = 1e-6;

// SurfaceRelaxOptions::chord_weight: a quad weighs at most this many times
// its area more (one quad spanning a gap would otherwise pull its whole
// neighbourhood into the gap: 3holes' Hausdorff/d_B 0.4% -> 6.4% uncapped).
constexpr double kChordFactorCap = 3.0;
constexpr int kChordEvery = 5;  // iterations between updates of the weights
// Vertices per task of the relaxation's parallel sweeps.
constexpr std::size_t kSweepChunk = 128;

// SurfaceRelaxer::raise_worst: past this fraction of the vertices in folded
// or nearly folded quads, each vertex projects only its kRankedCandidates
// best candidates by their tangent-plane score. On fertility's coarsest
// remesh (a third to nearly all of its vertices there, sweep by sweep):
// 198 -> 113 s at the same quality (median scaled Jacobian 0.288 -> 0.277,
// inverted quads 267 -> 266, Hausdorff/d_B 0.0841 -> 0.0846); 12: 132 s.
constexpr double kRankAboveBadFraction = 0.2;
constexpr std::size_t kRankedCandidates = 6;

// The mean of face f's corners.
Vec3 corner_mean(const PolyMesh& mesh, std::size_t f) {
  const Index* q = mesh.face_vertices(f);
  const Index m = mesh.face_size(f);
  Vec3 c{};
  for (Index k = 0; k < m; ++k) c = c + mesh.positions[q[k]];
  return c * (1.0 / double(m));
}

double sq_distance_to_segment(const Vec3& p, const Vec3& a, const Vec3& b, Vec3* closest) {
  const Vec3 ab = b - a;
  const double l = sqr_norm(ab);
  double t = l > 0 ? dot(p - a, ab) / l : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  const Vec3 c = a + ab * t;
  if (closest) *closest = c;
  return sqr_norm(p - c);
}

}  // namespace

SurfaceProjector::SurfaceProjector(const PolyMesh& surface, double feature_angle_deg)
    : surface_(surface), points_(surface.positions) {
  normals_.resize(surface_.num_triangles());
  for (std::size_t t = 0; t < normals_.size(); ++t) {
    const auto& tri = surface_.triangle(t);
    normals_[t] =
        normalized(cross(points_[tri[1]] - points_[tri[0]], points_[tri[2]] - points_[tri[0]]));
  }
  {
    detail::Incidence vt = detail::build_incidence(points_.size(), surface_.num_triangles(),
                                                   [&](std::size_t t, auto&& visit) {
                                                     for (Index v : surface_.triangle(t)) visit(v);
                                                   });
    vt_start_ = std::move(vt.start);
    vt_ = std::move(vt.items);
  }
  const detail::EdgeIndex edges = detail::build_edge_index(surface);
  const double cos_feature =
      feature_angle_deg > 0 ? std::cos(feature_angle_deg * std::numbers::pi / 180.0) : -2.0;
  for (std::size_t e = 0; e < edges.num_edges(); ++e) {
    bool curve = edges.face_count(e) != 2;
    if (!curve && feature_angle_deg > 0) {
      const Index* c = edges.corners(e);
      const Vec3 n0 = normalized(face_vector_area(surface, edges.corner_face[c[0]]));
      const Vec3 n1 = normalized(face_vector_area(surface, edges.corner_face[c[1]]));
      curve = dot(n0, n1) < cos_feature;
    }
    if (curve) segments_.push_back(edges.edge_vertices[e]);
  }
  vertex_segments_.resize(points_.size());
  for (std::size_t s = 0; s < segments_.size(); ++s)
    for (Index v : segments_[s]) vertex_segments_[v].push_back(Index(s));
  // Polylines: segments joined at vertices where exactly two meet (a
  // junction, where three or more meet, or an end ends a polyline).
  polyline_.assign(segments_.size(), kInvalidIndex);
  for (std::size_t seed = 0; seed < segments_.size(); ++seed) {
    if (polyline_[seed] != kInvalidIndex) continue;
    const Index id = Index(polyline_segments_.size());
    polyline_segments_.emplace_back();
    std::vector<Index> stack{Index(seed)};
    polyline_[seed] = id;
    while (!stack.empty()) {
      const Index sg = stack.back();
      stack.pop_back();
      polyline_segments_[id].push_back(sg);
      for (Index end : segments_[sg]) {
        if (vertex_segments_[end].size() != 2) continue;
        for (Index o : vertex_segments_[end])
          if (polyline_[o] == kInvalidIndex) {
            polyline_[o] = id;
            stack.push_back(o);
          }
      }
    }
  }
  // Each polyline in order: its vertices from one end (any vertex for a
  // closed one), the segment after each, and the arc length at each.
  polyline_path_.resize(polyline_segments_.size());
  for (std::size_t id = 0; id < polyline_segments_.size(); ++id) {
    PolylinePath& path = polyline_path_[id];
    const std::vector<Index>& segs = polyline_segments_[id];
    Index start = segments_[segs[0]][0];
    for (Index sg : segs)
      for (Index end : segments_[sg])
        if (vertex_segments_[end].size() != 2) start = end;
    Index v = start, prev_seg = kInvalidIndex;
    path.vertices.push_back(v);
    path.length.push_back(0);
    for (std::size_t step = 0; step < segs.size(); ++step) {
      Index next_seg = kInvalidIndex;
      for (Index o : vertex_segments_[v])
        if (o != prev_seg && polyline_[o] == id) {
          next_seg = o;
          break;
        }
      if (next_seg == kInvalidIndex) break;
      const Index w = segments_[next_seg][0] == v ? segments_[next_seg][1] : segments_[next_seg][0];
      path.segments.push_back(next_seg);
      path.length.push_back(path.length.back() + norm(points_[w] - points_[v]));
      path.vertices.push_back(w);
      prev_seg = next_seg;
      v = w;
      if (v == start) break;
    }
    path.closed = path.vertices.size() > 1 && path.vertices.back() == start &&
                  vertex_segments_[start].size() == 2;
    // Which way the faces run along it: every segment must agree.
    int way = 0;
    for (std::size_t k = 0; k + 1 < path.vertices.size(); ++k) {
      const Index a = path.vertices[k], b = path.vertices[k + 1];
      int along = 0, against = 0;
      for (Index i = vt_start_[a]; i < vt_start_[a + 1]; ++i) {
        const auto& t = surface_.triangle(vt_[i]);
        for (int j = 0; j < 3; ++j) {
          along += t[j] == a && t[(j + 1) % 3] == b;
          against += t[j] == b && t[(j + 1) % 3] == a;
        }
      }
      const int here = along == 1 && against == 0 ? 1 : along == 0 && against == 1 ? -1 : 0;
      if (here == 0 || (way != 0 && here != way)) {
        way = 0;
        break;
      }
      way = here;
    }
    path.orientation = way;
  }
  {
    const BoundingBox box = bounding_box(surface);
    const double diagonal = norm(box.max - box.min);
    for (PolylinePath& path : polyline_path_) find_corners(path, 0.05 * diagonal);
  }
  if (!segments_.empty()) {
    std::vector<std::array<Index, 3>> tris;
    tris.reserve(segments_.size());
    for (const auto& s : segments_) tris.push_back({s[0], s[1], s[1]});
    segment_bvh_ = std::make_unique<TriangleBvh>(points_, std::move(tris));
  }
}

void SurfaceProjector::find_corners(PolylinePath& path, double radius) const {
  std::vector<Vec3> pts;
  pts.reserve(path.vertices.size());
  for (Index v : path.vertices) pts.push_back(points_[v]);
  for (std::size_t i : polyline_corners(pts, path.closed, radius))
    path.corners.push_back(path.length[i]);
}

SurfaceProjector::Hit SurfaceProjector::on_surface(const Vec3& p, double max_dist) const {
  const ClosestHit h = surface_.closest_point(p, max_dist);
  Hit r;
  if (!h.found()) return r;
  r.point = h.point;
  r.triangle = h.triangle;
  r.normal = normals_[h.triangle];
  return r;
}

SurfaceProjector::Hit SurfaceProjector::near(const Vec3& p, Index start, double radius) const {
  if (start == kInvalidIndex || start >= surface_.num_triangles()) return on_surface(p);
  // The walk's marks, per thread (the relaxation projects in parallel): a
  // stamp per triangle, this walk's being `generation`, and the queue.
  struct Walk {
    std::vector<unsigned> stamp;
    unsigned generation = 0;
    std::vector<Index> queue;
  };
  thread_local Walk walk;
  if (walk.stamp.size() < surface_.num_triangles()) walk.stamp.resize(surface_.num_triangles(), 0);
  if (++walk.generation == 0) {  // wrapped: clear the stamps
    std::fill(walk.stamp.begin(), walk.stamp.end(), 0);
    walk.generation = 1;
  }
  std::vector<unsigned>& stamp = walk.stamp;
  const unsigned generation = walk.generation;
  const double r2 = radius * radius;
  Hit best;
  double best_d2 = std::numeric_limits<double>::infinity();
  std::vector<Index>& queue = walk.queue;
  queue.assign(1, start);
  stamp[start] = generation;
  for (std::size_t head = 0; head < queue.size(); ++head) {
    if (queue.size() > 20000) return on_surface(p);
    const Index t = queue[head];
    const auto& tri = surface_.triangle(t);
    const Vec3 &a = points_[tri[0]], &b = points_[tri[1]], &c3 = points_[tri[2]];
    if (head > 0) {
      // A triangle whose box is farther than both the radius and the best so
      // far is neither taken nor walked through: skip its exact distance.
      double box2 = 0;
      for (int k = 0; k < 3; ++k) {
        const double lo = std::min({a[k], b[k], c3[k]}), hi = std::max({a[k], b[k], c3[k]});
        const double e = p[k] < lo ? lo - p[k] : (p[k] > hi ? p[k] - hi : 0.0);
        box2 += e * e;
      }
      if (box2 > r2 && box2 >= best_d2) continue;
    }
    const TrianglePoint c = closest_point_on_triangle(p, a, b, c3);
    if (c.sq_distance < best_d2) {
      best_d2 = c.sq_distance;
      best.point = c.point;
      best.triangle = t;
      best.normal = normals_[t];
    }
    if (c.sq_distance > r2 && head > 0) continue;
    for (Index v : tri)
      for (Index k = vt_start_[v]; k < vt_start_[v + 1]; ++k) {
        const Index u = vt_[k];
        if (stamp[u] == generation) continue;
        stamp[u] = generation;
        queue.push_back(u);
      }
  }
  return best;
}

Index SurfaceProjector::nearest_segment(const Vec3& p) const {
  if (!segment_bvh_) return kInvalidIndex;
  return segment_bvh_->closest_point(p).triangle;
}

std::vector<Index> SurfaceProjector::polylines_at(const Vec3& p, double tol) const {
  std::vector<Index> out;
  const Index sg = nearest_segment(p);
  if (sg == kInvalidIndex) return out;
  const Vec3 &a = points_[segments_[sg][0]], &b = points_[segments_[sg][1]];
  if (sq_distance_to_segment(p, a, b, nullptr) > tol * tol) return out;
  for (int k = 0; k < 2; ++k) {
    const Index end = segments_[sg][k];
    if (sqr_norm(points_[end] - p) <= tol * tol)
      for (Index o : vertex_segments_[end]) out.push_back(polyline_[o]);
  }
  out.push_back(polyline_[sg]);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

double SurfaceProjector::curve_parameter(Index polyline, const Vec3& p) const {
  const PolylinePath& path = polyline_path_[polyline];
  double best = std::numeric_limits<double>::infinity(), t = 0;
  for (std::size_t k = 0; k < path.segments.size(); ++k) {
    const Vec3 &a = points_[path.vertices[k]], &b = points_[path.vertices[k + 1]];
    Vec3 c;
    const double d = sq_distance_to_segment(p, a, b, &c);
    if (d < best) {
      best = d;
      t = path.length[k] + norm(c - a);
    }
  }
  return t;
}

double SurfaceProjector::curve_length(Index polyline) const {
  return polyline_path_[polyline].length.back();
}

bool SurfaceProjector::curve_closed(Index polyline) const {
  return polyline_path_[polyline].closed;
}

Vec3 SurfaceProjector::curve_point(Index polyline, double t, Index& segment) const {
  const PolylinePath& path = polyline_path_[polyline];
  const double total = path.length.back();
  if (path.segments.empty()) {
    segment = polyline_segments_[polyline][0];
    return points_[path.vertices[0]];
  }
  if (path.closed && total > 0) t -= std::floor(t / total) * total;
  t = std::clamp(t, 0.0, total);
  std::size_t k = std::size_t(std::upper_bound(path.length.begin(), path.length.end(), t) -
                              path.length.begin());
  k = std::clamp<std::size_t>(k, 1, path.segments.size()) - 1;
  segment = path.segments[k];
  const double l = path.length[k + 1] - path.length[k];
  const double f = l > 0 ? (t - path.length[k]) / l : 0.0;
  return points_[path.vertices[k]] * (1 - f) + points_[path.vertices[k + 1]] * f;
}

Index SurfaceProjector::nearest_segment_on(const Vec3& p, Index polyline) const {
  Index best = kInvalidIndex;
  double best_d = std::numeric_limits<double>::infinity();
  for (Index sg : polyline_segments_[polyline]) {
    const double d =
        sq_distance_to_segment(p, points_[segments_[sg][0]], points_[segments_[sg][1]], nullptr);
    if (d < best_d) {
      best_d = d;
      best = sg;
    }
  }
  return best;
}

Vec3 SurfaceProjector::on_curve(const Vec3& p, Index& segment) const {
  Vec3 best_point;
  double best = sq_distance_to_segment(p, points_[segments_[segment][0]],
                                       points_[segments_[segment][1]], &best_point);
  // Walk to a neighbouring segment while that brings the point closer; the
  // walk stays on the curve the vertex is on.
  for (int step = 0; step < 4096; ++step) {
    Index next = kInvalidIndex;
    Vec3 next_point;
    for (Index end : segments_[segment]) {
      if (vertex_segments_[end].size() != 2) continue;  // never past a junction
      for (Index s : vertex_segments_[end]) {
        if (s == segment) continue;
        Vec3 c;
        const double d =
            sq_distance_to_segment(p, points_[segments_[s][0]], points_[segments_[s][1]], &c);
        if (d < best * (1 - 1e-12) - 1e-300) {
          best = d;
          next = s;
          next_point = c;
        }
      }
    }
    if (next == kInvalidIndex) break;
    segment = next;
    best_point = next_point;
  }
  return best_point;
}

SurfaceRelaxer::SurfaceRelaxer(PolyMesh& mesh, const SurfaceProjector& surface,
                               const std::vector<std::array<Index, 2>>& curve_edges,
                               const std::vector<char>& pinned)
    : mesh_(mesh), surface_(surface) {
  const std::size_t nv = mesh.num_vertices(), nf = mesh.num_faces();
  // Vertex -> faces and vertex -> edge neighbours.
  {
    detail::Incidence vf = detail::build_incidence(nv, nf, [&](std::size_t f, auto&& visit) {
      for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c)
        visit(mesh.corner_vertex[c]);
    });
    vf_start_ = std::move(vf.start);
    vf_ = std::move(vf.items);
  }
  nbr_.resize(nv);
  curve_nbr_.resize(nv);
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = mesh.face_vertices(f);
    const Index n = mesh.face_size(f);
    for (Index i = 0; i < n; ++i) {
      nbr_[q[i]].push_back(q[(i + 1) % n]);
      nbr_[q[(i + 1) % n]].push_back(q[i]);
    }
  }
  for (auto& l : nbr_) {
    std::sort(l.begin(), l.end());
    l.erase(std::unique(l.begin(), l.end()), l.end());
  }
  for (const auto& e : curve_edges) {
    curve_nbr_[e[0]].push_back(e[1]);
    curve_nbr_[e[1]].push_back(e[0]);
  }
  role_.assign(nv, kFree);
  covered_.assign(nv, 0);
  segment_.assign(nv, kInvalidIndex);
  normal_.resize(nv);
  host_.assign(nv, kInvalidIndex);
  for (std::size_t v = 0; v < nv; ++v) {
    if (!curve_nbr_[v].empty())
      role_[v] = curve_nbr_[v].size() == 2 && surface.num_segments() > 0 ? kCurve : kFixed;
    if (!pinned.empty() && pinned[v]) role_[v] = kFixed;
    if (vf_start_[v] == vf_start_[v + 1]) role_[v] = kFixed;  // isolated
  }
  schedule_sweeps();
  // Each chain of sliding vertices (between pinned ones) follows one
  // polyline of the surface: the one nearest the chain's middle vertex. Its
  // vertices start on it, at their closest points.
  double scale = 0;
  {
    const BoundingBox box = bounding_box(mesh);
    scale = norm(box.max - box.min);
  }
  std::vector<char> seen(nv, 0);
  std::vector<Index> chain_of(nv, kInvalidIndex);
  // Where the pinned vertices on each closed polyline are (arc lengths),
  // for the way round a chain between two of them takes (below).
  std::unordered_map<Index, std::vector<double>> pinned_on;
  for (std::size_t v = 0; v < nv; ++v) {
    if (role_[v] != kFixed || curve_nbr_[v].empty()) continue;
    for (Index line : surface.polylines_at(mesh.positions[v], 1e-7 * scale))
      if (surface.curve_closed(line))
        pinned_on[line].push_back(surface.curve_parameter(line, mesh.positions[v]));
  }
  for (std::size_t s = 0; s < nv; ++s) {
    if (role_[s] != kCurve || seen[s]) continue;
    std::vector<Index> chain{Index(s)};
    seen[s] = 1;
    for (std::size_t h = 0; h < chain.size(); ++h)
      for (Index w : curve_nbr_[chain[h]])
        if (role_[w] == kCurve && !seen[w]) {
          seen[w] = 1;
          chain.push_back(w);
        }
    for (Index v : chain) chain_of[v] = Index(s);
    // The polyline through both pinned ends of the chain (they sit on the
    // surface's curves: the simplifier keeps feature and boundary vertices
    // in place); without such ends, the one nearest the chain's middle.
    std::vector<Index> ends;
    for (Index v : chain)
      for (Index w : curve_nbr_[v])
        if (role_[w] == kFixed) ends.push_back(w);
    Index line = kInvalidIndex;
    if (!ends.empty()) {
      const double tol = 1e-7 * scale;
      std::vector<Index> common = surface.polylines_at(mesh.positions[ends[0]], tol);
      for (std::size_t k = 1; k < ends.size(); ++k) {
        const std::vector<Index> other = surface.polylines_at(mesh.positions[ends[k]], tol);
        std::vector<Index> both;
        std::set_intersection(common.begin(), common.end(), other.begin(), other.end(),
                              std::back_inserter(both));
        common.swap(both);
      }
      if (!common.empty()) line = common.front();
    }
    if (line == kInvalidIndex) {
      const Index first = surface.nearest_segment(mesh.positions[chain[chain.size() / 2]]);
      if (first == kInvalidIndex) continue;
      line = surface.polyline_of(first);
    }
    if (ends.size() == 2) {
      // Spread the chain evenly by arc length between its ends, in order:
      // the map may have put its vertices anywhere near the curve.
      std::vector<Index> ordered;
      Index prev = ends[0], cur = kInvalidIndex;
      for (Index w : curve_nbr_[prev])
        if (role_[w] == kCurve && chain_of[w] == Index(s)) cur = w;
      while (cur != kInvalidIndex && ordered.size() < chain.size()) {
        ordered.push_back(cur);
        Index next = kInvalidIndex;
        for (Index w : curve_nbr_[cur])
          if (w != prev && role_[w] == kCurve && chain_of[w] == Index(s)) next = w;
        prev = cur;
        cur = next;
      }
      if (ordered.size() == chain.size()) {
        const double ta = surface.curve_parameter(line, mesh.positions[ends[0]]);
        double tb = surface.curve_parameter(line, mesh.positions[ends[1]]);
        if (surface.curve_closed(line) && surface.curve_length(line) > 0) {
          // Of the two ways round, the one through the chain's middle.
          const double total = surface.curve_length(line);
          const double tm =
              surface.curve_parameter(line, mesh.positions[ordered[ordered.size() / 2]]);
          auto inside = [&](double a, double b, double x) {  // x on the way a -> b (b > a)
            while (x < a) x += total;
            return x <= b;
          };
          double b1 = tb;
          while (b1 < ta) b1 += total;  // forward
          // Which way: on a boundary, the way the grid's faces run along
          // the chain's first edge, as the surface's faces run along the
          // boundary (both are oriented alike); else (a closed feature
          // curve, faces on both sides) the way that passes no other
          // pinned vertex; else the way through the chain's middle, as the
          // map placed it.
          int decided = 0;  // +1 forward, -1 backward, 0 not yet
          if (const int way = surface.curve_orientation(line); way != 0) {
            bool along = false, against = false;
            for (Index i = vf_start_[ends[0]]; i < vf_start_[ends[0] + 1]; ++i) {
              const Index* q = mesh.face_vertices(vf_[i]);
              const Index n = mesh.face_size(vf_[i]);
              for (Index j = 0; j < n; ++j) {
                along = along || (q[j] == ends[0] && q[(j + 1) % n] == ordered[0]);
                against = against || (q[j] == ordered[0] && q[(j + 1) % n] == ends[0]);
              }
            }
            if (along != against) decided = along == (way > 0) ? 1 : -1;
          }
          if (decided == 0) {
            std::size_t ahead = 0, behind = 0;  // pinned vertices strictly inside
            const auto it = pinned_on.find(line);
            if (it != pinned_on.end()) {
              const double margin = 1e-9 * total;
              for (double x : it->second) {
                double y = x;
                while (y < ta) y += total;
                if (y - ta <= margin || std::fabs(y - b1) <= margin || y - ta >= total - margin)
                  continue;  // one of the ends
                ++(y < b1 ? ahead : behind);
              }
            }
            if ((ahead == 0) != (behind == 0)) decided = ahead == 0 ? 1 : -1;
          }
          const bool forward = decided != 0 ? decided > 0 : inside(ta, b1, tm);
          tb = forward ? b1 : b1 - total;
        }
        // Corners of the curve between the ends: each takes the chain
        // vertex nearest it (in order, one vertex each), which stays there;
        // the others are spread evenly between those and the ends.
        const std::size_t n = ordered.size();
        std::vector<double> t(n);
        for (std::size_t k = 0; k < n; ++k) t[k] = ta + (tb - ta) * double(k + 1) / double(n + 1);
        std::vector<std::pair<std::size_t, double>> pins;  // chain index, arc length
        {
          const double total = surface.curve_length(line);
          const double lo = std::min(ta, tb), hi = std::max(ta, tb);
          std::vector<double> inside;
          for (double c : surface.curve_corners(line))
            for (double shift : {-total, 0.0, total}) {
              if (shift != 0 && !surface.curve_closed(line)) continue;
              const double x = c + shift;
              const double margin = 1e-9 * (hi - lo);
              if (x > lo + margin && x < hi - margin) inside.push_back(x);
            }
          std::sort(inside.begin(), inside.end());
          if (tb < ta) std::reverse(inside.begin(), inside.end());
          std::size_t next_free = 0;
          for (double x : inside) {
            std::size_t best = n;
            for (std::size_t k = next_free; k < n; ++k)
              if (best == n || std::fabs(t[k] - x) < std::fabs(t[best] - x)) best = k;
            if (best == n) break;
            pins.push_back({best, x});
            next_free = best + 1;
          }
        }
        double from_t = ta;
        std::size_t from_k = 0;   // chain index after the previous pin
        pins.push_back({n, tb});  // the far end, as a pin past the chain
        for (const auto& [k_pin, t_pin] : pins) {
          const std::size_t count = k_pin - from_k;  // free vertices before this pin
          for (std::size_t j = 0; j < count; ++j)
            t[from_k + j] = from_t + (t_pin - from_t) * double(j + 1) / double(count + 1);
          if (k_pin < n) {
            t[k_pin] = t_pin;
            role_[ordered[k_pin]] = kFixed;
          }
          from_t = t_pin;
          from_k = k_pin + 1;
        }
        for (std::size_t k = 0; k < n; ++k)
          mesh.positions[ordered[k]] = surface.curve_point(line, t[k], segment_[ordered[k]]);
        continue;
      }
    }
    for (Index v : chain) {
      segment_[v] = surface.nearest_segment_on(mesh.positions[v], line);
      mesh.positions[v] = surface.on_curve(mesh.positions[v], segment_[v]);
    }
  }
  for (std::size_t v = 0; v < nv; ++v) {
    if (role_[v] == kCurve && segment_[v] == kInvalidIndex) {
      segment_[v] = surface.nearest_segment(mesh.positions[v]);
      if (segment_[v] == kInvalidIndex) role_[v] = kFixed;
    }
    const SurfaceProjector::Hit h = surface.on_surface(mesh.positions[v]);
    normal_[v] = h.found() ? h.normal : Vec3{};
    host_[v] = h.triangle;
  }
}

double SurfaceRelaxer::quality(Index f, Index v, const Vec3& p, const Vec3& n) const {
  const Index* q = mesh_.face_vertices(f);
  if (mesh_.face_size(f) != 4) return 1.0;
  Vec3 P[4], N{};
  for (int k = 0; k < 4; ++k) {
    P[k] = q[k] == v ? p : mesh_.positions[q[k]];
    N = N + (q[k] == v ? n : normal_[q[k]]);
  }
  const Vec3 a = cross((P[1] - P[0]) + (P[2] - P[3]), (P[2] - P[1]) + (P[3] - P[0]));
  if (dot(a, N) <= 0) return -1.0;
  // An edge a thousand times shorter than the longest: two corners all but
  // merged, a triangle in disguise whose corners can still score well (the
  // scaled Jacobian sees directions only). It counts as degenerate.
  double shortest = HUGE_VAL, longest = 0;
  for (int k = 0; k < 4; ++k) {
    const double l = sqr_norm(P[(k + 1) % 4] - P[k]);
    shortest = std::min(shortest, l);
    longest = std::max(longest, l);
  }
  if (shortest < kMinEdgeRatio2 * longest) return 0.0;
  return quad_scaled_jacobian(P[0], P[1], P[2], P[3]);
}

double SurfaceRelaxer::graded_quality(Index f, Index v, const Vec3& p, const Vec3& n) const {
  const double q = quality(f, v, p, n);
  if (q > -1.0 || mesh_.face_size(f) != 4) return q;
  const Index* c = mesh_.face_vertices(f);
  Vec3 P[4], N{};
  for (int k = 0; k < 4; ++k) {
    P[k] = c[k] == v ? p : mesh_.positions[c[k]];
    N = N + (c[k] == v ? n : normal_[c[k]]);
  }
  N = normalized(N);
  double worst = 1;
  for (int k = 0; k < 4; ++k) {
    const Vec3 in = P[k] - P[(k + 3) % 4], out = P[(k + 1) % 4] - P[k];
    const double l = norm(in) * norm(out);
    worst = std::min(worst, l > 0 ? dot(cross(in, out), N) / l : -1.0);
  }
  return -2.0 + worst;
}

double SurfaceRelaxer::graded_score(Index v, const Vec3& p, const Vec3& n) const {
  double worst = 1, bad_sum = 0;
  int bad = 0;
  for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
    const double q = graded_quality(vf_[c], v, p, n);
    worst = std::min(worst, q);
    if (q <= 0.05) {
      bad_sum += q;
      ++bad;
    }
  }
  return worst + (bad > 0 ? 0.1 * bad_sum / bad : 0.0);
}

double SurfaceRelaxer::face_quality(Index f) const {
  const Index v = mesh_.face_vertices(f)[0];
  return quality(f, v, mesh_.positions[v], normal_[v]);
}

double SurfaceRelaxer::ring_quality(Index v, const Vec3& p, const Vec3& n,
                                    double stop_below) const {
  double worst = 1;
  for (Index c = vf_start_[v]; c < vf_start_[v + 1] && worst >= stop_below; ++c)
    worst = std::min(worst, quality(vf_[c], v, p, n));
  return worst;
}

bool SurfaceRelaxer::acceptable(Index v, const Vec3& p, const Vec3& n, double min_quality) const {
  // The worst quad around v may not end below min_quality, or below the
  // worst before if that was worse already (a move never worsens a bad ring
  // nor folds a good one), and no more quads of the ring may be folded.
  double worst_before = 1, worst_after = 1;
  int folded_before = 0, folded_after = 0;
  for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
    const Index f = vf_[c];
    const double before = quality(f, v, mesh_.positions[v], normal_[v]);
    const double after = quality(f, v, p, n);
    worst_before = std::min(worst_before, before);
    worst_after = std::min(worst_after, after);
    folded_before += before <= 0;
    folded_after += after <= 0;
  }
  return worst_after >= std::min(worst_before, min_quality) && folded_after <= folded_before;
}

bool SurfaceRelaxer::try_move(Index v, const Vec3& target, double step, double min_quality) {
  const Vec3 p = mesh_.positions[v];
  Vec3 d = target - p;
  if (role_[v] == kFree) d = d - normal_[v] * dot(d, normal_[v]);
  const double len = norm(d);
  if (!(len > 0)) return false;
  for (int attempt = 0; attempt < 3; ++attempt, step *= 0.5) {
    const Vec3 want = p + d * step;
    Vec3 cand, cand_normal;
    Index cand_segment = segment_[v], cand_host = host_[v];
    if (role_[v] == kCurve) {
      cand = surface_.on_curve(want, cand_segment);
      const SurfaceProjector::Hit h = surface_.on_surface(cand);
      if (!h.found()) continue;
      cand_normal = h.normal;
      cand_host = h.triangle;
    } else {
      const SurfaceProjector::Hit h = surface_.near(want, host_[v], 2 * len * step);
      // The closest point may be on another sheet of the surface (thin
      // parts): refuse a move that lands facing the other way.
      if (!h.found() || dot(h.normal, normal_[v]) <= 0) continue;
      cand = h.point;
      cand_normal = h.normal;
      cand_host = h.triangle;
    }
    if (!acceptable(v, cand, cand_normal, min_quality)) continue;
    mesh_.positions[v] = cand;
    normal_[v] = cand_normal;
    segment_[v] = cand_segment;
    host_[v] = cand_host;
    return true;
  }
  return false;
}

void SurfaceRelaxer::schedule_sweeps() {
  // A vertex's move reads the vertices of its quads, and the sweep in
  // vertex order moves the lower ones first: it comes after every lower
  // vertex of its quads, and before every higher one. Its level is one past
  // the highest level of its lower quad-neighbours, so the vertices of a
  // level share no quad. (The Bunny's finest grid at default options:
  // 9,965 vertices in 61 levels, two thirds of them in the 19 levels of
  // 256 or more.)
  const std::size_t nv = mesh_.num_vertices();
  std::vector<std::size_t> level(nv, 0);
  sweep_levels_.clear();
  for (std::size_t v = 0; v < nv; ++v) {
    if (vf_start_[v] == vf_start_[v + 1]) continue;  // no quad: never moves
    std::size_t l = 0;
    for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
      const Index f = vf_[c];
      const Index* q = mesh_.face_vertices(f);
      for (Index k = 0; k < mesh_.face_size(f); ++k)
        if (q[k] < v) l = std::max(l, level[q[k]] + 1);
    }
    level[v] = l;
    if (l >= sweep_levels_.size()) sweep_levels_.resize(l + 1);
    sweep_levels_[l].push_back(Index(v));
  }
  sweep_level_sizes_.clear();
  for (const std::vector<Index>& l : sweep_levels_) sweep_level_sizes_.push_back(l.size());
}

template <class Move>
void SurfaceRelaxer::sweep(unsigned threads, SurfaceRelaxStats& stats, Move&& move) {
  std::atomic<std::size_t> moves{0}, rejected{0};
  detail::parallel_groups(sweep_level_sizes_, kSweepChunk, threads,
                          [&](std::size_t g, std::size_t b, std::size_t e) {
                            std::size_t m = 0, r = 0;
                            for (std::size_t k = b; k < e; ++k) {
                              const int moved = move(sweep_levels_[g][k]);
                              m += moved > 0;
                              r += moved == 0;
                            }
                            moves += m;
                            rejected += r;
                          });
  stats.moves += moves;
  stats.rejected += rejected;
}

int SurfaceRelaxer::relax_vertex(Index v, const SurfaceRelaxOptions& options,
                                 const std::vector<double>& chord_factor) {
  if (role_[v] == kFixed) return -1;
  const auto& ring = role_[v] == kCurve ? curve_nbr_[v] : nbr_[v];
  if (ring.empty()) return -1;
  Vec3 target{};
  if (role_[v] == kFree && options.area_weighted) {
    // The area-weighted mean of the quads' centroids: a vertex moves toward
    // its larger quads, which evens the sampling density out.
    double wsum = 0;
    for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
      const Index f = vf_[c];
      const Vec3 centroid = corner_mean(mesh_, f);
      const double w =
          norm(face_vector_area(mesh_, f)) * (chord_factor.empty() ? 1.0 : chord_factor[f]);
      target = target + centroid * w;
      wsum += w;
    }
    if (!(wsum > 0)) return -1;
    target = target * (1.0 / wsum);
  } else {
    for (Index w : ring) target = target + mesh_.positions[w];
    target = target * (1.0 / double(ring.size()));
  }
  return try_move(v, target, options.step, options.min_quality) ? 1 : 0;
}

SurfaceRelaxStats SurfaceRelaxer::relax(const SurfaceRelaxOptions& options,
                                        const std::atomic<bool>* cancel) {
  SurfaceRelaxStats stats;
  const std::size_t nf = mesh_.num_faces();
  std::vector<double> chord_factor;
  for (int it = 0; it < options.iterations; ++it) {
    check_cancel(cancel);
    if (options.area_weighted && options.chord_weight > 0 && it % kChordEvery == 0) {
      // Every few iterations (only once a call did much worse over the
      // test models), the closest points in parallel.
      chord_factor.assign(nf, 1.0);
      detail::parallel_chunks(nf, 1024, options.threads, [&](std::size_t b, std::size_t e) {
        for (std::size_t f = b; f < e; ++f) {
          const Index* q = mesh_.face_vertices(f);
          const Index m = mesh_.face_size(f);
          const Vec3 centre = corner_mean(mesh_, f);
          // (No farther than its nearest corner, which lies on the surface:
          // a bound that prunes the search and changes nothing.)
          double reach2 = HUGE_VAL;
          for (Index k = 0; k < m; ++k)
            reach2 = std::min(reach2, sqr_norm(mesh_.positions[q[k]] - centre));
          const SurfaceProjector::Hit h = surface_.on_surface(centre, 1.0001 * std::sqrt(reach2));
          const double a = norm(face_vector_area(mesh_, f));
          if (h.found() && a > 0)
            chord_factor[f] +=
                std::min(kChordFactorCap, options.chord_weight * sqr_norm(h.point - centre) / a);
        }
      });
    }
    // The Gauss-Seidel sweep in vertex order, run level by level
    // (schedule_sweeps): each vertex sees its neighbours exactly as the
    // sequential sweep leaves them, and a level's vertices move in parallel.
    check_cancel(cancel);
    sweep(options.threads, stats, [&](Index v) { return relax_vertex(v, options, chord_factor); });
  }
  return stats;
}

SurfaceRelaxStats SurfaceRelaxer::lloyd(const std::vector<Vec3>& samples,
                                        const std::vector<Vec3>& sample_normals,
                                        const std::vector<double>& weights, int iterations,
                                        const SurfaceRelaxOptions& options,
                                        const std::atomic<bool>* cancel) {
  SurfaceRelaxStats stats;
  const std::size_t nv = mesh_.num_vertices();
  std::vector<Vec3> sum(nv);
  std::vector<double> wsum(nv);
  BoundingBox sample_box;
  for (const Vec3& s : samples) sample_box.extend(s);
  for (int it = 0; it < iterations; ++it) {
    check_cancel(cancel);
    // Each sample goes to its nearest vertex facing the same way (a sample
    // on the far side of a thin part is left out), found in a grid of cells
    // about the mean edge's size.
    BoundingBox box = sample_box;
    double edges = 0;
    std::size_t edge_count = 0;
    for (const Vec3& x : mesh_.positions) box.extend(x);
    for (std::size_t f = 0; f < mesh_.num_faces(); ++f) {
      const Index* q = mesh_.face_vertices(f);
      const Index m = mesh_.face_size(f);
      for (Index k = 0; k < m; ++k)
        edges += norm(mesh_.positions[q[(k + 1) % m]] - mesh_.positions[q[k]]);
      edge_count += m;
    }
    const detail::PointGrid grid(mesh_.positions, box,
                                 1.5 * edges / double(std::max<std::size_t>(edge_count, 1)));
    std::fill(sum.begin(), sum.end(), Vec3{});
    std::fill(wsum.begin(), wsum.end(), 0.0);
    // About 20 samples per vertex are enough for its centroid: a coarse
    // mesh takes every stride-th sample.
    const std::size_t stride =
        std::max<std::size_t>(1, samples.size() / (20 * std::max<std::size_t>(nv, 1)));
    const std::size_t count = (samples.size() + stride - 1) / stride;
    std::vector<Index> owner(count, kInvalidIndex);
    detail::parallel_chunks(count, 4096, options.threads, [&](std::size_t b, std::size_t e) {
      check_cancel(cancel);
      for (std::size_t k = b; k < e; ++k) {
        const std::size_t i = k * stride;
        const Index v = grid.nearest(samples[i]);
        if (v != kInvalidIndex && dot(normal_[v], sample_normals[i]) > 0) owner[k] = v;
      }
    });
    for (std::size_t k = 0; k < count; ++k) {
      const Index v = owner[k];
      if (v == kInvalidIndex) continue;
      sum[v] = sum[v] + samples[k * stride] * weights[k * stride];
      wsum[v] += weights[k * stride];
    }
    // The moves in vertex order, level by level (as in relax()).
    sweep(options.threads, stats, [&](Index v) {
      if (role_[v] != kFree || !(wsum[v] > 0)) return -1;
      return try_move(v, sum[v] * (1.0 / wsum[v]), options.step, options.min_quality) ? 1 : 0;
    });
  }
  return stats;
}

std::vector<Vec3> SurfaceRelaxer::move_targets(Index v, int directions,
                                               std::initializer_list<double> radii) const {
  const Vec3 p = mesh_.positions[v];
  // Toward each neighbour, their mean and each ring quad's far corner.
  std::vector<Vec3> targets;
  Vec3 mean{};
  double r = 0;
  for (Index w : nbr_[v]) {
    mean = mean + mesh_.positions[w];
    r += norm(mesh_.positions[w] - p);
    targets.push_back(mesh_.positions[w]);
  }
  const double count = double(std::max<std::size_t>(1, nbr_[v].size()));
  targets.push_back(mean * (1.0 / count));
  r /= count;
  for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
    const Index* q = mesh_.face_vertices(vf_[c]);
    if (mesh_.face_size(vf_[c]) != 4) continue;
    for (int k = 0; k < 4; ++k)
      if (q[k] == v) targets.push_back(mesh_.positions[q[(k + 2) % 4]]);
  }
  // And a compass of tangent directions at multiples of the ring's mean edge
  // length: where every neighbour lies on one side (a thin part's tip), the
  // way out of a fold may be toward none of them.
  const Vec3& n = normal_[v];
  const Vec3 a = std::fabs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
  const Vec3 t1 = normalized(cross(n, a)), t2 = cross(n, t1);
  for (double radius : radii)
    for (int k = 0; k < directions; ++k) {
      const double th = 6.283185307179586 * k / directions;
      targets.push_back(p + (t1 * std::cos(th) + t2 * std::sin(th)) * (radius * r));
    }
  return targets;
}

bool SurfaceRelaxer::place_toward(Index v, const Vec3& target, double step,
                                  SurfaceProjector::Hit& h, Index& segment) const {
  const Vec3 p = mesh_.positions[v];
  Vec3 d = target - p;
  const bool on_curve = role_[v] == kCurve;
  if (!on_curve) d = d - normal_[v] * dot(d, normal_[v]);
  const double len = norm(d);
  if (!(len > 0)) return false;
  if (on_curve) {
    // A boundary or feature vertex slides along its curve only; as in
    // try_move, the point on the curve with the surface's normal there.
    const Vec3 c = surface_.on_curve(p + d * step, segment);
    h = surface_.on_surface(c);
    h.point = c;
    return h.found();
  }
  h = surface_.near(p + d * step, host_[v], 2 * len * step);
  return h.found() && dot(h.normal, normal_[v]) > 0;
}

std::size_t SurfaceRelaxer::raise_worst(int sweeps, const std::atomic<bool>* cancel) {
  const std::size_t nv = mesh_.num_vertices(), nf = mesh_.num_faces();
  struct Candidate {
    double estimate;
    Vec3 target;
    double step;
  };
  std::vector<Candidate> candidates;
  for (int sweep = 0; sweep < sweeps; ++sweep) {
    check_cancel(cancel);
    // Vertices of folded or nearly folded quads.
    std::vector<char> bad(nv, 0);
    bool any = false;
    for (std::size_t f = 0; f < nf; ++f)
      if (face_quality(Index(f)) <= 0.05) {
        any = true;
        const Index* q = mesh_.face_vertices(f);
        for (Index k = 0; k < mesh_.face_size(f); ++k) bad[q[k]] = 1;
      }
    if (!any) break;
    // On a grid this badly folded (a coarse domain's), the candidates are
    // ranked first (see below): fertility's coarsest remesh spent two
    // minutes here. At default options no test model comes near it (at
    // most 8% of the vertices), so their remeshes are as before.
    std::size_t bad_count = 0;
    for (char b : bad) bad_count += b;
    const bool ranked = double(bad_count) > kRankAboveBadFraction * double(nv);
    std::size_t moved_now = 0;
    for (std::size_t vi = 0; vi < nv; ++vi) {
      const Index v = Index(vi);
      if (!bad[v] || role_[v] == kFixed) continue;
      const Vec3 p = mesh_.positions[v];
      const double worst = graded_score(v, p, normal_[v]);
      // Candidates at a few step lengths; the one that raises the ring's
      // score most is taken.
      const std::vector<Vec3> targets = move_targets(v, 12, {1.0});
      double best = worst;
      Vec3 best_p = p, best_n = normal_[v];
      Index best_host = host_[v], best_segment = segment_[v];
      // Ranked: candidates by their score in the vertex's tangent plane (no
      // search on the surface), only the best few projected and scored for
      // real (a curve vertex's candidates all: they slide on the curve).
      candidates.clear();
      for (const Vec3& t : targets)
        for (double step : {0.5, 0.25, 0.1}) {
          Vec3 d = t - p;
          if (role_[v] != kCurve) d = d - normal_[v] * dot(d, normal_[v]);
          const double estimate =
              (role_[v] == kCurve || !ranked) ? 0.0 : graded_score(v, p + d * step, normal_[v]);
          candidates.push_back({estimate, t, step});
        }
      const std::size_t keep = (role_[v] == kCurve || !ranked)
                                   ? candidates.size()
                                   : std::min<std::size_t>(kRankedCandidates, candidates.size());
      if (keep < candidates.size())
        std::partial_sort(
            candidates.begin(), candidates.begin() + std::ptrdiff_t(keep), candidates.end(),
            [](const Candidate& a, const Candidate& b) { return a.estimate > b.estimate; });
      for (std::size_t ci = 0; ci < keep; ++ci) {
        const Vec3& t = candidates[ci].target;
        const double step = candidates[ci].step;
        Index segment = segment_[v];
        SurfaceProjector::Hit h;
        if (!place_toward(v, t, step, h, segment)) continue;
        const double q = graded_score(v, h.point, h.normal);
        if (q > best + 1e-9) {
          best = q;
          best_p = h.point;
          best_n = h.normal;
          best_host = h.triangle;
          best_segment = segment;
        }
      }
      if (best > worst) {
        mesh_.positions[v] = best_p;
        normal_[v] = best_n;
        host_[v] = best_host;
        segment_[v] = best_segment;
        ++moved_now;
      }
    }
    if (moved_now == 0) break;
  }
  std::size_t folded = 0;
  for (std::size_t f = 0; f < nf; ++f) folded += face_quality(Index(f)) <= 0;
  return folded;
}

std::size_t SurfaceRelaxer::mend_folds(int sweeps, const std::atomic<bool>* cancel) {
  const std::size_t nf = mesh_.num_faces();
  auto folded_faces = [&] {
    std::vector<Index> out;
    for (std::size_t f = 0; f < nf; ++f)
      if (face_quality(Index(f)) <= 0) out.push_back(Index(f));
    return out;
  };
  // The ring's folded quads and its worst graded quality at (p, n).
  struct Score {
    int folded = 0;
    double worst = 1;
    bool better_than(const Score& o) const {
      return folded < o.folded || (folded == o.folded && worst > o.worst + 1e-9);
    }
  };
  auto score = [&](Index v, const Vec3& p, const Vec3& n) {
    Score s;
    for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) {
      const double q = graded_quality(vf_[c], v, p, n);
      s.folded += q <= 0;
      s.worst = std::min(s.worst, q);
    }
    return s;
  };
  std::vector<Index> folded = folded_faces();
  std::size_t fewest_folded = folded.size();
  int stalled = 0;
  for (int sweep = 0; sweep < sweeps && !folded.empty(); ++sweep) {
    check_cancel(cancel);
    std::vector<Index> corners;
    for (Index f : folded) {
      const Index* q = mesh_.face_vertices(f);
      for (Index k = 0; k < mesh_.face_size(f); ++k) corners.push_back(q[k]);
    }
    std::sort(corners.begin(), corners.end());
    corners.erase(std::unique(corners.begin(), corners.end()), corners.end());
    std::size_t moved = 0;
    for (Index v : corners) {
      if (role_[v] == kFixed && !covered_[v]) continue;
      const Vec3 p = mesh_.positions[v];
      const Score before = score(v, p, normal_[v]);
      if (before.folded == 0) continue;  // mended by a neighbour's move
      // Candidates: as raise_worst's, with a compass of 24 tangent
      // directions at three radii.
      constexpr int kDirections = 24;
      const std::vector<Vec3> targets = move_targets(v, kDirections, {1.0, 0.5, 0.25});
      // The compass at half and a quarter radius repeats, at steps 1 and
      // 0.5, points already tried at a larger radius (the compass comes
      // last, largest radius first): those are skipped.
      const std::size_t repeats_from = targets.size() - 2 * kDirections;
      Score best = before;
      Vec3 best_p = p, best_n = normal_[v];
      Index best_host = host_[v], best_segment = segment_[v];
      bool found = false;
      for (std::size_t i = 0; i < targets.size(); ++i) {
        const Vec3& t = targets[i];
        for (double step : {1.0, 0.5, 0.25, 0.1}) {
          if (i >= repeats_from && step >= 0.5) continue;
          Index segment = segment_[v];
          SurfaceProjector::Hit h;
          if (!place_toward(v, t, step, h, segment)) continue;
          const Score s = score(v, h.point, h.normal);
          if (s.better_than(best)) {
            best = s;
            best_p = h.point;
            best_n = h.normal;
            best_host = h.triangle;
            best_segment = segment;
            found = true;
          }
        }
      }
      if (!found) continue;
      mesh_.positions[v] = best_p;
      normal_[v] = best_n;
      host_[v] = best_host;
      segment_[v] = best_segment;
      ++moved;
    }
    // Two corners at once, each pair of a quad still folded (a quad bent
    // over the rim of a thin flap: one corner's move alone leaves it or a
    // neighbour folded, both ends of the edge across the rim moved onto it
    // may not). Only where few folds are left: a pair's candidates are
    // thousands of placements.
    constexpr std::size_t kPairMovesUpTo = 16;
    const std::vector<Index> left = folded_faces();
    if (left.size() <= kPairMovesUpTo)
      for (Index f : left) {
        if (mesh_.face_size(f) != 4) continue;
        for (int k = 0; k < 4; ++k) moved += mend_pair(f, k, (k + 1) % 4);
        for (int k = 0; k < 2; ++k) moved += mend_pair(f, k, k + 2);
      }
    if (moved == 0) break;
    folded = folded_faces();
    // (Three sweeps without fewer folded quads than the fewest yet end it:
    // on a grid that starts badly folded, small gains in the worst quality
    // kept it going for 13 of a coarse cow's 30 s.)
    if (folded.size() < fewest_folded) {
      fewest_folded = folded.size();
      stalled = 0;
    } else if (++stalled >= 3) {
      break;
    }
  }
  return folded.size();
}

bool SurfaceRelaxer::mend_pair(Index f, int a, int b) {
  const Index* q = mesh_.face_vertices(f);
  if (face_quality(f) > 0) return false;  // (mended already)
  const Index u = q[a], w = q[b];
  for (Index v : {u, w})
    if (role_[v] == kFixed && !covered_[v]) return false;
  // The quads round either corner, and their folded count and worst graded
  // quality as the corners stand (both moved: positions set for the count).
  std::vector<Index> faces;
  for (Index v : {u, w})
    for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) faces.push_back(vf_[c]);
  std::sort(faces.begin(), faces.end());
  faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
  auto score = [&](int& folded, double& worst) {
    folded = 0;
    worst = 1;
    for (Index g : faces) {
      const Index c0 = mesh_.face_vertices(g)[0];
      const double gq = graded_quality(g, c0, mesh_.positions[c0], normal_[c0]);
      folded += gq <= 0;
      worst = std::min(worst, gq);
    }
  };
  int best_folded;
  double best_worst;
  score(best_folded, best_worst);
  // Candidates for each corner: toward the corner across the quad from it,
  // the neighbours and the quads' far corners (move_targets, no compass), at
  // steps 1, 0.5 and 0.25.
  struct Place {
    SurfaceProjector::Hit hit;
    Index segment;
  };
  auto places = [&](Index v, Index across) {
    std::vector<Vec3> targets = move_targets(v, 8, {4.0, 1.0, 0.5});
    targets.push_back(mesh_.positions[across]);
    std::vector<Place> out;
    for (const Vec3& t : targets)
      for (double step : {1.0, 0.5, 0.25}) {
        Place pl{{}, segment_[v]};
        if (place_toward(v, t, step, pl.hit, pl.segment)) out.push_back(pl);
      }
    return out;
  };
  // (Across the quad: the corner before a for a, the one after b for b.)
  const std::vector<Place> pu = places(u, q[(a + 3) % 4]), pw = places(w, q[(b + 1) % 4]);
  const Vec3 u0 = mesh_.positions[u], w0 = mesh_.positions[w];
  const Vec3 un = normal_[u], wn = normal_[w];
  std::size_t bi = pu.size(), bj = pw.size();
  for (std::size_t i = 0; i < pu.size(); ++i)
    for (std::size_t j = 0; j < pw.size(); ++j) {
      mesh_.positions[u] = pu[i].hit.point;
      normal_[u] = pu[i].hit.normal;
      mesh_.positions[w] = pw[j].hit.point;
      normal_[w] = pw[j].hit.normal;
      int folded;
      double worst;
      score(folded, worst);
      if (folded < best_folded || (folded == best_folded && worst > best_worst + 1e-9)) {
        best_folded = folded;
        best_worst = worst;
        bi = i;
        bj = j;
      }
    }
  mesh_.positions[u] = u0;
  normal_[u] = un;
  mesh_.positions[w] = w0;
  normal_[w] = wn;
  // (Taken as mend_folds' single moves are: fewer folded quads round the
  // pair, or as many with a better worst.)
  if (bi == pu.size()) return false;
  mesh_.positions[u] = pu[bi].hit.point;
  normal_[u] = pu[bi].hit.normal;
  host_[u] = pu[bi].hit.triangle;
  segment_[u] = pu[bi].segment;
  mesh_.positions[w] = pw[bj].hit.point;
  normal_[w] = pw[bj].hit.normal;
  host_[w] = pw[bj].hit.triangle;
  segment_[w] = pw[bj].segment;
  return true;
}

std::size_t SurfaceRelaxer::untangle(int rings, int iterations, const std::atomic<bool>* cancel) {
  const std::size_t nv = mesh_.num_vertices(), nf = mesh_.num_faces();
  auto folded = [&](Index f) { return face_quality(f) <= 0; };
  // Patch vertices: corners of folded quads, grown by `rings` rings.
  std::vector<char> in(nv, 0);
  std::size_t folded_total = 0;
  for (std::size_t f = 0; f < nf; ++f)
    if (folded(Index(f))) {
      ++folded_total;
      const Index* q = mesh_.face_vertices(f);
      for (Index k = 0; k < mesh_.face_size(f); ++k) in[q[k]] = 1;
    }
  if (folded_total == 0) return 0;
  for (int r = 0; r < rings; ++r) {
    std::vector<char> grown = in;
    for (std::size_t v = 0; v < nv; ++v)
      if (in[v])
        for (Index w : nbr_[v]) grown[w] = 1;
    in.swap(grown);
  }
  // Connected patches (over edges between patch vertices).
  std::vector<Index> patch(nv, kInvalidIndex);
  std::vector<std::vector<Index>> patches;
  for (std::size_t s = 0; s < nv; ++s) {
    if (!in[s] || patch[s] != kInvalidIndex) continue;
    const Index id = Index(patches.size());
    patches.emplace_back();
    std::vector<Index> stack{Index(s)};
    patch[s] = id;
    while (!stack.empty()) {
      const Index v = stack.back();
      stack.pop_back();
      patches[id].push_back(v);
      for (Index w : nbr_[v])
        if (in[w] && patch[w] == kInvalidIndex) {
          patch[w] = id;
          stack.push_back(w);
        }
    }
  }
  std::size_t left = folded_total;
  for (const std::vector<Index>& verts : patches) {
    check_cancel(cancel);
    // Faces of the patch: every face with a patch vertex. Free vertices:
    // patch vertices free to move whose neighbours are all in the patch.
    std::vector<Index> faces, free;
    for (Index v : verts) {
      for (Index c = vf_start_[v]; c < vf_start_[v + 1]; ++c) faces.push_back(vf_[c]);
      if (role_[v] != kFree) continue;
      bool inner = true;
      for (Index w : nbr_[v]) inner = inner && in[w];
      if (inner) free.push_back(v);
    }
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    if (free.empty()) continue;
    auto count = [&] {
      std::size_t k = 0;
      for (Index f : faces) k += folded(f);
      return k;
    };
    const std::size_t before = count();
    if (before == 0) continue;
    std::vector<Vec3> saved_pos;
    std::vector<Vec3> saved_normal;
    std::vector<Index> saved_host;
    for (Index v : free) {
      saved_pos.push_back(mesh_.positions[v]);
      saved_normal.push_back(normal_[v]);
      saved_host.push_back(host_[v]);
    }
    std::vector<Vec3> next(free.size());
    for (int it = 0; it < iterations; ++it) {
      for (std::size_t i = 0; i < free.size(); ++i) {
        const Index v = free[i];
        Vec3 target{};
        for (Index w : nbr_[v]) target = target + mesh_.positions[w];
        next[i] = target * (1.0 / double(nbr_[v].size()));
      }
      for (std::size_t i = 0; i < free.size(); ++i) {
        const Index v = free[i];
        const Vec3 p = mesh_.positions[v];
        const Vec3 d = next[i] - p;
        const SurfaceProjector::Hit h = surface_.near(p + d, host_[v], 2 * norm(d));
        if (!h.found()) continue;
        mesh_.positions[v] = h.point;
        normal_[v] = h.normal;
        host_[v] = h.triangle;
      }
    }
    const std::size_t after = count();
    if (after < before) {
      left -= before - after;
    } else {
      for (std::size_t i = 0; i < free.size(); ++i) {
        mesh_.positions[free[i]] = saved_pos[i];
        normal_[free[i]] = saved_normal[i];
        host_[free[i]] = saved_host[i];
      }
    }
  }
  return left;
}

std::size_t SurfaceRelaxer::cover(const std::vector<Vec3>& points, double tolerance,
                                  const std::atomic<bool>* cancel, const CoverOptions& options) {
  check_cancel(cancel);
  const TriangleBvh bvh(mesh_);
  // Every point's distance (in parallel), then the far ones in point order.
  std::vector<double> distance(points.size(), -1.0);
  detail::parallel_chunks(points.size(), 4096, options.threads, [&](std::size_t b, std::size_t e) {
    check_cancel(cancel);
    for (std::size_t i = b; i < e; ++i) {
      const ClosestHit h = bvh.closest_point(points[i]);
      if (h.found()) distance[i] = h.distance();
    }
  });
  std::vector<std::pair<double, Index>> far;
  for (std::size_t i = 0; i < points.size(); ++i)
    if (distance[i] > tolerance) far.push_back({distance[i], Index(i)});
  std::sort(far.begin(), far.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  });
  std::size_t pinned = 0;
  std::vector<char> touched(mesh_.num_vertices(), 0), patch_failed(mesh_.num_vertices(), 0);
  for (std::size_t n = 0; n < far.size(); ++n) {
    if ((n & 63) == 0) check_cancel(cancel);  // patch moves make each point dearer
    const Vec3& target = points[far[n].second];
    const ClosestHit h = bvh.closest_point(target);
    const SurfaceProjector::Hit sh = surface_.on_surface(target);
    if (!sh.found()) continue;
    // The nearest free corner of the face closest to the point, if moving
    // it there folds nothing; a corner moved this round is not moved again.
    const Index* q = mesh_.face_vertices(h.face);
    const Index m = mesh_.face_size(h.face);
    std::vector<std::pair<double, Index>> corners;
    for (Index k = 0; k < m; ++k)
      corners.push_back({sqr_norm(mesh_.positions[q[k]] - target), q[k]});
    std::sort(corners.begin(), corners.end());
    bool moved = false;
    for (const auto& [d2, v] : corners) {
      if (role_[v] != kFree || touched[v]) continue;
      if (ring_quality(v, sh.point, sh.normal, 0.05) < 0.05) continue;
      mesh_.positions[v] = sh.point;
      normal_[v] = sh.normal;
      host_[v] = sh.triangle;
      role_[v] = kFixed;
      covered_[v] = 1;
      touched[v] = 1;
      for (Index w : nbr_[v]) touched[w] = 1;
      moved = true;
      break;
    }
    // Else a corner with a patch around it, nearest corner and smallest
    // patch first; a corner whose patch moves failed is not tried again
    // this round (the points near one another try the same corners).
    for (std::size_t k = 0; k < corners.size() && !moved; ++k) {
      const Index v = corners[k].second;
      if (role_[v] != kFree || touched[v] || patch_failed[v]) continue;
      for (int rings = 2; rings <= options.patch_rings && !moved; rings *= 2)
        moved = cover_with_patch(v, sh, rings, options.patch_min_quality, touched);
      if (!moved) patch_failed[v] = 1;
    }
    pinned += moved;
  }
  return pinned;
}

double SurfaceRelaxer::face_deviation(Index f, Vec3* worst, double* mean, int steps) const {
  // Points (i, j, k) / steps of each triangle but its corners (which are
  // on the surface).
  const int kSteps = steps;
  const Index* q = mesh_.face_vertices(f);
  const Index n = mesh_.face_size(f);
  double far = 0, sum = 0;
  int count = 0;
  for (Index t = 0; t + 2 < n; ++t) {
    const Vec3 &a = mesh_.positions[q[0]], &b = mesh_.positions[q[t + 1]],
               &c = mesh_.positions[q[t + 2]];
    for (int i = 0; i <= kSteps; ++i)
      for (int j = 0; i + j <= kSteps; ++j) {
        const int k = kSteps - i - j;
        if (i == kSteps || j == kSteps || k == kSteps) continue;
        const Vec3 p = (a * double(i) + b * double(j) + c * double(k)) * (1.0 / kSteps);
        const SurfaceProjector::Hit h = surface_.on_surface(p);
        if (!h.found()) continue;
        const double d = norm(p - h.point);
        sum += d;
        ++count;
        if (d > far) {
          far = d;
          if (worst) *worst = p;
        }
      }
  }
  if (mean) *mean = count > 0 ? sum / count : 0.0;
  return far;
}

std::size_t SurfaceRelaxer::tighten(const std::vector<Vec3>& points, double tolerance,
                                    const std::atomic<bool>* cancel,
                                    const TightenOptions& options) {
  check_cancel(cancel);
  const std::size_t nf = mesh_.num_faces();
  // What the moves are judged by: each quad's deviation (dev) and each
  // point's distance from the mesh (dist; once a move has changed the quad
  // nearest it, an upper bound: its distance to the quads that moved), the
  // point counted with the quad nearest it when the call starts (owned).
  // Only the moves change them, so they are measured once for all rounds.
  std::vector<double> dev(nf), dist(points.size(), 0);
  // (Both measured in parallel: each quad's and each point's own.)
  detail::parallel_chunks(nf, 1024, options.threads, [&](std::size_t b, std::size_t e) {
    check_cancel(cancel);
    for (std::size_t f = b; f < e; ++f) {
      // A coarse look first (13 points instead of 50): a quad it finds well
      // within the tolerance keeps that figure, a lower bound, and is no
      // target.
      dev[f] = face_deviation(Index(f), nullptr, nullptr, 3);
      if (dev[f] > 0.5 * tolerance) dev[f] = face_deviation(Index(f));
    }
  });
  std::vector<std::vector<Index>> owned(nf);
  {
    const TriangleBvh bvh(mesh_);
    std::vector<Index> nearest(points.size(), kInvalidIndex);
    detail::parallel_chunks(points.size(), 4096, options.threads,
                            [&](std::size_t b, std::size_t e) {
                              check_cancel(cancel);
                              for (std::size_t i = b; i < e; ++i) {
                                const ClosestHit h = bvh.closest_point(points[i]);
                                if (!h.found()) continue;
                                nearest[i] = h.face;
                                dist[i] = h.distance();
                              }
                            });
    for (std::size_t i = 0; i < points.size(); ++i)
      if (nearest[i] != kInvalidIndex) owned[nearest[i]].push_back(Index(i));
  }
  const auto distance_to_faces = [&](const Vec3& p, const std::vector<Index>& faces) {
    double best = HUGE_VAL;
    for (Index f : faces) {
      const Index* q = mesh_.face_vertices(f);
      for (Index t = 0; t + 2 < mesh_.face_size(f); ++t)
        best = std::min(
            best, closest_point_on_triangle(p, mesh_.positions[q[0]], mesh_.positions[q[t + 1]],
                                            mesh_.positions[q[t + 2]])
                      .sq_distance);
    }
    return std::sqrt(best);
  };
  std::vector<char> touched(mesh_.num_vertices()), moving(mesh_.num_vertices(), 0);
  std::size_t kept = 0;
  for (int round = 0; round < options.rounds; ++round) {
    std::vector<std::pair<double, Index>> far;  // worst first
    for (std::size_t f = 0; f < nf; ++f)
      if (dev[f] > tolerance) far.push_back({dev[f], Index(f)});
    std::sort(far.begin(), far.end(), [](const auto& a, const auto& b) {
      return a.first != b.first ? a.first > b.first : a.second < b.second;
    });
    // The worst few only: on a grid that misses the input everywhere (a
    // very coarse domain) there are thousands, each up to 36 tries.
    if (far.size() > options.targets_per_face * double(nf))
      far.resize(std::size_t(options.targets_per_face * double(nf)));
    std::fill(touched.begin(), touched.end(), 0);
    std::size_t kept_now = 0;
    for (std::size_t n = 0; n < far.size(); ++n) {
      if ((n & 15) == 0) check_cancel(cancel);
      const Index f = far[n].second;
      const double before = dev[f];
      if (before <= tolerance) continue;  // an earlier move mended it
      // Where a corner should go: the surface point nearest the quad's
      // farthest point. The quad's progress is judged by its mean deviation
      // (one move may mend one of the two edges with which a quad spans a
      // groove, which leaves its largest deviation as it was).
      Vec3 aim;
      double measure = 0;
      face_deviation(f, &aim, &measure);
      const SurfaceProjector::Hit goal = surface_.on_surface(aim);
      if (!goal.found()) continue;
      const Index* q = mesh_.face_vertices(f);
      std::vector<std::pair<double, Index>> corners;
      for (Index k = 0; k < mesh_.face_size(f); ++k)
        corners.push_back({sqr_norm(mesh_.positions[q[k]] - goal.point), q[k]});
      std::sort(corners.begin(), corners.end());
      bool moved = false;
      for (std::size_t k = 0; k < corners.size() && !moved; ++k) {
        const Index v = corners[k].second;
        // A corner the cover (or an earlier round) pinned may move too: the
        // guard below keeps each of `points` it covered within the
        // tolerance. Over `qmap_bench --sweep` (110 remeshes) Hausdorff/d_B
        // within 1% on 63 against 50 (the knight on 10 of 11 sizes against
        // none, camelhead 11 against 9), mean 0.0125 -> 0.0122, the
        // inverted quads the same; with the last cover's targets inside the
        // input's faces guarded too, 56.
        if ((role_[v] != kFree && !covered_[v]) || touched[v]) continue;
        // All the way, then part of the way; alone, then with 2 and 4 rings.
        for (double frac : {1.0, 0.5, 0.25}) {
          if (moved) break;
          const SurfaceProjector::Hit target =
              surface_.on_surface(mesh_.positions[v] + (goal.point - mesh_.positions[v]) * frac);
          if (!target.found()) continue;
          for (int rings = 1; rings <= std::max(1, options.patch_rings) && !moved; rings *= 2) {
            PatchMove m = patch_around(v, rings, touched);
            // Only the quads with a moved corner change, and only the points
            // they had nearest may end farther from the mesh.
            for (Index a : m.moving) moving[a] = 1;
            std::vector<Index> changed, guard;
            for (Index g : m.faces) {
              const Index* c = mesh_.face_vertices(g);
              bool moves = false;
              for (Index k2 = 0; k2 < mesh_.face_size(g); ++k2) moves |= moving[c[k2]] != 0;
              if (!moves) continue;
              changed.push_back(g);
              guard.insert(guard.end(), owned[g].begin(), owned[g].end());
            }
            for (Index a : m.moving) moving[a] = 0;
            const auto [worst_before, folded_before] = worst_and_folded(changed);
            // Not among folded quads: the untangling and the climbs have
            // had their go there, and the projections in a tangle are slow.
            if (folded_before > 0) continue;
            apply_patch_move(m, target, 4 * rings);
            // Kept when the quad comes nearer, no quad gets worse than the
            // bound or folds, no quad ends farther from the surface than it
            // was unless within the tolerance or below the quad's deviation
            // before, and no point farther from the mesh (from the changed
            // quads: an upper bound) than it was unless within the
            // tolerance: neither side's largest distance grows.
            const auto [worst_after, folded_after] = worst_and_folded(changed);
            bool ok = worst_after >= std::min(options.min_quality, worst_before) &&
                      folded_after <= folded_before;
            // The quad itself first (the cheapest refusal).
            double now = measure, now_far = before;
            if (ok) {
              now_far = face_deviation(f, nullptr, &now);
              ok = now < options.progress * measure;
            }
            std::vector<double> dev_after(changed.size()), guard_after(guard.size());
            for (std::size_t i = 0; i < changed.size() && ok; ++i) {
              const Index g = changed[i];
              dev_after[i] = g == f ? now_far : face_deviation(g);
              ok = dev_after[i] <= std::max(tolerance, dev[g]) || dev_after[i] < before;
            }
            for (std::size_t i = 0; i < guard.size() && ok; ++i) {
              guard_after[i] = distance_to_faces(points[guard[i]], changed);
              ok = guard_after[i] <= std::max(tolerance, dist[guard[i]]);
            }
            if (!ok) {
              revert_patch_move(m);
              continue;
            }
            for (std::size_t i = 0; i < changed.size(); ++i) dev[changed[i]] = dev_after[i];
            for (std::size_t i = 0; i < guard.size(); ++i) dist[guard[i]] = guard_after[i];
            role_[v] = kFixed;
            covered_[v] = 1;
            for (Index a : m.verts) touched[a] = 1;
            moved = true;
          }
        }
      }
      kept_now += moved;
    }
    kept += kept_now;
    if (kept_now == 0) break;
  }
  return kept;
}

SurfaceRelaxer::PatchMove SurfaceRelaxer::patch_around(Index v, int rings,
                                                       const std::vector<char>& touched) {
  // The patch: v and the vertices up to `rings` edges from it. The outermost
  // ring holds still; the free vertices inside it follow v.
  PatchMove m;
  std::vector<int>& ring_of = patch_ring_;  // -1 outside every patch between calls
  if (ring_of.size() != mesh_.num_vertices()) ring_of.assign(mesh_.num_vertices(), -1);
  m.verts.push_back(v);
  ring_of[v] = 0;
  for (std::size_t i = 0; i < m.verts.size(); ++i) {
    const Index a = m.verts[i];
    if (ring_of[a] == rings) continue;
    for (Index w : nbr_[a])
      if (ring_of[w] < 0) {
        ring_of[w] = ring_of[a] + 1;
        m.verts.push_back(w);
      }
  }
  for (Index a : m.verts) {
    for (Index c = vf_start_[a]; c < vf_start_[a + 1]; ++c) m.faces.push_back(vf_[c]);
    if (a != v && ring_of[a] < rings && role_[a] == kFree && !touched[a]) m.free.push_back(a);
  }
  for (Index a : m.verts) ring_of[a] = -1;
  std::sort(m.faces.begin(), m.faces.end());
  m.faces.erase(std::unique(m.faces.begin(), m.faces.end()), m.faces.end());
  m.moving = m.free;
  m.moving.push_back(v);
  return m;
}

std::pair<double, std::size_t> SurfaceRelaxer::worst_and_folded(
    const std::vector<Index>& faces) const {
  std::pair<double, std::size_t> r{1.0, 0};
  for (Index f : faces) {
    const double q = face_quality(f);
    r.first = std::min(r.first, q);
    r.second += q <= 0;
  }
  return r;
}

void SurfaceRelaxer::apply_patch_move(PatchMove& m, const SurfaceProjector::Hit& target,
                                      int sweeps) {
  m.saved_pos.clear();
  m.saved_normal.clear();
  m.saved_host.clear();
  for (Index a : m.moving) {
    m.saved_pos.push_back(mesh_.positions[a]);
    m.saved_normal.push_back(normal_[a]);
    m.saved_host.push_back(host_[a]);
  }
  const Index v = m.moving.back();
  mesh_.positions[v] = target.point;
  normal_[v] = target.normal;
  host_[v] = target.triangle;
  // Jacobi sweeps toward the neighbours' mean, tangentially (so a vertex
  // stays on its sheet), back onto the surface near where it was every
  // fourth sweep and after the last (the projection is most of the cost,
  // and a try is kept only rarely).
  const std::vector<Index>& free = m.free;
  std::vector<Vec3> mean(free.size()), last(free.size());
  for (std::size_t i = 0; i < free.size(); ++i) last[i] = mesh_.positions[free[i]];
  for (int it = 0; it < sweeps; ++it) {
    for (std::size_t i = 0; i < free.size(); ++i) {
      Vec3 sum{};
      for (Index w : nbr_[free[i]]) sum = sum + mesh_.positions[w];
      mean[i] = sum * (1.0 / double(nbr_[free[i]].size()));
    }
    const bool project = it % 4 == 3 || it + 1 == sweeps;
    for (std::size_t i = 0; i < free.size(); ++i) {
      const Index a = free[i];
      Vec3 d = mean[i] - mesh_.positions[a];
      d = d - normal_[a] * dot(d, normal_[a]);
      mesh_.positions[a] = mesh_.positions[a] + d;
      if (!project) continue;
      // The closest point when it faces the vertex's way (nearly always;
      // the connected search near() does is slow on a dense input), else
      // the closest on the vertex's own sheet.
      SurfaceProjector::Hit h = surface_.on_surface(mesh_.positions[a]);
      if (!h.found() || dot(h.normal, normal_[a]) <= 0.5)
        h = surface_.near(mesh_.positions[a], host_[a], 2 * norm(mesh_.positions[a] - last[i]));
      if (h.found()) {
        mesh_.positions[a] = h.point;
        normal_[a] = h.normal;
        host_[a] = h.triangle;
      } else {
        mesh_.positions[a] = last[i];
      }
      last[i] = mesh_.positions[a];
    }
  }
}

void SurfaceRelaxer::revert_patch_move(const PatchMove& m) {
  for (std::size_t i = 0; i < m.moving.size(); ++i) {
    mesh_.positions[m.moving[i]] = m.saved_pos[i];
    normal_[m.moving[i]] = m.saved_normal[i];
    host_[m.moving[i]] = m.saved_host[i];
  }
}

bool SurfaceRelaxer::cover_with_patch(Index v, const SurfaceProjector::Hit& target, int rings,
                                      double min_quality, std::vector<char>& touched) {
  PatchMove m = patch_around(v, rings, touched);
  const auto [worst_before, folded_before] = worst_and_folded(m.faces);
  apply_patch_move(m, target, 4 * rings);
  const auto [worst_after, folded_after] = worst_and_folded(m.faces);
  if (worst_after >= std::min(min_quality, worst_before) && folded_after <= folded_before) {
    role_[v] = kFixed;
    covered_[v] = 1;
    for (Index a : m.verts) touched[a] = 1;
    return true;
  }
  revert_patch_move(m);
  return false;
}

}  // namespace qmap
