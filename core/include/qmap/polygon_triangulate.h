#pragma once
// Triangulation of non-convex polygons before the quad split. The split cuts
// an n-gon into n quads round its vertex average (quad_split.h), which is
// sound for a convex polygon only: at a reflex corner the corner's quad is
// a dart (scaled Jacobian negative there), and an L- or U-shaped face, whose
// vertex average can lie outside it, gives quads that overlap. Such quads
// are inverted in M from the start, the simplifier can only keep them, and
// the remesh came out folded (a star-shaped 10-gon beside an L-shaped
// hexagon: 63 inverted quads, Hausdorff/d_B 0.033).
//
// Each polygon with a reflex corner (seen along its Newell normal) is cut
// into triangles by ear clipping in its plane, the ear with the largest
// smallest angle first (the first ear found beyond 256 corners); a polygon
// whose projection is not simple (two of its edges meet), which ear clipping
// would cut into overlapping triangles, is left as it was and counted. Convex polygons,
// triangles and quads that are convex are kept as they are. The surface is
// the same for a planar polygon (the triangles tile it); a non-planar one
// is replaced by triangles over its own corners.

#include <cstddef>

#include "qmap/mesh.h"

namespace qmap {

struct PolygonTriangulateStats {
  std::size_t nonconvex_polygons = 0;  // polygons with a reflex corner
  std::size_t triangulated = 0;        // of them, cut into triangles
};

// Per-corner texture coordinates are not kept when anything changes.
PolyMesh triangulate_nonconvex_polygons(const PolyMesh& mesh,
                                        PolygonTriangulateStats* stats = nullptr);

}  // namespace qmap
