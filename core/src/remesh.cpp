#include "qmap/remesh.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include "edge_index.h"
#include "qmap/backproject.h"
#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/errors.h"
#include "qmap/map_untangle.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"
#include "qmap/surface_relax.h"
#include "qmap/topology.h"
#include "qmap/uv_atlas.h"

namespace qmap {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// A base domain whose quads have a median scaled Jacobian under this is
// made again at half the tolerance (at most kBaseRetries times). The test
// models' domains score 0.71 to 0.82.
constexpr double kMinBaseMedianQuality = 0.5;
constexpr int kBaseRetries = 4;

// The bounding box diagonal of the input's largest part (by area; parts are
// sets of faces sharing vertices). The deviation tolerance is measured
// against it, so that far-off debris (a scan's floating speck) does not
// loosen it for the rest: with d_B itself, the Bunny with a speck far away
// went to 30 base quads and kept 38 inverted quads.
double largest_part_diagonal(const PolyMesh& m) {
  detail::DisjointSets sets(m.num_vertices());
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    const Index* v = m.face_vertices(f);
    for (Index k = 1; k < m.face_size(f); ++k) sets.unite(v[0], v[k]);
  }
  std::vector<double> area(m.num_vertices(), 0.0);
  std::vector<BoundingBox> box(m.num_vertices());
  for (std::size_t f = 0; f < m.num_faces(); ++f) {
    if (m.face_size(f) == 0) continue;
    const Index root = sets.find(m.face_vertices(f)[0]);
    area[root] += norm(face_vector_area(m, f));
    for (Index k = 0; k < m.face_size(f); ++k) box[root].extend(m.positions[m.face_vertices(f)[k]]);
  }
  std::size_t best = 0;
  for (std::size_t v = 0; v < area.size(); ++v)
    if (area[v] > area[best]) best = v;
  return area.empty() ? 0.0 : box[best].diagonal();
}

// A retry with as many inverted quads as the first attempt is kept only if
// nearer the input by this factor.
constexpr double kRetryNearer = 0.9;

// A remesh farther than this from the input (Hausdorff over d_B, the
// issue's goal) says so in a warning, with where.
constexpr double kFarWarning = 0.01;

// A remesh with more than this times the target's vertices, or fewer than
// the target over this, says so (the chords' cells are rounded, so a few
// percent off is normal).
constexpr double kTargetWarning = 1.5;

// Most vertices a remesh may have: 2^level grids on a large base domain grow
// fast, and the result must fit in memory and in a response.
constexpr std::size_t kMaxOutputVertices = 20'000'000;

// Cells per chord for about `target_vertices` vertices with cells of about
// one size. A base quad's edges are measured scaled by how much larger the
// part of M mapped onto it is (in length; node_base[nv + f] is where M's face
// f's centroid lies), so a quad bulging over a curved region gets more cells.
std::vector<std::size_t> chord_cells_from_map(const PolyMesh& quads, const PolyMesh& base,
                                              const BaseChords& chords,
                                              const std::vector<BasePoint>& node_base,
                                              std::size_t target_vertices) {
  const std::size_t nv = quads.num_vertices(), nf = quads.num_faces(), nb = base.num_faces();
  std::vector<double> mapped_area(nb, 0.0), scale(nb, 1.0);
  const bool centroids = node_base.size() >= nv + nf;
  for (std::size_t f = 0; f < nf; ++f) {
    // The quad's area to its centroid's base quad, else a quarter to each
    // of its corners'.
    const double area = norm(face_vector_area(quads, f));
    const Index* q = quads.face_vertices(f);
    for (int k = 0; k < (centroids ? 1 : 4); ++k) {
      const Index b = node_base[centroids ? nv + f : q[k]].quad;
      if (b != kInvalidIndex && b < nb) mapped_area[b] += centroids ? area : 0.25 * area;
    }
  }
  for (std::size_t b = 0; b < nb; ++b) {
    const double own = norm(face_vector_area(base, b));
    if (own > 0 && mapped_area[b] > 0)
      scale[b] = std::clamp(std::sqrt(mapped_area[b] / own), 0.25, 4.0);
  }
  return chord_cells_for_vertices(base, chords, scale, target_vertices);
}

// Samples of the input for the Lloyd iterations: about 200,000 points spread
// by area (each triangle split into m x m similar sub-triangles, one sample
// at each one's centroid), with the triangle's normal and the sample's area.
struct SurfaceSamplesForLloyd {
  std::vector<Vec3> points, normals;
  std::vector<double> weights;
};
SurfaceSamplesForLloyd samples_for_lloyd(const PolyMesh& surface) {
  SurfaceSamplesForLloyd out;
  const FanTriangulation tri = fan_triangulate(surface);
  const std::vector<Vec3>& P = surface.positions;
  double total = 0;
  for (const auto& t : tri.triangles) total += norm(cross(P[t[1]] - P[t[0]], P[t[2]] - P[t[0]]));
  const double per_area = 200000.0 / std::max(total, 1e-300);
  for (const auto& t : tri.triangles) {
    const Vec3 &a = P[t[0]], &b = P[t[1]], &c = P[t[2]];
    const Vec3 n = cross(b - a, c - a);
    const double area = norm(n);
    if (!(area > 0)) continue;
    const int m = std::clamp(int(std::ceil(std::sqrt(area * per_area))), 1, 64);
    const Vec3 unit = n * (1.0 / area);
    const double w = area / double(m * m);
    for (int i = 0; i < m; ++i)
      for (int j = 0; i + j < m; ++j) {
        // Upward sub-triangle (i, j) and, when it exists, the downward one.
        for (int down = 0; down < 2; ++down) {
          if (down && i + j + 1 >= m) continue;
          const double u = (double(i) + (down ? 2.0 : 1.0) / 3.0) / double(m);
          const double v = (double(j) + (down ? 2.0 : 1.0) / 3.0) / double(m);
          out.points.push_back(a + (b - a) * u + (c - a) * v);
          out.normals.push_back(unit);
          out.weights.push_back(w);
        }
      }
  }
  return out;
}

