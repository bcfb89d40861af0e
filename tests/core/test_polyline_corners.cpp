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

TEST_CASE("polyline_corners: a small slit's two ends are corners, however round",
          "[polyline_corners]") {
  // A stadium 2 long and 0.2 wide (a slit in a scan): straight sides of 8
  // segments, round ends of 6 (30 degrees at each of their vertices, under
  // the 60 a sharp corner turns by at its vertex). Shorter than 8 radius
  // (4.6 against 8) but not than 4, and not a polygon; over an eighth of
  // its length it turns back by nearly 180 degrees at the middle of each
  // end, and only there.
  std::vector<Vec3> p;
  for (int i = 0; i < 8; ++i) p.push_back({2.0 * i / 8, -0.1, 0});
  for (int i = 0; i < 6; ++i) {
    const double a = -std::numbers::pi / 2 + std::numbers::pi * i / 6;
    p.push_back({2 + 0.1 * std::cos(a), 0.1 * std::sin(a), 0});
  }
  for (int i = 0; i < 8; ++i) p.push_back({2 - 2.0 * i / 8, 0.1, 0});
  for (int i = 0; i < 6; ++i) {
    const double a = std::numbers::pi / 2 + std::numbers::pi * i / 6;
    p.push_back({0.1 * std::cos(a), 0.1 * std::sin(a), 0});
  }
  p.push_back(p.front());
  // The ends' middle points: (2.1, 0) is point 11, (-0.1, 0) point 25.
  REQUIRE(p[11].x == Approx(2.1));
  REQUIRE(p[25].x == Approx(-0.1));
  CHECK(polyline_corners(p, true, 1.0) == std::vector<std::size_t>{11, 25});
  // Under 4 radius long (radius 2: an eighth of it is under half the
  // radius) the slit is a few cells of a remesh across: none.
  CHECK(polyline_corners(p, true, 2.0).empty());
  // The same slit widened to a round-ended hole 2 x 1.4 turns back by less
  // than 120 degrees over an eighth of its length: none.
  std::vector<Vec3> wide = p;
  for (Vec3& q : wide) q.y *= 7;
  CHECK(polyline_corners(wide, true, 1.0).empty());
}
