#include "qmap/remesh.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>

#include "qmap/base_grid.h"
#include "qmap/errors.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/uv_atlas.h"

namespace qmap {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Most vertices a remesh may have: 2^level grids on a large base domain grow
// fast, and the result must fit in memory and in a response.
constexpr std::size_t kMaxOutputVertices = 20'000'000;

// Tangential Laplacian relaxation of a quad mesh on a surface: every interior
// vertex moves to the mean of its edge neighbours and back onto the surface
// by closest point; boundary vertices stay. Part of the quality phase of
// section 3.5, used here on the interim R^0.
void relax_on_surface(PolyMesh& mesh, const PolyMesh& surface, int iterations,
                      const std::atomic<bool>* cancel) {
  const std::size_t nv = mesh.num_vertices();
  std::vector<std::vector<Index>> nb(nv);
  std::vector<int> edge_use;
  std::vector<std::pair<std::uint64_t, int>> edges;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index n = mesh.face_size(f);
    const Index* q = mesh.face_vertices(f);
    for (Index k = 0; k < n; ++k) {
      const Index a = q[k], b = q[(k + 1) % n];
      edges.push_back({(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), 1});
    }
  }
  std::sort(edges.begin(), edges.end());
  std::vector<bool> boundary(nv, false);
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    const Index a = Index(edges[i].first >> 32), b = Index(edges[i].first & 0xffffffffu);
    nb[a].push_back(b);
    nb[b].push_back(a);
    if (j - i == 1) boundary[a] = boundary[b] = true;
    i = j;
  }
  const TriangleBvh bvh(surface);
  ScopedFlushDenormals ftz;
  std::vector<Vec3> next(nv);
  for (int it = 0; it < iterations; ++it) {
    check_cancel(cancel);
    for (std::size_t v = 0; v < nv; ++v) {
      if (boundary[v] || nb[v].empty()) {
        next[v] = mesh.positions[v];
        continue;
      }
      Vec3 sum;
      for (Index w : nb[v]) sum += mesh.positions[w];
      const Vec3 target = sum / double(nb[v].size());
      const ClosestHit h = bvh.closest_point(target);
      next[v] = h.found() ? h.point : target;
    }
    mesh.positions.swap(next);
  }
}

}  // namespace

void validate(const RemeshOptions& o) {
  if (o.base_quads > 0 && o.max_extraordinary >= 0)
    throw OptionError("bad_option",
                      "options 'base_quads' and 'max_extraordinary' exclude each other: give one");
  if (!(o.base_tolerance > 0 && o.base_tolerance <= 1))
    throw OptionError("bad_option", "option 'base_tolerance' must be in (0, 1] (relative to d_B)");
  if (o.level < 0 || o.level > 16)
    throw OptionError("bad_option", "option 'level' must be in 0..16");
  if (o.level == 0 && (o.target_vertices < 8 || o.target_vertices > kMaxOutputVertices))
    throw OptionError("bad_option", "option 'target_vertices' must be in 8.." +
                                        std::to_string(kMaxOutputVertices));
  if (!(o.feature_angle >= 0 && o.feature_angle < 180))
    throw OptionError("bad_option", "option 'feature_angle' must be in [0, 180) degrees");
  if (!(o.keyframe_distance > 0 && o.keyframe_distance <= 1))
    throw OptionError("bad_option", "option 'keyframe_distance' must be in (0, 1]");
}

