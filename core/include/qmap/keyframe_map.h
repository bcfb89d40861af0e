#pragma once
// Hierarchical keyframe mapping (sections 3.3 and 3.4 of the paper): a map of
// the finest keyframe K^M = M onto the base domain K^0, built level by level.
//
// Every quad of every keyframe is split virtually into four triangles around
// its centroid; the nodes of a keyframe are its vertices and its quad
// centroids. phi^m sends each node of K^m to a location on K^{m-1} by
// closest-point projection (Embree; boundary nodes onto boundary edges). The
// composed map is built from the base upward: a node's base coordinates are the
// barycentric combination, in the base chart of the triangle it landed on, of
// the base coordinates of that triangle's three nodes (section 3.4's direct
// case; across base edges and vertices the neighbouring charts are unfolded,
// see base_charts.h; a triangle that spans charts which cannot be unfolded
// together is pushed down by projecting its 3D image onto the base domain, the
// ray-cast case).
//
// After each level the triangles of that level are checked in their base
// charts; flipped ones are relaxed (section 3.3: every node of a flipped
// triangle moves half way, alpha = 0.5, toward the centroid of its neighbours,
// tangentially, which in the base chart is exact and needs no reprojection),
// growing the relaxed region until no triangle is flipped or the budget is
// spent. A map that is still folded then is an error naming the level and
// the number of folded triangles.

#include <atomic>
#include <cstddef>
#include <vector>

#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/mesh.h"
#include "qmap/progress.h"

namespace qmap {

struct MapOptions {
  double alpha = 0.5;               // relaxation step toward the neighbour centroid
  int relax_iterations = 60;        // sweeps per relaxation round
  int relax_rounds = 8;             // each round grows the relaxed region by one ring
  unsigned threads = 0;             // 0 = all cores
};

struct MapLevelStats {
  std::size_t quads = 0;         // of the keyframe K^m
  std::size_t flips_before = 0;  // flipped triangles (of 4 per quad) before relaxation
  std::size_t flips_after = 0;
  std::size_t iterations = 0;  // relaxation sweeps
  std::size_t pushed_3d = 0;   // nodes pushed down by the 3D (ray-cast) case
};

struct KeyframeMap {
  // Base coordinates of every vertex and every quad centroid of M (= keyframes.front()).
  std::vector<BasePoint> vertex;
  std::vector<BasePoint> centroid;
  // Levels from K^M (first) to K^1; K^0 is the base itself.
  std::vector<MapLevelStats> levels;
  std::size_t worst_flips = 0;  // the largest flips_before over the levels
  std::size_t relax_iterations = 0;
  // Sum of the (u, v) areas of M's triangles in their charts: the number of
  // base quads when the map is bijective.
  double image_area = 0;
};

// `keyframes` as produced by simplify_to_base_domain (K^M first, K^0 last).
// Throws Error("mapping_failed") when a level stays folded after relaxation,
// CancelledError when `cancel` is set.
KeyframeMap map_keyframes(const std::vector<PolyMesh>& keyframes, const BaseCharts& charts,
                          const MapOptions& options = {}, const ProgressFn& progress = {},
                          const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
