#include "qmap/topology.h"

#include <algorithm>

#include "edge_index.h"

namespace qmap {

using detail::DisjointSets;
using detail::EdgeIndex;

namespace {

// Corners around each vertex grouped into fans: two corners at the same
// vertex belong to one fan when their faces share an edge at that vertex.
std::size_t count_extra_fans(const PolyMesh& mesh, const EdgeIndex& ix) {
  const std::size_t nc = mesh.num_corners();
  DisjointSets fans(nc);
  for (std::size_t e = 0; e < ix.num_edges(); ++e) {
    if (ix.face_count(e) != 2) continue;
    const Index c1 = ix.corners(e)[0], c2 = ix.corners(e)[1];
    const Index a1 = c1, b1 = ix.next_corner[c1];
    const Index a2 = c2, b2 = ix.next_corner[c2];
    if (mesh.corner_vertex[a1] == mesh.corner_vertex[a2]) {
      fans.unite(a1, a2);
      fans.unite(b1, b2);
    } else {
      fans.unite(a1, b2);
      fans.unite(b1, a2);
    }
  }
  // A vertex is non-manifold when its corners fall into more than one fan.
  std::vector<Index> first_root(mesh.num_vertices(), kInvalidIndex);
  std::vector<bool> counted(mesh.num_vertices(), false);
  std::size_t bad = 0;
  for (std::size_t c = 0; c < nc; ++c) {
    const Index v = mesh.corner_vertex[c];
    const Index r = fans.find(static_cast<Index>(c));
    if (first_root[v] == kInvalidIndex) {
      first_root[v] = r;
    } else if (first_root[v] != r && !counted[v]) {
      counted[v] = true;
      ++bad;
    }
  }
  return bad;
}

}  // namespace

TopologyReport analyze_topology(const PolyMesh& mesh) {
  TopologyReport r;
  const std::size_t nf = mesh.num_faces();
  const EdgeIndex ix = detail::build_edge_index(mesh);
  r.faces = nf;
  r.edges = ix.num_edges();
  for (std::size_t f = 0; f < nf; ++f) ++r.faces_by_size[mesh.face_size(f)];

  std::vector<bool> used(mesh.num_vertices(), false);
  for (Index v : mesh.corner_vertex) used[v] = true;
  r.vertices = static_cast<std::size_t>(std::count(used.begin(), used.end(), true));
  r.isolated_vertices = mesh.num_vertices() - r.vertices;

  DisjointSets faces(nf);
  DisjointSets boundary(mesh.num_vertices());
  std::vector<bool> on_boundary(mesh.num_vertices(), false);
  for (std::size_t e = 0; e < ix.num_edges(); ++e) {
    const Index n = ix.face_count(e);
    const Index* cs = ix.corners(e);
    if (n > 2) ++r.non_manifold_edges;
    if (n == 1) {
      ++r.boundary_edges;
      boundary.unite(ix.edge_vertices[e][0], ix.edge_vertices[e][1]);
      on_boundary[ix.edge_vertices[e][0]] = on_boundary[ix.edge_vertices[e][1]] = true;
    }
    for (Index k = 1; k < n; ++k) faces.unite(ix.corner_face[cs[0]], ix.corner_face[cs[k]]);
    if (n == 2 && mesh.corner_vertex[cs[0]] == mesh.corner_vertex[cs[1]]) ++r.inconsistent_edges;
  }
  r.non_manifold_vertices = count_extra_fans(mesh, ix);

  // Components, numbered in order of their first face.
  std::vector<Index> comp_of_root(nf, kInvalidIndex);
  std::vector<Index> face_comp(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    const Index root = faces.find(static_cast<Index>(f));
    if (comp_of_root[root] == kInvalidIndex) {
      comp_of_root[root] = static_cast<Index>(r.per_component.size());
      r.per_component.emplace_back();
    }
    face_comp[f] = comp_of_root[root];
    ++r.per_component[face_comp[f]].faces;
  }
  r.components = r.per_component.size();

  // Vertices and boundary loops by component (a vertex belongs to the component
  // of any face using it; for manifold input that is unique).
  std::vector<Index> vert_comp(mesh.num_vertices(), kInvalidIndex);
  for (std::size_t c = 0; c < mesh.num_corners(); ++c) {
    const Index v = mesh.corner_vertex[c];
    if (vert_comp[v] == kInvalidIndex) {
      vert_comp[v] = face_comp[ix.corner_face[c]];
      ++r.per_component[vert_comp[v]].vertices;
    }
  }
  for (std::size_t e = 0; e < ix.num_edges(); ++e)
    ++r.per_component[face_comp[ix.corner_face[ix.corners(e)[0]]]].edges;
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    if (on_boundary[v] && boundary.find(static_cast<Index>(v)) == v) {
      ++r.boundary_loops;
      ++r.per_component[vert_comp[v]].boundary_loops;
    }
  }
  for (ComponentTopology& c : r.per_component) {
    c.euler_characteristic = long(c.vertices) - long(c.edges) + long(c.faces);
    c.genus = (2 - c.euler_characteristic - long(c.boundary_loops)) / 2;
    r.genus += c.genus;
  }
  r.euler_characteristic = long(r.vertices) - long(r.edges) + long(r.faces);
  return r;
}

VertexValences vertex_valences(const PolyMesh& mesh) {
  const EdgeIndex ix = detail::build_edge_index(mesh);
  VertexValences out;
  out.valence.assign(mesh.num_vertices(), 0);
  out.on_boundary.assign(mesh.num_vertices(), false);
  for (std::size_t e = 0; e < ix.num_edges(); ++e) {
    for (Index v : ix.edge_vertices[e]) {
      ++out.valence[v];
      if (ix.face_count(e) == 1) out.on_boundary[v] = true;
    }
  }
  return out;
}

}  // namespace qmap
