#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "../../core/src/point_grid.h"

using qmap::BoundingBox;
using qmap::Index;
using qmap::Vec3;
using qmap::detail::PointGrid;

namespace {
// The lowest index among the points nearest p, by brute force.
Index brute_nearest(const std::vector<Vec3>& pts, const Vec3& p) {
  Index best = qmap::kInvalidIndex;
  double best_d2 = HUGE_VAL;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double d2 = qmap::sqr_norm(pts[i] - p);
    if (d2 < best_d2) {
      best_d2 = d2;
      best = Index(i);
    }
  }
  return best;
}
}  // namespace

TEST_CASE("PointGrid finds the nearest point exactly, near and far from the points",
          "[point_grid]") {
  // Points on a sphere (a surface, as the Lloyd step's vertices are);
  // queries on it, inside it and out to the box's corners, with cells
  // smaller than, about and much larger than the spacing.
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<Vec3> pts;
  for (int i = 0; i < 2000; ++i) {
    const Vec3 d{g(rng), g(rng), g(rng)};
    pts.push_back(d * (1.0 / qmap::norm(d)));
  }
  BoundingBox box;
  for (const Vec3& p : pts) box.extend(p);
  box.extend(Vec3{-2, -2, -2});
  box.extend(Vec3{2, 2, 2});
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (double cell : {0.01, 0.07, 0.5, 5.0}) {
    INFO("cell " << cell);
    const PointGrid grid(pts, box, cell);
    std::size_t agree = 0, queries = 0;
    for (int i = 0; i < 400; ++i, ++queries) {
      const Vec3 d{g(rng), g(rng), g(rng)};
      const Vec3 on = d * (1.0 / qmap::norm(d));
      agree += grid.nearest(on) == brute_nearest(pts, on);
    }
    for (int i = 0; i < 400; ++i, ++queries) {
      const Vec3 q{u(rng), u(rng), u(rng)};
      agree += grid.nearest(q) == brute_nearest(pts, q);
    }
    for (const Vec3 corner : {Vec3{-2, -2, -2}, Vec3{2, 2, 2}, Vec3{2, -2, 2}, Vec3{0, 0, 0}}) {
      agree += grid.nearest(corner) == brute_nearest(pts, corner);
      ++queries;
    }
    CHECK(agree == queries);
  }
}

TEST_CASE("PointGrid: ties go to the lowest index; an empty set has no nearest", "[point_grid]") {
  const std::vector<Vec3> pts = {{1, 0, 0}, {0, 1, 0}, {1, 0, 0}, {-1, 0, 0}};
  BoundingBox box;
  for (const Vec3& p : pts) box.extend(p);
  const PointGrid grid(pts, box, 0.3);
  CHECK(grid.nearest({0.9, 0.1, 0}) == 0);  // points 0 and 2 coincide
  CHECK(grid.nearest({-0.8, 0, 0}) == 3);
  CHECK(grid.nearest({0.5, 0.5, 0}) == 0);  // equidistant from 0 (2) and 1
  const std::vector<Vec3> none;
  const PointGrid empty(none, box, 0.3);
  CHECK(empty.nearest({0, 0, 0}) == qmap::kInvalidIndex);
}

TEST_CASE("PointGrid caps its cells on a large box", "[point_grid]") {
  // A cell far smaller than the box would need 10^15 cells: the side grows
  // until the grid fits, and the answers stay exact.
  const std::vector<Vec3> pts = {{0, 0, 0}, {1000, 1000, 1000}, {500, 1, 2}};
  BoundingBox box;
  for (const Vec3& p : pts) box.extend(p);
  const PointGrid grid(pts, box, 1e-2);
  CHECK(grid.nearest({990, 990, 990}) == 1);
  CHECK(grid.nearest({400, 0, 0}) == 2);
  CHECK(grid.nearest({10, 10, 10}) == 0);
}
