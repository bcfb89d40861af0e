#pragma once
// Refinement of long edges before the quad split: every edge longer than a
// bound is split at its midpoint, longest first (longest-edge bisection, so
// the triangles it makes keep bounded angles), and the edges the splits made
// are flipped to the Delaunay diagonal where both triangles lie in one plane.
// The surface does not change: new vertices lie on the old edges, flips
// happen only inside planes, and a polygon with a long edge is cut around
// its vertex average, as the quad split would cut it (exact for a planar
// polygon).
//
// Why: CAD and STL exports cover flat or ruled regions with long, thin
// triangles (a cylinder as one row of facets, a disc as a fan). The quad
// split turns each into thin quads, the simplifier's operations can only keep
// or worsen such shapes, and the base domain came out of slivers (a
// 64-segment cylinder: base domain median scaled Jacobian 0.07, remesh 0.11).
// The remesh needs no input edge longer than a few of its own cells (three).

#include <cstddef>

#include "qmap/mesh.h"

namespace qmap {

// A thin face: its longest edge squared over its area above this (a
// triangle whose longest edge is more than 4 times its height on it; a right
// isosceles triangle scores 4, an equilateral one 2.3). The refinement and
// the sliver collapse (sliver_collapse.h) count thin faces alike.
inline constexpr double kThinFace = 8.0;

struct EdgeRefineOptions {
  double max_length = 0;  // edges longer than this are split (<= 0: none)
  // Only when at least this fraction of the area, or of the faces, is in
  // thin faces (kThinFace) with a long edge; 0 = always. (By count too: a thin plate exported
  // CAD-style has most of its faces on its rim as slivers, but only a few percent of its area.
  // Counted are the thin faces at least max_length / 8 high on their
  // longest edge, which splitting mends.)
  double min_thin_fraction = 0;
  double flat_deg = 1.0;                  // two triangles within this angle count as one plane
  std::size_t max_vertices = 20'000'000;  // stop splitting beyond this many vertices
};

struct EdgeRefineStats {
  double thin_fraction = 0;       // of the area, in thin faces with a long edge
  double thin_face_fraction = 0;  // of the faces, thin with a long edge (and high enough)
  std::size_t split_edges = 0;
  std::size_t flipped_edges = 0;
  std::size_t triangulated_faces = 0;  // polygons with a long edge, cut into triangles
};

// Faces with no long edge are kept as they are (polygons too); a polygon with
// a long edge is cut into triangles around its vertex average first. Per-corner texture
// coordinates are not kept when anything changes. Throws InvalidMeshError on
// a face index out of range.
PolyMesh refine_long_edges(const PolyMesh& mesh, const EdgeRefineOptions& options,
                           EdgeRefineStats* stats = nullptr);

}  // namespace qmap
