#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <thread>

#include "mesh_builders.h"
#include "qmap/errors.h"
#include "qmap/raycast/embree_scene.h"

using namespace qmap;

namespace {

void check_vec(const Vec3& got, const Vec3& want, double tol = 1e-12) {
  INFO("got (" << got.x << ", " << got.y << ", " << got.z << "), want (" << want.x << ", " << want.y
               << ", " << want.z << ")");
  CHECK(norm(got - want) <= tol);
}

void check_bary(const std::array<double, 3>& got, const std::array<double, 3>& want) {
  for (int i = 0; i < 3; ++i) CHECK(got[i] == Approx(want[i]).margin(1e-12));
}

// A closed, bumpy sphere-like surface from a latitude/longitude grid: quads
// in the middle, triangle fans at the poles, uneven sizes.
PolyMesh bumpy_sphere(int nu, int nv) {
  PolyMesh m;
  const double pi = std::acos(-1.0);
  m.positions.push_back({0, 0, -1});
  for (int j = 1; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double th = pi * j / nv, ph = 2 * pi * i / nu;
      const double r = 1 + 0.2 * std::sin(3 * ph) * std::sin(2 * th) + 0.05 * std::cos(7 * th);
      m.positions.push_back(
          {r * std::sin(th) * std::cos(ph), r * std::sin(th) * std::sin(ph), -r * std::cos(th)});
    }
  m.positions.push_back({0, 0, 1.1});
  auto id = [nu](int i, int j) { return Index(1 + (j - 1) * nu + (i % nu)); };
  const Index top = Index(m.positions.size() - 1);
  for (int i = 0; i < nu; ++i) m.add_face({0, id(i + 1, 1), id(i, 1)});
  for (int j = 1; j + 1 < nv; ++j)
    for (int i = 0; i < nu; ++i)
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  for (int i = 0; i < nu; ++i) m.add_face({id(i, nv - 1), id(i + 1, nv - 1), top});
  return m;
}

// Brute force over all triangles, ties to the lowest index (the contract).
ClosestHit brute_force(const TriangleBvh& bvh, const Vec3& p) {
  ClosestHit best;
  for (std::size_t t = 0; t < bvh.num_triangles(); ++t) {
    const auto& tri = bvh.triangle(t);
    const TrianglePoint tp = closest_point_on_triangle(
        p, bvh.positions()[tri[0]], bvh.positions()[tri[1]], bvh.positions()[tri[2]]);
    if (tp.sq_distance < best.sq_distance) {
      best.sq_distance = tp.sq_distance;
      best.point = tp.point;
      best.triangle = Index(t);
      best.face = bvh.triangle_face(t);
      best.barycentric = tp.barycentric;
    }
  }
  return best;
}

}  // namespace

