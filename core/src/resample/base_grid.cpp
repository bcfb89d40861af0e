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

namespace {

detail::EdgeIndex checked_edge_index(const PolyMesh& base) {
  if (!base.is_quad_only())
    throw InvalidMeshError("not_quad_only", "the base domain must be quad-only");
  detail::EdgeIndex edges = detail::build_edge_index(base);
  for (std::size_t e = 0; e < edges.num_edges(); ++e) {
    const Index* c = edges.corners(e);
    if (edges.face_count(e) > 2 ||
        (edges.face_count(e) == 2 && edges.corner_face[c[0]] == edges.corner_face[c[1]]))
      throw TopologyError("non_manifold_edge",
                          "base domain edge " + std::to_string(edges.edge_vertices[e][0]) + "-" +
                              std::to_string(edges.edge_vertices[e][1]) +
                              " is not shared by exactly one or two distinct quads");
  }
  return edges;
}

BaseChords chords_of(const PolyMesh& base, const detail::EdgeIndex& edges) {
  detail::DisjointSets sets(edges.num_edges());
  for (std::size_t f = 0; f < base.num_faces(); ++f) {
    const Index c0 = base.face_start[f];
    sets.unite(edges.edge_of_corner[c0], edges.edge_of_corner[c0 + 2]);
    sets.unite(edges.edge_of_corner[c0 + 1], edges.edge_of_corner[c0 + 3]);
  }
  BaseChords ch;
  ch.edges = edges.edge_vertices;
  ch.chord.assign(edges.num_edges(), kInvalidIndex);
  std::vector<Index> id(edges.num_edges(), kInvalidIndex);
  for (std::size_t e = 0; e < edges.num_edges(); ++e) {
    const Index root = sets.find(Index(e));
    if (id[root] == kInvalidIndex) id[root] = Index(ch.count++);
    ch.chord[e] = id[root];
  }
  return ch;
}

// Vertices of the grid with `cells` per chord: the base vertices, the inner
// vertices of every edge and of every quad.
std::size_t count_vertices(const PolyMesh& base, const detail::EdgeIndex& edges,
                           const BaseChords& ch, const std::vector<std::size_t>& cells) {
  std::size_t total = base.num_vertices();
  for (std::size_t e = 0; e < edges.num_edges(); ++e) total += cells[ch.chord[e]] - 1;
  for (std::size_t f = 0; f < base.num_faces(); ++f) {
    const Index c0 = base.face_start[f];
    total += (cells[ch.chord[edges.edge_of_corner[c0]]] - 1) *
             (cells[ch.chord[edges.edge_of_corner[c0 + 1]]] - 1);
  }
  return total;
}

}  // namespace

BaseChords base_chords(const PolyMesh& base) {
  return chords_of(base, checked_edge_index(base));
}

std::size_t grid_vertex_count(const PolyMesh& base, const BaseChords& chords,
                              const std::vector<std::size_t>& chord_cells) {
  const detail::EdgeIndex edges = checked_edge_index(base);
  if (chord_cells.size() != chords.count || chords.chord.size() != edges.num_edges())
    throw OptionError("bad_option", "one cell count per chord of the base domain is needed");
  return count_vertices(base, edges, chords, chord_cells);
}

