#pragma once
// R^0 of section 3.5: every base quad refined into an n x n grid of quads,
// conforming across base edges (the grid vertices on a base edge are shared by
// the two quads on it, and each base vertex is one grid vertex), so every
// extraordinary vertex of the result is a base-domain vertex.
//
// Base quad q with corners c0 c1 c2 c3 (in face order) is parameterised over
// the unit square with c0 = (0,0), c1 = (1,0), c2 = (1,1), c3 = (0,1). The
// position of (q, u, v) on the base domain is piecewise linear over the four
// triangles (c_k, c_k+1, centroid), the centroid at (1/2, 1/2): the same
// virtual split the mapping stage uses (section 3.3).

#include <array>
#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

// A point of the base domain: base quad and (u, v) in its unit square.
struct BasePoint {
  Index quad = kInvalidIndex;
  double u = 0, v = 0;
};

struct BaseGrid {
  PolyMesh mesh;                 // the quads; positions on the base domain
  std::size_t n = 0;             // grid cells per base edge
  std::vector<BasePoint> point;  // per vertex: one chart it lies in
  std::vector<Index> face_quad;  // base quad of each face
  // Per corner: (u, v) of the corner's vertex in the face's own base quad
  // (a vertex on a base edge has different coordinates in the two quads).
  std::vector<Vec2> corner_uv;
  // The base domain's edges (low, high vertex) in the order of the vertex
  // numbering, and which of them are boundary edges.
  std::vector<std::array<Index, 2>> base_edges;  // sorted
  std::size_t base_vertices = 0;
  std::vector<char> base_edge_on_boundary;
};

// The grid edges along the given base edges (vertex pairs of the base, in
// either order; pairs that are not base edges are ignored), as grid vertex pairs.
std::vector<std::array<Index, 2>> grid_edges_along(const BaseGrid& grid,
                                                   const std::vector<std::array<Index, 2>>& edges);

// Throws InvalidMeshError("not_quad_only") when the base is not quad-only and
// TopologyError("non_manifold_edge") when two base quads share an edge twice
// or an edge has more than two quads.
BaseGrid refine_base_domain(const PolyMesh& base, std::size_t n);

// Grid size for about `target_vertices` vertices on `base_quads` quads.
std::size_t grid_size_for_vertices(std::size_t base_quads, std::size_t target_vertices);

// Position of a base point on the base domain (piecewise linear, see above).
Vec3 base_position(const PolyMesh& base, const BasePoint& p);

// The sub-triangle k (0..3) of (u, v) and its barycentric weights of
// (c_k, c_k+1, centroid).
struct SubTriangle {
  int k = 0;
  double w0 = 0, w1 = 0, wc = 0;
};
SubTriangle base_subtriangle(double u, double v);
// Inverse: (u, v) of barycentric weights on sub-triangle k.
Vec2 subtriangle_uv(int k, double w0, double w1, double wc);

}  // namespace qmap
