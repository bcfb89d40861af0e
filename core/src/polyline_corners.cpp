#include "qmap/polyline_corners.h"

#include <algorithm>
#include <cmath>

namespace qmap {

namespace {

// A small loop's turn back on itself, as the cosine of the turn over r
// (more than 120 degrees): a slit's ends; a round hole turns by 45 degrees
// over an eighth of its length, a rounded square by about 90.
constexpr double kHairpin = -0.5;

// Whether a closed polyline (first point repeated last) runs straight
// between consecutive corners: no point farther from the chord joining the
// two corners around it than kStraight of the chord's length. Fewer than
// two corners: not a polygon.
constexpr double kStraight = 0.02;

bool straight_between(const std::vector<Vec3>& points, const std::vector<std::size_t>& corners) {
  if (corners.size() < 2) return false;
  const std::size_t m = points.size() - 1;  // distinct points
  for (std::size_t c = 0; c < corners.size(); ++c) {
    const std::size_t a = corners[c], b = corners[(c + 1) % corners.size()];
    const Vec3 &pa = points[a], &pb = points[b];
    const Vec3 chord = pb - pa;
    const double l2 = sqr_norm(chord);
    if (!(l2 > 0)) return false;
    for (std::size_t i = (a + 1) % m; i != b; i = (i + 1) % m) {
      const double t = std::clamp(dot(points[i] - pa, chord) / l2, 0.0, 1.0);
      if (sqr_norm(points[i] - (pa + chord * t)) > kStraight * kStraight * l2) return false;
    }
  }
  return true;
}

}  // namespace

std::vector<std::size_t> polyline_corners(const std::vector<Vec3>& points, bool closed,
                                          double radius) {
  std::vector<std::size_t> corners;
  const std::size_t n = points.size();
  if (n < 3) return corners;
  std::vector<double> length(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) length[i] = length[i - 1] + norm(points[i] - points[i - 1]);
  const double total = length.back();
  if (!(total > 0)) return corners;
  // A closed curve shorter than 8 r (a small hole) is judged at an eighth of
  // its length, where a scanner's zigzag can look like corners: its corners
  // count only if the curve runs straight between them (a square hole in a
  // plate), else it has none.
  const bool small_loop = closed && total < 8 * radius;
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
  // The turn over r at vertex i: the cosine between the directions from the
  // point r before it and to the point r after it.
  auto turn = [&](std::size_t i) {
    const Vec3& x = points[i];
    return dot(normalized(x - at(length[i] - r)), normalized(at(length[i] + r) - x));
  };
  const std::size_t first = closed ? 0 : 1, last = n - 1;
  std::vector<std::pair<std::size_t, double>> found;  // vertex, cosine of the turn
  for (std::size_t i = first; i < last; ++i) {
    const Vec3& x = points[i];
    const Vec3& before = points[i == 0 ? n - 2 : i - 1];
    const Vec3& after = points[i + 1];
    if (dot(normalized(x - before), normalized(after - x)) > kCos60) continue;
    const double c = turn(i);
    if (c <= kCos60) found.push_back({i, c});
  }
  // One corner per turn: of those within r of each other along the curve,
  // the sharpest (a rounded corner, or a zigzag, has several).
  const auto sharpest = [&](const std::vector<std::pair<std::size_t, double>>& turns) {
    std::vector<std::size_t> out;
    for (const auto& [i, c] : turns) {
      bool best = true;
      for (const auto& [j, d] : turns) {
        double apart = std::fabs(length[i] - length[j]);
        if (closed) apart = std::min(apart, total - apart);
        if (apart < r && (d < c || (d == c && j < i))) best = false;
      }
      if (best) out.push_back(i);
    }
    return out;
  };
  corners = sharpest(found);
  if (small_loop && !straight_between(points, corners)) {
    // Not a polygon; but the ends of a slit, where the loop turns back on
    // itself (more than kHairpin over r, however round the end is at its
    // own vertices), are corners: the Bunny's base has a slit whose remesh
    // had one edge across its end without them, 1% of d_B off the input.
    // Only where r is at least half the radius (a loop of 4 radius or
    // more): a smaller hole is a few cells of the remesh across, and a
    // corner there put a quad's corner on a straight stretch of its
    // boundary (the Bunny's hole of 0.03, 12% of d_B: scaled Jacobian 1e-13).
    corners.clear();
    if (r >= 0.5 * radius) {
      std::vector<std::pair<std::size_t, double>> hairpins;
      for (std::size_t i = first; i < last; ++i)
        if (const double c = turn(i); c <= kHairpin) hairpins.push_back({i, c});
      corners = sharpest(hairpins);
    }
  }
  return corners;
}

}  // namespace qmap
