#include "qmap/base_grid.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "../edge_index.h"
#include "qmap/errors.h"

namespace qmap {

namespace {

constexpr Vec2 kCornerUv[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};

}  // namespace

SubTriangle base_subtriangle(double u, double v) {
  // The four triangles meet at the centre; which one holds (u, v) follows
  // from the two diagonals u = v and u + v = 1.
  const double du = u - 0.5, dv = v - 0.5;
  SubTriangle s;
  if (dv <= 0 && std::fabs(du) <= -dv) {
    s.k = 0;  // bottom: (0,0) (1,0) centre
  } else if (du >= 0 && std::fabs(dv) <= du) {
    s.k = 1;  // right: (1,0) (1,1)
  } else if (dv >= 0 && std::fabs(du) <= dv) {
    s.k = 2;  // top: (1,1) (0,1)
  } else {
    s.k = 3;  // left: (0,1) (0,0)
  }
  // Solve p = w0 a + w1 b + wc c with w0 + w1 + wc = 1.
  const Vec2 a = kCornerUv[s.k], b = kCornerUv[(s.k + 1) % 4];
  const double ax = a.u - 0.5, ay = a.v - 0.5, bx = b.u - 0.5, by = b.v - 0.5;
  const double det = ax * by - ay * bx;  // = 0.5 for every k
  s.w0 = (du * by - dv * bx) / det;
  s.w1 = (ax * dv - ay * du) / det;
  s.wc = 1 - s.w0 - s.w1;
  return s;
}

Vec2 subtriangle_uv(int k, double w0, double w1, double wc) {
  const Vec2 a = kCornerUv[k], b = kCornerUv[(k + 1) % 4];
  return {w0 * a.u + w1 * b.u + wc * 0.5, w0 * a.v + w1 * b.v + wc * 0.5};
}

Vec3 base_position(const PolyMesh& base, const BasePoint& p) {
  const Index* q = base.face_vertices(p.quad);
  const Vec3 c =
      (base.positions[q[0]] + base.positions[q[1]] + base.positions[q[2]] + base.positions[q[3]]) *
      0.25;
  const SubTriangle s = base_subtriangle(p.u, p.v);
  return base.positions[q[s.k]] * s.w0 + base.positions[q[(s.k + 1) % 4]] * s.w1 + c * s.wc;
}

std::size_t grid_size_for_vertices(std::size_t base_quads, std::size_t target_vertices) {
  if (base_quads == 0) return 1;
  // V ~ F n^2 for a closed quad mesh (V = F for the base, n^2 F for the grid).
  const double n = std::sqrt(double(target_vertices) / double(base_quads));
  return std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(n)));
}

BaseGrid refine_base_domain(const PolyMesh& base, std::size_t n) {
  if (!base.is_quad_only())
    throw InvalidMeshError("not_quad_only", "the base domain must be quad-only");
  if (n == 0) n = 1;
  const detail::EdgeIndex edges = detail::build_edge_index(base);
  for (std::size_t e = 0; e < edges.num_edges(); ++e) {
    const Index* c = edges.corners(e);
    if (edges.face_count(e) > 2 ||
        (edges.face_count(e) == 2 && edges.corner_face[c[0]] == edges.corner_face[c[1]]))
      throw TopologyError("non_manifold_edge",
                          "base domain edge " + std::to_string(edges.edge_vertices[e][0]) + "-" +
                              std::to_string(edges.edge_vertices[e][1]) +
                              " is not shared by exactly one or two distinct quads");
  }

  BaseGrid g;
  g.n = n;
  const std::size_t nv = base.num_vertices(), ne = edges.num_edges(), nf = base.num_faces();
  // Vertex numbering: base vertices, then n-1 per edge (from its low vertex),
  // then (n-1)^2 per quad.
  const std::size_t edge_first = nv, quad_first = nv + ne * (n - 1);
  const std::size_t total = quad_first + nf * (n - 1) * (n - 1);
  g.point.assign(total, BasePoint{});
  g.mesh.positions.assign(total, Vec3{});

  std::vector<Index> grid((n + 1) * (n + 1));
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = base.face_vertices(f);
    const Index c0 = base.face_start[f];
    auto id = [&](std::size_t i, std::size_t j) -> Index& { return grid[j * (n + 1) + i]; };
    // Corners.
    const std::size_t ci[4][2] = {{0, 0}, {n, 0}, {n, n}, {0, n}};
    for (int k = 0; k < 4; ++k) id(ci[k][0], ci[k][1]) = q[k];
    // Edge k from corner k to k+1, grid steps (di, dj).
    for (int k = 0; k < 4; ++k) {
      const Index e = edges.edge_of_corner[c0 + k];
      const bool forward = edges.edge_vertices[e][0] == q[k];
      const long di = long(ci[(k + 1) % 4][0]) - long(ci[k][0]);
      const long dj = long(ci[(k + 1) % 4][1]) - long(ci[k][1]);
      for (std::size_t t = 1; t < n; ++t) {
        const std::size_t along = forward ? t : n - t;
        const std::size_t i = std::size_t(long(ci[k][0]) + di / long(n) * long(t));
        const std::size_t j = std::size_t(long(ci[k][1]) + dj / long(n) * long(t));
        id(i, j) = Index(edge_first + e * (n - 1) + (along - 1));
      }
    }
    for (std::size_t j = 1; j < n; ++j)
      for (std::size_t i = 1; i < n; ++i)
        id(i, j) = Index(quad_first + f * (n - 1) * (n - 1) + (j - 1) * (n - 1) + (i - 1));
    for (std::size_t j = 0; j <= n; ++j)
      for (std::size_t i = 0; i <= n; ++i) {
        BasePoint& p = g.point[id(i, j)];
        if (p.quad == kInvalidIndex) p = {Index(f), double(i) / n, double(j) / n};
      }
    for (std::size_t j = 0; j < n; ++j)
      for (std::size_t i = 0; i < n; ++i) {
        g.mesh.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
        g.face_quad.push_back(Index(f));
        g.corner_uv.push_back({double(i) / n, double(j) / n});
        g.corner_uv.push_back({double(i + 1) / n, double(j) / n});
        g.corner_uv.push_back({double(i + 1) / n, double(j + 1) / n});
        g.corner_uv.push_back({double(i) / n, double(j + 1) / n});
      }
  }
  for (std::size_t v = 0; v < total; ++v) g.mesh.positions[v] = base_position(base, g.point[v]);
  g.base_edges = edges.edge_vertices;
  g.base_vertices = nv;
  g.base_edge_on_boundary.resize(ne);
  for (std::size_t e = 0; e < ne; ++e) g.base_edge_on_boundary[e] = edges.face_count(e) == 1;
  return g;
}

std::vector<std::array<Index, 2>> grid_edges_along(const BaseGrid& g,
                                                   const std::vector<std::array<Index, 2>>& edges) {
  std::vector<std::array<Index, 2>> out;
  const std::size_t n = g.n;
  for (auto e : edges) {
    if (e[0] > e[1]) std::swap(e[0], e[1]);
    const auto it = std::lower_bound(g.base_edges.begin(), g.base_edges.end(), e);
    if (it == g.base_edges.end() || *it != e) continue;
    const std::size_t k = std::size_t(it - g.base_edges.begin());
    Index prev = e[0];
    for (std::size_t t = 1; t < n; ++t) {
      const Index cur = Index(g.base_vertices + k * (n - 1) + (t - 1));
      out.push_back({prev, cur});
      prev = cur;
    }
    out.push_back({prev, e[1]});
  }
  return out;
}

}  // namespace qmap
