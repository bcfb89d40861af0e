#include "qmap/quad_quality.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>

#include "qmap/topology.h"

namespace qmap {

double quad_scaled_jacobian(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3) {
  const std::array<Vec3, 4> p{p0, p1, p2, p3};
  const Vec3 n = normalized(cross((p1 - p0) + (p2 - p3), (p2 - p1) + (p3 - p0)));
  if (sqr_norm(n) == 0) return 0.0;
  double worst = 1.0;
  for (int i = 0; i < 4; ++i) {
    const Vec3 in = p[i] - p[(i + 3) % 4];   // L_{i-1}
    const Vec3 out = p[(i + 1) % 4] - p[i];  // L_i
    const double l = norm(in) * norm(out);
    if (l == 0) return 0.0;
    worst = std::min(worst, dot(cross(in, out), n) / l);
  }
  return worst;
}

Statistics statistics(std::vector<double> values) {
  Statistics s;
  s.count = values.size();
  if (values.empty()) return s;
  const std::size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  s.median = values[mid];
  if (values.size() % 2 == 0) {
    s.median = 0.5 * (s.median + *std::max_element(values.begin(), values.begin() + mid));
  }
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  s.min = *lo;
  s.max = *hi;
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / double(values.size());
  double var = 0;
  for (double v : values) var += (v - s.mean) * (v - s.mean);
  s.stddev = std::sqrt(var / double(values.size()));
  return s;
}

MeshQuality mesh_quality(const PolyMesh& mesh) {
  MeshQuality q;
  q.faces = mesh.num_faces();
  q.quad_only = mesh.is_quad_only();
  const VertexValences val = vertex_valences(mesh);
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    const Index k = val.valence[v];
    if (k == 0) continue;  // isolated: not part of the surface
    ++q.vertices;
    q.max_valence = std::max<std::size_t>(q.max_valence, k);
    if (!val.on_boundary[v]) {
      q.extraordinary.interior += k != 4;
    } else if (k == 2) {
      ++q.extraordinary.corners;
    } else {
      q.extraordinary.boundary += k != 3;
    }
  }
  std::vector<double> sj, angles, sides;
  sj.reserve(q.faces);
  angles.reserve(mesh.num_corners());
  sides.reserve(mesh.num_corners());
  for (std::size_t f = 0; f < q.faces; ++f) {
    const Index* v = mesh.face_vertices(f);
    const Index n = mesh.face_size(f);
    for (Index i = 0; i < n; ++i) {
      const Vec3 a = mesh.positions[v[(i + n - 1) % n]] - mesh.positions[v[i]];
      const Vec3 b = mesh.positions[v[(i + 1) % n]] - mesh.positions[v[i]];
      // atan2 of |a x b| and a.b is accurate for angles near 0 and 180 degrees.
      angles.push_back(std::atan2(norm(cross(a, b)), dot(a, b)) * 180.0 / std::numbers::pi);
      sides.push_back(norm(b));
    }
    if (n == 4) {
      const double s = quad_scaled_jacobian(mesh.positions[v[0]], mesh.positions[v[1]],
                                            mesh.positions[v[2]], mesh.positions[v[3]]);
      sj.push_back(s);
      q.inverted += s <= 0;
    }
  }
  q.scaled_jacobian = statistics(std::move(sj));
  q.angle_deg = statistics(std::move(angles));
  q.edge_length = statistics(sides);
  const double crushed = kCrushedEdgeFraction * q.edge_length.median;
  std::size_t at = 0;
  for (std::size_t f = 0; f < q.faces; ++f) {
    bool short_side = false;
    for (Index i = 0; i < mesh.face_size(f); ++i)
      short_side = short_side || sides[at + i] < crushed;
    at += mesh.face_size(f);
    q.crushed_faces += short_side;
  }
  return q;
}

}  // namespace qmap