TEST_CASE("closest point on a triangle, each Voronoi region", "[distance]") {
  const Vec3 a{0, 0, 0}, b{1, 0, 0}, c{0, 1, 0};
  struct Case {
    const char* region;
    Vec3 p, q;
    double d2;
    std::array<double, 3> bary;
  };
  const Case cases[] = {
      {"vertex a", {-1, -1, 0.5}, {0, 0, 0}, 2.25, {1, 0, 0}},
      {"vertex a, in plane", {-0.5, -0.1, 0}, {0, 0, 0}, 0.26, {1, 0, 0}},
      {"vertex b", {2, -0.5, 1}, {1, 0, 0}, 2.25, {0, 1, 0}},
      {"vertex c", {-0.5, 2, -1}, {0, 1, 0}, 2.25, {0, 0, 1}},
      {"edge ab", {0.5, -1, 2}, {0.5, 0, 0}, 5, {0.5, 0.5, 0}},
      {"edge ab, near b", {0.9, -0.3, 0}, {0.9, 0, 0}, 0.09, {0.1, 0.9, 0}},
      {"edge bc", {1, 1, 3}, {0.5, 0.5, 0}, 9.5, {0, 0.5, 0.5}},
      {"edge bc, off centre", {1.2, 0.4, 0}, {0.9, 0.1, 0}, 0.18, {0, 0.9, 0.1}},
      {"edge ca", {-2, 0.3, 0}, {0, 0.3, 0}, 4, {0.7, 0, 0.3}},
      {"face, below", {0.2, 0.3, -0.7}, {0.2, 0.3, 0}, 0.49, {0.5, 0.2, 0.3}},
      {"face, above", {0.25, 0.25, 2}, {0.25, 0.25, 0}, 4, {0.5, 0.25, 0.25}},
      {"face, on it", {0.1, 0.1, 0}, {0.1, 0.1, 0}, 0, {0.8, 0.1, 0.1}},
      {"on vertex b", {1, 0, 0}, {1, 0, 0}, 0, {0, 1, 0}},
  };
  for (const Case& k : cases) {
    INFO(k.region);
    const TrianglePoint tp = closest_point_on_triangle(k.p, a, b, c);
    check_vec(tp.point, k.q);
    CHECK(tp.sq_distance == Approx(k.d2).margin(1e-12));
    check_bary(tp.barycentric, k.bary);
    // The answer does not depend on which corner comes first.
    const TrianglePoint rot = closest_point_on_triangle(k.p, b, c, a);
    check_vec(rot.point, k.q);
    CHECK(rot.sq_distance == Approx(k.d2).margin(1e-12));
  }
}

TEST_CASE("closest point on a tilted triangle matches the plane projection", "[distance]") {
  const Vec3 a{1, 2, 3}, b{4, 2.5, 2}, c{2, 5, 4};
  const Vec3 n = normalized(cross(b - a, c - a));
  const Vec3 inside = a * 0.2 + b * 0.3 + c * 0.5;
  const TrianglePoint tp = closest_point_on_triangle(inside + n * 0.75, a, b, c);
  check_vec(tp.point, inside, 1e-12);
  CHECK(tp.sq_distance == Approx(0.5625).epsilon(1e-12));
  check_bary(tp.barycentric, {0.2, 0.3, 0.5});
}

TEST_CASE("closest point on degenerate triangles", "[distance]") {
  SECTION("collinear corners: the longest edge") {
    const TrianglePoint tp =
        closest_point_on_triangle({1.5, 1, 0}, {0, 0, 0}, {1, 0, 0}, {2, 0, 0});
    check_vec(tp.point, {1.5, 0, 0});
    CHECK(tp.sq_distance == Approx(1.0));
    const Vec3 back = Vec3{0, 0, 0} * tp.barycentric[0] + Vec3{1, 0, 0} * tp.barycentric[1] +
                      Vec3{2, 0, 0} * tp.barycentric[2];
    check_vec(back, tp.point);
  }
  SECTION("collinear, beyond the far end") {
    const TrianglePoint tp = closest_point_on_triangle({3, 0, 1}, {0, 0, 0}, {2, 0, 0}, {1, 0, 0});
    check_vec(tp.point, {2, 0, 0});
    CHECK(tp.sq_distance == Approx(2.0));
  }
  SECTION("two equal corners") {
    const TrianglePoint tp =
        closest_point_on_triangle({0.5, 2, 0}, {0, 0, 0}, {1, 0, 0}, {1, 0, 0});
    check_vec(tp.point, {0.5, 0, 0});
    CHECK(tp.sq_distance == Approx(4.0));
  }
  SECTION("all corners equal") {
    const TrianglePoint tp = closest_point_on_triangle({1, 2, 2}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0});
    check_vec(tp.point, {0, 0, 0});
    CHECK(tp.sq_distance == Approx(9.0));
    CHECK(tp.barycentric[0] + tp.barycentric[1] + tp.barycentric[2] == Approx(1.0));
  }
  SECTION("nearly collinear sliver") {
    const TrianglePoint tp =
        closest_point_on_triangle({0.5, 1, 0}, {0, 0, 0}, {1, 0, 0}, {0.5, 1e-15, 0});
    CHECK(tp.sq_distance == Approx(1.0).epsilon(1e-9));
  }
}

