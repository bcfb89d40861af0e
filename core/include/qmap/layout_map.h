#pragma once
// A bijective map of M onto the base domain by construction: the tracked
// map (simplify.cpp, relaxed by map_untangle.h) only guides a layout, and
// the map is then made anew inside it.
//
// 1. Corners. Every base vertex gets a node of M: the nearest in space to
//    the base vertex (the simplifier leaves base vertices on M) among the
//    nodes the tracked map puts into the vertex's quads, with more edges
//    than the vertex has quads, and at least three edges from any other
//    corner (on M's boundary for base vertices on the base's boundary).
// 2. Paths. Every base edge gets a path of M's edges between its corners:
//    M's boundary for a boundary edge. For the others, each corner's ring
//    of neighbours is dealt out beforehand to its base edges in the base's
//    cyclic order (evenly spread, turned to fit the tracked images; when
//    that routing fails, turned again to fit them and the directions to
//    the edges' other corners, see corner_direction_weights), so
//    every path leaves and enters its corners in the right order; then the
//    paths are routed by negotiation (McMurchie and Ebeling's PathFinder,
//    1995): each takes its cheapest way, an edge costing its 3D length
//    weighted by how far its nodes' tracked images lie from the base edge
//    and by a price on nodes that other paths use, raised round after round
//    on the nodes that stay shared, until no two paths share a node (vertex-
//    disjoint paths on a triangulated surface cannot cross). A path with a
//    chord (an edge joining two of its nodes that are not consecutive) is
//    cut short along it, so that no triangle has three nodes on one side.
// 3. Check. The paths cut M into regions; each must be a disk (Euler
//    characteristic 1) whose border is exactly the four paths of one base
//    quad, on the quad's side of each, every quad getting one region.
// 4. Embedding. Each region is mapped onto its quad's unit square: its
//    border by arc length along the four sides (a node on a base edge gets
//    the same point from both quads), its inside by Tutte's barycentric
//    embedding with positive, symmetrised mean-value weights, solved by
//    conjugate gradients from the tracked positions. For a disk whose border
//    goes onto a convex polygon, with positive weights and no chord between
//    two nodes of one side, the embedding is one-to-one (Floater 2003,
//    "One-to-one piecewise linear mappings over triangulations"); the result
//    is checked triangle by triangle all the same (rounding). Then each
//    inside node moves back toward its tracked position as far as no
//    triangle around it turns over (the border and the orientation stay,
//    so the map stays one-to-one; Tutte's embedding alone spreads a curved
//    region's area unevenly).
//
// Where M is too coarse for the paths (a few nodes per base quad, or base
// vertices closer on M than its edges), sub-triangles are split at their
// edges' midpoints, all of them before the first try or around the places
// a try failed, and the layout is tried again. M's surface does not change
// (the new nodes lie on its triangles) and neither does the base domain.

#include <array>
#include <atomic>
#include <cstddef>
#include <string>
#include <vector>

#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/mesh.h"
#include "qmap/progress.h"
#include "qmap/simplify.h"

