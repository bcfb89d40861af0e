#pragma once
// The quad split of section 3 of the paper: one Catmull-Clark topology step
// with linear positions. Every edge gets its midpoint, every face its centroid,
// and an n-gon becomes n quads (corner, next edge midpoint, centroid, previous
// edge midpoint), so the result is quad-only whatever the input polygons were,
// and lies on the input surface (planar faces) or on its bilinear/fan
// interpolation (non-planar ones).
//
// Vertex order of the result: the input vertices first (same indices), then
// one per edge, then one per face. Orientation, boundaries, genus and
// components are unchanged. Texture coordinates are carried: midpoints and
// centroids get the averages of the face's corner uvs, so seams stay seams.

#include <array>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

// Precondition: indices in range, faces with at least 3 vertices (repair_mesh
// guarantees this). A cube's 6 quads give 24 quads; F triangles give 3F quads.
PolyMesh catmull_clark_split(const PolyMesh& mesh);

// The surface of a split as few triangles as it allows: each fan of three
// quads around a vertex that tiles a triangle exactly (the split of an input
// triangle: every edge point the midpoint of its corners, the centre in
// their plane and inside) as that one triangle, every other face as a fan
// from its first corner (a quad split at (0, 2)). The same point set as the
// faces' fan triangulation, with a sixth of the triangles for a triangle
// mesh's split: what closest-point queries on M search.
struct SplitSurface {
  std::vector<std::array<Index, 3>> triangles;
  // Per triangle: the split's centre and edge points when it stands for a
  // fan of three quads (mid[k] between corners k and k + 1); centre
  // kInvalidIndex when it is part of one face of the split.
  struct Fan {
    Index centre = kInvalidIndex;
    std::array<Index, 3> mid{};
  };
  std::vector<Fan> fans;

  // The point with barycentric coordinates b in triangle t, as a point of
  // the fan triangulation of the split's faces: that triangle's corners and
  // the point's coordinates there (for interpolating per-vertex data of the
  // split exactly as over its own faces).
  struct Fine {
    std::array<Index, 3> corners;
    std::array<double, 3> weights;
  };
  Fine fine(std::size_t t, const std::array<double, 3>& b) const;
};
SplitSurface split_surface_triangles(const PolyMesh& split);

}  // namespace qmap