// Curves of the base domain (its boundary and feature edges). Base
// vertices where curves meet, or where the base's curve turns by more
// than 30 degrees, stay where the simplifier left them (on the input,
// exactly there); a corner of the base's outline among them (a boundary
// vertex on one base quad) moves onto the input's nearest corner when
// there is one close by (else its quad keeps a straight angle where the
// simplifier cut a corner). The others slide along their curve like any
// grid vertex on it.
struct BaseCurves {
  std::vector<std::array<Index, 2>> edges;  // base vertex pairs
  std::vector<char> pinned;                 // per base vertex
  std::vector<Vec3> start;                  // where pinned base vertices start
};
BaseCurves base_curves_and_pins(const PolyMesh& base,
                                const std::vector<std::array<Index, 2>>& feature_edges,
                                const SurfaceProjector& surface, double diagonal) {
  BaseCurves out;
  out.edges = feature_edges;
  out.pinned.assign(base.num_vertices(), 0);
  out.start = base.positions;
  const std::size_t nb = base.num_vertices();
  const BaseGrid edges = refine_base_domain(base, 1);
  std::vector<char> on_boundary(nb, 0);
  for (std::size_t e = 0; e < edges.base_edges.size(); ++e)
    if (edges.base_edge_on_boundary[e]) {
      out.edges.push_back(edges.base_edges[e]);
      on_boundary[edges.base_edges[e][0]] = on_boundary[edges.base_edges[e][1]] = 1;
    }
  std::vector<int> quads_at(nb, 0);
  for (std::size_t f = 0; f < base.num_faces(); ++f)
    for (Index k = 0; k < base.face_size(f); ++k) ++quads_at[base.face_vertices(f)[k]];
  std::vector<std::vector<Index>> curve_nbr(nb);
  for (const auto& e : out.edges) {
    curve_nbr[e[0]].push_back(e[1]);
    curve_nbr[e[1]].push_back(e[0]);
  }
  const double tol = 1e-7 * diagonal;
  // The input's corner nearest base vertex v along its curve, if nearer
  // than half the way to either curve neighbour.
  auto snap_to_corner = [&](Index v) {
    const Vec3& p = base.positions[v];
    double best = HUGE_VAL;
    for (Index line : surface.polylines_at(p, tol)) {
      const std::vector<double>& corners = surface.curve_corners(line);
      if (corners.empty()) continue;
      const double total = surface.curve_length(line);
      const bool closed = surface.curve_closed(line);
      auto apart = [&](double x, double y) {
        const double d = std::fabs(x - y);
        return closed ? std::min(d, total - d) : d;
      };
      const double tv = surface.curve_parameter(line, p);
      double reach = HUGE_VAL;
      for (Index w : curve_nbr[v])
        reach = std::min(reach, 0.5 * apart(tv, surface.curve_parameter(line, base.positions[w])));
      for (double c : corners) {
        const double d = apart(c, tv);
        if (d < reach && d < best) {
          Index segment = kInvalidIndex;
          best = d;
          out.start[v] = surface.curve_point(line, c, segment);
        }
      }
    }
  };
  for (std::size_t v = 0; v < nb; ++v) {
    if (curve_nbr[v].empty()) continue;
    bool pin = curve_nbr[v].size() != 2;
    if (!pin) {
      const Vec3 a = normalized(base.positions[curve_nbr[v][0]] - base.positions[v]);
      const Vec3 b = normalized(base.positions[curve_nbr[v][1]] - base.positions[v]);
      pin = dot(a, b) > -0.866;  // turns by more than 30 degrees
    }
    if (pin && on_boundary[v] && quads_at[v] == 1) snap_to_corner(Index(v));
    out.pinned[v] = pin;
  }
  return out;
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
  if (o.extraordinary_goal < -1)
    throw OptionError("bad_option",
                      "option 'extraordinary_goal' must be -1 (off) or a number of vertices");
  if (!(o.retry_hausdorff >= 0))
    throw OptionError("bad_option", "option 'retry_hausdorff' must be 0 (off) or positive");
}

