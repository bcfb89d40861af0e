#include "qmap/mesh.h"

#include <algorithm>

namespace qmap {

void BoundingBox::extend(const Vec3& p) {
  min = {std::min(min.x, p.x), std::min(min.y, p.y), std::min(min.z, p.z)};
  max = {std::max(max.x, p.x), std::max(max.y, p.y), std::max(max.z, p.z)};
}

void PolyMesh::add_face(const std::vector<Index>& vertices, const std::vector<Index>& uv) {
  corner_vertex.insert(corner_vertex.end(), vertices.begin(), vertices.end());
  if (!uv.empty()) corner_uv.insert(corner_uv.end(), uv.begin(), uv.end());
  face_start.push_back(static_cast<Index>(corner_vertex.size()));
}

void PolyMesh::clear() {
  *this = PolyMesh{};
}

bool PolyMesh::is_quad_only() const {
  for (std::size_t f = 0; f < num_faces(); ++f)
    if (face_size(f) != 4) return false;
  return num_faces() > 0;
}

BoundingBox bounding_box(const PolyMesh& mesh) {
  BoundingBox box;
  for (const Vec3& p : mesh.positions) box.extend(p);
  return box;
}

Vec3 face_vector_area(const PolyMesh& mesh, std::size_t f) {
  const Index* v = mesh.face_vertices(f);
  const Index n = mesh.face_size(f);
  Vec3 a;
  for (Index i = 0; i < n; ++i) a += cross(mesh.positions[v[i]], mesh.positions[v[(i + 1) % n]]);
  return a * 0.5;
}

}  // namespace qmap
