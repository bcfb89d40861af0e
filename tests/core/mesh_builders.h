#pragma once
// Small meshes built in code, with counts known by hand.
#include <cmath>
#include <utility>
#include <vector>

#include "qmap/mesh.h"

namespace qmap::test {

// Unit cube centred at the origin, 6 outward-facing quads.
inline PolyMesh cube(double side = 1.0) {
  PolyMesh m;
  const double h = side / 2;
  for (int i = 0; i < 8; ++i)
    m.positions.push_back({(i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h});
  // Faces counter-clockwise seen from outside.
  m.add_face({0, 2, 3, 1});  // z = -h
  m.add_face({4, 5, 7, 6});  // z = +h
  m.add_face({0, 1, 5, 4});  // y = -h
  m.add_face({2, 6, 7, 3});  // y = +h
  m.add_face({0, 4, 6, 2});  // x = -h
  m.add_face({1, 3, 7, 5});  // x = +h
  return m;
}

// A box of sides x, y, z centred at the origin, each face two triangles (as
// a CAD or STL export writes it), outward-facing.
inline PolyMesh cad_box(double x, double y, double z) {
  const PolyMesh c = cube(1.0);
  PolyMesh m;
  for (const Vec3& p : c.positions) m.positions.push_back({p.x * x, p.y * y, p.z * z});
  for (std::size_t f = 0; f < c.num_faces(); ++f) {
    const Index* q = c.face_vertices(f);
    m.add_face({q[0], q[1], q[2]});
    m.add_face({q[0], q[2], q[3]});
  }
  return m;
}

inline PolyMesh tetrahedron() {
  PolyMesh m;
  m.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.add_face({0, 1, 2});
  m.add_face({0, 2, 3});
  m.add_face({0, 3, 1});
  m.add_face({1, 3, 2});
  return m;
}

// A unit UV sphere as modelling tools build it: `segments` x (`rings` - 2)
// quads between two poles, each pole a fan of `segments` triangles (its
// vertex has valence `segments`), outward-facing.
inline PolyMesh uv_sphere(int segments, int rings) {
  PolyMesh m;
  const double pi = 3.14159265358979323846;
  m.positions.push_back({0, 0, 1});
  for (int j = 1; j < rings; ++j)
    for (int i = 0; i < segments; ++i) {
      const double th = pi * j / rings, ph = 2 * pi * i / segments;
      m.positions.push_back(
          {std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)});
    }
  const Index south = Index(m.positions.size());
  m.positions.push_back({0, 0, -1});
  auto id = [segments](int j, int i) { return Index(1 + (j - 1) * segments + (i % segments)); };
  for (int i = 0; i < segments; ++i) m.add_face({0, id(1, i), id(1, i + 1)});
  for (int j = 1; j + 1 < rings; ++j)
    for (int i = 0; i < segments; ++i)
      m.add_face({id(j, i), id(j + 1, i), id(j + 1, i + 1), id(j, i + 1)});
  for (int i = 0; i < segments; ++i) m.add_face({south, id(rings - 1, i + 1), id(rings - 1, i)});
  return m;
}

// A closed cylinder (radius 1, height h) tessellated as CAD and STL exports
// do: one row of `segments` long facets (two triangles each) around the
// side and a fan of `segments` thin triangles on each cap, outward-facing.
inline PolyMesh cad_cylinder(int segments, double h) {
  PolyMesh m;
  const double pi = 3.14159265358979323846;
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < segments; ++i) {
      const double a = 2 * pi * i / segments;
      m.positions.push_back({std::cos(a), std::sin(a), k * h});
    }
  const Index bottom = Index(m.positions.size()), top = bottom + 1;
  m.positions.push_back({0, 0, 0});
  m.positions.push_back({0, 0, h});
  const Index n = Index(segments);
  for (Index i = 0; i < n; ++i) {
    const Index a = i, b = (i + 1) % n, c = n + (i + 1) % n, d = n + i;
    m.add_face({a, b, c});
    m.add_face({a, c, d});
    m.add_face({bottom, b, a});
    m.add_face({top, d, c});
  }
  return m;
}

