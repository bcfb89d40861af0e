#pragma once
// Quad-only simplification to a coarse base domain with the keyframe stack of
// sections 3.1 and 3.2 of the paper (Daniels, Silva, Cohen 2009), using the
// deletion operators of quad-mesh simplification (Daniels et al. 2008; Tarini
// et al. 2010): diagonal collapse, doublet removal and edge rotation, and the
// global polychord collapse when no local operation applies (it is also what
// shortens boundary loops: diagonal collapses never remove a boundary vertex).
//
// Guarantees after every operation: quad-only, manifold, no degenerate quad
// (the four triangles from its centroid to its edges, the paper's virtual
// split, all turn the quad's way), consistent orientation; genus, boundary
// loops and components unchanged (every operation keeps V - E + F and every
// vertex fan a single disk or half-disk, and joins two boundary vertices only
// by collapsing the boundary edge between them at the end of a polychord);
// boundary vertices stay on the boundary and feature vertices in place; every
// vertex lies on the input surface (closest-point projection on M). An
// operation that would break one of these, or produce a quad folded with
// respect to the surface, is not applied.
//
// The judgement relaxes in phases, each entered when nothing more applies:
// corners no worse than `min_quality` against the surface normals; then any
// positive corner; then corners against the quad's own normal, the quad
// facing the surface (up to here every corner is convex: scaled Jacobian
// > 0); last, shape only: star-shaped quads (a reflex corner allowed), no
// two neighbouring quads folded onto each other (turn > 172 degrees), closed
// components keeping the sign of their volume. The last phase is what takes
// thin limbs (a horse's legs, a knight's arms) down to a 6-12 quad domain:
// on them the surface normals under a coarse quad's corners point every way.
// A target (`base_quads`, `max_extraordinary`) met before the phase never
// sees it, and a run with a deviation stop (`max_distance`, the remesh's
// default) never enters it: there a well-shaped domain matters more than
// the last quads (with feature curves the stop may never come, and the
// phase would coarsen the domain into badly shaped quads).

#include <array>
#include <atomic>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "qmap/mesh.h"
#include "qmap/progress.h"

