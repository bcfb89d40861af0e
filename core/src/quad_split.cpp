#include "qmap/quad_split.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <utility>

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

SplitSurface split_surface_triangles(const PolyMesh& m) {
  const std::size_t nv = m.num_vertices(), nf = m.num_faces();
  // Up to three (quad, corner) pairs per vertex; more marks it as not a centre.
  std::vector<std::uint8_t> count(nv, 0);
  std::vector<std::array<std::pair<Index, int>, 3>> at(nv);
  for (std::size_t f = 0; f < nf; ++f) {
    if (m.face_size(f) != 4) continue;
    const Index* v = m.face_vertices(f);
    for (int i = 0; i < 4; ++i) {
      std::uint8_t& c = count[v[i]];
      if (c < 3) at[v[i]][c] = {Index(f), i};
      if (c < 4) ++c;
    }
  }
  std::vector<std::uint8_t> covered(nf, 0);
  SplitSurface out;
  out.triangles.reserve(nf * 2);
  out.fans.reserve(nf * 2);
  const auto& P = m.positions;
  for (std::size_t c = 0; c < nv; ++c) {
    if (count[c] != 3) continue;
    // The three quads around c, each (c, in, corner, out), in their order
    // around c: each one's `out` edge point is the next one's `in`.
    struct Arm {
      Index in, corner, out;
    } arm[3];
    for (int j = 0; j < 3; ++j) {
      const auto [f, i] = at[c][j];
      const Index* v = m.face_vertices(f);
      arm[j] = {v[(i + 1) % 4], v[(i + 2) % 4], v[(i + 3) % 4]};
    }
    const int second = arm[1].in == arm[0].out ? 1 : 2, third = 3 - second;
    const Arm fan[3] = {arm[0], arm[second], arm[third]};
    if (fan[1].in != fan[0].out || fan[2].in != fan[1].out || fan[0].in != fan[2].out) continue;
    const Index corner[3] = {fan[0].corner, fan[1].corner, fan[2].corner};
    if (corner[0] == corner[1] || corner[1] == corner[2] || corner[0] == corner[2]) continue;
    // Exact tiling: each edge point the midpoint of its two corners, c in
    // their plane.
    const Vec3 &a = P[corner[0]], &b = P[corner[1]], &d = P[corner[2]];
    const double scale = std::max({norm(b - a), norm(d - b), norm(a - d)});
    const double eps = 1e-9 * scale;
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k)
      ok = norm(P[fan[k].out] - (P[corner[k]] + P[corner[(k + 1) % 3]]) * 0.5) <= eps;
    const Vec3 n = cross(b - a, d - a);
    if (!ok || !(norm(n) > 0)) continue;
    if (std::fabs(dot(P[c] - a, n)) > eps * norm(n)) continue;
    // Inside the triangle: the three sub-triangles around c turn its way.
    for (int k = 0; k < 3 && ok; ++k)
      ok = dot(cross(P[corner[k]] - P[c], P[corner[(k + 1) % 3]] - P[c]), n) > 0;
    if (!ok) continue;
    out.triangles.push_back({corner[0], corner[1], corner[2]});
    out.fans.push_back({Index(c), {fan[0].out, fan[1].out, fan[2].out}});
    for (int k = 0; k < 3; ++k) covered[at[c][k].first] = 1;
  }
  for (std::size_t f = 0; f < nf; ++f) {
    if (covered[f]) continue;
    const Index* v = m.face_vertices(f);
    for (Index k = 1; k + 1 < m.face_size(f); ++k) {
      out.triangles.push_back({v[0], v[k], v[k + 1]});
      out.fans.push_back({});
    }
  }
  return out;
}

SplitSurface::Fine SplitSurface::fine(std::size_t t, const std::array<double, 3>& b) const {
  const Fan& f = fans[t];
  const std::array<Index, 3>& tri = triangles[t];
  if (f.centre == kInvalidIndex) return {tri, b};
  // The six fine triangles around the centre are the six orders of the
  // barycentric coordinates: b_i >= b_j >= b_k is (corner i, the edge point
  // of i and j, centre), with weights b_i - b_j, 2 (b_j - b_k), 3 b_k.
  int i = 0, j = 1, k = 2;
  if (b[i] < b[j]) std::swap(i, j);
  if (b[j] < b[k]) std::swap(j, k);
  if (b[i] < b[j]) std::swap(i, j);
  const Index edge_point = j == (i + 1) % 3 ? f.mid[i] : f.mid[j];
  return {{tri[i], edge_point, f.centre}, {b[i] - b[j], 2 * (b[j] - b[k]), 3 * b[k]}};
}

}  // namespace qmap
