#include <atomic>
#include <catch2/catch.hpp>
#include <cmath>

#include "mesh_builders.h"
#include "qmap/errors.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/surface_distance.h"

using namespace qmap;

namespace {

// Distance from p to face f of `mesh` (over its fan triangles).
double distance_to_face(const PolyMesh& mesh, std::size_t f, const Vec3& p) {
  const Index* v = mesh.face_vertices(f);
  double best = HUGE_VAL;
  for (Index k = 0; k + 2 < mesh.face_size(f); ++k) {
    const TrianglePoint tp = closest_point_on_triangle(
        p, mesh.positions[v[0]], mesh.positions[v[k + 1]], mesh.positions[v[k + 2]]);
    best = std::min(best, tp.sq_distance);
  }
  return std::sqrt(best);
}

PolyMesh translated(PolyMesh m, const Vec3& d) {
  for (Vec3& p : m.positions) p += d;
  return m;
}

void check_same(const SurfaceDistance& x, const SurfaceDistance& y) {
  CHECK(x.hausdorff == y.hausdorff);
  CHECK(x.a_to_b_max == y.a_to_b_max);
  CHECK(x.b_to_a_max == y.b_to_a_max);
  CHECK(x.mean_a_to_b == y.mean_a_to_b);
  CHECK(x.mean_b_to_a == y.mean_b_to_a);
  CHECK(x.mean == y.mean);
  CHECK(x.rms == y.rms);
  CHECK(x.samples_a == y.samples_a);
  CHECK(x.samples_b == y.samples_b);
  CHECK(x.a_to_b_witness.sample == y.a_to_b_witness.sample);
  CHECK(x.b_to_a_witness.sample == y.b_to_a_witness.sample);
  CHECK(x.b_to_a_witness.closest == y.b_to_a_witness.closest);
}

}  // namespace

TEST_CASE("sample_surface: counts, points on their faces, vertices flagged", "[distance]") {
  const PolyMesh cube = test::cube();
  const SurfaceSamples s = sample_surface(cube, 1000, 42);
  REQUIRE(s.num_area_samples == 1000);
  REQUIRE(s.num_vertex_samples() == 8);
  REQUIRE(s.size() == 1008);
  REQUIRE(s.faces.size() == s.size());
  CHECK(s.area == Approx(6.0));
  for (std::size_t i = 0; i < s.size(); ++i) {
    REQUIRE(s.faces[i] < cube.num_faces());
    CHECK(distance_to_face(cube, s.faces[i], s.points[i]) < 1e-12);
  }
  for (std::size_t v = 0; v < 8; ++v) {
    CHECK(s.is_vertex_sample(1000 + v));
    CHECK(s.points[1000 + v] == cube.positions[v]);
  }
  CHECK_FALSE(s.is_vertex_sample(999));

  SECTION("deterministic for a seed") {
    const SurfaceSamples again = sample_surface(cube, 1000, 42);
    CHECK(again.points == s.points);
    CHECK(again.faces == s.faces);
    const SurfaceSamples other = sample_surface(cube, 1000, 43);
    CHECK(other.points != s.points);
  }
  SECTION("unused vertices are not samples") {
    PolyMesh m = cube;
    m.positions.push_back({5, 5, 5});
    CHECK(sample_surface(m, 10, 1).num_vertex_samples() == 8);
  }
  SECTION("no faces") {
    PolyMesh empty;
    empty.positions = {{0, 0, 0}};
    try {
      sample_surface(empty, 10, 1);
      FAIL("no exception");
    } catch (const InvalidMeshError& e) {
      CHECK(e.code() == "no_faces");
    }
  }
}