namespace qmap {

// Where a tracked point of M is on a domain: face, its sub-triangle k
// (corners k, k+1 and the centroid) and the weights of the first two.
struct TrackedLocation {
  Index face = kInvalidIndex;
  int k = 0;
  double w0 = 0, w1 = 0;
};

// A level of the simplification with the tracked map onto it (see
// SimplifyOptions::on_level): the domain as it is, where every tracked
// point is on it (TrackedLocation::face indexes the domain's faces), and
// the simplifier's ids of the domain's vertices and faces (those of
// DomainStep), with the number of steps reported before it.
struct DomainLevel {
  const PolyMesh& domain;
  const std::vector<TrackedLocation>& tracked;
  std::vector<Index> vertex_ids, quad_ids;
  std::size_t steps = 0;
};
using LevelFn = std::function<void(const DomainLevel&)>;

// A change of the domain (SimplifyOptions::on_step): these quads replaced
// by those over the same rim, as simplifier quad ids with their corners
// (simplifier vertex ids, counter-clockwise) and the corners' positions.
struct DomainStepQuad {
  Index id;
  std::array<Index, 4> v;
  std::array<Vec3, 4> p;
};
struct DomainStep {
  std::vector<DomainStepQuad> before, after;
  // The same quads with the same corners: a smoothing move, which changes
  // positions only (no layout of the domain changes with it).
  bool moves_only() const {
    if (before.size() != after.size()) return false;
    for (std::size_t j = 0; j < before.size(); ++j)
      if (before[j].id != after[j].id || before[j].v != after[j].v) return false;
    return true;
  }
};
using StepFn = std::function<void(const DomainStep&)>;

struct SimplifyOptions {
  // Stop when the domain has at most this many quads; 0 = no quad target.
  std::size_t base_quads = 0;
  // Stop when the domain has at most this many extraordinary vertices;
  // negative = no such target. With neither target, simplify as far as the
  // operators allow (the coarsest domain).
  long max_extraordinary = -1;
  // A keyframe is committed when the current mesh is farther than this from
  // the last keyframe (relative to the bounding-box diagonal d_B), or when
  // projecting the last keyframe onto it flips an element (section 3.2).
  double keyframe_distance = 0.01;
  // Keep the intermediate keyframes (K^M .. K^0) in the result. The mapping
  // stage needs them; `qmap simplify` without --keyframes-dir does not.
  bool keep_keyframes = true;
  // Track every vertex and quad centroid of M through every operation and
  // smoothing move (a bijective, geometric map of each operation's small
  // disk, see simplify.cpp), giving SimplifyResult::point_map. Work in
  // progress; off by default.
  bool track_points = false;
  // With track_points: M's quad centroids too (point_map then holds M's
  // vertices, then its centroids). The layout map routes through them; the
  // remesh's map does without them (they were half the tracked points and
  // a quarter of the simplification's time on the Bunny).
  bool track_centroids = true;
  // 2: the split phase's two halves run on two threads (inputs of 50,000
  // quads or more, see simplify.cpp), and with track_points the tracking of
  // the whole-domain phase runs on a second thread, fed in the order of the
  // operations. The same result as 1, in less time on two cores; 1 keeps
  // everything on the calling thread (as does a single-core machine).
  int threads = 2;
  // With track_points and no other target: stop once the domain deviates
  // from M by more than this (relative to d_B; the largest distance from a
  // vertex of M to its tracked point, checked every time another 5% of the
  // quads is gone). 0 = off.
  double max_distance = 0;
  // With max_distance: when the domain first deviates by more with more
  // extraordinary vertices than this, the run does not stop there. The
  // quads that deviate (hosting a point tracked farther than 3/4 of
  // max_distance) and those around them are frozen, and the rest of the
  // domain simplifies on, each place frozen as it comes to deviate, until
  // the domain has at most this many extraordinary vertices or no operation
  // applies in the judgement it had at the first deviation. So one tip or
  // thin part that reaches the tolerance early no longer holds the whole
  // domain at a fine level. Negative = off (the first deviation stops the
  // run). Not in the split phase, whose deviation stops the run.
  long extraordinary_goal = -1;
  // Edges of M whose dihedral angle (between the two quads' normals) is above
  // this many degrees are feature curves: no operation collapses across them,
  // so they stay base-domain edges. 0 = off (the default, as in Blender's and
  // Instant Meshes' remeshers).
  double feature_angle = 0;
  // Minimum corner quality (scaled Jacobian measured against the surface
  // normals at the quad's vertices) an operation may leave behind.
  double min_quality = 0.05;
  // No operation leaves a boundary vertex in a single quad (a corner of the
  // domain) where M's boundary has no corner (polyline corners at 5% of d_B):
  // that quad's corner would be a straight angle, and the grid resampled
  // into it degenerate there. The remesh asks for it; off by default, as it
  // keeps open models' coarsest domains finer (camelhead 1 -> 20 quads).
  // Once nothing else applies, corners the domain already has on a smooth
  // part of the boundary (M has them where an input face has two boundary
  // edges in a row: a disc that is one polygon has nothing else) may move
  // along it: an operation may make one where it removes one.
  bool corners_only_at_boundary_corners = false;
  // Edge rotations toward valence 4 around each collapse also while the
  // domain has more than 1/8 of M's quads. Off by default: at those finest
  // levels a rotation is soon undone or overtaken by the next collapses
  // nearby, and trying one at every irregular vertex around every collapse
  // was a third of the work (the Bunny: 169k rotations for 162k collapses;
  // without them 23k rotations, 142k collapses, and its coarsest domain in
  // 4.1 s instead of 6.4 s, 13 quads / 9 extraordinary instead of 16 / 14).
  // The remesh turns them on: its default domains, stopped by deviation,
  // came out with better-shaped remeshes with them (median scaled Jacobian
  // >= 0.95 on all ten test models against eight of ten without).
  bool fine_level_rotations = false;
  // After a deviation stop (max_distance, with track_points): diagonal
  // collapses of interior quads that take two or more irregular vertices
  // off (valence-3 corners across one diagonal, 5 across the other), away
  // from where the domain already deviates by half max_distance. Off by
  // default; the remesh turns it on: over its ten test models at five grid
  // sizes, extraordinary vertices 117 -> 97 a model on average, with the
  // same Hausdorff distance (median 0.0178 -> 0.0155 of d_B, mean 0.0180 ->
  // 0.0183) and inverted quads 36 -> 44 over the fifty remeshes.
  bool valence_collapses = false;
  // With track_points: called with the domain and the tracked map onto it
  // each time the quads have halved since the last call (checked with the
  // deviation, every 5% of the quads removed) once the domain is simplified
  // whole (not in the split phase), and with the base domain at the end.
  // Each call waits for the tracking to catch up and copies the domain:
  // for reports (`qmap map`), not for the remesh.
  LevelFn on_level;
  // Called with every change of the domain's quads (operations and
  // smoothing moves, in order) once the domain is simplified whole and has
  // at most step_quads quads, and for the levels after that (on_level's
  // `steps` counts them). For replaying the domain's coarsest changes
  // (layout_map.h); the remesh does without.
  StepFn on_step;
  std::size_t step_quads = 0;
};

struct SimplifyStats {
  std::size_t collapses = 0;
  std::size_t doublets = 0;
  std::size_t rotations = 0;
  std::size_t valence_collapses = 0;  // of `collapses`: SimplifyOptions::valence_collapses
  std::size_t polychords = 0;         // polychord collapses
  // SimplifyOptions::extraordinary_goal: quads kept as they were where the
  // domain deviated (0: the run stopped at the first deviation, or had none).
  std::size_t kept_deviating = 0;
  std::size_t rejected = 0;  // operations refused by a topology or geometry check
  std::size_t smoothing_moves = 0;
  std::size_t keyframes_by_distance = 0;  // committed: farther than d from the last
  std::size_t keyframes_by_flip = 0;      // committed: the last would flip on projection
};

struct SimplifyResult {
  PolyMesh base;                    // M^0 = K^0
  std::vector<PolyMesh> keyframes;  // K^M = M first, K^0 = base last
  // Per keyframe, per vertex: the vertex of M it descends from (the same id in
  // two keyframes is the same simplifier vertex, possibly moved). The mapping
  // uses it to carry unchanged regions over exactly.
  std::vector<std::vector<Index>> keyframe_ids;
  // With track_points: where each vertex (first) and each quad centroid of M
  // (with track_centroids) ended on the base domain: base face, its
  // sub-triangle k (corners k, k+1 and the centroid) and the weights of the
  // first two.
  using BaseLocation = TrackedLocation;
  std::vector<BaseLocation> point_map;
  std::size_t tracked_transfers = 0;  // operations that moved tracked points
  std::size_t tracked_fallbacks = 0;  // of them, regions mapped by closest point
  double tracked_distance = 0;        // the last deviation measured (relative to d_B)
  std::size_t input_quads = 0;
  // Rounds of the split phase (two halves simplified on two threads, see
  // simplify.cpp): 0 for inputs under 50,000 quads, with feature curves or
  // with an extraordinary-vertex target.
  std::size_t split_rounds = 0;
  std::size_t base_quads = 0;
  std::size_t extraordinary = 0;                          // of the base domain
  std::size_t feature_edges = 0;                          // of M, with feature_angle > 0
  std::vector<std::array<Index, 2>> base_feature_edges;   // base-domain vertex pairs
  std::vector<std::array<Index, 2>> input_feature_edges;  // M's vertex pairs (low, high)
  // False when the topology stopped short of the requested target; true
  // without a target (the coarsest domain was asked for).
  bool target_reached = false;
  // (true without a target: the coarsest was asked for)
  std::string stop_reason;
  SimplifyStats stats;
};

// `quads` is the quad split M of the input (quad-only, manifold, consistently
// oriented: repair_mesh + catmull_clark_split). Throws InvalidMeshError when it
// is not quad-only, OptionError for invalid options, CancelledError when
// `cancel` is set (checked every few operations).
SimplifyResult simplify_to_base_domain(const PolyMesh& quads, const SimplifyOptions& options = {},
                                       const ProgressFn& progress = {},
                                       const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
