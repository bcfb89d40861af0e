#include <algorithm>
#include <array>
#include <atomic>
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <utility>

#include "mesh_builders.h"
#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/simplify.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {

PolyMesh load_split(const std::string& name) {
  PolyMesh m = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/" + name).mesh;
  repair_mesh(m);
  return catmull_clark_split(m);
}

// The coarsest domain, without keyframes (the tests that only look at it).
SimplifyResult coarsest(const PolyMesh& m) {
  SimplifyOptions o;
  o.keep_keyframes = false;
  return simplify_to_base_domain(m, o);
}

// No degenerate quad: the four triangles from the centroid to each edge (the
// paper's virtual split) have positive area and turn the quad's way.
std::size_t degenerate_quads(const PolyMesh& m) {
  std::size_t bad = 0;
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* v = m.face_vertices(f);
    Vec3 p[4];
    for (int i = 0; i < 4; ++i) p[i] = m.positions[v[i]];
    const Vec3 c = (p[0] + p[1] + p[2] + p[3]) * 0.25;
    const Vec3 own = cross((p[1] - p[0]) + (p[2] - p[3]), (p[2] - p[1]) + (p[3] - p[0]));
    bool ok = true;
    for (int i = 0; i < 4; ++i) ok = ok && dot(cross(p[i] - c, p[(i + 1) % 4] - c), own) > 0;
    bad += ok ? 0 : 1;
  }
  return bad;
}

// The guarantees of the simplification stage (simplify.h), checked on a
// result. `convex`: also no reflex corner (every scaled Jacobian positive),
// which holds until the last, shape-only phase (see simplify.h).
void check_guarantees(const PolyMesh& input, const PolyMesh& base, bool convex = false) {
  const TopologyReport a = analyze_topology(input), b = analyze_topology(base);
  CHECK(base.is_quad_only());
  CHECK(b.manifold());
  CHECK(b.consistently_oriented());
  CHECK(b.genus == a.genus);
  CHECK(b.boundary_loops == a.boundary_loops);
  CHECK(b.components == a.components);
  CHECK(b.isolated_vertices == 0);
  CHECK(degenerate_quads(base) == 0);
  if (convex) CHECK(mesh_quality(base).inverted == 0);
  // Every vertex lies on the input surface.
  const TriangleBvh surface(input);
  const double diag = bounding_box(input).diagonal();
  double worst = 0;
  for (const Vec3& p : base.positions) worst = std::max(worst, surface.closest_point(p).distance());
  CHECK(worst <= 1e-9 * diag);
}

// The remesh's settings for the simplification at a deviation stop
// (remesh.cpp), without the valence collapses.
SimplifyOptions remesh_settings(double max_distance) {
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.track_points = true;
  o.track_centroids = false;
  o.max_distance = max_distance;
  o.fine_level_rotations = true;
  o.corners_only_at_boundary_corners = true;
  return o;
}

// Every vertex of M tracked onto a face of the base domain.
void check_every_vertex_mapped(const PolyMesh& m, const SimplifyResult& r) {
  std::size_t mapped = 0;
  for (const auto& p : r.point_map) mapped += p.face < r.base.num_faces();
  CHECK(mapped == m.num_vertices());
}

}  // namespace

TEST_CASE("simplify: a cube's split goes back to a cube", "[simplify]") {
  const PolyMesh m = catmull_clark_split(catmull_clark_split(test::cube()));
  const SimplifyResult r = simplify_to_base_domain(m);
  check_guarantees(m, r.base);
  CHECK(r.base_quads == 6);
  CHECK(r.extraordinary == 8);
  CHECK(r.input_quads == 96);
  REQUIRE(r.keyframes.size() >= 2);
  CHECK(r.keyframes.front().num_faces() == 96);
  CHECK(r.keyframes.back().num_faces() == 6);
}

TEST_CASE("simplify: closed models keep their topology at the coarsest domain", "[simplify]") {
  for (const char* name : {"decimated-knight.off", "spot.obj", "3holes.off"}) {
    INFO(name);
    const PolyMesh m = load_split(name);
    const SimplifyResult r = simplify_to_base_domain(m);
    check_guarantees(m, r.base);
    CHECK(r.base_quads < m.num_faces() / 20);
    CHECK(r.base_quads == r.base.num_faces());
    CHECK(r.extraordinary == mesh_quality(r.base).extraordinary.total());
  }
}

