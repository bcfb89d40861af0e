#include "qmap/quad_split.h"

#include <algorithm>
#include <cstdint>
#include <unordered_map>

#include "edge_index.h"

namespace qmap {

PolyMesh catmull_clark_split(const PolyMesh& mesh) {
  const detail::EdgeIndex ix = detail::build_edge_index(mesh);
  const std::size_t nv = mesh.num_vertices(), ne = ix.num_edges(), nf = mesh.num_faces();
  PolyMesh out;
  out.positions.reserve(nv + ne + nf);
  out.positions = mesh.positions;
  for (std::size_t e = 0; e < ne; ++e) {
    const auto [a, b] = ix.edge_vertices[e];
    out.positions.push_back((mesh.positions[a] + mesh.positions[b]) * 0.5);
  }
  for (std::size_t f = 0; f < nf; ++f) {
    Vec3 c;
    const Index* v = mesh.face_vertices(f);
    for (Index i = 0; i < mesh.face_size(f); ++i) c += mesh.positions[v[i]];
    out.positions.push_back(c / double(mesh.face_size(f)));
  }

  const bool has_uv = mesh.has_uvs();
  std::unordered_map<std::uint64_t, Index> uv_mid;  // (uv a, uv b) -> midpoint uv
  if (has_uv) {
    out.uvs = mesh.uvs;
    uv_mid.reserve(mesh.num_corners());
  }
  auto mid_uv = [&](Index a, Index b) {
    if (a > b) std::swap(a, b);
    const std::uint64_t key = (std::uint64_t(a) << 32) | b;
    auto [it, inserted] = uv_mid.try_emplace(key, static_cast<Index>(out.uvs.size()));
    if (inserted) {
      const Vec2 p = mesh.uvs[a], q = mesh.uvs[b];
      out.uvs.push_back({(p.u + q.u) * 0.5, (p.v + q.v) * 0.5});
    }
    return it->second;
  };

  out.face_start.reserve(mesh.num_corners() + 1);
  out.corner_vertex.reserve(4 * mesh.num_corners());
  if (has_uv) out.corner_uv.reserve(4 * mesh.num_corners());
  std::vector<Index> quad(4), quad_uv(4), edge_uv;
  for (std::size_t f = 0; f < nf; ++f) {
    const Index b = mesh.face_start[f], n = mesh.face_size(f);
    const Index centroid = static_cast<Index>(nv + ne + f);
    Index centroid_uv = kInvalidIndex;
    if (has_uv) {
      Vec2 c;
      edge_uv.resize(n);
      for (Index i = 0; i < n; ++i) {
        const Vec2 p = mesh.uvs[mesh.corner_uv[b + i]];
        c.u += p.u;
        c.v += p.v;
        edge_uv[i] = mid_uv(mesh.corner_uv[b + i], mesh.corner_uv[b + (i + 1) % n]);
      }
      centroid_uv = static_cast<Index>(out.uvs.size());
      out.uvs.push_back({c.u / n, c.v / n});
    }
    for (Index i = 0; i < n; ++i) {
      const Index prev = (i + n - 1) % n;
      quad[0] = mesh.corner_vertex[b + i];
      quad[1] = static_cast<Index>(nv + ix.edge_of_corner[b + i]);
      quad[2] = centroid;
      quad[3] = static_cast<Index>(nv + ix.edge_of_corner[b + prev]);
      if (has_uv) {
        quad_uv[0] = mesh.corner_uv[b + i];
        quad_uv[1] = edge_uv[i];
        quad_uv[2] = centroid_uv;
        quad_uv[3] = edge_uv[prev];
      }
      out.add_face(quad, has_uv ? quad_uv : std::vector<Index>{});
    }
  }
  return out;
}

}  // namespace qmap
