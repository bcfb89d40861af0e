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

#include "qmap/mesh.h"

namespace qmap {

// Precondition: indices in range, faces with at least 3 vertices (repair_mesh
// guarantees this). A cube's 6 quads give 24 quads; F triangles give 3F quads.
PolyMesh catmull_clark_split(const PolyMesh& mesh);

}  // namespace qmap
