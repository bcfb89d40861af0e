#include <catch2/catch.hpp>

#include "mesh_builders.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"

using namespace qmap;

TEST_CASE("scaled Jacobian of known quads", "[quality]") {
  CHECK(quad_scaled_jacobian({0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}) == Approx(1.0));
  CHECK(quad_scaled_jacobian({0, 0, 0}, {3, 0, 0}, {3, 1, 0}, {0, 1, 0}) == Approx(1.0));
  // Rotated rectangle in 3D.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {0, 2, 0}, {0, 2, 5}, {0, 0, 5}) == Approx(1.0));
  // Rhombus with a 60 degree corner: sin(60).
  const double s = std::sqrt(3.0) / 2;
  CHECK(quad_scaled_jacobian({0, 0, 0}, {1, 0, 0}, {1.5, s, 0}, {0.5, s, 0}) == Approx(s));
  // Three collinear corners: 0.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 1, 0}) ==
        Approx(0.0).margin(1e-12));
  // A reflex (arrow-head) corner: negative.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {2, 0, 0}, {0.5, 0.5, 0}, {0, 2, 0}) < 0);
  // A folded (bow-tie) quad: negative.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {3, 0, 0}, {0, 1, 0}, {1, 2, 0}) < 0);
  // A symmetric bow tie has no defined normal: 0, which counts as inverted.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}) == 0.0);
  // A zero-length edge.
  CHECK(quad_scaled_jacobian({0, 0, 0}, {0, 0, 0}, {1, 1, 0}, {0, 1, 0}) == 0.0);
}

TEST_CASE("statistics", "[quality]") {
  const Statistics s = statistics({4, 1, 3, 2});
  CHECK(s.median == Approx(2.5));
  CHECK(s.mean == Approx(2.5));
  CHECK(s.min == 1);
  CHECK(s.max == 4);
  CHECK(s.stddev == Approx(std::sqrt(1.25)));
  CHECK(statistics({5, 1, 3}).median == 3);
}

TEST_CASE("quality of grids and cubes", "[quality]") {
  SECTION("grid") {
    const MeshQuality q = mesh_quality(test::grid(3));
    CHECK(q.vertices == 16);
    CHECK(q.faces == 9);
    CHECK(q.quad_only);
    CHECK(q.extraordinary.interior == 0);
    CHECK(q.extraordinary.boundary == 0);
    CHECK(q.extraordinary.corners == 4);
    CHECK(q.extraordinary.total() == 0);
    CHECK(q.max_valence == 4);
    CHECK(q.scaled_jacobian.min == Approx(1.0));
    CHECK(q.inverted == 0);
    CHECK(q.angle_deg.median == Approx(90.0));
    CHECK(q.angle_deg.stddev == Approx(0.0).margin(1e-9));
    CHECK(q.edge_length.median == Approx(1.0));
    CHECK(q.edge_length.min == Approx(1.0));
    CHECK(q.crushed_faces == 0);
  }
  SECTION("a column crushed into a groove: rectangles all, but crushed") {
    // The grid's columns 0.99, 0.01 and 2 wide: all rectangles (scaled
    // Jacobian 1), the middle one's sides 1% of the median side (1).
    PolyMesh m = test::grid(3);
    for (Vec3& p : m.positions) p.x = p.x == 1.0 ? 0.99 : p.x == 2.0 ? 1.0 : p.x;
    const MeshQuality q = mesh_quality(m);
    CHECK(q.scaled_jacobian.min == Approx(1.0));
    CHECK(q.inverted == 0);
    CHECK(q.edge_length.median == Approx(1.0));
    CHECK(q.edge_length.min == Approx(0.01));
    CHECK(q.edge_length.max == Approx(2.0));
    CHECK(q.crushed_faces == 3);
    // 0.03 wide instead: 3% of the median side, not crushed.
    for (Vec3& p : m.positions)
      if (p.x == 1.0) p.x = 1.02;
    CHECK(mesh_quality(m).crushed_faces == 0);
  }
  SECTION("cube: 8 valence-3 corners") {
    const MeshQuality q = mesh_quality(test::cube());
    CHECK(q.extraordinary.interior == 8);
    CHECK(q.max_valence == 3);
    const MeshQuality s = mesh_quality(catmull_clark_split(test::cube()));
    CHECK(s.extraordinary.interior == 8);  // the split adds only valence-4 vertices
    CHECK(s.scaled_jacobian.median == Approx(1.0));
  }
  SECTION("split tetrahedron: valence-3 vertices everywhere but midpoints") {
    const MeshQuality q = mesh_quality(catmull_clark_split(test::tetrahedron()));
    CHECK(q.extraordinary.interior == 8);
    CHECK(q.inverted == 0);
  }
  SECTION("triangles are counted but have no scaled Jacobian") {
    const MeshQuality q = mesh_quality(test::tetrahedron());
    CHECK_FALSE(q.quad_only);
    CHECK(q.scaled_jacobian.count == 0);
    CHECK(q.angle_deg.median == Approx(60.0));
  }
}