TEST_CASE("fan triangulation keeps the face and fan index", "[distance]") {
  PolyMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {-0.5, 0.5, 0}, {2, 0, 0}};
  m.add_face({0, 1, 2, 3, 4});  // pentagon: 3 triangles
  m.add_face({1, 5, 2});
  const FanTriangulation ft = fan_triangulate(m);
  REQUIRE(ft.size() == 4);
  CHECK(ft.triangles[0] == std::array<Index, 3>{0, 1, 2});
  CHECK(ft.triangles[1] == std::array<Index, 3>{0, 2, 3});
  CHECK(ft.triangles[2] == std::array<Index, 3>{0, 3, 4});
  CHECK(ft.triangles[3] == std::array<Index, 3>{1, 5, 2});
  CHECK(ft.face == std::vector<Index>{0, 0, 0, 1});
  CHECK(ft.fan == std::vector<Index>{0, 1, 2, 0});

  PolyMesh bad = m;
  bad.corner_vertex[2] = 17;
  CHECK_THROWS_AS(fan_triangulate(bad), InvalidMeshError);
}

TEST_CASE("closest point on a cube", "[distance]") {
  const PolyMesh cube = test::cube();
  const TriangleBvh bvh(cube);
  REQUIRE(bvh.num_triangles() == 12);
  // Quads split along diagonal 0-2: face f has triangles 2f and 2f+1.
  CHECK(bvh.triangle(10) == std::array<Index, 3>{1, 3, 7});
  CHECK(bvh.triangle(11) == std::array<Index, 3>{1, 7, 5});
  CHECK(bvh.triangle_face(11) == 5);
  CHECK(bvh.triangle_fan_index(11) == 1);

  SECTION("outside a face") {
    const ClosestHit h = bvh.closest_point({2, 0.1, -0.2});
    REQUIRE(h.found());
    check_vec(h.point, {0.5, 0.1, -0.2});
    CHECK(h.sq_distance == Approx(2.25));
    CHECK(h.face == 5);  // x = +h
  }
  SECTION("outside a corner") {
    const ClosestHit h = bvh.closest_point({1, 1, 1});
    REQUIRE(h.found());
    check_vec(h.point, {0.5, 0.5, 0.5});
    CHECK(h.sq_distance == Approx(0.75));
  }
  SECTION("outside an edge") {
    const ClosestHit h = bvh.closest_point({1, -1, 0.25});
    REQUIRE(h.found());
    check_vec(h.point, {0.5, -0.5, 0.25});
    CHECK(h.sq_distance == Approx(0.5));
  }
  SECTION("inside") {
    const ClosestHit h = bvh.closest_point({0.1, 0.05, -0.3});
    REQUIRE(h.found());
    check_vec(h.point, {0.1, 0.05, -0.5});
    CHECK(h.sq_distance == Approx(0.04));
    CHECK(h.face == 0);  // z = -h
  }
  SECTION("barycentrics reproduce the point") {
    const ClosestHit h = bvh.closest_point({0.3, 2, 0.1});
    REQUIRE(h.found());
    const auto& tri = bvh.triangle(h.triangle);
    const Vec3 back = cube.positions[tri[0]] * h.barycentric[0] +
                      cube.positions[tri[1]] * h.barycentric[1] +
                      cube.positions[tri[2]] * h.barycentric[2];
    check_vec(back, h.point);
    CHECK(h.face == 3);  // y = +h
  }
  SECTION("max_dist limits the search") {
    CHECK_FALSE(bvh.closest_point({2, 0, 0}, 1.0).found());
    CHECK(bvh.closest_point({2, 0, 0}, 1.5).found());  // inclusive
    CHECK(bvh.closest_point({2, 0, 0}, 2.0).found());
  }
  SECTION("non-finite query point") {
    CHECK_FALSE(bvh.closest_point({NAN, 0, 0}).found());
  }
}