TEST_CASE("simplify: genus-0 closed models reach a cube-like domain of 6 to 12 quads",
          "[simplify]") {
  // Thin limbs included (the knight's arms, the horse's and the cow's legs):
  // the last phase judges quads by their own shape, not the surface normals.
  for (const char* name :
       {"spot.obj", "decimated-knight.off", "horse_quad.obj", "cow.obj", "fandisk.obj"}) {
    INFO(name);
    const PolyMesh m = load_split(name);
    const SimplifyResult r = coarsest(m);
    check_guarantees(m, r.base);
    CHECK(r.base_quads >= 6);
    CHECK(r.base_quads <= 12);
  }
}

TEST_CASE("simplify: a deviation stop never enters the shape-only phase", "[simplify]") {
  // The remesh's default: with max_distance set and never exceeded (here 1,
  // the whole diagonal) the simplification ends where the convex phases
  // end, every base quad convex, instead of coarsening on into reflex ones.
  // The horse's plain coarsest domain has quads with a reflex corner.
  const PolyMesh m = load_split("horse_quad.obj");
  SimplifyOptions plain;
  plain.keep_keyframes = false;
  CHECK(mesh_quality(simplify_to_base_domain(m, plain).base).inverted > 0);
  SimplifyOptions o = plain;
  o.track_points = true;
  o.max_distance = 1.0;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  check_guarantees(m, r.base, true);
  CHECK(r.stop_reason == "coarsest domain the operators allow");
}

TEST_CASE("simplify: a UV sphere's poles of valence 128 go down to a cube", "[simplify]") {
  const PolyMesh sphere = test::uv_sphere(128, 64);
  const PolyMesh m = catmull_clark_split(sphere);
  SimplifyOptions o;
  o.keep_keyframes = false;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  check_guarantees(m, r.base, true);
  CHECK(r.base_quads == 6);
  CHECK(mesh_quality(r.base).max_valence <= 4);
}

TEST_CASE("simplify: open and multi-component meshes keep boundaries", "[simplify]") {
  const PolyMesh m = load_split("suzanne.obj");
  const SimplifyResult r = simplify_to_base_domain(m);
  check_guarantees(m, r.base);
}

TEST_CASE("simplify: stopping rules", "[simplify]") {
  const PolyMesh m = load_split("decimated-knight.off");
  SECTION("base quads") {
    SimplifyOptions o;
    o.base_quads = 500;
    const SimplifyResult r = simplify_to_base_domain(m, o);
    CHECK(r.target_reached);
    CHECK(r.base_quads <= 500);
    CHECK(r.base_quads >= 495);  // stops as soon as the target is met
    check_guarantees(m, r.base, true);
  }
  SECTION("extraordinary vertices") {
    SimplifyOptions o;
    o.max_extraordinary = 200;
    const SimplifyResult r = simplify_to_base_domain(m, o);
    CHECK(r.target_reached);
    CHECK(r.extraordinary <= 200);
  }
  SECTION("an unreachable target stops at the coarsest domain, not an error") {
    SimplifyOptions o;
    o.base_quads = 1;
    const SimplifyResult r = simplify_to_base_domain(m, o);
    CHECK_FALSE(r.target_reached);
    CHECK(r.base_quads > 1);
    CHECK_THAT(r.stop_reason, Catch::Contains("before the target"));
  }
}

TEST_CASE("simplify: bad input and options", "[simplify]") {
  CHECK_THROWS_AS(simplify_to_base_domain(test::tetrahedron()), InvalidMeshError);
  SimplifyOptions o;
  o.max_extraordinary = -5;
  CHECK_THROWS_AS(simplify_to_base_domain(test::cube(), o), OptionError);
  o = {};
  o.keyframe_distance = -1;
  CHECK_THROWS_AS(simplify_to_base_domain(test::cube(), o), OptionError);
  std::atomic<bool> cancel{true};
  const PolyMesh m = catmull_clark_split(catmull_clark_split(catmull_clark_split(test::cube())));
  CHECK_THROWS_AS(simplify_to_base_domain(m, {}, {}, &cancel), CancelledError);
}