// A torus of quads around the z axis: radius R to the tube's centre, tube
// radius r, nu quads around the axis and nv around the tube, outward-facing.
inline PolyMesh quad_torus(double R, double r, int nu, int nv) {
  PolyMesh m;
  const double pi = 3.14159265358979323846;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * pi * i / nu, v = 2 * pi * j / nv;
      m.positions.push_back({(R + r * std::cos(v)) * std::cos(u),
                             (R + r * std::cos(v)) * std::sin(u), r * std::sin(v)});
    }
  auto id = [&](int i, int j) { return Index((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j)
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  return m;
}

// A box of sides x, y, z with its corner at the origin, each face an n x n
// grid of cells, each cell two triangles (a modeller's subdivided cube,
// scaled), outward-facing.
inline PolyMesh grid_box(int n, double x, double y, double z) {
  PolyMesh m;
  const double size[3] = {x, y, z};
  std::vector<std::vector<std::vector<Index>>> id(
      n + 1, std::vector<std::vector<Index>>(n + 1, std::vector<Index>(n + 1, kInvalidIndex)));
  auto vertex = [&](int i, int j, int k) {
    Index& v = id[i][j][k];
    if (v == kInvalidIndex) {
      v = Index(m.positions.size());
      m.positions.push_back({size[0] * i / n, size[1] * j / n, size[2] * k / n});
    }
    return v;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side)
      for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
          auto at = [&](int u, int w) {
            int c[3];
            c[axis] = side * n;
            c[(axis + 1) % 3] = u;
            c[(axis + 2) % 3] = w;
            return vertex(c[0], c[1], c[2]);
          };
          Index q[4] = {at(a, b), at(a + 1, b), at(a + 1, b + 1), at(a, b + 1)};
          if (side == 0) std::swap(q[1], q[3]);
          m.add_face({q[0], q[1], q[2]});
          m.add_face({q[0], q[2], q[3]});
        }
  return m;
}

// An n x m grid of triangulated cells, w x h, in the plane z = 0 (a disk).
inline PolyMesh tri_grid(int n, int nm, double w, double h) {
  PolyMesh m;
  for (int j = 0; j <= nm; ++j)
    for (int i = 0; i <= n; ++i) m.positions.push_back({w * i / n, h * j / nm, 0});
  auto id = [n](int i, int j) { return Index(j * (n + 1) + i); };
  for (int j = 0; j < nm; ++j)
    for (int i = 0; i < n; ++i) {
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.add_face({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

// An n x n grid of unit quads in the plane z = 0 (a disk with one boundary).
inline PolyMesh grid(int n) {
  PolyMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.push_back({double(i), double(j), 0});
  auto id = [n](int i, int j) { return Index(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      m.add_face({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
  return m;
}

// A 3 x 3 grid with the middle quad removed: an annulus (2 boundary loops).
inline PolyMesh grid_with_hole() {
  PolyMesh full = grid(3);
  PolyMesh m;
  m.positions = full.positions;
  for (std::size_t f = 0; f < full.num_faces(); ++f) {
    if (f == 4) continue;
    const Index* v = full.face_vertices(f);
    m.add_face({v[0], v[1], v[2], v[3]});
  }
  return m;
}

// A quad mesh with a T-junction: two quads on top of one wide quad, whose
// top edge carries the middle vertex 3 of the upper row. For connectivity the
// wide quad is the 5-gon (0, 1, 4, 3, 2) with three collinear corners.
//   5---6---7
//   |   |   |
//   2---3---4
//   |       |
//   0-------1
inline PolyMesh quad_with_t_junction() {
  PolyMesh m;
  m.positions = {{0, 0, 0}, {2, 0, 0}, {0, 1, 0}, {1, 1, 0},
                 {2, 1, 0}, {0, 2, 0}, {1, 2, 0}, {2, 2, 0}};
  m.add_face({0, 1, 4, 3, 2});
  m.add_face({2, 3, 6, 5});
  m.add_face({3, 4, 7, 6});
  return m;
}

}  // namespace qmap::test
