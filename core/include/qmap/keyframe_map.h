#pragma once
// Hierarchical keyframe mapping (sections 3.3 and 3.4 of the paper): a
// bijective map of the finest keyframe K^M = M onto the base domain K^0, as
// base coordinates (base quad, u, v) of every vertex and quad centroid of M.
//
// Every quad of every keyframe is split virtually into four triangles around
// its centroid (section 3.3). Points are located on a keyframe as (sub-triangle,
// barycentric weights) and pushed down one keyframe at a time (section 3.4):
//
// * Where the operations between two keyframes did not touch the mesh (a quad
//   with the same corners, by simplifier vertex, in the same order), a point
//   keeps its sub-triangle and weights: that part of phi^m is the identity,
//   exactly, whatever smoothing did to positions.
// * The quads the operations changed form regions. Each region and its
//   counterpart on the coarser keyframe are topological disks bounded by the
//   same cycle of unchanged vertices (grown by rings of unchanged quads until
//   they are). Both are embedded in the unit disk by Tutte's barycentric
//   embedding with that cycle on the circle, and a point goes from one
//   embedding to the other. Both embeddings are bijective (Tutte, Floater), so
//   is phi^m, with no fold to relax, at any coarseness. Points on the surface
//   boundary move along the circle, so they stay on the boundary.
//
// This replaces the paper's closest-point projection and its relaxation of
// flipped elements: between coarse keyframes closest points pile up on convex
// corners (measured on spot: 60k of 70k triangles of M folded), which is what
// made the paper's mapping stage slow (1348 s on its Bunny). A region that
// cannot be made a disk (a strip around a handle) falls back to closest-point
// projection onto the coarser region (counted in fallback_regions).
//
// Status (work in progress, not used by remesh() yet): every level map is a
// bijection and the composed map inverts exactly (locate_on_top of the image
// of a vertex of M gives the vertex back, see tests), but the composition is
// far too distorted to resample: embeddings of long regions crowd, and the
// image of M's small triangles in the base charts folds in its straight-line
// approximation (folded_triangles), so a grid pulled back through it has
// inverted quads.

#include <array>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/mesh.h"
#include "qmap/progress.h"

namespace qmap {

struct MapOptions {
  int max_growth = 12;  // rings of unchanged quads added to make a region a disk
  // A quad whose corners moved (smoothing) by more than this fraction of its
  // size counts as changed.
  bool planar = true;        // try each region on its own plane before the circle
  bool geometric = true;     // place the coarser side by closest points
  double drift = 0.2;        // (relative to the quad's diagonal; infinite = off)
  double tolerance = 1e-10;  // relative residual of the embedding solves
  unsigned threads = 0;      // 0 = all cores
};

struct MapLevelStats {
  std::size_t quads = 0;              // of the finer keyframe K^m
  std::size_t changed_quads = 0;      // touched by the operations down to K^{m-1}
  std::size_t regions = 0;            // disks embedded
  std::size_t fallback_regions = 0;   // regions mapped by closest point instead
  std::size_t solver_iterations = 0;  // embedding solver iterations, all regions
  std::size_t largest_region = 0;     // quads of the finer keyframe in the largest region
  std::size_t solved_t_sides = 0;     // regions whose coarser side needed its own embedding
  std::size_t planar_regions = 0;     // regions embedded on their own plane (not the circle)
};

namespace detail {
struct MapLevels;
}

struct KeyframeMap {
  // Base coordinates of every vertex and every quad centroid of M (= keyframes.front()).
  std::vector<BasePoint> vertex;
  std::vector<BasePoint> centroid;
  // One entry per consecutive pair, from (K^M, K^{M-1}) to (K^1, K^0).
  std::vector<MapLevelStats> levels;
  std::size_t fallback_regions = 0;
  // Triangles of M (four per quad) whose image in the base charts is folded
  // or degenerate. Zero for a bijective map.
  std::size_t folded_triangles = 0;
  // Sum of the signed (u, v) areas of M's triangles in the base charts: the
  // number of base quads when the image covers the base exactly once
  // (triangles around a cone vertex that do not unfold are left out).
  double image_area = 0;
  std::size_t unfolded_triangles = 0;  // triangles in image_area

  // The exact inverse: the point of M at a base point, as face f of M, its
  // sub-triangle k (corners f_k, f_k+1, centroid) and the weights of the
  // first two. Pulls the point up through every level map (no search on M).
  struct TopLocation {
    Index face = kInvalidIndex;
    int k = 0;
    double w0 = 0, w1 = 0;
  };
  // `region_steps`, when given, counts the levels where the point crossed a
  // changed region (the others carry it over exactly).
  TopLocation locate_on_top(const BasePoint& p, std::size_t* region_steps = nullptr) const;
  // Its position on M (M's vertices and quad centroids interpolated).
  Vec3 position_on_top(const BasePoint& p) const;
  // The forward map of any point of M, and the point of M closest to x.
  BasePoint base_of_top(const TopLocation& t) const;
  TopLocation closest_on_top(const Vec3& x) const;

  // The level maps; they refer to the keyframes, which must outlive this.
  std::shared_ptr<const detail::MapLevels> impl;
  // Triangles that do not unfold (around cone vertices, or large), checked
  // in 3D against the normal of the base quad under their centroid node.
  std::size_t cone_triangles = 0;
  std::size_t folded_cone_triangles = 0;
};

// `keyframes` and `ids` (SimplifyResult::keyframe_ids) as produced by
// simplify_to_base_domain (K^M first, K^0 last). Throws
// Error("mapping_failed") when the map is folded, InvalidMeshError for a
// stack that is not quad-only or whose ids do not match, CancelledError when
// `cancel` is set.
KeyframeMap map_keyframes(const std::vector<PolyMesh>& keyframes,
                          const std::vector<std::vector<Index>>& ids, const BaseCharts& charts,
                          const MapOptions& options = {}, const ProgressFn& progress = {},
                          const std::atomic<bool>* cancel = nullptr);

// The unfolded (u, v) corners of a triangle whose corners have base points
// p0, p1, p2, in the chart of p2, when the unfolding is exact (one quad, two
// quads sharing an edge, or quads around one vertex that is not a cone), and
// the triangle is small against a chart; nullopt otherwise.
std::optional<std::array<Vec2, 3>> unfold_triangle(const PolyMesh& base, const BaseCharts& charts,
                                                   const std::vector<bool>& flat_vertex,
                                                   const BasePoint& p0, const BasePoint& p1,
                                                   const BasePoint& p2);
// Per base vertex: not a cone (interior valence 4, or on the boundary).
std::vector<bool> flat_base_vertices(const PolyMesh& base);

}  // namespace qmap