TEST_CASE("simplify: results are deterministic", "[simplify]") {
  const PolyMesh m = load_split("decimated-knight.off");
  const SimplifyResult a = simplify_to_base_domain(m), b = simplify_to_base_domain(m);
  CHECK(a.base.corner_vertex == b.base.corner_vertex);
  CHECK(a.base.positions == b.base.positions);
}

namespace {
const char* const kShippedModels[] = {"stanford-bunny.obj", "fertility.off",
                                      "3holes.off",         "fandisk.obj",
                                      "camelhead.off",      "cow.obj",
                                      "spot.obj",           "horse_quad.obj",
                                      "suzanne.obj",        "decimated-knight.off"};
}  // namespace

TEST_CASE("simplify: every shipped model keeps every guarantee", "[simplify][slow]") {
  for (const char* name : kShippedModels) {
    INFO(name);
    const PolyMesh m = load_split(name);
    const SimplifyResult r = coarsest(m);
    check_guarantees(m, r.base);
    CHECK(r.base_quads < m.num_faces() / 20);
  }
}

TEST_CASE("simplify: every keyframe of every shipped model keeps the guarantees",
          "[simplify][slow]") {
  // The intermediate domains (K^M .. K^0) as committed, split-phase merges
  // included (the Bunny and camelhead take it).
  for (const char* name : kShippedModels) {
    INFO(name);
    const PolyMesh m = load_split(name);
    const SimplifyResult r = simplify_to_base_domain(m);
    REQUIRE(r.keyframes.size() >= 2);
    CHECK(r.keyframes.front().corner_vertex == m.corner_vertex);
    CHECK(r.keyframes.back().corner_vertex == r.base.corner_vertex);
    for (std::size_t k = 1; k < r.keyframes.size(); ++k) {
      INFO("keyframe " << k);
      check_guarantees(m, r.keyframes[k]);
      CHECK(r.keyframes[k].num_faces() <= r.keyframes[k - 1].num_faces());
    }
  }
}

namespace {
// Feature edges of a quad mesh by the dihedral angle between quad normals.
std::vector<std::array<Index, 2>> dihedral_features(const PolyMesh& m, double degrees) {
  std::map<std::pair<Index, Index>, std::vector<Vec3>> normals;
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* v = m.face_vertices(f);
    const Vec3 n = normalized(
        cross(m.positions[v[2]] - m.positions[v[0]], m.positions[v[3]] - m.positions[v[1]]));
    for (int i = 0; i < 4; ++i)
      normals[{std::min(v[i], v[(i + 1) % 4]), std::max(v[i], v[(i + 1) % 4])}].push_back(n);
  }
  std::vector<std::array<Index, 2>> out;
  const double c = std::cos(degrees * 3.14159265358979 / 180.0);
  for (const auto& [e, ns] : normals)
    if (ns.size() == 2 && dot(ns[0], ns[1]) < c) out.push_back({e.first, e.second});
  return out;
}
}  // namespace

TEST_CASE("simplify: feature curves stay base-domain edges", "[simplify]") {
  // A cube split three times: its 12 sharp edges are the feature curves.
  const PolyMesh m = catmull_clark_split(catmull_clark_split(catmull_clark_split(test::cube())));
  SimplifyOptions o;
  o.feature_angle = 40;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  check_guarantees(m, r.base);
  const auto input_features = dihedral_features(m, 40);
  CHECK(r.feature_edges == input_features.size());
  CHECK(input_features.size() == 12 * 8);
  // The tracked feature edges of the base domain join vertices on the cube's
  // edges (feature vertices never move), and all 8 corners are among them.
  REQUIRE(!r.base_feature_edges.empty());
  std::set<Index> corners;
  for (const auto& e : r.base_feature_edges)
    for (Index v : e) {
      const Vec3 p = r.base.positions[v];
      int on_face_planes = 0;
      for (int k = 0; k < 3; ++k) on_face_planes += std::abs(std::abs(p[k]) - 0.5) < 1e-12;
      CHECK(on_face_planes >= 2);
      if (on_face_planes == 3) corners.insert(v);
    }
  CHECK(corners.size() == 8);
  // Without features the same input goes down to a cube as well, but its
  // corners need not stay on the cube's edges.
  CHECK(simplify_to_base_domain(m).base_quads <= r.base_quads);
}

