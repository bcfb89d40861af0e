#pragma once
// Internal: the undirected edges of a polygon mesh, with the corners that use
// each edge. Built by sorting corner edges (O(C log C)), no hashing. Used by
// repair, topology, the quad split and the metrics, which all need "which
// faces share this edge" without a full halfedge structure.

#include <vector>

#include "qmap/mesh.h"

namespace qmap::detail {

struct EdgeIndex {
  // Corner c of face f runs from corner_vertex[c] to the next corner of f;
  // edge_of_corner[c] is its undirected edge.
  std::vector<Index> edge_of_corner;
  std::vector<Index> corner_face;                   // face of each corner
  std::vector<Index> next_corner;                   // next corner in the same face
  std::vector<std::array<Index, 2>> edge_vertices;  // (low, high)
  // CSR: corners of edge e are edge_corners[edge_start[e] .. edge_start[e+1]).
  std::vector<Index> edge_start;
  std::vector<Index> edge_corners;

  std::size_t num_edges() const { return edge_vertices.size(); }
  Index face_count(std::size_t e) const { return edge_start[e + 1] - edge_start[e]; }
  const Index* corners(std::size_t e) const { return edge_corners.data() + edge_start[e]; }
};

EdgeIndex build_edge_index(const PolyMesh& mesh);

// Union-find with path halving, for components of faces, corners and boundaries.
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) {
    for (std::size_t i = 0; i < n; ++i) parent_[i] = static_cast<Index>(i);
  }
  Index find(Index x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  void unite(Index a, Index b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[a < b ? b : a] = a < b ? a : b;  // smallest index is root: deterministic
  }

 private:
  std::vector<Index> parent_;
};

}  // namespace qmap::detail