TEST_CASE("sample_surface is area-uniform", "[distance]") {
  // A unit square and a 1 x 3 rectangle: a quarter and three quarters of the area.
  PolyMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                 {2, 0, 0}, {3, 0, 0}, {3, 3, 0}, {2, 3, 0}};
  m.add_face({0, 1, 2, 3});
  m.add_face({4, 5, 6, 7});
  const std::size_t n = 100000;
  const SurfaceSamples s = sample_surface(m, n, 9);
  std::size_t on_square = 0, lower_left = 0;
  Vec3 mean_square;
  for (std::size_t i = 0; i < n; ++i)
    if (s.faces[i] == 0) {
      ++on_square;
      mean_square += s.points[i];
      if (s.points[i].x < 0.5 && s.points[i].y < 0.5) ++lower_left;
    }
  // Stratified: the count per triangle is within one of its expectation.
  CHECK(std::abs(double(on_square) - n / 4.0) <= 2.0);
  mean_square = mean_square / double(on_square);
  CHECK(mean_square.x == Approx(0.5).margin(5e-3));
  CHECK(mean_square.y == Approx(0.5).margin(5e-3));
  CHECK(double(lower_left) / double(on_square) == Approx(0.25).margin(0.01));
}

TEST_CASE("cube against the cube scaled by 1.1", "[distance]") {
  const PolyMesh small = test::cube(1.0);
  const PolyMesh big = test::cube(1.1);
  const SurfaceDistance d = surface_distance(small, big);

  CHECK(d.samples_a == 200000);  // the default minimum
  CHECK(d.samples_b == 200000);
  CHECK(d.vertex_samples_a == 8);
  CHECK(d.vertex_samples_b == 8);
  // Exact two-sided Hausdorff: a corner of the big cube to the small cube. The
  // vertex samples make the sampled value exact.
  const double corner = std::sqrt(3.0) * 0.05;
  CHECK(std::abs(d.hausdorff - corner) < 1e-9);
  CHECK(std::abs(d.b_to_a_max - corner) < 1e-9);
  // Every point of the small cube is 0.05 from the big one.
  CHECK(std::abs(d.a_to_b_max - 0.05) < 1e-9);
  CHECK(std::abs(d.mean_a_to_b - 0.05) < 1e-9);
  // From the big cube: 0.05 over the middle of each face, more near the
  // edges; by integration (0.05 + 0.2 * 0.05 * 1.147794 + 0.01 * 0.05 *
  // 1.280789) / 1.21 = 0.0513375.
  CHECK(d.mean_b_to_a == Approx(0.0513375).margin(2e-4));
  CHECK(d.mean == Approx(0.05).epsilon(0.03));
  CHECK(d.mean == Approx(0.0506687).margin(1e-4));
  CHECK(d.rms_a_to_b == Approx(0.05).margin(1e-9));
  CHECK(d.rms >= d.mean);

  // The worst sample is a corner of the big cube, its closest point a corner of the small one.
  const DistanceWitness& w = d.b_to_a_witness;
  CHECK(w.vertex_sample);
  CHECK(std::abs(std::abs(w.sample.x) - 0.55) < 1e-12);
  CHECK(std::abs(std::abs(w.sample.y) - 0.55) < 1e-12);
  CHECK(std::abs(std::abs(w.sample.z) - 0.55) < 1e-12);
  CHECK(norm(w.closest - w.sample * (0.5 / 0.55)) < 1e-12);
  CHECK(w.closest_face < small.num_faces());

  // Swapping the arguments swaps the sides.
  SurfaceDistanceOptions opt;
  opt.samples_per_surface = 20000;
  const SurfaceDistance s = surface_distance(big, small, opt);
  CHECK(std::abs(s.a_to_b_max - corner) < 1e-9);
  CHECK(std::abs(s.b_to_a_max - 0.05) < 1e-9);
  CHECK(s.samples_a == 20000);
}

TEST_CASE("translated cube: Hausdorff is the translation", "[distance]") {
  SurfaceDistanceOptions opt;
  opt.samples_per_surface = 20000;
  const SurfaceDistance d =
      surface_distance(test::cube(), translated(test::cube(), {0.3, 0, 0}), opt);
  CHECK(std::abs(d.hausdorff - 0.3) < 1e-9);
  CHECK(std::abs(d.a_to_b_max - 0.3) < 1e-9);
  CHECK(std::abs(d.b_to_a_max - 0.3) < 1e-9);
}

