#include "qmap/edge_refine.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <queue>
#include <string>
#include <unordered_map>

#include "qmap/errors.h"

namespace qmap {

namespace {

std::uint64_t edge_key(Index a, Index b) {
  if (a > b) std::swap(a, b);
  return (std::uint64_t(a) << 32) | b;
}

// The triangles being refined, with the triangles on each edge.
struct Triangles {
  std::vector<Vec3>& pos;
  std::vector<std::array<Index, 3>> tri;
  std::vector<char> alive;
  std::unordered_map<std::uint64_t, std::vector<Index>> on_edge;

  explicit Triangles(std::vector<Vec3>& p) : pos(p) {}

  void link(Index t) {
    for (int k = 0; k < 3; ++k) on_edge[edge_key(tri[t][k], tri[t][(k + 1) % 3])].push_back(t);
  }
  void unlink(Index t) {
    for (int k = 0; k < 3; ++k) {
      const auto it = on_edge.find(edge_key(tri[t][k], tri[t][(k + 1) % 3]));
      if (it == on_edge.end()) continue;
      std::vector<Index>& list = it->second;
      list.erase(std::remove(list.begin(), list.end(), t), list.end());
      if (list.empty()) on_edge.erase(it);
    }
  }
  void add(const std::array<Index, 3>& t) {
    tri.push_back(t);
    alive.push_back(1);
    link(Index(tri.size() - 1));
  }
  void remove(Index t) {
    unlink(t);
    alive[t] = 0;
  }
  Vec3 normal(const std::array<Index, 3>& t) const {
    return cross(pos[t[1]] - pos[t[0]], pos[t[2]] - pos[t[0]]);
  }
};

double angle_at(const Vec3& apex, const Vec3& a, const Vec3& b) {
  const Vec3 u = a - apex, v = b - apex;
  return std::atan2(norm(cross(u, v)), dot(u, v));
}

}  // namespace

PolyMesh refine_long_edges(const PolyMesh& mesh, const EdgeRefineOptions& options,
                           EdgeRefineStats* stats) {
  EdgeRefineStats st;
  const std::size_t nv0 = mesh.num_vertices();
  for (Index c : mesh.corner_vertex)
    if (c >= nv0)
      throw InvalidMeshError("bad_index", "a face names vertex " + std::to_string(c) +
                                              " but the mesh has " + std::to_string(nv0) +
                                              " vertices");
  const double max2 = options.max_length * options.max_length;
  // Faces with a long edge.
  std::vector<char> long_face(mesh.num_faces(), 0);
  bool any = false;
  if (options.max_length > 0)
    for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
      const Index* v = mesh.face_vertices(f);
      const Index n = mesh.face_size(f);
      for (Index i = 0; i < n && !long_face[f]; ++i)
        long_face[f] = sqr_norm(mesh.positions[v[(i + 1) % n]] - mesh.positions[v[i]]) > max2;
      any = any || long_face[f];
    }
  if (any) {
    // Thin faces with a long edge, by area and by count.
    double total = 0, thin = 0;
    std::size_t thin_faces = 0;
    for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
      const double a = norm(face_vector_area(mesh, f));
      total += a;
      if (!long_face[f]) continue;
      const Index* v = mesh.face_vertices(f);
      const Index n = mesh.face_size(f);
      double l2 = 0;
      for (Index i = 0; i < n; ++i)
        l2 = std::max(l2, sqr_norm(mesh.positions[v[(i + 1) % n]] - mesh.positions[v[i]]));
      if (l2 > kThinFace * a) {
        thin += a;
        // Counted only where splitting mends it: a face at least an eighth
        // of the split length high on its longest edge (a CAD plate's rim
        // face, 10 by 0.2, split to 0.43; not a sliver of a subdivided box
        // scaled thin, 0.5 by 0.01, which splitting only multiplies).
        thin_faces += 2 * a >= 0.125 * options.max_length * std::sqrt(l2);
      }
    }
    st.thin_fraction = total > 0 ? thin / total : 0.0;
    st.thin_face_fraction = double(thin_faces) / double(mesh.num_faces());
    any = st.thin_fraction >= options.min_thin_fraction ||
          st.thin_face_fraction >= options.min_thin_fraction;
  }
  if (!any) {
    if (stats) *stats = st;
    return mesh;
  }
  std::vector<Vec3> pos = mesh.positions;
  Triangles T(pos);
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (!long_face[f]) continue;
    const Index* v = mesh.face_vertices(f);
    const Index n = mesh.face_size(f);
    if (n == 3) {
      T.add({v[0], v[1], v[2]});
      continue;
    }
    // A polygon: triangles around its vertex average (as the quad split
    // would), whose edges are all new (a fan's diagonals may repeat an edge
    // the mesh already has).
    ++st.triangulated_faces;
    Vec3 c;
    for (Index k = 0; k < n; ++k) c += pos[v[k]];
    const Index centre = Index(pos.size());
    pos.push_back(c / double(n));
    for (Index k = 0; k < n; ++k) T.add({v[k], v[(k + 1) % n], centre});
  }
  // Longest first: a max-heap of (squared length, edge), stale entries
  // skipped when popped.
  using Entry = std::pair<double, std::uint64_t>;
  std::priority_queue<Entry> heap;
  auto push = [&](Index a, Index b) {
    const double l2 = sqr_norm(pos[a] - pos[b]);
    if (l2 > max2) heap.push({l2, edge_key(a, b)});
  };
  for (const auto& [key, list] : T.on_edge) {
    (void)list;
    push(Index(key >> 32), Index(key & 0xffffffffu));
  }
  std::vector<Index> around;
  while (!heap.empty() && pos.size() < options.max_vertices) {
    const auto [l2, key] = heap.top();
    heap.pop();
    const auto it = T.on_edge.find(key);
    if (it == T.on_edge.end()) continue;
    const Index a = Index(key >> 32), b = Index(key & 0xffffffffu);
    if (sqr_norm(pos[a] - pos[b]) != l2) continue;
    around = it->second;
    std::sort(around.begin(), around.end());
    around.erase(std::unique(around.begin(), around.end()), around.end());
    {
      // Two triangles on the edge with the same third corner (a two-face
      // pillow, a doubled sheet): a split would give its new edge to both.
      std::vector<Index> third;
      for (Index t : around)
        for (Index v : T.tri[t])
          if (v != a && v != b) third.push_back(v);
      std::sort(third.begin(), third.end());
      if (third.size() != around.size() ||
          std::adjacent_find(third.begin(), third.end()) != third.end())
        continue;
    }
    const Index m = Index(pos.size());
    pos.push_back((pos[a] + pos[b]) * 0.5);
    for (Index t : around) {
      // t = (p, q, r) with (p, q) the edge, in t's own order.
      std::array<Index, 3> c = T.tri[t];
      while (edge_key(c[0], c[1]) != key) c = {c[1], c[2], c[0]};
      T.remove(t);
      T.add({c[0], m, c[2]});
      T.add({m, c[1], c[2]});
      push(m, c[2]);
      push(c[0], m);
      push(m, c[1]);
    }
    ++st.split_edges;
  }
  // Delaunay flips inside planes, on the refined triangles only; a flip may
  // not make an edge that a face left alone already has.
  std::unordered_map<std::uint64_t, char> kept_edges;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (long_face[f]) continue;
    const Index* v = mesh.face_vertices(f);
    const Index n = mesh.face_size(f);
    for (Index i = 0; i < n; ++i) kept_edges.emplace(edge_key(v[i], v[(i + 1) % n]), 1);
  }
  const double flat_cos = std::cos(options.flat_deg * M_PI / 180.0);
  std::vector<std::uint64_t> work;
  work.reserve(T.on_edge.size());
  for (const auto& [key, list] : T.on_edge)
    if (list.size() == 2) work.push_back(key);
  std::sort(work.begin(), work.end());  // a fixed order: the same result every run
  const std::size_t budget = 20 * work.size() + 100;
  for (std::size_t step = 0; step < work.size() && step < budget; ++step) {
    const std::uint64_t key = work[step];
    const auto it = T.on_edge.find(key);
    if (it == T.on_edge.end() || it->second.size() != 2) continue;
    const Index t0 = it->second[0], t1 = it->second[1];
    std::array<Index, 3> c0 = T.tri[t0], c1 = T.tri[t1];
    while (edge_key(c0[0], c0[1]) != key) c0 = {c0[1], c0[2], c0[0]};
    while (edge_key(c1[0], c1[1]) != key) c1 = {c1[1], c1[2], c1[0]};
    // c0 = (a, b, c), c1 must be (b, a, d) for a consistently oriented pair.
    if (c1[0] != c0[1] || c1[1] != c0[0]) continue;
    const Index a = c0[0], b = c0[1], c = c0[2], d = c1[2];
    if (c == d || T.on_edge.count(edge_key(c, d)) || kept_edges.count(edge_key(c, d))) continue;
    const Vec3 n0 = T.normal(c0), n1 = T.normal(c1);
    const double l0 = norm(n0), l1 = norm(n1);
    if (!(l0 > 0 && l1 > 0) || dot(n0, n1) < flat_cos * l0 * l1) continue;
    // Not Delaunay: the angles opposite the edge add up to more than pi.
    if (angle_at(pos[c], pos[a], pos[b]) + angle_at(pos[d], pos[a], pos[b]) <= M_PI + 1e-9)
      continue;
    const std::array<Index, 3> n2{c, a, d}, n3{d, b, c};
    const Vec3 m2 = T.normal(n2), m3 = T.normal(n3);
    if (dot(m2, n0) <= 0 || dot(m3, n0) <= 0) continue;  // the quad (a, d, b, c) is not convex
    T.remove(t0);
    T.remove(t1);
    T.add(n2);
    T.add(n3);
    ++st.flipped_edges;
    for (const std::uint64_t k : {edge_key(a, d), edge_key(d, b), edge_key(b, c), edge_key(c, a)})
      work.push_back(k);
  }
  PolyMesh out;
  out.positions = std::move(pos);
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (long_face[f]) continue;
    const Index* v = mesh.face_vertices(f);
    out.add_face(std::vector<Index>(v, v + mesh.face_size(f)));
  }
  for (std::size_t t = 0; t < T.tri.size(); ++t)
    if (T.alive[t]) out.add_face({T.tri[t][0], T.tri[t][1], T.tri[t][2]});
  if (stats) *stats = st;
  return out;
}

}  // namespace qmap