RemeshResult remesh(const PolyMesh& input, const RemeshOptions& options, const ProgressFn& progress,
                    const std::atomic<bool>* cancel) {
  validate(options);
  const auto t_start = Clock::now();
  auto report = [&](std::string_view stage, double f) {
    if (progress) progress(stage, f);
  };
  RemeshResult r;

  // Repair.
  auto t = Clock::now();
  report("repair", 0);
  PolyMesh original = input;
  r.repairs = repair_mesh(original);
  r.input_topology = analyze_topology(original);
  r.seconds.repair = seconds_since(t);
  check_cancel(cancel);

  // Split.
  t = Clock::now();
  report("split", 0);
  const PolyMesh quads = catmull_clark_split(original);
  r.seconds.split = seconds_since(t);
  check_cancel(cancel);

  // Simplify.
  t = Clock::now();
  SimplifyOptions so;
  so.base_quads = options.base_quads;
  so.max_extraordinary = options.max_extraordinary;
  so.keyframe_distance = options.keyframe_distance;
  so.feature_angle = options.feature_angle;
  so.keep_keyframes = true;
  SimplifyResult s = simplify_to_base_domain(quads, so, progress, cancel);
  r.seconds.simplify = seconds_since(t);
  r.base = s.base;
  r.base_quads = s.base_quads;
  r.base_extraordinary = s.extraordinary;
  r.keyframes = s.keyframes.size();
  r.simplify_stop_reason = s.stop_reason;
  if (!s.target_reached)
    r.warnings.push_back("the base domain target was not reached: " + s.stop_reason);

  // Map + resample. INTERIM: until the keyframe mapping lands, grid points of
  // R^0 are placed by closest-point projection of the base domain onto the
  // input, which is not the paper's bijective map and may fold.
  t = Clock::now();
  report("resample", 0);
  std::size_t n = options.level > 0 ? (std::size_t(1) << options.level)
                                    : grid_size_for_vertices(r.base_quads, options.target_vertices);
  if (double(n) * n * double(r.base_quads) > double(kMaxOutputVertices))
    throw OptionError("bad_option", "the requested level gives more than " +
                                        std::to_string(kMaxOutputVertices) +
                                        " vertices on this base domain; choose a lower level");
  BaseGrid grid = refine_base_domain(r.base, n);
  {
    const TriangleBvh bvh(original);
    ScopedFlushDenormals ftz;
    for (std::size_t v = 0; v < grid.mesh.num_vertices(); ++v) {
      if (v % 4096 == 0) check_cancel(cancel);
      const ClosestHit h = bvh.closest_point(grid.mesh.positions[v]);
      if (h.found()) grid.mesh.positions[v] = h.point;
    }
  }
  relax_on_surface(grid.mesh, original, 20, cancel);
  r.approximate = true;
  r.warnings.push_back(
      "approximate remesh: the keyframe mapping stage is not finished, so the grid R^0 is placed "
      "by closest-point projection of the base domain onto the input and Laplacian relaxation; "
      "expect folded quads and regions of the input that the remesh misses (see "
      "hausdorff_over_diag and scaled_jacobian.inverted)");
  r.seconds.resample = seconds_since(t);

  // UV atlas: one chart per base quad.
  std::vector<double> areas(r.base_quads);
  for (std::size_t f = 0; f < grid.mesh.num_faces(); ++f)
    areas[grid.face_quad[f]] += norm(face_vector_area(grid.mesh, f));
  const std::vector<ChartRect> charts = pack_square_charts(areas);
  PolyMesh& out = grid.mesh;
  out.uvs.resize(out.num_corners());
  out.corner_uv.resize(out.num_corners());
  for (std::size_t c = 0; c < out.num_corners(); ++c) {
    // corner_uv of the grid is per corner already; corners of one chart that
    // share a grid vertex share the value, so exporters weld them.
    const ChartRect& rect = charts[grid.face_quad[c / 4]];
    out.uvs[c] = {rect.u0 + grid.corner_uv[c].u * rect.size,
                  rect.v0 + grid.corner_uv[c].v * rect.size};
    out.corner_uv[c] = Index(c);
  }
  const UvCheck uv = check_uvs(out, grid.face_quad, charts);
  r.uv = {charts.size(), uv.flipped_faces, uv.overlapping_faces};
  r.remesh = std::move(out);
  check_cancel(cancel);

  // Metrics.
  t = Clock::now();
  report("metrics", 0);
  MetricsOptions mo;
  mo.samples = options.metric_samples;
  mo.threads = options.threads;
  r.metrics = compute_metrics(original, r.remesh, mo, cancel);
  r.seconds.metrics = seconds_since(t);
  r.seconds.total = seconds_since(t_start);
  report("done", 1);
  return r;
}

}  // namespace qmap
