#include "qmap/polyline_corners.h"

#include <algorithm>
#include <cmath>

namespace qmap {

std::vector<std::size_t> polyline_corners(const std::vector<Vec3>& points, bool closed,
                                          double radius) {
  std::vector<std::size_t> corners;
  const std::size_t n = points.size();
  if (n < 3) return corners;
  std::vector<double> length(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) length[i] = length[i - 1] + norm(points[i] - points[i - 1]);
  const double total = length.back();
  if (!(total > 0)) return corners;
  // A closed curve shorter than 8 r (a small hole) has no corners: at its
  // scale a scanner's zigzag looks like them.
  if (closed && total < 8 * radius) return corners;
  const double r = std::min(radius, total / 8);
  // The point at arc length t (wrapped on a closed polyline, clamped on an
  // open one).
  auto at = [&](double t) {
    if (closed) {
      t = std::fmod(t, total);
      if (t < 0) t += total;
    } else {
      t = std::clamp(t, 0.0, total);
    }
    std::size_t i = std::size_t(std::upper_bound(length.begin(), length.end(), t) - length.begin());
    i = std::clamp<std::size_t>(i, 1, n - 1) - 1;
    const double seg = length[i + 1] - length[i];
    const double w = seg > 0 ? std::clamp((t - length[i]) / seg, 0.0, 1.0) : 0.0;
    return points[i] * (1 - w) + points[i + 1] * w;
  };
  constexpr double kCos60 = 0.5;
  const std::size_t first = closed ? 0 : 1, last = n - 1;
  std::vector<std::pair<std::size_t, double>> found;  // vertex, cosine of the turn
  for (std::size_t i = first; i < last; ++i) {
    const Vec3& x = points[i];
    const Vec3& before = points[i == 0 ? n - 2 : i - 1];
    const Vec3& after = points[i + 1];
    if (dot(normalized(x - before), normalized(after - x)) > kCos60) continue;
    const Vec3 far_in = normalized(x - at(length[i] - r));
    const Vec3 far_out = normalized(at(length[i] + r) - x);
    const double c = dot(far_in, far_out);
    if (c <= kCos60) found.push_back({i, c});
  }
  // One corner per turn: of those within r of each other along the curve,
  // the sharpest (a rounded corner, or a zigzag, has several).
  for (const auto& [i, c] : found) {
    bool sharpest = true;
    for (const auto& [j, d] : found) {
      double apart = std::fabs(length[i] - length[j]);
      if (closed) apart = std::min(apart, total - apart);
      if (apart < r && (d < c || (d == c && j < i))) sharpest = false;
    }
    if (sharpest) corners.push_back(i);
  }
  return corners;
}

}  // namespace qmap