TEST_CASE("simplify: feature_angle must be an angle", "[simplify]") {
  SimplifyOptions o;
  o.feature_angle = -1;
  CHECK_THROWS_AS(simplify_to_base_domain(test::cube(), o), OptionError);
  o.feature_angle = 181;
  CHECK_THROWS_AS(simplify_to_base_domain(test::cube(), o), OptionError);
}

TEST_CASE("simplify: the keyframe stack runs from M to the base domain", "[simplify]") {
  const PolyMesh m = load_split("decimated-knight.off");
  SimplifyOptions o;
  o.keyframe_distance = 0.05;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  REQUIRE(r.keyframes.size() >= 3);
  CHECK(r.keyframes.front().corner_vertex == m.corner_vertex);      // K^M = M
  CHECK(r.keyframes.back().corner_vertex == r.base.corner_vertex);  // K^0 = M^0
  CHECK(r.stats.keyframes_by_distance + r.stats.keyframes_by_flip + 2 >= r.keyframes.size());
  const TopologyReport t = analyze_topology(m);
  for (std::size_t k = 1; k < r.keyframes.size(); ++k) {
    INFO("keyframe " << k);
    CHECK(r.keyframes[k].num_faces() < r.keyframes[k - 1].num_faces());
    const TopologyReport tk = analyze_topology(r.keyframes[k]);
    CHECK(tk.genus == t.genus);
    CHECK(tk.manifold());
    CHECK(r.keyframes[k].is_quad_only());
  }
  // A larger d commits fewer keyframes.
  o.keyframe_distance = 0.2;
  CHECK(simplify_to_base_domain(m, o).keyframes.size() < r.keyframes.size());
  // Without keep_keyframes none are kept, and the domain is the same.
  o.keyframe_distance = 0.05;
  o.keep_keyframes = false;
  const SimplifyResult bare = simplify_to_base_domain(m, o);
  CHECK(bare.keyframes.empty());
  CHECK(bare.base.corner_vertex == r.base.corner_vertex);
}

TEST_CASE("simplify: fandisk keeps its sharp edges at 40 degrees", "[simplify][slow]") {
  const PolyMesh m = load_split("fandisk.obj");
  SimplifyOptions o;
  o.feature_angle = 40;
  o.keep_keyframes = false;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  check_guarantees(m, r.base);
  CHECK(r.base_quads < m.num_faces() / 10);
  // Every base feature edge joins two vertices that were on M's feature curves.
  std::set<std::array<double, 3>> curve_points;
  for (const auto& e : dihedral_features(m, 40))
    for (Index v : e) curve_points.insert({m.positions[v].x, m.positions[v].y, m.positions[v].z});
  REQUIRE(!r.base_feature_edges.empty());
  for (const auto& e : r.base_feature_edges)
    for (Index v : e) {
      const Vec3 p = r.base.positions[v];
      CHECK(curve_points.count({p.x, p.y, p.z}) == 1);
    }
}

namespace {
// Two results of the same input agree exactly: domain, keyframes, map.
void check_same(const SimplifyResult& a, const SimplifyResult& b) {
  CHECK(a.split_rounds == b.split_rounds);
  CHECK(a.base.corner_vertex == b.base.corner_vertex);
  CHECK(a.base.positions == b.base.positions);
  REQUIRE(a.keyframes.size() == b.keyframes.size());
  for (std::size_t k = 0; k < a.keyframes.size(); ++k) {
    INFO("keyframe " << k);
    CHECK(a.keyframes[k].corner_vertex == b.keyframes[k].corner_vertex);
    CHECK(a.keyframes[k].positions == b.keyframes[k].positions);
    CHECK(a.keyframe_ids[k] == b.keyframe_ids[k]);
  }
  REQUIRE(a.point_map.size() == b.point_map.size());
  std::size_t same = 0;
  for (std::size_t i = 0; i < a.point_map.size(); ++i) {
    const auto &x = a.point_map[i], &y = b.point_map[i];
    same += x.face == y.face && x.k == y.k && x.w0 == y.w0 && x.w1 == y.w1;
  }
  CHECK(same == a.point_map.size());
}

// The remesh's settings (tracked points, a deviation stop) on one thread,
// then on two.
std::pair<SimplifyResult, SimplifyResult> tracked_on_one_and_two_threads(const PolyMesh& m) {
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.track_points = true;
  o.max_distance = 0.1;
  o.threads = 1;
  SimplifyResult a = simplify_to_base_domain(m, o);
  o.threads = 2;
  return {std::move(a), simplify_to_base_domain(m, o)};
}
}  // namespace

