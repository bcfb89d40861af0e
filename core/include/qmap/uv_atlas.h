#pragma once
// The UV atlas of the remesh: every base quad is one chart, a rectangle with
// the quad's surface area and the proportions of its sides on the surface (so
// texel density is about even and texels about square), packed without
// overlap into [0,1]^2 with a gutter between charts. Shelf packing, tallest
// first.

#include <array>
#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

struct ChartRect {
  // The chart's unit square maps to [u0, u0 + width] x [v0, v0 + height].
  double u0 = 0, v0 = 0, width = 0, height = 0;
};

struct AtlasOptions {
  // Space around every chart, as a fraction of the atlas side.
  double gutter = 0.004;
};

// `sizes[i]` = (width, height) > 0 wanted for chart i, in any common unit;
// returns one rectangle per chart in those proportions (scaled alike),
// pairwise disjoint with at least 2 * gutter between them, inside [0,1]^2.
// A chart whose longer side is under 1/8 of the longest side of any chart is
// scaled up to that, in proportion, and no side is under 1/64 of it (a tiny
// chart would get no texels).
std::vector<ChartRect> pack_charts(const std::vector<std::array<double, 2>>& sizes,
                                   const AtlasOptions& options = {});
// Squares: chart i gets side sqrt(areas[i]).
std::vector<ChartRect> pack_square_charts(const std::vector<double>& areas,
                                          const AtlasOptions& options = {});

struct UvCheck {
  std::size_t flipped_faces = 0;      // UV polygon with signed area <= 0
  std::size_t overlapping_faces = 0;  // outside its chart, or in an overlapping chart
};

// Texel anisotropy of the quads of `mesh` (with per-corner UVs): per quad,
// its aspect in UV (the mean of its edges 0-1 and 3-2 over the mean of 1-2
// and 0-3) over the same aspect on the surface, or the inverse, whichever is
// >= 1 (1: square texels); the median and 95th percentile over the quads
// (0 and 0 without any).
struct TexelAnisotropy {
  double median = 0;
  double p95 = 0;
};
TexelAnisotropy texel_anisotropy(const PolyMesh& mesh);

// Checks the per-corner UVs of `mesh` against the charts: `face_chart[f]` is
// face f's chart.
UvCheck check_uvs(const PolyMesh& mesh, const std::vector<Index>& face_chart,
                  const std::vector<ChartRect>& charts);

}  // namespace qmap