TEST_CASE("closest point agrees with brute force", "[distance]") {
  const PolyMesh m = bumpy_sphere(40, 25);
  const TriangleBvh bvh(m);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.6, 1.6);
  std::vector<Vec3> queries;
  for (int i = 0; i < 3000; ++i) queries.push_back({u(rng), u(rng), u(rng)});
  for (int i = 0; i < 200; ++i) queries.push_back(m.positions[i * 7 % m.positions.size()]);
  for (const Vec3& p : queries) {
    const ClosestHit h = bvh.closest_point(p);
    const ClosestHit want = brute_force(bvh, p);
    REQUIRE(h.found());
    CHECK(h.sq_distance == want.sq_distance);
    CHECK(h.triangle == want.triangle);
    // A bound just above the answer gives the same answer.
    const ClosestHit bounded = bvh.closest_point(p, std::sqrt(want.sq_distance) * 1.001 + 1e-12);
    CHECK(bounded.triangle == want.triangle);
  }
}

TEST_CASE("concurrent closest point queries", "[distance]") {
  const PolyMesh m = bumpy_sphere(60, 40);
  const TriangleBvh bvh(m);
  std::vector<Vec3> queries;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-2, 2);
  for (int i = 0; i < 20000; ++i) queries.push_back({u(rng), u(rng), u(rng)});
  std::vector<ClosestHit> serial(queries.size()), parallel(queries.size());
  for (std::size_t i = 0; i < queries.size(); ++i) serial[i] = bvh.closest_point(queries[i]);
  {
    std::vector<std::thread> pool;
    for (int t = 0; t < 4; ++t)
      pool.emplace_back([&, t] {
        for (std::size_t i = t; i < queries.size(); i += 4)
          parallel[i] = bvh.closest_point(queries[i]);
      });
    for (auto& th : pool) th.join();
  }
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < queries.size(); ++i)
    if (serial[i].sq_distance != parallel[i].sq_distance ||
        serial[i].triangle != parallel[i].triangle)
      ++mismatches;
  CHECK(mismatches == 0);
}

TEST_CASE("ray intersection on a cube", "[distance]") {
  const PolyMesh cube = test::cube();
  const TriangleBvh bvh(cube);
  SECTION("hit the near face") {
    const auto h = bvh.intersect({0.1, 0.2, -5}, {0, 0, 1});
    REQUIRE(h);
    CHECK(h->t == Approx(4.5).epsilon(1e-12));
    check_vec(h->point, {0.1, 0.2, -0.5});
    CHECK(h->face == 0);
    CHECK(std::abs(h->normal.z) == Approx(1.0));
    const auto& tri = bvh.triangle(h->triangle);
    const Vec3 back = cube.positions[tri[0]] * h->barycentric[0] +
                      cube.positions[tri[1]] * h->barycentric[1] +
                      cube.positions[tri[2]] * h->barycentric[2];
    check_vec(back, h->point);
  }
  SECTION("unnormalised direction: t in its units") {
    const auto h = bvh.intersect({-3, 0.1, 0.1}, {2, 0, 0});
    REQUIRE(h);
    CHECK(h->t == Approx(1.25).epsilon(1e-12));
    CHECK(h->face == 4);  // x = -h
  }
  SECTION("miss beside the cube") {
    CHECK_FALSE(bvh.intersect({2, 2, -5}, {0, 0, 1}));
    CHECK_FALSE(bvh.intersect({0, 0, -5}, {0, 0, -1}));  // pointing away
  }
  SECTION("tfar before the surface") {
    CHECK_FALSE(bvh.intersect({0, 0, -5}, {0, 0, 1}, 0, 4.0));
  }
  SECTION("tnear past the near face gives the far face") {
    const auto h = bvh.intersect({0, 0.1, -5}, {0, 0, 1}, 5.0);
    REQUIRE(h);
    CHECK(h->t == Approx(5.5).epsilon(1e-12));
    CHECK(h->face == 1);  // z = +h
  }
  SECTION("from inside") {
    const auto h = bvh.intersect({0, 0, 0}, {0, 1, 0});
    REQUIRE(h);
    CHECK(h->t == Approx(0.5));
    CHECK(h->face == 3);
  }
  SECTION("zero direction") {
    CHECK_FALSE(bvh.intersect({0, 0, -5}, {0, 0, 0}));
  }
}

