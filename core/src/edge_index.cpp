#include "edge_index.h"

#include <algorithm>
#include <cstdint>

namespace qmap::detail {

EdgeIndex build_edge_index(const PolyMesh& mesh) {
  EdgeIndex ix;
  const std::size_t nc = mesh.num_corners();
  ix.corner_face.resize(nc);
  ix.next_corner.resize(nc);
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index b = mesh.face_start[f], e = mesh.face_start[f + 1];
    for (Index c = b; c < e; ++c) {
      ix.corner_face[c] = static_cast<Index>(f);
      ix.next_corner[c] = c + 1 < e ? c + 1 : b;
    }
  }
  std::vector<std::pair<std::uint64_t, Index>> keyed(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    Index a = mesh.corner_vertex[c], b = mesh.corner_vertex[ix.next_corner[c]];
    if (a > b) std::swap(a, b);
    keyed[c] = {(std::uint64_t(a) << 32) | b, static_cast<Index>(c)};
  }
  std::sort(keyed.begin(), keyed.end());
  ix.edge_of_corner.resize(nc);
  ix.edge_corners.resize(nc);
  ix.edge_start.clear();
  for (std::size_t i = 0; i < nc; ++i) {
    if (i == 0 || keyed[i].first != keyed[i - 1].first) {
      ix.edge_start.push_back(static_cast<Index>(i));
      ix.edge_vertices.push_back(
          {Index(keyed[i].first >> 32), Index(keyed[i].first & 0xffffffffu)});
    }
    ix.edge_of_corner[keyed[i].second] = static_cast<Index>(ix.edge_vertices.size() - 1);
    ix.edge_corners[i] = keyed[i].second;
  }
  ix.edge_start.push_back(static_cast<Index>(nc));
  return ix;
}

}  // namespace qmap::detail
