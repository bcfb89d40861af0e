#pragma once
// The whole pipeline in one call (the entry point of the CLI's `qmap remesh`
// and of the server's workers): repair, Catmull-Clark split, simplification to
// the base domain with its keyframes, keyframe mapping, resampling and
// backward projection onto the input, UV atlas, metrics.
//
// The option names below are the public ones: the CLI flags (with dashes),
// the server's query parameters and the Python client's keywords use them.

#include <array>
#include <atomic>
#include <cstddef>
#include <string>
#include <vector>

#include "qmap/base_grid.h"
#include "qmap/edge_refine.h"
#include "qmap/layout_map.h"
#include "qmap/map_untangle.h"
#include "qmap/mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/metrics.h"
#include "qmap/polygon_triangulate.h"
#include "qmap/progress.h"
#include "qmap/simplify.h"
#include "qmap/sliver_collapse.h"
#include "qmap/topology.h"

namespace qmap {

struct RemeshOptions {
  // Base domain size. At most one of base_quads / max_extraordinary is set;
  // with neither, simplification stops when the base domain deviates from the
  // input by more than base_tolerance (relative to d_B) or cannot go further.
  std::size_t base_quads = 0;
  long max_extraordinary = -1;
  double base_tolerance = 0.1;
  // At the deviation stop (no base_quads / max_extraordinary): a domain
  // with more extraordinary vertices than this when it first deviates
  // simplifies on where it does not deviate yet, toward at most this many
  // (SimplifyOptions::extraordinary_goal); -1 = stop at the first deviation
  // (the default). At 100, over the 80 remeshes of `qmap_bench --scaled`:
  // with at most 100 extraordinary vertices 47 -> 55, within 1%
  // Hausdorff/d_B 39 -> 43, with an inverted quad 2 either way, but with a
  // median scaled Jacobian of at least 0.95 72 -> 62 (the coarser domain has
  // worse-shaped quads, and a remesh's cells follow its quads' shapes), and
  // all four of the gates met on 29 against 27; a trade, not a
  // better default (README "Benchmark").
  long extraordinary_goal = -1;
  // Output density: about target_vertices vertices, or, when level > 0, every
  // base quad split into a 2^level x 2^level grid.
  std::size_t target_vertices = 10000;
  int level = 0;
  // Feature curves: edges with a dihedral angle above this (degrees); 0 = off.
  double feature_angle = 0;
  // Keyframe spacing, relative to d_B (section 3.2).
  double keyframe_distance = 0.01;
  // At the deviation stop (no base_quads / max_extraordinary), a remesh
  // farther than this from the input (Hausdorff/d_B) is made again at half
  // the tolerance and the better of the two kept (fewer inverted quads, then
  // nearer), with a warning; 0 = never. (Not a server or CLI option.)
  double retry_hausdorff = 0.05;
  // Likewise a remesh left with inverted quads (thin plates, whose rim is
  // thinner than the tolerance: a 10 x 10 x 0.2 plate 17-22 inverted, none
  // to 3 at half the tolerance). (Not a server or CLI option.)
  bool retry_inverted = true;
  // Likewise a remesh that misses a part of the input (Hausdorff/d_B above
  // this, attained on the input's side: an ear or a horn thinner than the
  // tolerance, which the base domain flattened), when neither retry above
  // applies and no extraordinary_goal is set: made again at half the
  // tolerance with the extraordinary_goal at the first base domain's
  // extraordinary count (the places that deviate keep their quads, the rest
  // simplifies on toward as few extraordinary vertices as before; the cow's
  // ears and horns: 0.0323 -> 0.0080, 88 -> 101 extraordinary vertices, SJ
  // median 0.967 -> 0.937), and
  // the second kept if it is at most half as far with no more inverted
  // quads; 0 = never. (Not a server or CLI option.)
  double retry_missed = 0.01;
  // Metrics sampling (0 = automatic) and seed.
  std::size_t metric_samples = 0;
  unsigned threads = 0;  // 0 = all cores
};

// Validates option ranges; throws OptionError naming the option.
void validate(const RemeshOptions& options);

struct StageTimes {
  double repair = 0;    // read-side validation and repair
  double split = 0;     // Catmull-Clark split
  double simplify = 0;  // Table 1 column I
  double map = 0;       // column II
  double resample = 0;  // column III
  double metrics = 0;
  double total = 0;  // column T
};

struct UvReport {
  std::size_t charts = 0;
  std::size_t flipped_faces = 0;
  std::size_t overlapping_faces = 0;
  // Texel anisotropy of a face: its aspect in UV (mean of the two u edges
  // over the mean of the two v edges) over its aspect on the surface, or the
  // inverse, whichever is >= 1 (1: square texels); median and 95th
  // percentile over the faces.
  double texel_anisotropy_median = 0;
  double texel_anisotropy_p95 = 0;
};

struct RemeshResult {
  PolyMesh remesh;  // quads with per-corner UVs
  PolyMesh base;    // the base domain M^0
  std::size_t base_quads = 0;
  std::size_t base_extraordinary = 0;
  std::size_t keyframes = 0;
  RepairReport repairs;
  // Slivers' short edges collapsed (sliver_collapse.h), then long input
  // edges split (edge_refine.h), before the quad split.
  PolygonTriangulateStats polygons;
  SliverCollapseStats slivers;
  EdgeRefineStats refinement;
  TopologyReport input_topology;
  RemeshMetrics metrics;
  UvReport uv;
  StageTimes seconds;
  std::string simplify_stop_reason;
  // The deviation tolerance the base domain was made with (0 with an
  // explicit target): base_tolerance, or less after retries (a domain of
  // thin quads is made again at half the tolerance, see remesh.cpp).
  double base_tolerance = 0;
  int base_retries = 0;
  // Of the simplification's collapses, those made for valence after the
  // deviation stop (SimplifyOptions::valence_collapses).
  std::size_t base_valence_collapses = 0;
  // Base quads kept as they were where the domain deviated while the rest
  // simplified on (RemeshOptions::extraordinary_goal); 0 when it stopped at
  // the first deviation.
  std::size_t base_kept_deviating = 0;
  // Sub-triangles of M whose image on the base domain is folded, before and
  // after the map's relaxation (map_untangle.h).
  std::size_t map_flips_before = 0, map_flips_after = 0;
  // True when the remesh misses a guarantee of the method (see warnings):
  // some quads are inverted (scaled Jacobian <= 0) because the relaxation
  // could not untangle them.
  bool approximate = false;
  std::vector<std::string> warnings;
};

// The tracked map at one level of the simplification (BaseMap::levels):
// the domain's size and M's sub-triangles folded on it.
struct MapLevel {
  std::size_t quads = 0;
  std::size_t extraordinary = 0;
  MapFlips flips;  // of the tracked map onto this domain, as it is
};

// The first half of remesh(): repair, long-edge refinement, quad split, the
// base domain (made again when it comes out of thin quads) and the map of M
// onto it, relaxed. remesh() resamples through it; `qmap map` shows it.
struct BaseMap {
  PolyMesh original;  // the input after repair
  // `original` with its non-convex polygons cut into triangles (a fan over
  // an L-shaped face covers ground outside it): the surface the remesh's
  // vertices are put on.
  PolyMesh exact;
  PolyMesh surface;           // after sliver collapse and long-edge refinement (the same surface)
  PolyMesh quads;             // M: the quad split of `surface`
  SimplifyResult simplified;  // the base domain M^0 and the tracked points
  // M's nodes: its vertices, then its quad centroids (then, with a layout
  // that split sub-triangles for room, edge midpoints); each quad's four
  // sub-triangles (corner k, corner k+1, centroid), or their parts, the
  // map's elements. Without the layout: M's vertices alone, each quad's two
  // halves across its shorter diagonal the elements (the layout's paths run
  // through the centroids; on the Bunny, tracking them too took a quarter
  // of the simplification's time, and relaxing their map twice as long).
  std::vector<Vec3> node_position;
  std::vector<BasePoint> node_base;  // the map: every node's base point
  std::vector<std::array<Index, 3>> triangles;
  MapUntangleStats relaxation;  // folded sub-triangles before and after
  // The map made anew in a layout of M cut along paths for the base edges
  // (layout_map.h), when asked for; when it holds (layout.bijective) it is
  // the map above, node_base, with the nodes its splits added; else the
  // relaxed tracked map is kept and layout.failure says why.
  LayoutMapStats layout;
  MapFlips flips;  // of the map kept (count_map_flips)
  // The tracked map after its relaxation, at M's own nodes (vertices, and
  // quad centroids with the layout): the layout's guide, kept for inspection.
  std::vector<BasePoint> tracked;
  // With `levels`: the tracked map each time the domain's quads have
  // halved (SimplifyOptions::on_level) and at the base domain (last; before
  // the relaxation, `relaxation` has both counts), of the simplification
  // the map was made from.
  std::vector<MapLevel> levels;
  RepairReport repairs;
  TopologyReport input_topology;
  PolygonTriangulateStats polygons;
  SliverCollapseStats slivers;
  EdgeRefineStats refinement;
  double base_tolerance = 0;  // as in RemeshResult
  int base_retries = 0;
  std::vector<std::string> warnings;
  StageTimes seconds;  // repair, split, simplify, map
};

// Progress stages "repair", "split", "simplify", "map"; throws as remesh().
// `layout`: make the layout map too (the map kept where it holds); without
// it the map is the relaxed tracked one over M's vertices, which remesh()
// resamples through for now (the resampling is not yet robust to the layout
// map's distribution: README "Mapping").
// `layout_options`: the layout's own (its threads come from `options`).
// `levels`: fill BaseMap::levels (each level waits for the tracking and
// counts the folds over all of M; `qmap map` reports them).
BaseMap map_to_base_domain(const PolyMesh& input, const RemeshOptions& options = {},
                           const ProgressFn& progress = {},
                           const std::atomic<bool>* cancel = nullptr, bool layout = true,
                           const LayoutMapOptions& layout_options = {}, bool levels = false);

// `input` is any polygon mesh as read (it is repaired first). Progress stages:
// "repair", "split", "simplify", "map", "resample", "metrics". Throws the
// core's errors (InvalidMeshError, TopologyError, OptionError, CancelledError,
// Error with code "mapping_failed" ...) with messages meant for users.
RemeshResult remesh(const PolyMesh& input, const RemeshOptions& options = {},
                    const ProgressFn& progress = {}, const std::atomic<bool>* cancel = nullptr);

// remesh()'s choice between a first attempt and its retry at half the
// tolerance (RemeshOptions::retry_hausdorff, retry_inverted), on their
// Hausdorff distances and inverted quads; `far` is retry_hausdorff. True
// keeps the retry. (Exposed for its test.)
bool retry_is_better(const RemeshResult& first, const RemeshResult& again, double far);

}  // namespace qmap