TEST_CASE("TriangleBvh from raw triangles", "[distance]") {
  std::vector<Vec3> pos = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const TriangleBvh bvh(pos, {{0, 1, 2}, {0, 3, 1}});
  REQUIRE(bvh.num_triangles() == 2);
  const ClosestHit h = bvh.closest_point({0.25, 3, 0.25});
  REQUIRE(h.found());
  CHECK(h.triangle == 0);
  CHECK(h.face == 0);
  check_vec(h.point, {0, 1, 0});  // corner c of triangle 0 (d^2 4.125 < 9)
  const auto r = bvh.intersect({0.2, -1, 0.2}, {0, 1, 0});
  REQUIRE(r);
  CHECK(r->triangle == 1);
  CHECK(r->t == Approx(1.0));

  CHECK_THROWS_AS(TriangleBvh(pos, {{0, 1, 9}}), InvalidMeshError);
  pos[3].x = NAN;
  try {
    TriangleBvh broken(pos, {{0, 3, 1}});
    FAIL("no exception for a NaN position");
  } catch (const InvalidMeshError& e) {
    CHECK(e.code() == "invalid_position");
  }
  const TriangleBvh empty(std::vector<Vec3>{}, {});
  CHECK_FALSE(empty.closest_point({0, 0, 0}).found());
  CHECK_FALSE(empty.intersect({0, 0, 0}, {1, 0, 0}));
}

TEST_CASE("far from the origin: closest points and rays as at the origin", "[distance]") {
  // A millimetre-sized bumpy sphere a kilometre out (a scan in site
  // coordinates): float coordinates there are 6e-5 apart, a tenth of the
  // model's triangles. Embree gets the points less the centre of the box,
  // so its culling stays tight and its rays hit the right triangle.
  PolyMesh far = bumpy_sphere(40, 25);
  const Vec3 offset{1000, -2000, 500};
  for (Vec3& p : far.positions) p = p * 1e-3 + offset;
  const TriangleBvh bvh(far);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.6e-3, 1.6e-3);
  for (int i = 0; i < 500; ++i) {
    const Vec3 p = offset + Vec3{u(rng), u(rng), u(rng)};
    const ClosestHit h = bvh.closest_point(p);
    const ClosestHit want = brute_force(bvh, p);
    REQUIRE(h.found());
    CHECK(h.sq_distance == want.sq_distance);
    CHECK(h.triangle == want.triangle);
  }
  // Rays from outside toward the centre cross the surface once on the way
  // in: the hit is the nearest crossing, within rounding of the double
  // refinement.
  std::size_t wrong = 0;
  for (int i = 0; i < 500; ++i) {
    const Vec3 from = offset + normalized(Vec3{u(rng), u(rng), u(rng)}) * 5e-3;
    const Vec3 dir = offset - from;
    const auto h = bvh.intersect(from, dir);
    REQUIRE(h);
    double best = HUGE_VAL;
    for (std::size_t t = 0; t < bvh.num_triangles(); ++t) {
      const auto& tri = bvh.triangle(Index(t));
      const Vec3 &a = far.positions[tri[0]], &b = far.positions[tri[1]], &c = far.positions[tri[2]];
      // Moeller-Trumbore in double.
      const Vec3 e1 = b - a, e2 = c - a, pv = cross(dir, e2);
      const double det = dot(e1, pv);
      if (std::fabs(det) < 1e-300) continue;
      const Vec3 tv = from - a;
      const double bu = dot(tv, pv) / det;
      const Vec3 qv = cross(tv, e1);
      const double bv = dot(dir, qv) / det, t_hit = dot(e2, qv) / det;
      if (bu >= 0 && bv >= 0 && bu + bv <= 1 && t_hit >= 0) best = std::min(best, t_hit);
    }
    REQUIRE(best < HUGE_VAL);
    wrong += std::fabs(h->t - best) > 1e-9;
  }
  CHECK(wrong == 0);
}