TEST_CASE("simplify: the point tracking on its own thread gives the same map", "[simplify]") {
  const PolyMesh m = load_split("cow.obj");
  const auto [a, b] = tracked_on_one_and_two_threads(m);
  check_same(a, b);
  CHECK(a.tracked_distance == b.tracked_distance);
  CHECK(a.tracked_transfers == b.tracked_transfers);
  CHECK(a.tracked_fallbacks == b.tracked_fallbacks);
  std::size_t mapped = 0;
  for (const auto& p : a.point_map) mapped += p.face != kInvalidIndex;
  CHECK(mapped == a.point_map.size());
}

TEST_CASE("simplify: tracking M's vertices alone maps them as tracking the centroids too does",
          "[simplify]") {
  // Each point is carried through each operation on its own, so leaving the
  // quad centroids out (the remesh's map) changes nothing for the vertices,
  // and the domain (whose deviation stop reads the vertices only) is the same.
  const PolyMesh m = load_split("spot.obj");
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.track_points = true;
  o.max_distance = 0.1;
  const SimplifyResult with = simplify_to_base_domain(m, o);
  o.track_centroids = false;
  const SimplifyResult without = simplify_to_base_domain(m, o);
  REQUIRE(with.point_map.size() == m.num_vertices() + m.num_faces());
  REQUIRE(without.point_map.size() == m.num_vertices());
  CHECK(without.base.corner_vertex == with.base.corner_vertex);
  CHECK(without.base.positions == with.base.positions);
  CHECK(without.tracked_distance == with.tracked_distance);
  std::size_t same = 0, mapped = 0;
  for (std::size_t v = 0; v < m.num_vertices(); ++v) {
    const auto &x = with.point_map[v], &y = without.point_map[v];
    same += x.face == y.face && x.k == y.k && x.w0 == y.w0 && x.w1 == y.w1;
    mapped += y.face < without.base.num_faces();
  }
  CHECK(same == m.num_vertices());
  CHECK(mapped == m.num_vertices());
}

TEST_CASE("simplify: valence collapses after the deviation stop take extraordinary vertices off",
          "[simplify]") {
  // The remesh's settings with and without them: the same run up to the
  // stop, then collapses that each take two or more irregular vertices off
  // (the final rotations run on either domain), every guarantee kept.
  for (const char* name : {"horse_quad.obj", "spot.obj"}) {
    INFO(name);
    const PolyMesh m = load_split(name);
    SimplifyOptions o = remesh_settings(0.1);
    const SimplifyResult without = simplify_to_base_domain(m, o);
    o.valence_collapses = true;
    const SimplifyResult with = simplify_to_base_domain(m, o);
    CHECK(without.stats.valence_collapses == 0);
    REQUIRE(with.stats.valence_collapses > 0);
    CHECK(with.base_quads < without.base_quads);
    // (At least one fewer a collapse in the end: horse 113 -> 86 in 11,
    // spot 70 -> 53 in 9.)
    CHECK(with.extraordinary + with.stats.valence_collapses <= without.extraordinary);
    CHECK(with.stop_reason.find("deviates") != std::string::npos);
    check_guarantees(m, with.base, true);
    check_every_vertex_mapped(m, with);
  }
  // Without a deviation stop (a quad target) they do nothing.
  const PolyMesh m = load_split("spot.obj");
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.track_points = true;
  o.base_quads = 100;
  o.valence_collapses = true;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  CHECK(r.stats.valence_collapses == 0);
}

