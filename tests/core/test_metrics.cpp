#include <catch2/catch.hpp>
#include <cmath>

#include "mesh_builders.h"
#include "qmap/errors.h"
#include "qmap/metrics.h"
#include "qmap/quad_split.h"

using namespace qmap;

TEST_CASE("metrics of a cube against the cube scaled by 1.1", "[metrics]") {
  const PolyMesh original = catmull_clark_split(test::cube(1.0));
  const PolyMesh remesh = catmull_clark_split(test::cube(1.1));
  MetricsOptions opt;
  opt.samples = 20000;
  const RemeshMetrics m = compute_metrics(original, remesh, opt);
  // d_B = sqrt(3); the farthest point is a corner of the big cube, at distance
  // sqrt(3) * 0.05 from the small one: exactly 0.05 d_B.
  CHECK(m.diagonal == Approx(std::sqrt(3.0)));
  CHECK(m.hausdorff_over_diag == Approx(0.05).epsilon(1e-9));
  // Both sides, and where: the big cube's farthest points are its corners
  // (0.05 d_B off the small one); every point of the small cube is 0.05
  // (a face's distance) from the big one: 0.05 / sqrt(3) d_B.
  CHECK(m.remesh_to_original_over_diag == Approx(0.05).epsilon(1e-9));
  CHECK(m.original_to_remesh_over_diag == Approx(0.05 / std::sqrt(3.0)).epsilon(1e-6));
  CHECK(std::fabs(m.remesh_farthest.x) == Approx(0.55));
  CHECK(std::fabs(m.remesh_farthest.y) == Approx(0.55));
  CHECK(std::fabs(m.remesh_farthest.z) == Approx(0.55));
  CHECK(std::fabs(m.original_farthest.x) <= 0.5 + 1e-12);
  // Parallel faces 0.05 apart, a little more near edges and corners.
  CHECK(m.mean_distance == Approx(0.05).epsilon(0.05));
  CHECK(m.quality.quad_only);
  CHECK(m.quality.faces == 24);
  CHECK(m.quality.extraordinary.interior == 8);
  CHECK(m.quality.scaled_jacobian.median == Approx(1.0));
  CHECK(m.original_topology.genus == 0);
  CHECK(m.remesh_topology.boundary_loops == 0);
}

TEST_CASE("metrics of a mesh against itself", "[metrics]") {
  const PolyMesh g = catmull_clark_split(test::grid_with_hole());
  const RemeshMetrics m = compute_metrics(g, g);
  CHECK(m.hausdorff == Approx(0.0).margin(1e-12));
  CHECK(m.remesh_topology.boundary_loops == 2);
  // The four inner corners of the hole have valence 4 on the boundary.
  CHECK(m.quality.extraordinary.boundary == 4);
  CHECK(m.quality.extraordinary.interior == 0);
  CHECK(m.quality.extraordinary.corners == 4);
}

TEST_CASE("metrics read a non-convex polygon of the original as its own area", "[metrics]") {
  // One U-shaped octagon (3 x 2 with a 1 x 1 notch at the top) against the
  // same U as five unit-height rectangles. A fan from the first corner covers
  // the notch too, which would put the original's farthest point in it,
  // 0.5 from the rectangles.
  PolyMesh u;
  u.positions = {{0, 0, 0}, {3, 0, 0}, {3, 2, 0}, {2, 2, 0},
                 {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}};
  u.add_face({0, 1, 2, 3, 4, 5, 6, 7});
  PolyMesh rects;
  rects.positions = u.positions;
  rects.positions.push_back({1, 0, 0});  // 8
  rects.positions.push_back({2, 0, 0});  // 9
  rects.positions.push_back({0, 1, 0});  // 10
  rects.positions.push_back({3, 1, 0});  // 11
  rects.add_face({0, 8, 5, 10});
  rects.add_face({8, 9, 4, 5});
  rects.add_face({9, 1, 11, 4});
  rects.add_face({10, 5, 6, 7});
  rects.add_face({4, 11, 2, 3});
  MetricsOptions opt;
  opt.samples = 20000;
  const RemeshMetrics m = compute_metrics(u, rects, opt);
  CHECK(m.hausdorff_over_diag == Approx(0.0).margin(1e-12));
  CHECK(m.mean_distance == Approx(0.0).margin(1e-12));
}

TEST_CASE("metrics honour the cancel flag", "[metrics]") {
  std::atomic<bool> cancel{true};
  CHECK_THROWS_AS(compute_metrics(test::cube(), test::cube(), {}, &cancel), CancelledError);
}