std::vector<std::size_t> chord_cells_for_vertices(const PolyMesh& base, const BaseChords& chords,
                                                  const std::vector<double>& quad_scale,
                                                  std::size_t target_vertices) {
  const detail::EdgeIndex edges = checked_edge_index(base);
  if (chords.chord.size() != edges.num_edges())
    throw OptionError("bad_option", "the chords are not those of this base domain");
  std::vector<double> sum_p(chords.count, 0.0), count(chords.count, 0.0);
  for (std::size_t f = 0; f < base.num_faces(); ++f) {
    const Index* q = base.face_vertices(f);
    const double s = f < quad_scale.size() ? quad_scale[f] : 1.0;
    for (int k = 0; k < 4; ++k) {
      const Index c = chords.chord[edges.edge_of_corner[base.face_start[f] + k]];
      const double l = norm(base.positions[q[(k + 1) % 4]] - base.positions[q[k]]) * s;
      sum_p[c] += (l * l) * (l * l);
      count[c] += 1;
    }
  }
  std::vector<double> length(chords.count, 0.0);
  double longest = 0, shortest = HUGE_VAL;
  for (std::size_t c = 0; c < chords.count; ++c) {
    length[c] = count[c] > 0 ? std::sqrt(std::sqrt(sum_p[c] / count[c])) : 0.0;
    longest = std::max(longest, length[c]);
    if (length[c] > 0) shortest = std::min(shortest, length[c]);
  }
  std::vector<std::size_t> cells(chords.count, 1);
  if (!(longest > 0)) return cells;
  // At most this many cells on a chord: the caller bounds the total.
  constexpr double kMaxCells = 1 << 16;
  auto cells_for = [&](double h, std::vector<std::size_t>& out) {
    for (std::size_t c = 0; c < chords.count; ++c)
      out[c] = std::size_t(std::clamp(std::round(length[c] / h), 1.0, kMaxCells));
    return count_vertices(base, edges, chords, out);
  };
  // The count falls as h grows: bisect on log h between a size that gives
  // one cell per chord and one that gives the most.
  double lo = std::log(longest / kMaxCells), hi = std::log(2 * longest);
  std::vector<std::size_t> trial(chords.count);
  if (cells_for(std::exp(hi), trial) >= target_vertices) return trial;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (cells_for(std::exp(mid), trial) >= target_vertices)
      lo = mid;
    else
      hi = mid;
  }
  // The nearer of the two sides of the target.
  std::vector<std::size_t> above(chords.count), below(chords.count);
  const std::size_t va = cells_for(std::exp(lo), above), vb = cells_for(std::exp(hi), below);
  const double da = std::fabs(double(va) - double(target_vertices));
  const double db = std::fabs(double(vb) - double(target_vertices));
  return da <= db ? above : below;
}

namespace {

// The grid of refine_base_domain, with the edge index and chords built once.
BaseGrid build_grid(const PolyMesh& base, const detail::EdgeIndex& edges, const BaseChords& ch,
                    const std::vector<std::size_t>& chord_cells) {
  BaseGrid g;
  const std::size_t nv = base.num_vertices(), ne = edges.num_edges(), nf = base.num_faces();
  g.edge_cells.resize(ne);
  g.edge_first_vertex.resize(ne);
  // Vertex numbering: base vertices, then the inner vertices of each edge
  // (from its low vertex), then those of each quad, row by row.
  std::size_t next = nv;
  for (std::size_t e = 0; e < ne; ++e) {
    g.edge_cells[e] = std::max<std::size_t>(1, chord_cells[ch.chord[e]]);
    g.edge_first_vertex[e] = next;
    next += g.edge_cells[e] - 1;
  }
  g.quad_cells.resize(nf);
  g.quad_first_face.resize(nf);
  std::vector<std::size_t> quad_first_vertex(nf);
  std::size_t faces = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    const Index c0 = base.face_start[f];
    g.quad_cells[f] = {g.edge_cells[edges.edge_of_corner[c0]],
                       g.edge_cells[edges.edge_of_corner[c0 + 1]]};
    quad_first_vertex[f] = next;
    next += (g.quad_cells[f][0] - 1) * (g.quad_cells[f][1] - 1);
    g.quad_first_face[f] = faces;
    faces += g.quad_cells[f][0] * g.quad_cells[f][1];
  }
  const std::size_t total = next;
  g.point.assign(total, BasePoint{});
  g.mesh.positions.assign(total, Vec3{});
  g.mesh.face_start.reserve(faces + 1);
  g.mesh.corner_vertex.reserve(4 * faces);
  g.face_quad.reserve(faces);
  g.corner_uv.reserve(4 * faces);