TEST_CASE("simplify: extraordinary_goal simplifies on where the domain does not deviate yet",
          "[simplify]") {
  // The remesh's settings at the deviation stop, with and without the goal:
  // the knight first deviates by more than the tolerance with more than 100
  // extraordinary vertices (118 in its base as shipped), the cow with more
  // than 60. With the goal the places that deviate are kept as they are and
  // the rest goes on: a coarser domain, fewer extraordinary vertices, every
  // guarantee kept, every point of M still mapped, and the domain no
  // farther from M than twice the tolerance.
  for (const auto& [name, goal] :
       {std::pair<const char*, long>{"decimated-knight.off", 100}, {"cow.obj", 60}}) {
    INFO(name);
    const PolyMesh m = load_split(name);
    SimplifyOptions o = remesh_settings(0.1);
    o.valence_collapses = true;
    const SimplifyResult without = simplify_to_base_domain(m, o);
    o.extraordinary_goal = goal;
    const SimplifyResult with = simplify_to_base_domain(m, o);
    REQUIRE(long(without.extraordinary) > goal);
    CHECK(without.stats.kept_deviating == 0);
    CHECK(with.stats.kept_deviating > 0);
    CHECK(with.stats.kept_deviating < with.base_quads);
    CHECK(with.base_quads < without.base_quads);
    CHECK(with.extraordinary < without.extraordinary);
    CHECK(with.stop_reason.find("in places") != std::string::npos);
    CHECK(without.stop_reason.find("in places") == std::string::npos);
    CHECK(with.tracked_distance <= 2 * o.max_distance);
    check_guarantees(m, with.base, true);
    check_every_vertex_mapped(m, with);
  }
  // A goal the stop already meets changes nothing.
  const PolyMesh m = load_split("spot.obj");
  SimplifyOptions o = remesh_settings(0.1);
  const SimplifyResult plain = simplify_to_base_domain(m, o);
  o.extraordinary_goal = long(plain.extraordinary) + 50;
  const SimplifyResult met = simplify_to_base_domain(m, o);
  CHECK(met.stats.kept_deviating == 0);
  CHECK(met.base_quads == plain.base_quads);
  CHECK(met.base.positions == plain.base.positions);
}

TEST_CASE("simplify: a run tracking points on its own thread can be cancelled", "[simplify]") {
  const PolyMesh m = load_split("spot.obj");
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.track_points = true;
  std::atomic<bool> cancel{false};
  const ProgressFn progress = [&](std::string_view, double fraction) {
    if (fraction > 0.5) cancel = true;
  };
  CHECK_THROWS_AS(simplify_to_base_domain(m, o, progress, &cancel), CancelledError);
  o.threads = 0;
  CHECK_THROWS_AS(simplify_to_base_domain(m, o), OptionError);
}

TEST_CASE("simplify: progress is reported and a run can be cancelled midway", "[simplify]") {
  const PolyMesh m = load_split("spot.obj");
  std::vector<double> seen;
  std::atomic<bool> cancel{false};
  const ProgressFn progress = [&](std::string_view stage, double fraction) {
    CHECK(stage == "simplify");
    seen.push_back(fraction);
    if (fraction > 0.3) cancel = true;
  };
  CHECK_THROWS_AS(simplify_to_base_domain(m, {}, progress, &cancel), CancelledError);
  REQUIRE(seen.size() >= 2);
  CHECK(std::is_sorted(seen.begin(), seen.end()));
  CHECK(seen.back() > 0.3);
  CHECK(seen.back() < 1.0);  // it stopped before the end
}

TEST_CASE("simplify: a run in the split phase reports progress and can be cancelled",
          "[simplify]") {
  // camelhead: 68k quads, two halves on two threads; the calling thread
  // reports progress, both check the flag.
  const PolyMesh m = load_split("camelhead.off");
  for (const double at : {0.1, 0.5}) {
    INFO("cancelled at " << at);
    std::vector<double> seen;
    std::atomic<bool> cancel{false};
    const ProgressFn progress = [&](std::string_view, double fraction) {
      seen.push_back(fraction);
      if (fraction > at) cancel = true;
    };
    SimplifyOptions o;
    o.keep_keyframes = false;
    CHECK_THROWS_AS(simplify_to_base_domain(m, o, progress, &cancel), CancelledError);
    REQUIRE(seen.size() >= 2);
    CHECK(std::is_sorted(seen.begin(), seen.end()));
    CHECK(seen.back() > at);
    CHECK(seen.back() < 1.0);
  }
  // Uncancelled, the fractions never go back and end at 1.
  std::vector<double> seen;
  const ProgressFn progress = [&](std::string_view, double f) { seen.push_back(f); };
  SimplifyOptions o;
  o.keep_keyframes = false;
  CHECK(simplify_to_base_domain(m, o, progress).split_rounds >= 1);
  CHECK(std::is_sorted(seen.begin(), seen.end()));
  REQUIRE(!seen.empty());
  CHECK(seen.back() == 1.0);
}

