#include "qmap/polygon_triangulate.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace qmap {

namespace {

struct P2 {
  double x = 0, y = 0;
};

double cross2(const P2& o, const P2& a, const P2& b) {
  return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

// Smallest angle of the triangle (radians).
double min_angle(const P2& a, const P2& b, const P2& c) {
  const auto angle = [](const P2& o, const P2& p, const P2& q) {
    const double ux = p.x - o.x, uy = p.y - o.y, vx = q.x - o.x, vy = q.y - o.y;
    return std::atan2(std::fabs(ux * vy - uy * vx), ux * vx + uy * vy);
  };
  return std::min({angle(a, b, c), angle(b, c, a), angle(c, a, b)});
}

// No two edges of the closed polygon `p` meet but neighbours at their
// shared corner (touching counts as meeting).
bool simple(const std::vector<P2>& p, double eps) {
  const std::size_t n = p.size();
  const auto side = [&](const P2& a, const P2& b, const P2& c) {
    const double d = cross2(a, b, c);
    return d > eps ? 1 : (d < -eps ? -1 : 0);
  };
  const auto on_segment = [](const P2& a, const P2& b, const P2& q) {
    return std::min(a.x, b.x) <= q.x && q.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= q.y &&
           q.y <= std::max(a.y, b.y);
  };
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      if (j == i + 1 || (i == 0 && j == n - 1)) continue;  // neighbours
      const P2 &a = p[i], &b = p[(i + 1) % n], &c = p[j], &d = p[(j + 1) % n];
      const int s1 = side(a, b, c), s2 = side(a, b, d), s3 = side(c, d, a), s4 = side(c, d, b);
      if (s1 * s2 < 0 && s3 * s4 < 0) return false;
      if ((s1 == 0 && on_segment(a, b, c)) || (s2 == 0 && on_segment(a, b, d)) ||
          (s3 == 0 && on_segment(c, d, a)) || (s4 == 0 && on_segment(c, d, b)))
        return false;
    }
  return true;
}

// Ear clipping of the counter-clockwise polygon `p`: triangles as index
// triples into it, or false when some step finds no ear (the polygon is not
// simple). `eps` is the area below which a corner counts as straight.
bool ear_clip(const std::vector<P2>& p, double eps, std::vector<std::array<int, 3>>& out) {
  const int n = int(p.size());
  std::vector<int> ring(n);
  for (int i = 0; i < n; ++i) ring[i] = i;
  out.clear();
  // Beyond this many corners the first ear found is taken (each step then
  // costs a pass, not a pass per candidate).
  const bool pick_best = n <= 256;
  int start = 0;
  while (ring.size() > 3) {
    const int m = int(ring.size());
    int best = -1;
    double best_angle = -1;
    for (int k = 0; k < m; ++k) {
      const int at = (start + k) % m;
      const P2 &a = p[ring[(at + m - 1) % m]], &b = p[ring[at]], &c = p[ring[(at + 1) % m]];
      if (cross2(a, b, c) <= eps) continue;  // reflex or straight: not an ear
      bool empty = true;
      for (int j = 0; j < m && empty; ++j) {
        if (j == at || j == (at + m - 1) % m || j == (at + 1) % m) continue;
        const P2& q = p[ring[j]];
        // Inside or on the triangle (a vertex on its edge blocks it too).
        empty = !(cross2(a, b, q) >= -eps && cross2(b, c, q) >= -eps && cross2(c, a, q) >= -eps);
      }
      if (!empty) continue;
      const double angle = min_angle(a, b, c);
      if (angle > best_angle) {
        best_angle = angle;
        best = at;
      }
      if (!pick_best) break;
    }
    if (best < 0) return false;
    out.push_back({ring[(best + m - 1) % m], ring[best], ring[(best + 1) % m]});
    ring.erase(ring.begin() + best);
    start = best % int(ring.size());
  }
  out.push_back({ring[0], ring[1], ring[2]});
  return true;
}

}  // namespace

PolyMesh triangulate_nonconvex_polygons(const PolyMesh& mesh, PolygonTriangulateStats* stats) {
  PolygonTriangulateStats st;
  PolyMesh out;
  out.positions = mesh.positions;
  out.face_start.reserve(mesh.num_faces() + 1);
  out.corner_vertex.reserve(mesh.num_corners());
  std::vector<P2> p;
  std::vector<std::array<int, 3>> tris;
  std::vector<Index> face;
  bool changed = false;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index n = mesh.face_size(f);
    const Index* v = mesh.face_vertices(f);
    face.assign(v, v + n);
    if (n >= 4) {
      // Newell's normal and a basis of the polygon's plane.
      Vec3 normal;
      for (Index i = 0; i < n; ++i) {
        const Vec3 &a = mesh.positions[v[i]], &b = mesh.positions[v[(i + 1) % n]];
        normal += cross(a, b);
      }
      const double len = norm(normal);
      if (len > 0) {
        const Vec3 nz = normal / len;
        const Vec3 axis = std::fabs(nz.x) < 0.6 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
        const Vec3 e1 = normalized(cross(axis, nz)), e2 = cross(nz, e1);
        p.resize(n);
        double size = 0;
        for (Index i = 0; i < n; ++i) {
          const Vec3 d = mesh.positions[v[i]] - mesh.positions[v[0]];
          p[i] = {dot(d, e1), dot(d, e2)};
          size = std::max({size, std::fabs(p[i].x), std::fabs(p[i].y)});
        }
        const double eps = 1e-12 * size * size;
        bool reflex = false;
        for (Index i = 0; i < n && !reflex; ++i)
          reflex = cross2(p[(i + n - 1) % n], p[i], p[(i + 1) % n]) < -eps;
        if (reflex) {
          ++st.nonconvex_polygons;
          if (simple(p, eps) && ear_clip(p, eps, tris)) {
            ++st.triangulated;
            changed = true;
            for (const auto& t : tris) out.add_face({v[t[0]], v[t[1]], v[t[2]]});
            continue;
          }
        }
      }
    }
    out.add_face(face);
  }
  if (stats) *stats = st;
  if (!changed) return mesh;
  return out;
}

}  // namespace qmap