namespace qmap {

// Feature curves to keep: M's feature edges (node pairs; M's vertices are
// its first nodes) and the base domain's feature edges (base vertex pairs).
// A feature base edge's path runs along M's feature edges where it can, so
// that M's feature vertices map onto feature base edges.
struct LayoutFeatures {
  std::vector<std::array<Index, 2>> nodes;
  std::vector<std::array<Index, 2>> base;
};

struct LayoutMapOptions {
  // Path cost per edge: 3D length x (1 + a guide weight x the mean distance
  // of its nodes' tracked images from the base edge, in units of the quad).
  // When the routing fails at the first weight through every split for
  // room, it starts again at the next from M as first split, if some try
  // came close (at most 128 places in trouble): a map folded where a path
  // must go can lead the paths of the knight's 100-quad domain into places
  // they cannot get apart from, which a weaker guide lets them leave
  // (qmap_bench --map).
  std::vector<double> guide_weights{50, 5};
  // Cost factor of M's feature edges on a feature base edge's path.
  double feature_weight = 0.02;
  // Steps at the corners (2. above) dealt to fit the tracked images, plus
  // this weight times (1 - cos) of the angle at the corner between a ring
  // node and the edge's other corner. When the routing fails, the next
  // weight is tried on the same M before splitting for room: dealt by the
  // tracked images alone, the paths of camelhead's and fertility's 100-quad
  // domains do not get apart, with 0.3 the horse's (qmap_bench --map).
  // (Empty: the tracked images alone.)
  std::vector<double> corner_direction_weights{0, 0.3};
  double cg_tolerance = 1e-12;  // relative residual
  int cg_max_iterations = 20000;
  int max_rounds = 40;  // of negotiated routing
  // Sweeps moving each inside node back toward its tracked position, as far
  // as no triangle around it turns over (0 = Tutte's embedding as solved).
  int pull_sweeps = 20;
  // Where paths find no room (base vertices closer on M than its edges),
  // the sub-triangles within refine_rings rings of their corners are split
  // and the layout traced again, at most max_refinements times, and past
  // the third only while the routing is close (at most 128 places in
  // trouble) and they get fewer than the fewest yet at least every second
  // try.
  int max_refinements = 6;
  // Below this many nodes per base quad, every sub-triangle is split first
  // (up to three times).
  double min_nodes_per_quad = 128;
  int refine_rings = 2;
  unsigned threads = 0;  // 0 = all cores
  // map_to_base_domain: when to try a layout carried down from a finer
  // level of the simplification (layout_by_replay): last, when the base's
  // own layouts (guided by the tracked map, then by the relaxed one) fail
  // (the default: where they hold, the map is theirs); first (the base's
  // own then only if it fails); or never.
  enum class CarryDown { kFallback, kFirst, kNever };
  CarryDown carry_down = CarryDown::kFallback;
};

struct LayoutMapStats {
  // False when no layout was found (the reason in `failure`, node_base left
  // as it was) or the embedding came out with flipped or degenerate triangles.
  bool bijective = false;
  std::string failure;
  std::size_t paths = 0;               // base edges traced
  std::size_t shortcuts = 0;           // chords paths were cut short along
  int rounds = 0;                      // of routing until no two paths shared a node
  double guide_weight = 0;             // of the try that held (or the last)
  double corner_direction_weight = 0;  // of the deal at the corners that held (or the last)
  std::size_t regions = 0;
  // Triangles with negative / zero signed area in their region's square.
  std::size_t flipped = 0, degenerate = 0;
  int cg_iterations = 0;  // most over the regions
  std::size_t cg_unconverged = 0;
  int uniform_splits = 0;       // of every sub-triangle, before the first try
  int refinements = 0;          // rounds of splitting before the layout held
  std::size_t nodes_added = 0;  // by the splits (edge midpoints)
  // layout_by_replay: the domain's changes carried over, from a level of
  // so many quads.
  std::size_t replayed_steps = 0, replayed_from_quads = 0;
  // Wall-clock seconds, over all attempts: corners and paths; regions,
  // embedding and pull; splits for room.
  double route_seconds = 0, embed_seconds = 0, refine_seconds = 0;
};

// A layout's corners and paths: per base vertex its node, per base edge
// (low, high vertex) the nodes of its path from low's corner to high's.
struct LayoutPaths {
  std::vector<Index> corner;
  std::vector<std::array<Index, 2>> edges;
  std::vector<std::vector<Index>> path;
};

// `tris`: M's sub-triangles (node triples, counter-clockwise, the base
// domain oriented alike); `node_base`: the tracked map. When the layout
// holds, node_base is replaced by the embedding; splits for room append
// nodes (edge midpoints, on M) and replace split triangles by their parts,
// the nodes before keeping their numbers. Throws CancelledError. Progress:
// stage "layout", after each try (a failing layout can take minutes on a
// coarse domain of high genus), 1 at the end.
LayoutMapStats layout_map(const PolyMesh& base, const BaseCharts& charts,
                          std::vector<Vec3>& node_position, std::vector<BasePoint>& node_base,
                          std::vector<std::array<Index, 3>>& tris,
                          const LayoutFeatures& features = {}, const LayoutMapOptions& options = {},
                          const std::atomic<bool>* cancel = nullptr,
                          const ProgressFn& progress = {}, LayoutPaths* paths = nullptr);

// The layout of the base domain carried down from a finer level of the
// simplification, for coarse domains whose tracked map is too distorted to
// guide the routing (fertility's 22-quad domain: 37% of M's sub-triangles
// folded on it, base quads whose preimage is not a disk). The finer
// level's layout (made by layout_map, guided by its tracked map) is changed
// step by step as the simplifier changed the domain (SimplifyOptions::
// on_step): each step's region of M, the triangles inside its rim's paths,
// loses the old quads' inside paths and corners and gets the new ones,
// drawn straight: the region embedded in the plane with its rim's corners
// on a circle (Tutte's embedding, mean-value weights; edges joining two
// nodes of one side split first, so that it is one-to-one, Floater 2003),
// the new quads drawn in the same polygon, a node for each new vertex where
// its drawing falls, and each new edge cut into the region's triangles
// along its segment (the triangle edges it crosses split there, on M).
// Straight segments of one planar drawing do not cross and leave each
// corner in the drawing's order, so every step leaves a layout of the new
// domain. A rim that passes a vertex twice gets a polygon corner for each
// passage. The base's layout is then checked and embedded as layout_map's
// is (3. and 4. there; no pull toward the tracked map). Fails (with the
// step and the reason) on a rim that is not one loop or an embedding that
// folds in rounding.
struct LayoutReplay {
  const PolyMesh* fine = nullptr;      // the finer level's domain
  std::vector<Index> fine_vertex_ids;  // the simplifier's ids of its vertices
  std::vector<Index> fine_quad_ids;    // and of its faces
  LayoutPaths fine_layout;             // its layout on M (layout_map's `paths`)
  std::vector<DomainStep> steps;       // the simplifier's steps after it, in order
  std::vector<Index> base_vertex_ids, base_quad_ids;
};

// `node_position`, `tris`: M as the finer level's layout left it (its
// splits for room included). When the layout holds, node_base is replaced
// by it (its cuts and splits append nodes and replace triangles, as
// layout_map's); else everything is left as it was and `failure` says why.
LayoutMapStats layout_by_replay(const PolyMesh& base, const BaseCharts& charts,
                                const LayoutReplay& replay, std::vector<Vec3>& node_position,
                                std::vector<BasePoint>& node_base,
                                std::vector<std::array<Index, 3>>& tris,
                                const LayoutMapOptions& options = {},
                                const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