TEST_CASE("identical surfaces are at distance 0", "[distance]") {
  SurfaceDistanceOptions opt;
  opt.samples_per_surface = 20000;
  SECTION("the same mesh") {
    const SurfaceDistance d = surface_distance(test::cube(), test::cube(), opt);
    CHECK(d.hausdorff < 1e-12);
    CHECK(d.mean < 1e-12);
  }
  SECTION("a mesh and its quad split (same surface, other triangles)") {
    const PolyMesh tet = test::tetrahedron();
    const SurfaceDistance d = surface_distance(tet, catmull_clark_split(tet), opt);
    CHECK(d.hausdorff < 1e-12);
    CHECK(d.mean < 1e-12);
    CHECK(d.vertex_samples_b == 4 + 6 + 4);
  }
}

TEST_CASE("surface distance is deterministic whatever the thread count", "[distance]") {
  const PolyMesh a = catmull_clark_split(test::tetrahedron());
  PolyMesh b = test::cube(1.3);
  for (Vec3& p : b.positions) p = {p.x + 0.1 * p.y, p.y, p.z - 0.05 * p.x};  // shear
  SurfaceDistanceOptions opt;
  opt.samples_per_surface = 30000;
  opt.threads = 1;
  const SurfaceDistance one = surface_distance(a, b, opt);
  opt.threads = 2;
  const SurfaceDistance two = surface_distance(a, b, opt);
  opt.threads = 5;
  const SurfaceDistance five = surface_distance(a, b, opt);
  check_same(one, two);
  check_same(one, five);
  CHECK(one.hausdorff > 0.1);

  // The same samples as sample_surface (generated chunk by chunk inside),
  // the same exact distances as single point queries.
  const SurfaceSamples s = sample_surface(a, 30000, opt.seed);
  const TriangleBvh bvh_b(b);
  double sum = 0, max = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double dist = bvh_b.closest_point(s.points[i]).distance();
    if (!s.is_vertex_sample(i)) sum += dist;
    max = std::max(max, dist);
  }
  CHECK(one.mean_a_to_b == Approx(sum / 30000).epsilon(1e-12));
  CHECK(one.a_to_b_max == max);
  CHECK(bvh_b.closest_point(one.a_to_b_witness.sample).distance() == max);

  opt.seed = 12345;
  const SurfaceDistance other_seed = surface_distance(a, b, opt);
  CHECK(other_seed.mean != one.mean);
  CHECK(other_seed.mean == Approx(one.mean).epsilon(0.01));
}

TEST_CASE("surface distance: errors and cancellation", "[distance]") {
  const PolyMesh cube = test::cube();
  SECTION("cancel flag already set") {
    std::atomic<bool> cancel{true};
    CHECK_THROWS_AS(surface_distance(cube, cube, {}, &cancel), CancelledError);
  }
  SECTION("cancel flag clear") {
    std::atomic<bool> cancel{false};
    SurfaceDistanceOptions opt;
    opt.samples_per_surface = 5000;
    CHECK_NOTHROW(surface_distance(cube, cube, opt, &cancel));
  }
  SECTION("empty meshes") {
    PolyMesh empty;
    for (int side = 0; side < 2; ++side) {
      try {
        if (side == 0)
          surface_distance(empty, cube);
        else
          surface_distance(cube, empty);
        FAIL("no exception");
      } catch (const InvalidMeshError& e) {
        CHECK(e.code() == "no_faces");
      }
    }
  }
  SECTION("too many samples") {
    SurfaceDistanceOptions opt;
    opt.samples_per_surface = 60'000'000;
    CHECK_THROWS_AS(surface_distance(cube, cube, opt), OptionError);
  }
}