  std::vector<Index> grid;
  for (std::size_t f = 0; f < nf; ++f) {
    const Index* q = base.face_vertices(f);
    const Index c0 = base.face_start[f];
    const std::size_t nu = g.quad_cells[f][0], nvv = g.quad_cells[f][1];
    grid.assign((nu + 1) * (nvv + 1), kInvalidIndex);
    auto id = [&](std::size_t i, std::size_t j) -> Index& { return grid[j * (nu + 1) + i]; };
    const std::size_t ci[4][2] = {{0, 0}, {nu, 0}, {nu, nvv}, {0, nvv}};
    for (int k = 0; k < 4; ++k) id(ci[k][0], ci[k][1]) = q[k];
    // Edge k runs from corner k to corner k+1 in unit grid steps (di, dj).
    for (int k = 0; k < 4; ++k) {
      const Index e = edges.edge_of_corner[c0 + k];
      const std::size_t m = g.edge_cells[e];
      const bool forward = edges.edge_vertices[e][0] == q[k];
      const long di = (long(ci[(k + 1) % 4][0]) - long(ci[k][0])) / long(m);
      const long dj = (long(ci[(k + 1) % 4][1]) - long(ci[k][1])) / long(m);
      for (std::size_t t = 1; t < m; ++t) {
        const std::size_t along = forward ? t : m - t;
        const std::size_t i = std::size_t(long(ci[k][0]) + di * long(t));
        const std::size_t j = std::size_t(long(ci[k][1]) + dj * long(t));
        id(i, j) = Index(g.edge_first_vertex[e] + (along - 1));
      }
    }
    for (std::size_t j = 1; j < nvv; ++j)
      for (std::size_t i = 1; i < nu; ++i)
        id(i, j) = Index(quad_first_vertex[f] + (j - 1) * (nu - 1) + (i - 1));
    for (std::size_t j = 0; j <= nvv; ++j)
      for (std::size_t i = 0; i <= nu; ++i) {
        BasePoint& p = g.point[id(i, j)];
        if (p.quad == kInvalidIndex)
          p = {Index(f), double(i) / double(nu), double(j) / double(nvv)};
      }
    for (std::size_t j = 0; j < nvv; ++j)
      for (std::size_t i = 0; i < nu; ++i) {
        g.mesh.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
        g.face_quad.push_back(Index(f));
        const double u0 = double(i) / double(nu), u1 = double(i + 1) / double(nu);
        const double v0 = double(j) / double(nvv), v1 = double(j + 1) / double(nvv);
        g.corner_uv.push_back({u0, v0});
        g.corner_uv.push_back({u1, v0});
        g.corner_uv.push_back({u1, v1});
        g.corner_uv.push_back({u0, v1});
      }
  }
  for (std::size_t v = 0; v < total; ++v) g.mesh.positions[v] = base_position(base, g.point[v]);
  g.base_edges = edges.edge_vertices;
  g.base_vertices = nv;
  g.base_edge_on_boundary.resize(ne);
  for (std::size_t e = 0; e < ne; ++e) g.base_edge_on_boundary[e] = edges.face_count(e) == 1;
  return g;
}

}  // namespace

BaseGrid refine_base_domain(const PolyMesh& base, std::size_t n) {
  const detail::EdgeIndex edges = checked_edge_index(base);
  const BaseChords ch = chords_of(base, edges);
  return build_grid(base, edges, ch,
                    std::vector<std::size_t>(ch.count, std::max<std::size_t>(n, 1)));
}

BaseGrid refine_base_domain(const PolyMesh& base, const std::vector<std::size_t>& chord_cells) {
  const detail::EdgeIndex edges = checked_edge_index(base);
  const BaseChords ch = chords_of(base, edges);
  if (chord_cells.size() != ch.count)
    throw OptionError("bad_option", "one cell count per chord of the base domain is needed (" +
                                        std::to_string(ch.count) + ", got " +
                                        std::to_string(chord_cells.size()) + ")");
  return build_grid(base, edges, ch, chord_cells);
}

std::vector<std::array<Index, 2>> grid_edges_along(const BaseGrid& g,
                                                   const std::vector<std::array<Index, 2>>& edges) {
  std::vector<std::array<Index, 2>> out;
  for (auto e : edges) {
    if (e[0] > e[1]) std::swap(e[0], e[1]);
    const auto it = std::lower_bound(g.base_edges.begin(), g.base_edges.end(), e);
    if (it == g.base_edges.end() || *it != e) continue;
    const std::size_t k = std::size_t(it - g.base_edges.begin());
    Index prev = e[0];
    for (std::size_t t = 1; t < g.edge_cells[k]; ++t) {
      const Index cur = Index(g.edge_first_vertex[k] + (t - 1));
      out.push_back({prev, cur});
      prev = cur;
    }
    out.push_back({prev, e[1]});
  }
  return out;
}

}  // namespace qmap
