#include "qmap/remesh.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>

#include "qmap/backproject.h"
#include "qmap/base_charts.h"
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
  // The map: M's points tracked through every operation (see simplify.cpp);
  // the keyframe stack is not needed for it. Without a target, stop where
  // the domain leaves the input by more than base_tolerance.
  so.keep_keyframes = false;
  so.track_points = true;
  if (options.base_quads == 0 && options.max_extraordinary < 0)
    so.max_distance = options.base_tolerance;
  SimplifyResult s = simplify_to_base_domain(quads, so, progress, cancel);
  r.seconds.simplify = seconds_since(t);
  r.base = s.base;
  r.base_quads = s.base_quads;
  r.base_extraordinary = s.extraordinary;
  r.keyframes = s.keyframes.size();
  r.simplify_stop_reason = s.stop_reason;
  if (!s.target_reached)
    r.warnings.push_back("the base domain target was not reached: " + s.stop_reason);

  // Resample: R^0 located in the image of M on the base domain (exact
  // backward projection: every vertex lies on M).
  t = Clock::now();
  report("resample", 0);
  std::size_t n = options.level > 0 ? (std::size_t(1) << options.level)
                                    : grid_size_for_vertices(r.base_quads, options.target_vertices);
  if (double(n) * n * double(r.base_quads) > double(kMaxOutputVertices))
    throw OptionError("bad_option", "the requested level gives more than " +
                                        std::to_string(kMaxOutputVertices) +
                                        " vertices on this base domain; choose a lower level");
  BaseGrid grid = refine_base_domain(r.base, n);
  std::size_t outside = 0;
  {
    const std::size_t nv = quads.num_vertices(), nf = quads.num_faces();
    std::vector<Vec3> node_pos(quads.positions);
    std::vector<BasePoint> node_base(nv + nf);
    std::vector<std::array<Index, 3>> tris;
    tris.reserve(4 * nf);
    for (std::size_t f = 0; f < nf; ++f) {
      const Index* q = quads.face_vertices(f);
      node_pos.push_back((quads.positions[q[0]] + quads.positions[q[1]] + quads.positions[q[2]] +
                          quads.positions[q[3]]) *
                         0.25);
      for (int k = 0; k < 4; ++k) tris.push_back({q[k], q[(k + 1) % 4], Index(nv + f)});
    }
    for (std::size_t i = 0; i < s.point_map.size(); ++i) {
      const SimplifyResult::BaseLocation& l = s.point_map[i];
      if (l.face == kInvalidIndex) continue;
      const Vec2 uv = subtriangle_uv(l.k, l.w0, l.w1, 1 - l.w0 - l.w1);
      node_base[i] = {l.face, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
    }
    const BaseCharts base_charts(r.base);
    const BaseLocator locator(r.base, base_charts, std::move(node_pos), node_base, tris);
    report("resample", 0.3);
    for (std::size_t v = 0; v < grid.mesh.num_vertices(); ++v) {
      if (v % 4096 == 0) check_cancel(cancel);
      const BaseLocator::Hit h = locator.locate(grid.point[v]);
      grid.mesh.positions[v] = h.position;
      outside += !h.inside;
    }
  }
  r.approximate = true;
  r.warnings.push_back(
      "approximate remesh: the input is mapped onto the base domain through every simplification "
      "step and the grid is placed on the input exactly through that map, but the resampling is "
      "a uniform grid per base quad: the area-weighted relaxation of section 3.5 is not built, so "
      "very coarse base domains give stretched and some inverted quads (see scaled_jacobian)");
  if (outside > 0)
    r.warnings.push_back(std::to_string(outside) + " of " +
                         std::to_string(grid.mesh.num_vertices()) +
                         " grid vertices fell outside the image of the input on the base domain "
                         "(a fold of the map) and were put on the nearest triangle");
  if (s.tracked_fallbacks > 0)
    r.warnings.push_back(std::to_string(s.tracked_fallbacks) + " of " +
                         std::to_string(s.tracked_transfers) +
                         " simplification steps were mapped by closest point (their region did "
                         "not flatten); the map may fold there");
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
