#pragma once
// R^0 of section 3.5: every base quad refined into a grid of quads,
// conforming across base edges (the grid vertices on a base edge are shared by
// the two quads on it, and each base vertex is one grid vertex), so every
// extraordinary vertex of the result is a base-domain vertex.
//
// The grid need not be n x n everywhere: conformity only asks that both quads
// on a base edge divide it alike, and a quad's opposite edges alike (so its
// grid is regular). The base edges that must agree form the chords of the
// base domain (the strips of base quads: an edge, the opposite edge of either
// quad on it, and so on), and each chord gets its own number of cells. Sized
// from the lengths of its edges, the cells come out about the same size on
// big and small, square and elongated base quads, and no vertex other than a
// base vertex becomes irregular. A uniform n for every chord is the paper's
// semi-regular R^0 (used for an explicit subdivision level).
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
  std::vector<std::size_t> edge_cells;  // cells along each base edge
  // The grid vertices inside base edge e, from its low vertex to its high
  // one, are edge_first_vertex[e] .. edge_first_vertex[e] + edge_cells[e] - 2.
  std::vector<std::size_t> edge_first_vertex;
  // Per base quad: cells along u (its edges c0-c1 and c3-c2) and along v,
  // and its first face; its cell (i, j) is face quad_first_face + j * nu + i.
  std::vector<std::array<std::size_t, 2>> quad_cells;
  std::vector<std::size_t> quad_first_face;

  Index cell_face(Index quad, std::size_t i, std::size_t j) const {
    return Index(quad_first_face[quad] + j * quad_cells[quad][0] + i);
  }
};

// The chords of a base domain: chord[e] for each base edge in the order of
// BaseGrid::base_edges (sorted (low, high) pairs).
struct BaseChords {
  std::vector<std::array<Index, 2>> edges;  // sorted (low, high)
  std::vector<Index> chord;                 // per edge
  std::size_t count = 0;
};
// Throws like refine_base_domain.
BaseChords base_chords(const PolyMesh& base);

// The grid edges along the given base edges (vertex pairs of the base, in
// either order; pairs that are not base edges are ignored), as grid vertex pairs.
std::vector<std::array<Index, 2>> grid_edges_along(const BaseGrid& grid,
                                                   const std::vector<std::array<Index, 2>>& edges);

// Throws InvalidMeshError("not_quad_only") when the base is not quad-only and
// TopologyError("non_manifold_edge") when two base quads share an edge twice
// or an edge has more than two quads.
// Uniform: n cells along every base edge.
BaseGrid refine_base_domain(const PolyMesh& base, std::size_t n);
// Per chord: chord_cells[c] cells (at least 1) along every edge of chord c
// of base_chords(base). Throws OptionError when the size does not match.
BaseGrid refine_base_domain(const PolyMesh& base, const std::vector<std::size_t>& chord_cells);

// Cells per chord for about `target_vertices` grid vertices with cells of
// about the same size: chord c gets round(L_c / h) cells (at least 1), L_c
// the power mean (p = 4) of its edges' lengths, which leans toward the
// longer ones so that the big quads of a chord are not undersampled (it
// tested better than p = 1, 2 or 16 on the models of tests/data), each
// length scaled by the
// `quad_scale` of the quad it is measured in (1 when empty: e.g. how much
// larger the surface region mapped onto the quad is than the quad, in
// length), and h chosen for the target.
std::vector<std::size_t> chord_cells_for_vertices(const PolyMesh& base, const BaseChords& chords,
                                                  const std::vector<double>& quad_scale,
                                                  std::size_t target_vertices);

// Vertices of the grid refine_base_domain(base, chord_cells) would make.
std::size_t grid_vertex_count(const PolyMesh& base, const BaseChords& chords,
                              const std::vector<std::size_t>& chord_cells);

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