namespace {

// Without a base_quads or max_extraordinary target the simplification
// stops at base_tolerance.
bool stops_by_tolerance(const RemeshOptions& o) {
  return o.base_quads == 0 && o.max_extraordinary < 0;
}

// Levels of at most this many quads are kept for a layout carried down to
// the base domain, from one with at least kReplayFactor times its quads.
constexpr std::size_t kReplayQuads = 1024;
constexpr std::size_t kReplayFactor = 3;

// The tracked points as base points (u, v in the face's unit square), for
// `nodes` nodes (those not tracked stay unmapped).
std::vector<BasePoint> base_points(const std::vector<TrackedLocation>& at, std::size_t nodes) {
  std::vector<BasePoint> out(nodes, BasePoint{});
  for (std::size_t i = 0; i < at.size() && i < nodes; ++i) {
    const TrackedLocation& l = at[i];
    if (l.face == kInvalidIndex) continue;
    const Vec2 uv = subtriangle_uv(l.k, l.w0, l.w1, 1 - l.w0 - l.w1);
    out[i] = {l.face, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
  }
  return out;
}

}  // namespace

BaseMap map_to_base_domain(const PolyMesh& input, const RemeshOptions& options,
                           const ProgressFn& progress, const std::atomic<bool>* cancel, bool layout,
                           const LayoutMapOptions& layout_options, bool levels) {
  validate(options);
  auto report = [&](std::string_view stage, double f) {
    if (progress) progress(stage, f);
  };
  BaseMap b;

  // Repair.
  auto t = Clock::now();
  report("repair", 0);
  b.original = input;
  b.repairs = repair_mesh(b.original);
  b.input_topology = analyze_topology(b.original);
  b.seconds.repair = seconds_since(t);
  check_cancel(cancel);
  // Inputs tessellated CAD-style (long, thin triangles over flat and ruled
  // regions: a cylinder as one row of facets, a disc as a fan) get their long
  // edges split first, so that no edge is longer than three times the remesh's
  // cells (the surface stays the same; edge_refine.h). The quad split of a
  // long, thin triangle is a sliver the simplifier can only keep, and a base
  // domain of slivers carries no sound grid. Meshes with less than 10% of
  // their area and of their faces in such faces are left as they are.
  t = Clock::now();
  report("split", 0);
  double area = 0;
  for (std::size_t f = 0; f < b.original.num_faces(); ++f)
    area += norm(face_vector_area(b.original, f));
  const double cell = std::sqrt(area / double(std::max<std::size_t>(options.target_vertices, 8)));
  // Slivers first: the short edge of a thin triangle, under a cell long,
  // collapses where the surface stays as it is (inside a plane, along a
  // straight crease or boundary; sliver_collapse.h). What splitting cannot
  // mend (a thin-scaled subdivided box's rim) this removes.
  // Before them, polygons with a reflex corner become triangles: their
  // quad split round the vertex average would fold (polygon_triangulate.h).
  b.exact = triangulate_nonconvex_polygons(b.original, &b.polygons);
  SliverCollapseOptions sco;
  sco.max_length = cell;
  const PolyMesh collapsed = collapse_slivers(b.exact, sco, &b.slivers);
  EdgeRefineOptions eo;
  eo.max_length = 3 * cell;
  eo.min_thin_fraction = 0.1;
  b.surface = refine_long_edges(collapsed, eo, &b.refinement);
  b.quads = catmull_clark_split(b.surface);
  const PolyMesh& quads = b.quads;
  b.seconds.split = seconds_since(t);
  check_cancel(cancel);

  // The map's nodes (M's vertices, then, for the layout, its quad
  // centroids) and the triangles between them: each quad's four
  // sub-triangles round its centroid, or its two halves across the
  // shorter diagonal.
  {
    const std::size_t nv = quads.num_vertices(), nf = quads.num_faces();
    b.node_position = quads.positions;
    b.node_base.assign(layout ? nv + nf : nv, BasePoint{});
    b.triangles.reserve((layout ? 4 : 2) * nf);
    const Vec3* P = quads.positions.data();
    for (std::size_t f = 0; f < nf; ++f) {
      const Index* q = quads.face_vertices(f);
      if (!layout) {
        const int d = sqr_norm(P[q[2]] - P[q[0]]) <= sqr_norm(P[q[3]] - P[q[1]]) ? 0 : 1;
        b.triangles.push_back({q[d], q[d + 1], q[(d + 2) % 4]});
        b.triangles.push_back({q[(d + 2) % 4], q[(d + 3) % 4], q[d]});
        continue;
      }
      b.node_position.push_back((P[q[0]] + P[q[1]] + P[q[2]] + P[q[3]]) * 0.25);
      for (int k = 0; k < 4; ++k) b.triangles.push_back({q[k], q[(k + 1) % 4], Index(nv + f)});
    }
  }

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
  so.track_centroids = layout;  // (see BaseMap::node_position)
  so.corners_only_at_boundary_corners = true;
  so.fine_level_rotations = true;  // (see the option)
  so.valence_collapses = true;     // (see the option)
  const bool by_tolerance = stops_by_tolerance(options);
  if (by_tolerance) {
    // (max_distance is relative to d_B: the tolerance, scaled to the
    // largest part's diagonal.)
    const double whole = bounding_box(quads).diagonal();
    const double part = largest_part_diagonal(quads);
    so.max_distance = options.base_tolerance * (whole > 0 && part > 0 ? part / whole : 1.0);
    so.extraordinary_goal = options.extraordinary_goal;
  }
  // (Progress never goes back: a retry's bar holds until it passes the
  // fraction the attempt before reached.)
  double reached = 0;
  const ProgressFn held = [&](std::string_view stage, double f) {
    if (!progress) return;
    if (stage == "simplify") {
      reached = std::max(reached, f);
      f = reached;
    }
    progress(stage, f);
  };
  if (levels) {
    // (Each simplification starts the list anew: a retry's levels replace
    // the first's.)
    const std::size_t nodes = b.node_base.size();
    so.on_level = [&b, nodes](const DomainLevel& l) {
      const PolyMesh& domain = l.domain;
      const std::vector<TrackedLocation>& at = l.tracked;
      if (!b.levels.empty() && domain.num_faces() > b.levels.back().quads) b.levels.clear();
      MapLevel level;
      level.quads = domain.num_faces();
      level.extraordinary = mesh_quality(domain).extraordinary.total();
      level.flips = count_map_flips(BaseCharts(domain), b.triangles, base_points(at, nodes));
      // (The base domain at the end replaces a level of as many quads.)
      if (!b.levels.empty() && b.levels.back().quads == level.quads)
        b.levels.back() = level;
      else
        b.levels.push_back(level);
    };
  }
  // For a layout carried down from a finer level (layout_by_replay, when
  // the base domain's own layout fails): the levels of at most
  // kReplayQuads quads with their tracked maps, and every change of the
  // domain after the first of them. (A simplification made again starts
  // them anew.)
  struct ReplayLevel {
    PolyMesh domain;
    std::vector<BasePoint> tracked;
    std::vector<Index> vertex_ids, quad_ids;
    std::size_t first_step = 0;  // into replay_steps
  };
  std::vector<ReplayLevel> replay_levels;
  std::vector<DomainStep> replay_steps;
  if (layout) {
    so.step_quads = kReplayQuads;
    so.on_step = [&replay_steps](const DomainStep& step) {
      if (!step.moves_only()) replay_steps.push_back(step);
    };
    const LevelFn report_level = so.on_level;
    const std::size_t nodes = b.node_base.size();
    so.on_level = [&, report_level, nodes](const DomainLevel& l) {
      if (report_level) report_level(l);
      if (l.domain.num_faces() <= kReplayQuads)
        replay_levels.push_back({l.domain, base_points(l.tracked, nodes), l.vertex_ids, l.quad_ids,
                                 replay_steps.size()});
    };
  }
  auto simplify_domain = [&] {
    replay_levels.clear();
    replay_steps.clear();
    return simplify_to_base_domain(quads, so, held, cancel);
  };
  SimplifyResult& s = b.simplified;
  s = simplify_domain();
  b.base_tolerance = so.max_distance;
  // A tolerance relative to d_B lets thin parts (a tube much thinner than
  // the whole, a plate) be cut across; the base domain then comes out of
  // slivers, and no grid on it is sound (a torus of tube radius 0.1 on a
  // ring of radius 2: base median scaled Jacobian 0.33, remesh 0.56 with 29
  // inverted quads; at a quarter of the tolerance 0.69 and 0.968). Such a
  // domain is made again at half the tolerance, up to four times (a 100:1
  // tube needs all four: median 0.37 with 49 inverted quads before, 0.957
  // and none after, its simplification then 26 s of the 29).
  for (int retry = 0; by_tolerance && retry < kBaseRetries; ++retry) {
    const double median = mesh_quality(s.base).scaled_jacobian.median;
    if (!(median < kMinBaseMedianQuality)) break;
    char text[200];
    std::snprintf(text, sizeof text,
                  "the base domain at base_tolerance %.3g was made of thin quads (median scaled "
                  "Jacobian %.2f, under %.2f): simplified again at %.3g",
                  so.max_distance, median, kMinBaseMedianQuality, so.max_distance / 2);
    b.warnings.push_back(text);
    so.max_distance /= 2;
    s = simplify_domain();
    b.base_tolerance = so.max_distance;
    ++b.base_retries;
  }
  b.seconds.simplify = seconds_since(t);
  if (!s.target_reached)
    b.warnings.push_back("the base domain target was not reached: " + s.stop_reason);

  // The map: every node of M at the base point the tracking left it.
  t = Clock::now();
  report("map", 0);
  b.node_base = base_points(s.point_map, b.node_base.size());
  // Straight triangles between tracked images fold where the map squeezes
  // M hard; relax those nodes in the base charts (M's boundary stays).
  // (The map itself is built inside the simplification, stage I; this
  // relaxation is reported as the map stage, II.)
  {
    const BaseCharts charts(s.base);
    std::vector<char> fixed(b.node_base.size(), 0);
    const VertexValences val = vertex_valences(quads);
    for (std::size_t v = 0; v < quads.num_vertices(); ++v) fixed[v] = val.on_boundary[v];
    auto relax = [&] {
      b.relaxation = untangle_map(charts, b.triangles, b.node_base, fixed, 300, cancel);
      b.tracked = b.node_base;
    };
    if (!layout) {
      relax();
      b.flips = b.relaxation.after;
      b.seconds.map = seconds_since(t);
      return b;
    }
    // A fold-free map by construction where a layout can be routed: first
    // guided by the tracked map as it is (the relaxation is then not needed:
    // it held so on the eight models where it holds at all, and on the
    // coarsest Bunny the relaxation alone takes 22 s), else by the relaxed
    // one; the relaxed tracked map stays where none is found (said in the
    // warnings).
    b.relaxation.before = b.relaxation.after = count_map_flips(charts, b.triangles, b.node_base);
    b.tracked = b.node_base;
    LayoutMapOptions lo = layout_options;
    lo.threads = options.threads;
    const LayoutFeatures features{s.input_feature_edges, s.base_feature_edges};
    // (Progress: the first layout the map stage's first half, the second
    // one, after the relaxation, its second.)
    auto share = [&](double from) -> ProgressFn {
      return [&report, from](std::string_view, double f) { report("map", from + 0.5 * f); };
    };
    // Where the tracked map is too distorted to guide the base's layout, a
    // finer level's layout carried down (the last level is the base's own):
    // from the coarsest level with at least kReplayFactor times the base's
    // quads whose own layout holds, then the next finer one.
    auto carry_down = [&] {
      if (!features.nodes.empty() || replay_levels.size() < 2) return false;
      const ReplayLevel& last = replay_levels.back();
      int tries = 0;
      for (std::size_t i = replay_levels.size() - 1; i-- > 0 && tries < 2;) {
        const ReplayLevel& level = replay_levels[i];
        if (level.domain.num_faces() < kReplayFactor * s.base.num_faces() && i > 0) continue;
        ++tries;
        const std::string from =
            "the level of " + std::to_string(level.domain.num_faces()) + " quads";
        std::vector<Vec3> position = b.node_position;
        std::vector<BasePoint> at = level.tracked;
        std::vector<std::array<Index, 3>> tris = b.triangles;
        LayoutReplay replay;
        replay.fine = &level.domain;
        replay.fine_vertex_ids = level.vertex_ids;
        replay.fine_quad_ids = level.quad_ids;
        const LayoutMapStats fine = layout_map(level.domain, BaseCharts(level.domain), position, at,
                                               tris, {}, lo, cancel, {}, &replay.fine_layout);
        if (!fine.bijective) {
          b.warnings.push_back("no layout to carry down from " + from + ": " +
                               (fine.failure.empty() ? "its embedding folds" : fine.failure));
          continue;
        }
        replay.steps.assign(replay_steps.begin() + std::ptrdiff_t(level.first_step),
                            replay_steps.end());
        replay.base_vertex_ids = last.vertex_ids;
        replay.base_quad_ids = last.quad_ids;
        std::vector<BasePoint> mapped = at;
        LayoutMapStats carried =
            layout_by_replay(s.base, charts, replay, position, mapped, tris, lo, cancel);
        carried.replayed_from_quads = level.domain.num_faces();
        carried.nodes_added = mapped.size() - b.node_base.size();  // (the finer level's too)
        carried.route_seconds += fine.route_seconds;
        carried.embed_seconds += fine.embed_seconds;
        carried.refine_seconds += fine.refine_seconds;
        if (!carried.bijective) {
          b.warnings.push_back("the layout carried down from " + from +
                               " failed: " + carried.failure);
          continue;
        }
        b.node_position = std::move(position);
        b.triangles = std::move(tris);
        b.node_base = std::move(mapped);
        b.layout = carried;
        return true;
      }
      return false;
    };
    // The base's own layout, guided by the tracked map as it is, then by
    // the relaxed one; the layout carried down last (or first).
    using CarryDown = LayoutMapOptions::CarryDown;
    const bool carried_first = lo.carry_down == CarryDown::kFirst && carry_down();
    if (!carried_first) {
      b.layout = layout_map(s.base, charts, b.node_position, b.node_base, b.triangles, features, lo,
                            cancel, share(0));
      if (!b.layout.bijective) {
        relax();
        b.layout = layout_map(s.base, charts, b.node_position, b.node_base, b.triangles, features,
                              lo, cancel, share(0.5));
      }
      if (!b.layout.bijective && lo.carry_down == CarryDown::kFallback) carry_down();
    }
    // (The layout's count is exact, each sub-triangle in its own region's
    // square; count_map_flips unfolds charts the short way round a base
    // vertex, which can misjudge a triangle there.)
    b.flips = b.layout.bijective ? MapFlips{} : count_map_flips(charts, b.triangles, b.node_base);
    if (!b.layout.bijective)
      b.warnings.push_back(
          "no fold-free map: " +
          (b.layout.failure.empty()
               ? std::to_string(b.layout.flipped + b.layout.degenerate) +
                     " sub-triangles came out flipped or flat in the layout's embedding"
               : "the layout of M along the base edges failed (" + b.layout.failure + ")") +
          "; the tracked map is used, with " + std::to_string(b.flips.flipped) +
          " folded sub-triangles");
  }
  b.seconds.map = seconds_since(t);
  return b;
}

namespace {

RemeshResult remesh_once(const PolyMesh& input, const RemeshOptions& options,
                         const ProgressFn& progress, const std::atomic<bool>* cancel);

}  // namespace

// Whether the retry at half the tolerance is kept over the first attempt:
// the one within `far` of d_B (the retry's bound) over one beyond it; then
// fewer inverted quads, except that of two that both have some, one nearer
// by half with at most twice as many (and two) is kept (fandisk with
// feature curves at 30 degrees: 0.0374 of d_B off with 3 inverted quads
// against 0.0083 with 6); then nearer by a tenth, else the first, whose
// coarser base domain has fewer extraordinary vertices (beetle.obj at
// 4,000 target vertices: 0.00958 of d_B with 2,993 base quads and 1,022
// extraordinary vertices against 0.00949 with 10,723 and 3,946).
bool retry_is_better(const RemeshResult& first, const RemeshResult& again, double far) {
  const double h1 = first.metrics.hausdorff_over_diag, h2 = again.metrics.hausdorff_over_diag;
  const std::size_t i1 = first.metrics.quality.inverted, i2 = again.metrics.quality.inverted;
  if (far > 0 && (h1 > far) != (h2 > far)) return h2 <= far;
  if (i1 > 0 && i2 > 0) {
    if (h2 <= 0.5 * h1 && i2 <= 2 * i1 + 2) return true;
    if (h1 <= 0.5 * h2 && i1 <= 2 * i2 + 2) return false;
  }
  if (i1 != i2) return i2 < i1;
  return h2 < kRetryNearer * h1;
}

RemeshResult remesh(const PolyMesh& input, const RemeshOptions& options, const ProgressFn& progress,
                    const std::atomic<bool>* cancel) {
  const auto t_start = Clock::now();
  // Each attempt's progress without its "done" (sent once, at the end),
  // its stages under `prefix`.
  const auto attempt_progress = [&progress](std::string prefix) -> ProgressFn {
    return [&progress, prefix](std::string_view stage, double f) {
      if (progress && stage != "done") progress(prefix + std::string(stage), f);
    };
  };
  RemeshResult r = remesh_once(input, options, attempt_progress(""), cancel);
  // A remesh at the deviation stop that ends far off the input
  // (RemeshOptions::retry_hausdorff, default 0.05) is made again at half the
  // tolerance. The test models at default options end at 0.0323 at most
  // (the cow; over the 110 remeshes of `qmap_bench --sweep`); a torus of
  // 3,072 triangles, tube radius 0.5 on a ring of radius 2, ended at 0.069
  // with 5 inverted quads (two cells spanning its tube next to a fold of
  // the map) and comes out at 0.0013 with none at half the tolerance. So
  // is one left with inverted quads (RemeshOptions::retry_inverted): a thin
  // plate's rim is thinner than the tolerance, and the base domain's quads
  // that turn round it leave folded cells (a CAD plate 10 x 10 x 0.2: 17
  // inverted at the tolerance, none at half of it). Over the 80 remeshes of
  // `qmap_bench --scaled`, see the README.
  const bool far_off =
      options.retry_hausdorff > 0 && r.metrics.hausdorff_over_diag > options.retry_hausdorff;
  const bool inverted = options.retry_inverted && r.metrics.quality.inverted > 0;
  // The attempt kept, with the retry's warning first.
  const auto finish = [&](RemeshResult& kept, const char* text) {
    kept.warnings.insert(kept.warnings.begin(), text);
    kept.seconds.total = seconds_since(t_start);
    if (progress) progress("done", 1);
    return std::move(kept);
  };
  if (stops_by_tolerance(options) && !far_off && !inverted && options.retry_missed > 0 &&
      options.extraordinary_goal < 0 && r.metrics.hausdorff_over_diag > options.retry_missed &&
      r.metrics.original_to_remesh_over_diag >= r.metrics.remesh_to_original_over_diag) {
    RemeshOptions again_options = options;
    again_options.extraordinary_goal = long(r.base_extraordinary);
    again_options.base_tolerance = options.base_tolerance / 2;
    RemeshResult again = remesh_once(input, again_options, attempt_progress("retry: "), cancel);
    const bool second = again.metrics.quality.inverted <= r.metrics.quality.inverted &&
                        again.metrics.hausdorff_over_diag <= 0.5 * r.metrics.hausdorff_over_diag;
    char text[400];
    std::snprintf(text, sizeof text,
                  "the remesh missed a part of the input (%.3g of d_B off it, over %.2g): made "
                  "again at base_tolerance %.3g, simplifying on where the base domain does not "
                  "deviate, toward at most %zu extraordinary vertices (%.3g, %zu extraordinary "
                  "vertices, %zu inverted quads); kept the %s",
                  r.metrics.hausdorff_over_diag, options.retry_missed, again_options.base_tolerance,
                  r.base_extraordinary, again.metrics.hausdorff_over_diag, again.base_extraordinary,
                  again.metrics.quality.inverted, second ? "second" : "first");
    return finish(second ? again : r, text);
  }
  if (!stops_by_tolerance(options) || !(far_off || inverted) || r.base_retries >= kBaseRetries) {
    if (progress) progress("done", 1);
    return r;
  }
  RemeshOptions again_options = options;
  again_options.base_tolerance = options.base_tolerance / double(1 << (r.base_retries + 1));
  // (Its progress goes out as "retry: <stage>": a stage the server does not
  // know, so a job's progress holds where the first attempt left it.)
  RemeshResult again = remesh_once(input, again_options, attempt_progress("retry: "), cancel);
  const bool second = retry_is_better(r, again, options.retry_hausdorff);
  char why[80];
  if (far_off)
    std::snprintf(why, sizeof why, "over %.2g", options.retry_hausdorff);
  else
    std::snprintf(why, sizeof why, "inverted quads left");
  char text[360];
  std::snprintf(text, sizeof text,
                "the remesh at base_tolerance %.3g was %.3g of d_B off the input (Hausdorff, %zu "
                "inverted quads), %s: made again at %.3g (%.3g, %zu inverted quads); kept the %s",
                options.base_tolerance / double(1 << r.base_retries), r.metrics.hausdorff_over_diag,
                r.metrics.quality.inverted, why, again_options.base_tolerance,
                again.metrics.hausdorff_over_diag, again.metrics.quality.inverted,
                second ? "second" : "first");
  return finish(second ? again : r, text);
}

namespace {

RemeshResult remesh_once(const PolyMesh& input, const RemeshOptions& options,
                         const ProgressFn& progress, const std::atomic<bool>* cancel) {
  const auto t_start = Clock::now();
  auto report = [&](std::string_view stage, double f) {
    if (progress) progress(stage, f);
  };
  // (Through the relaxed tracked map: resampled through the layout map,
  // Hausdorff/d_B went up on four of the ten models, 3holes 0.5% -> 6.4%;
  // README "Mapping".)
  BaseMap bm = map_to_base_domain(input, options, progress, cancel, /*layout=*/false);
  const PolyMesh& original = bm.original;
  const PolyMesh& surface_mesh = bm.surface;
  const PolyMesh& quads = bm.quads;
  const SimplifyResult& s = bm.simplified;
  RemeshResult r;
  r.repairs = bm.repairs;
  r.input_topology = bm.input_topology;
  r.polygons = bm.polygons;
  r.slivers = bm.slivers;
  r.refinement = bm.refinement;
  r.base_tolerance = bm.base_tolerance;
  r.base_retries = bm.base_retries;
  r.base_valence_collapses = s.stats.valence_collapses;
  r.base_kept_deviating = s.stats.kept_deviating;
  r.warnings = bm.warnings;
  r.seconds = bm.seconds;
  r.base = s.base;
  r.base_quads = s.base_quads;
  r.base_extraordinary = s.extraordinary;
  r.keyframes = s.keyframes.size();
  r.simplify_stop_reason = s.stop_reason;
  r.map_flips_before = bm.relaxation.before.flipped;
  r.map_flips_after = bm.relaxation.after.flipped;

  // Resample: R^0 located in the image of M on the base domain (exact
  // backward projection: every vertex lies on M).
  auto t = Clock::now();
  report("resample", 0);
  const BaseChords chords = base_chords(r.base);
  if (options.level > 0) {
    const double side = double(std::size_t(1) << options.level);
    if (side * side * double(r.base_quads) > double(kMaxOutputVertices))
      throw OptionError("bad_option", "the requested level gives more than " +
                                          std::to_string(kMaxOutputVertices) +
                                          " vertices on this base domain; choose a lower level");
  }
  std::size_t outside = 0, reprojection_fallbacks = 0;
  const BaseCharts base_charts(r.base);
  std::vector<Vec3>& node_pos = bm.node_position;
  const std::vector<BasePoint>& node_base = bm.node_base;
  const std::vector<std::array<Index, 3>>& tris = bm.triangles;
  // Cells per chord of the base domain: 2^level on every chord when a level
  // is asked for (the paper's semi-regular R^0), else sized for the target.
  const std::vector<std::size_t> finest =
      options.level > 0
          ? std::vector<std::size_t>(chords.count, std::size_t(1) << options.level)
          : chord_cells_from_map(quads, r.base, chords, node_base, options.target_vertices);
  // Grids from coarse to fine: the relaxation moves vertices far on a
  // coarse grid cheaply, each finer grid starts from the relaxed one before
  // (section 3.5 interleaves relaxation with refinement the same way). Each
  // coarser grid halves every chord's cells, until the largest is below 4.
  std::vector<std::vector<std::size_t>> sizes{finest};
  while (!sizes.back().empty() &&
         *std::max_element(sizes.back().begin(), sizes.back().end()) >= 4) {
    std::vector<std::size_t> coarser = sizes.back();
    for (std::size_t& c : coarser) c = (c + 1) / 2;
    sizes.push_back(std::move(coarser));
  }
  std::reverse(sizes.begin(), sizes.end());
  const BaseLocator locator(r.base, base_charts, std::move(node_pos), node_base, tris);
  const SurfaceProjector surface(bm.exact, options.feature_angle);
  const BoundingBox box = bounding_box(original);
  const double diagonal = norm(box.max - box.min);
  const SurfaceSamplesForLloyd lloyd_samples = samples_for_lloyd(bm.exact);
  const BaseCurves curves = base_curves_and_pins(r.base, s.base_feature_edges, surface, diagonal);
  BaseGrid grid;
  std::vector<Index> hosts;  // of the previous grid's vertices
  for (std::size_t li = 0; li < sizes.size(); ++li) {
    BaseGrid g = refine_base_domain(r.base, sizes[li]);
    for (std::size_t v = 0; v < g.mesh.num_vertices(); ++v) {
      if (v % 4096 == 0) check_cancel(cancel);
      if (li == 0) {
        // Pinned base vertices where the simplifier left them; the rest
        // through the map.
        // Both lie on M, which leaves the input where it has non-planar
        // faces (M's face centroids): onto the input itself.
        Vec3 p;
        if (v < r.base.num_vertices() && curves.pinned[v]) {
          p = curves.start[v];
        } else {
          const BaseLocator::Hit h = locator.locate(g.point[v]);
          p = h.position;
          outside += !h.inside;
        }
        const SurfaceProjector::Hit h = surface.on_surface(p);
        g.mesh.positions[v] = h.found() ? h.point : p;
        continue;
      }
      // Base vertices stay where the coarser grid has them.
      if (v < r.base.num_vertices()) {
        g.mesh.positions[v] = grid.mesh.positions[v];
        continue;
      }
      // Bilinear in the relaxed coarser grid, then onto the surface.
      const BasePoint& bp = g.point[v];
      const std::size_t nu = grid.quad_cells[bp.quad][0], nvv = grid.quad_cells[bp.quad][1];
      const double x = bp.u * double(nu), y = bp.v * double(nvv);
      const std::size_t i = std::min<std::size_t>(std::size_t(std::max(0.0, x)), nu - 1);
      const std::size_t j = std::min<std::size_t>(std::size_t(std::max(0.0, y)), nvv - 1);
      const double a = x - double(i), b = y - double(j);
      const Index* c = grid.mesh.face_vertices(grid.cell_face(bp.quad, i, j));
      const Vec3* P = grid.mesh.positions.data();
      const Vec3 want = P[c[0]] * ((1 - a) * (1 - b)) + P[c[1]] * (a * (1 - b)) +
                        P[c[2]] * (a * b) + P[c[3]] * ((1 - a) * b);
      const Vec3 cell_normal = cross(P[c[2]] - P[c[0]], P[c[3]] - P[c[1]]);
      // The closest point on M when it faces the cell's way (nearly always);
      // else the closest within reach of the surface triangle of the cell's
      // nearest corner (a walk over M's triangles; on the Bunny it visited a
      // thousand or more per vertex, a second per level).
      SurfaceProjector::Hit h = surface.on_surface(want);
      if (!h.found() || dot(h.normal, normalized(cell_normal)) <= 0.5) {
        const Index corner = c[(a < 0.5 ? (b < 0.5 ? 0 : 3) : (b < 0.5 ? 1 : 2))];
        h = surface.near(want, hosts[corner], 2 * norm(P[c[2]] - P[c[0]]));
      }
      // Refuse only a point on a sheet facing away (a thin part's other
      // side); across a crease the normals may differ by 90 degrees.
      if (h.found() && dot(h.normal, normalized(cell_normal)) > -0.1) {
        g.mesh.positions[v] = h.point;
      } else {
        // Through the map, which lands on M: then onto the input itself.
        const Vec3 p = locator.locate(bp).position;
        const SurfaceProjector::Hit on = surface.on_surface(p);
        g.mesh.positions[v] = on.found() ? on.point : p;
        ++reprojection_fallbacks;
      }
    }
    std::vector<char> pinned(g.mesh.num_vertices(), 0);
    std::copy(curves.pinned.begin(), curves.pinned.end(), pinned.begin());
    const std::vector<std::array<Index, 2>> curve_edges = grid_edges_along(g, curves.edges);
    SurfaceRelaxer relaxer(g.mesh, surface, curve_edges, pinned);
    SurfaceRelaxOptions ro;
    ro.threads = unsigned(options.threads);
    ro.iterations = li == 0 ? 40 : 15;
    ro.area_weighted = true;
    // Quads cutting through a curved part weigh more (see
    // SurfaceRelaxOptions::chord_weight): over the ten test models at ten
    // grid sizes (100 remeshes), inverted quads 79 -> 61 and remeshes with
    // none 65 -> 75, Hausdorff/d_B mean 0.0173 -> 0.0170.
    ro.chord_weight = 3;
    relaxer.relax(ro, cancel);
    // Lloyd: pull vertices into what the coarse placement undersampled.
    ro.area_weighted = false;
    relaxer.lloyd(lloyd_samples.points, lloyd_samples.normals, lloyd_samples.weights, 10, ro,
                  cancel);
    ro.area_weighted = true;
    CoverOptions co;
    co.threads = unsigned(options.threads);
    double cover_tol = 0;
    {
      // Cover: points of the input farther from this grid than a quarter of
      // its mean edge (at least 0.5% of d_B) pull the nearest vertex onto them.
      double edge_sum = 0;
      std::size_t edge_count = 0;
      for (std::size_t f = 0; f < g.mesh.num_faces(); ++f) {
        const Index* q = g.mesh.face_vertices(f);
        for (int k = 0; k < 4; ++k)
          edge_sum += norm(g.mesh.positions[q[k]] - g.mesh.positions[q[(k + 1) % 4]]);
        edge_count += 4;
      }
      cover_tol = std::max(0.005 * diagonal,
                           0.25 * edge_sum / double(std::max<std::size_t>(1, edge_count)));
      for (int round = 0; round < 6; ++round) {
        const std::size_t moved = relaxer.cover(surface_mesh.positions, cover_tol, cancel, co);
        if (moved == 0) break;
        ro.iterations = 8;
        relaxer.relax(ro, cancel);
      }
    }
    ro.area_weighted = false;
    ro.iterations = 10;
    relaxer.relax(ro, cancel);
    // Tangles left: re-place them in growing patches.
    for (int rings : {1, 2, 4, 8}) {
      if (relaxer.untangle(rings, 30, cancel) == 0) break;
      ro.iterations = 5;
      relaxer.relax(ro, cancel);
    }
    // Then hill-climb on the worst quads that are left.
    relaxer.raise_worst(20, cancel);
    if (li + 1 == sizes.size()) relaxer.mend_folds(20, cancel);
    // A last cover on the finished grid: the relaxation, untangling and
    // hill climbs since the cover above can pull vertices off tips again
    // (its moves fold nothing, so the quads keep what the climbs gave them).
    // Its targets are the input's vertices and every fourth of the Lloyd
    // samples (~50,000 points inside the input's faces): a big face of a
    // low-poly model (suzanne's ears) can pass far from the grid between
    // its corners. Over `qmap_bench --sweep` (110 remeshes) Hausdorff/d_B
    // mean 0.0132 -> 0.0125, suzanne's 0.0244 -> 0.0176, the inverted
    // quads the same (targets along the input's edges and inside its
    // faces every half cell, for every cover, put a quad across a hole of
    // 3holes: see the README's "Resampling").
    if (li + 1 == sizes.size()) {
      std::vector<Vec3> targets = surface_mesh.positions;
      for (std::size_t i = 0; i < lloyd_samples.points.size(); i += 4)
        targets.push_back(lloyd_samples.points[i]);
      for (int round = 0; round < 3; ++round)
        if (relaxer.cover(targets, cover_tol, cancel, co) == 0) break;
    }
    // And the other side: quads whose middles leave the input although
    // their corners lie on it (a quad spanning a crease or a groove) pull a
    // corner toward it where that brings the quad nearer and uncovers
    // nothing (see SurfaceRelaxer::tighten). Over the ten test models at
    // eleven grid sizes (`qmap_bench --sweep`, 110 remeshes): Hausdorff/d_B
    // within 1% on 51 against 45, mean 0.0143 -> 0.0132, inverted quads the
    // same.
    if (li + 1 == sizes.size()) {
      TightenOptions to;
      to.threads = unsigned(options.threads);
      // Six rounds, not three: over the 80 remeshes of `qmap_bench
      // --scaled`, within 1% 41 -> 45, Hausdorff/d_B mean 0.0121 -> 0.0115,
      // all four gates 27 -> 29, remeshes without an inverted quad 78 = 78.
      to.rounds = 6;
      relaxer.tighten(surface_mesh.positions, cover_tol, cancel, to);
    }
    hosts = relaxer.host_triangles();
    report("resample", 0.3 + 0.6 * double(li + 1) / double(sizes.size()));
    grid = std::move(g);
  }
  if (outside > 0)
    r.warnings.push_back(std::to_string(outside) + " of " +
                         std::to_string(grid.mesh.num_vertices()) +
                         " grid vertices fell outside the image of the input on the base domain "
                         "(a fold of the map) and started on the nearest triangle");
  if (s.tracked_fallbacks > 0)
    r.warnings.push_back(std::to_string(s.tracked_fallbacks) + " of " +
                         std::to_string(s.tracked_transfers) +
                         " simplification steps were mapped by closest point (their region did "
                         "not flatten); the map may fold there");
  if (reprojection_fallbacks > 0)
    r.warnings.push_back(std::to_string(reprojection_fallbacks) +
                         " refined grid vertices could not be projected from the coarser grid "
                         "and were placed through the map instead");
  // Far from the target either way: cells come in whole numbers along
  // each chord, so a base domain of few long chords has few sizes
  // (cheburashka's second attempt: one chord through all 1,673 quads, 6,694
  // vertices at two cells or 15,059 at three), and one of more quads than
  // the target allows cells has one cell a quad (thin base domains made
  // again at smaller tolerances).
  const double out_vertices = double(grid.mesh.num_vertices());
  if (options.level == 0 && (out_vertices > kTargetWarning * double(options.target_vertices) ||
                             kTargetWarning * out_vertices < double(options.target_vertices))) {
    char text[320];
    std::snprintf(text, sizeof text,
                  "the remesh has %zu vertices for a target of %zu: cells come in whole numbers "
                  "along each of the %zu chords (strips of quads) of its base domain of %zu "
                  "quads, one a quad at the least, and this is the nearest size (base_tolerance "
                  "%.3g)",
                  grid.mesh.num_vertices(), options.target_vertices, chords.count,
                  r.base.num_faces(), bm.base_tolerance);
    r.warnings.push_back(text);
  }
  r.seconds.resample = seconds_since(t);

  // UV atlas: one chart per base quad, a rectangle as long and as wide as
  // the quad's grid is on the surface (the mean length of its rows of cells
  // and of its columns), so texels come out about square and even in size
  // even where a quad has many more cells one way than the other.
  std::vector<std::array<double, 2>> chart_sizes(r.base_quads, {0.0, 0.0});
  for (std::size_t f = 0; f < grid.mesh.num_faces(); ++f) {
    const Index* q = grid.mesh.face_vertices(f);
    const Vec3* P = grid.mesh.positions.data();
    const Index b = grid.face_quad[f];
    // Grid faces run (i, j) (i+1, j) (i+1, j+1) (i, j+1): edges 0-1 and
    // 3-2 along u, 1-2 and 0-3 along v; a row has quad_cells[b][0] cells.
    chart_sizes[b][0] +=
        0.5 * (norm(P[q[1]] - P[q[0]]) + norm(P[q[2]] - P[q[3]])) / double(grid.quad_cells[b][1]);
    chart_sizes[b][1] +=
        0.5 * (norm(P[q[2]] - P[q[1]]) + norm(P[q[3]] - P[q[0]])) / double(grid.quad_cells[b][0]);
  }
  const std::vector<ChartRect> charts = pack_charts(chart_sizes);
  PolyMesh& out = grid.mesh;
  out.uvs.resize(out.num_corners());
  out.corner_uv.resize(out.num_corners());
  for (std::size_t c = 0; c < out.num_corners(); ++c) {
    // corner_uv of the grid is per corner already; corners of one chart that
    // share a grid vertex share the value, so exporters weld them.
    const ChartRect& rect = charts[grid.face_quad[c / 4]];
    out.uvs[c] = {rect.u0 + grid.corner_uv[c].u * rect.width,
                  rect.v0 + grid.corner_uv[c].v * rect.height};
    out.corner_uv[c] = Index(c);
  }
  const UvCheck uv = check_uvs(out, grid.face_quad, charts);
  r.uv.charts = charts.size();
  r.uv.flipped_faces = uv.flipped_faces;
  r.uv.overlapping_faces = uv.overlapping_faces;
  const TexelAnisotropy texels = texel_anisotropy(out);
  r.uv.texel_anisotropy_median = texels.median;
  r.uv.texel_anisotropy_p95 = texels.p95;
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
  if (r.metrics.quality.inverted > 0) {
    r.approximate = true;
    r.warnings.push_back(std::to_string(r.metrics.quality.inverted) + " of " +
                         std::to_string(r.metrics.quality.faces) +
                         " quads are inverted (scaled Jacobian <= 0): the relaxation could not "
                         "untangle them (usually around thin parts or where the map folded)");
  }
  if (r.metrics.hausdorff_over_diag > kFarWarning) {
    // Which side, and where: the place to look at in a viewer.
    const bool remesh_side =
        r.metrics.remesh_to_original_over_diag >= r.metrics.original_to_remesh_over_diag;
    const Vec3& at = remesh_side ? r.metrics.remesh_farthest : r.metrics.original_farthest;
    char text[320];
    std::snprintf(text, sizeof text,
                  "the remesh is %.3g of d_B from the input at its farthest (over the %g%% "
                  "aimed at): %s near (%.6g, %.6g, %.6g)",
                  r.metrics.hausdorff_over_diag, 100 * kFarWarning,
                  remesh_side ? "a quad of the remesh spans a gap or a groove of the input"
                              : "the remesh misses a part of the input (a tip or a thin part)",
                  at.x, at.y, at.z);
    r.warnings.push_back(text);
  }
  if (r.metrics.quality.crushed_faces > 0)
    r.warnings.push_back(std::to_string(r.metrics.quality.crushed_faces) + " of " +
                         std::to_string(r.metrics.quality.faces) +
                         " quads are crushed (a side under " +
                         std::to_string(int(100 * kCrushedEdgeFraction + 0.5)) +
                         "% of the median edge): usually in a narrow groove where the base "
                         "domain has sliver quads");
  r.seconds.total = seconds_since(t_start);
  report("done", 1);
  return r;
}

}  // namespace

}  // namespace qmap
