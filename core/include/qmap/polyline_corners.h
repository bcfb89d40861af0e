#pragma once
// Corners of a polyline on a surface: the sharp turns of a boundary loop or a
// feature curve that a remesh must keep (a square's four corners), told apart
// from the zigzag of a scanned outline, a rounded corner or a small hole.

#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

// `points` in order along the polyline; a closed one repeats its first point
// at the end. Returns the indices (into `points`, ascending) of the vertices
// where it turns by more than 60 degrees both at the vertex (its two
// segments) and over a larger scale (the directions to the points an arc
// length r away on either side, r = `radius` or an eighth of the polyline,
// whichever is shorter), one per turn (the sharpest of those closer than r
// along the curve). A closed polyline shorter than 8 `radius` (a small hole)
// keeps them only if it runs straight between them (a square hole); else,
// if it is 4 `radius` long or more, its corners are where it turns back on
// itself, by more than 120 degrees over r (the two ends of a slit, rounded
// or not); a round one has none, nor a shorter one. The two ends of an
// open polyline are never reported (they are curve ends, kept anyway).
std::vector<std::size_t> polyline_corners(const std::vector<Vec3>& points, bool closed,
                                          double radius);

}  // namespace qmap