TEST_CASE("simplify: without a target the coarsest domain counts as reached", "[simplify]") {
  const SimplifyResult r =
      simplify_to_base_domain(catmull_clark_split(catmull_clark_split(test::cube())));
  CHECK(r.target_reached);
  CHECK(r.stop_reason == "coarsest domain the operators allow");
}

TEST_CASE("simplify: a torus keeps genus 1", "[simplify]") {
  // A 24 x 12 quad torus, radii 1 and 0.35.
  PolyMesh m;
  const int nu = 24, nv = 12;
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double u = 2 * 3.14159265358979 * i / nu, v = 2 * 3.14159265358979 * j / nv;
      const double r = 1 + 0.35 * std::cos(v);
      m.positions.push_back({r * std::cos(u), r * std::sin(u), 0.35 * std::sin(v)});
    }
  auto id = [&](int i, int j) { return Index(((j + nv) % nv) * nu + (i + nu) % nu); };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i)
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  REQUIRE(analyze_topology(m).genus == 1);
  const PolyMesh split = catmull_clark_split(m);
  const SimplifyResult r = simplify_to_base_domain(split);
  check_guarantees(split, r.base);
  CHECK(r.base_quads < split.num_faces() / 10);
}

TEST_CASE("simplify: corners_only_at_boundary_corners makes no corner on a smooth boundary",
          "[simplify]") {
  // A 24 x 24 grid mapped onto a round disk: the boundary is a circle, with
  // no corner; only the grid's four corner vertices lie in one quad.
  PolyMesh m = test::grid(24);
  for (Vec3& p : m.positions) {
    const double x = p.x / 12 - 1, y = p.y / 12 - 1;
    p = {x * std::sqrt(1 - y * y / 2), y * std::sqrt(1 - x * x / 2), 0};
  }
  // Boundary vertices in a single quad, by position.
  const auto corners = [](const PolyMesh& mesh) {
    const VertexValences val = vertex_valences(mesh);
    std::vector<Vec3> out;
    for (std::size_t v = 0; v < mesh.num_vertices(); ++v)
      if (val.on_boundary[v] && val.valence[v] == 2) out.push_back(mesh.positions[v]);
    return out;
  };
  const std::vector<Vec3> before = corners(m);
  REQUIRE(before.size() == 4);
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.corners_only_at_boundary_corners = true;
  const SimplifyResult r = simplify_to_base_domain(m, o);
  check_guarantees(m, r.base);
  CHECK(r.base_quads <= 20);
  for (const Vec3& p : corners(r.base)) {
    double nearest = HUGE_VAL;
    for (const Vec3& q : before) nearest = std::min(nearest, norm(p - q));
    CHECK(nearest < 1e-12);  // one of the input's own
  }
  // Without the option the coarsest domain takes corners anywhere.
  o.corners_only_at_boundary_corners = false;
  const SimplifyResult loose = simplify_to_base_domain(m, o);
  INFO("base quads " << r.base_quads << " vs " << loose.base_quads);
  CHECK(loose.base_quads < r.base_quads);
}

TEST_CASE("simplify: a finished domain gets the edge rotations that remove irregular vertices",
          "[simplify]") {
  // A 4 x 4 grid with one interior edge rotated: the hexagon of its two quads
  // split the other way leaves four irregular vertices (two of valence 3,
  // two of 5). A target met from the start means no collapse runs; the
  // final pass alone must rotate the edge back.
  PolyMesh g = test::grid(4);
  auto id = [](int i, int j) { return Index(j * 5 + i); };
  PolyMesh m;
  m.positions = g.positions;
  for (std::size_t f = 0; f < g.num_faces(); ++f) {
    const Index* q = g.face_vertices(f);
    if (q[0] == id(1, 1) || q[0] == id(2, 1)) continue;  // the two quads replaced
    m.add_face({q[0], q[1], q[2], q[3]});
  }
  m.add_face({id(1, 1), id(2, 1), id(3, 1), id(3, 2)});
  m.add_face({id(3, 2), id(2, 2), id(1, 2), id(1, 1)});
  REQUIRE(mesh_quality(m).extraordinary.interior == 4);
  SimplifyOptions o;
  o.keep_keyframes = false;
  o.base_quads = m.num_faces();
  const SimplifyResult r = simplify_to_base_domain(m, o);
  CHECK(r.base_quads == m.num_faces());
  CHECK(r.stats.rotations >= 1);
  CHECK(r.extraordinary == 0);
  CHECK(mesh_quality(r.base).extraordinary.interior == 0);
  check_guarantees(m, r.base, true);
}

