#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <vector>

#include "qmap/polyline_corners.h"

using namespace qmap;

namespace {

// A closed polyline round a w x h rectangle from (0, 0), n points a side,
// its first point repeated last.
std::vector<Vec3> rectangle(double w, double h, int n) {
  std::vector<Vec3> p;
  const Vec3 corner[4] = {{0, 0, 0}, {w, 0, 0}, {w, h, 0}, {0, h, 0}};
  for (int s = 0; s < 4; ++s)
    for (int i = 0; i < n; ++i) {
      const double t = double(i) / n;
      p.push_back(corner[s] * (1 - t) + corner[(s + 1) % 4] * t);
    }
  p.push_back(p.front());
  return p;
}

}  // namespace

TEST_CASE("polyline_corners: a large rectangle has its four corners", "[polyline_corners]") {
  const std::vector<Vec3> p = rectangle(10, 5, 8);
  CHECK(polyline_corners(p, true, 0.5) == std::vector<std::size_t>{0, 8, 16, 24});
}

TEST_CASE("polyline_corners: a small square hole keeps its corners, a small round one has none",
          "[polyline_corners]") {
  // Shorter than 8 radius: judged at an eighth of its length. The square's
  // sides run straight between its corners.
  const std::vector<Vec3> square = rectangle(1, 1, 4);
  CHECK(polyline_corners(square, true, 1.0) == std::vector<std::size_t>{0, 4, 8, 12});
  // A circle of 24 points has none. With a scanner's zigzag (every other
  // point pushed out by a fifth of the radius) its points turn by more than
  // 60 degrees and some look like corners at an eighth of its length, but
  // it does not run straight between them: none either.
  for (double zig : {0.0, 0.2}) {
    std::vector<Vec3> circle;
    for (int i = 0; i < 24; ++i) {
      const double a = 2 * std::numbers::pi * i / 24, r = 0.5 * (1 + (i % 2 ? zig : 0));
      circle.push_back({r * std::cos(a), r * std::sin(a), 0});
    }
    circle.push_back(circle.front());
    CHECK(polyline_corners(circle, true, 1.0).empty());
  }
}
