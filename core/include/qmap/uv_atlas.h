#pragma once
// The UV atlas of the remesh: every base quad is one chart, a square whose
// side follows the square root of the quad's surface area (so texel density is
// about even), packed without overlap into [0,1]^2 with a gutter between
// charts. Shelf packing, largest first.

#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

struct ChartRect {
  double u0 = 0, v0 = 0, size = 0;  // the chart's unit square maps to [u0,u0+size]x[v0,v0+size]
};

struct AtlasOptions {
  // Space around every chart, as a fraction of the atlas side.
  double gutter = 0.004;
};

// `areas[i]` > 0 for chart i; returns one square per chart, pairwise disjoint
// with at least 2 * gutter between them, inside [0,1]^2.
std::vector<ChartRect> pack_square_charts(const std::vector<double>& areas,
                                          const AtlasOptions& options = {});

struct UvCheck {
  std::size_t flipped_faces = 0;      // UV polygon with signed area <= 0
  std::size_t overlapping_faces = 0;  // outside its chart, or in an overlapping chart
};

// Checks the per-corner UVs of `mesh` against the charts: `face_chart[f]` is
// face f's chart.
UvCheck check_uvs(const PolyMesh& mesh, const std::vector<Index>& face_chart,
                  const std::vector<ChartRect>& charts);

}  // namespace qmap
