#pragma once
// Internal: which elements (faces, triangles) use each vertex, in compressed
// rows, built in two passes (count, then fill) over the elements' vertices.
// Shared by the resampling's relaxer and the map relaxation.

#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap::detail {

struct Incidence {
  // The elements of vertex v: items[start[v] .. start[v + 1]), ascending.
  std::vector<Index> start, items;
};

// `vertices_of(e, visit)` calls visit(v) for every vertex v of element e.
template <class VerticesOf>
Incidence build_incidence(std::size_t num_vertices, std::size_t num_elements,
                          VerticesOf&& vertices_of) {
  Incidence r;
  r.start.assign(num_vertices + 1, 0);
  for (std::size_t e = 0; e < num_elements; ++e) vertices_of(e, [&](Index v) { ++r.start[v + 1]; });
  for (std::size_t v = 0; v < num_vertices; ++v) r.start[v + 1] += r.start[v];
  r.items.resize(r.start.back());
  std::vector<Index> fill(r.start.begin(), r.start.end() - 1);
  for (std::size_t e = 0; e < num_elements; ++e)
    vertices_of(e, [&](Index v) { r.items[fill[v]++] = Index(e); });
  return r;
}

}  // namespace qmap::detail
