#pragma once
// Removal of slivers before the quad split by edge collapses that leave the
// surface as it is: the short edge of a thin triangle collapses when its
// removed end lies inside a plane (every face around it in one plane) or on a
// straight crease or boundary line, moving along it, so that each face it
// changes stays in its own plane, facing the same way, and no face of its
// ring ends thinner than the thinnest was. "One plane" is within
// `flat_deg`: the surface moves by at most the edge's length times its sine
// (nothing in a true plane).
//
// Why: a box subdivided and then scaled thin (a plate, a wall, a shelf, as
// modellers make them) has its rim covered by slivers, 0.5 long and 0.01
// high on a 10 x 10 x 0.2 plate. The quad split turns each into thin quads,
// which the simplifier can only keep; such a plate's base domain stayed at
// 9,066 quads with a median scaled Jacobian of 0.05. Splitting long edges
// (edge_refine.h) only multiplies slivers that low; collapsing their short
// edges inside the rim's planes leaves triangles as high as the rim.
//
// Only triangle meshes are changed (a mesh with a polygon, or one OpenMesh
// cannot hold as a manifold, comes back as it was). Per-corner texture
// coordinates are not kept when anything changes.

#include <cstddef>

#include "qmap/mesh.h"

namespace qmap {

struct SliverCollapseOptions {
  // The shortest edge of a thin triangle (kThinFace in edge_refine.h)
  // collapses when shorter than this (<= 0: none).
  double max_length = 0;
  // Faces within this angle count as one plane: a true plane up to the
  // rounding of written coordinates (six decimals on a sliver 0.01 high tilt
  // its normal by up to 0.006 degrees). Over the 80 remeshes of `qmap_bench
  // --scaled`, 1 degree (edge_refine's plane) took nearly flat parts of the
  // scans too: camelhead 4 -> 11 inverted quads, the Bunny 0 -> 6.
  double flat_deg = 0.01;
};

struct SliverCollapseStats {
  std::size_t thin_faces_before = 0;  // thin triangles with an edge under max_length
  std::size_t thin_faces_after = 0;
  std::size_t collapsed_edges = 0;
};

PolyMesh collapse_slivers(const PolyMesh& mesh, const SliverCollapseOptions& options,
                          SliverCollapseStats* stats = nullptr);

}  // namespace qmap
