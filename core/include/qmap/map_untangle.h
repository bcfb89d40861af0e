#pragma once
// Flips of a map of M onto the base domain, and their removal (the paper's
// section 3.3 relaxation, done on the composed map in the base domain's
// charts instead of between keyframes).
//
// The map is given at M's nodes (vertices and quad centroids, see
// remesh.cpp) as base points; M's sub-triangles are node triples. A triangle
// is flipped when its three images, unfolded into the chart of its first
// node (base_charts.h), have negative signed area. Point tracking through
// the simplification maps every node consistently, but the straight
// triangle between three images can still fold where the map compresses a
// part of M hard (a leg squeezed into a sliver of a base quad).

#include <array>
#include <atomic>
#include <cstddef>
#include <vector>

#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/mesh.h"

namespace qmap {

struct MapFlips {
  std::size_t flipped = 0;    // negative signed area in the chart
  std::size_t unchecked = 0;  // nodes not in neighbouring charts (around a base vertex)
};

MapFlips count_map_flips(const BaseCharts& charts, const std::vector<std::array<Index, 3>>& tris,
                         const std::vector<BasePoint>& node_base);

struct MapUntangleStats {
  MapFlips before, after;
  int sweeps = 0;
  std::size_t moves = 0;
};

// Moves the free nodes of flipped triangles (fixed[i] = true: node i stays,
// e.g. on the base boundary) to the mean of their neighbours in their own
// chart when that leaves fewer flipped, or less flipped, triangles around
// them; up to max_sweeps sweeps over the nodes near a flip. Throws
// CancelledError when `cancel` is set.
MapUntangleStats untangle_map(const BaseCharts& charts,
                              const std::vector<std::array<Index, 3>>& tris,
                              std::vector<BasePoint>& node_base, const std::vector<char>& fixed,
                              int max_sweeps = 50, const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