TEST_CASE("simplify: the split phase gives the same keyframe stack on one thread and on two",
          "[simplify]") {
  // 68k quads: above the split phase's threshold (two halves, then the whole).
  const PolyMesh m = load_split("camelhead.off");
  SimplifyOptions o;
  o.threads = 1;
  const SimplifyResult a = simplify_to_base_domain(m, o);
  o.threads = 2;
  const SimplifyResult b = simplify_to_base_domain(m, o);
  CHECK(a.split_rounds >= 1);
  check_same(a, b);
  check_guarantees(m, b.base);
  // The merged keyframes are whole domains: each one valid, none larger than
  // the one before, K^M = M and K^0 = the base, ids for every vertex.
  const TopologyReport t = analyze_topology(m);
  REQUIRE(b.keyframes.size() >= 3);
  CHECK(b.keyframes.front().corner_vertex == m.corner_vertex);
  CHECK(b.keyframes.back().corner_vertex == b.base.corner_vertex);
  CHECK(b.stats.keyframes_by_distance + b.stats.keyframes_by_flip + 2 + 2 * b.split_rounds >=
        b.keyframes.size());
  for (std::size_t k = 1; k < b.keyframes.size(); ++k) {
    INFO("keyframe " << k);
    const PolyMesh& K = b.keyframes[k];
    CHECK(K.num_faces() <= b.keyframes[k - 1].num_faces());
    CHECK(K.is_quad_only());
    const TopologyReport tk = analyze_topology(K);
    CHECK(tk.manifold());
    CHECK(tk.consistently_oriented());
    CHECK(tk.genus == t.genus);
    CHECK(tk.boundary_loops == t.boundary_loops);
    CHECK(tk.components == t.components);
    REQUIRE(b.keyframe_ids[k].size() == K.num_vertices());
    // A keyframe's vertex is the simplifier's vertex with that id.
    std::size_t valid = 0;
    for (Index id : b.keyframe_ids[k]) valid += id < m.num_vertices();
    CHECK(valid == K.num_vertices());
  }
  // A small input runs whole.
  CHECK(coarsest(load_split("decimated-knight.off")).split_rounds == 0);
}

TEST_CASE("simplify: the split phase keeps to the targets", "[simplify]") {
  const PolyMesh m = load_split("camelhead.off");  // 68k quads
  SimplifyOptions o;
  o.keep_keyframes = false;
  // A quad target inside the first round's range is met, not overshot.
  o.base_quads = 20000;
  SimplifyResult r = simplify_to_base_domain(m, o);
  CHECK(r.split_rounds >= 1);
  CHECK(r.target_reached);
  CHECK(r.base_quads <= 20000);
  CHECK(r.base_quads > 15000);
  check_guarantees(m, r.base, true);
  // An extraordinary-vertex target, or feature curves: no split.
  o.base_quads = 0;
  o.max_extraordinary = 50;
  r = simplify_to_base_domain(m, o);
  CHECK(r.split_rounds == 0);
  CHECK(r.target_reached);
  CHECK(r.extraordinary <= 50);
  o.max_extraordinary = -1;
  o.feature_angle = 60;
  CHECK(simplify_to_base_domain(m, o).split_rounds == 0);
}

TEST_CASE("simplify: the split phase tracks every point of M, on one thread as on two",
          "[simplify]") {
  const PolyMesh m = load_split("camelhead.off");
  const auto [a, b] = tracked_on_one_and_two_threads(m);
  CHECK(a.split_rounds >= 1);
  check_same(a, b);
  CHECK(a.tracked_distance == b.tracked_distance);
  CHECK(a.tracked_transfers == b.tracked_transfers);
  // Every vertex and quad centroid of M is on the domain exactly once.
  REQUIRE(b.point_map.size() == m.num_vertices() + m.num_faces());
  std::size_t mapped = 0;
  for (const auto& p : b.point_map) mapped += p.face < b.base.num_faces();
  CHECK(mapped == b.point_map.size());
}
