#include "qmap/sliver_collapse.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>
#include <algorithm>
#include <cmath>
#include <mutex>
#include <utility>
#include <vector>

#include "qmap/edge_refine.h"

// OpenMesh is seen only here: its half-edge mesh gives the collapse and its
// link-condition check (is_collapse_ok), which keep the mesh manifold.

namespace qmap {

namespace {

struct Traits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;
  using Normal = OpenMesh::Vec3d;
};
using OmMesh = OpenMesh::TriMesh_ArrayKernelT<Traits>;
using OmPoint = OmMesh::Point;

double thinness(const OmPoint& a, const OmPoint& b, const OmPoint& c) {
  const double area = 0.5 * OpenMesh::cross(b - a, c - a).norm();
  const double l2 = std::max({(b - a).sqrnorm(), (c - b).sqrnorm(), (a - c).sqrnorm()});
  return area > 0 ? l2 / area : HUGE_VAL;
}

// The face's corners, in order.
void corners(const OmMesh& m, OmMesh::FaceHandle f, OmMesh::VertexHandle (&v)[3]) {
  int k = 0;
  for (OmMesh::VertexHandle x : m.fv_range(f)) v[k++] = x;
}

// The shortest edge of each live thin triangle whose shortest edge is under
// `max2` (squared), as the halfedge of its face that runs along it.
std::vector<std::pair<double, OmMesh::HalfedgeHandle>> thin_edges(const OmMesh& m, double max2) {
  std::vector<std::pair<double, OmMesh::HalfedgeHandle>> out;
  for (OmMesh::FaceHandle f : m.faces()) {
    OmMesh::HalfedgeHandle shortest;
    double s2 = HUGE_VAL;
    OmPoint p[3];
    int k = 0;
    for (OmMesh::HalfedgeHandle h : m.fh_range(f)) {
      p[k++] = m.point(m.from_vertex_handle(h));
      const double l2 = m.calc_edge_sqr_length(h);
      if (l2 < s2) s2 = l2, shortest = h;
    }
    if (s2 < max2 && thinness(p[0], p[1], p[2]) > kThinFace) out.push_back({s2, shortest});
  }
  return out;
}

class Collapser {
 public:
  Collapser(OmMesh& m, double flat_deg)
      : m_(m), cos_flat_(std::cos(flat_deg * 3.14159265358979323846 / 180.0)) {}

  // Collapses h's from-vertex into its to-vertex when that leaves the
  // surface as it is and no face of the ring thinner than the thinnest was.
  bool try_collapse(OmMesh::HalfedgeHandle h) {
    if (m_.status(m_.edge_handle(h)).deleted() || !m_.is_collapse_ok(h)) return false;
    const OmMesh::VertexHandle v0 = m_.from_vertex_handle(h), v1 = m_.to_vertex_handle(h);
    const OmPoint p0 = m_.point(v0), p1 = m_.point(v1);
    if (m_.is_boundary(v0)) {
      // Along the boundary only, and only where it runs straight on.
      if (!m_.is_boundary(m_.edge_handle(h))) return false;
      OmMesh::VertexHandle other;
      for (OmMesh::HalfedgeHandle o : m_.voh_range(v0)) {
        const OmMesh::VertexHandle w = m_.to_vertex_handle(o);
        if (w != v1 && m_.is_boundary(m_.edge_handle(o))) other = w;
      }
      if (!other.is_valid() || !straight(m_.point(other), p0, p1)) return false;
    }
    const OmMesh::FaceHandle gone[2] = {m_.face_handle(h),
                                        m_.face_handle(m_.opposite_halfedge_handle(h))};
    double worst_before = 0, worst_after = 0;
    for (OmMesh::FaceHandle f : m_.vf_range(v0)) {
      OmMesh::VertexHandle v[3];
      corners(m_, f, v);
      OmPoint old_p[3], new_p[3];
      for (int k = 0; k < 3; ++k) {
        old_p[k] = m_.point(v[k]);
        new_p[k] = v[k] == v0 ? p1 : old_p[k];
      }
      worst_before = std::max(worst_before, thinness(old_p[0], old_p[1], old_p[2]));
      if (f == gone[0] || f == gone[1]) continue;
      // The face keeps its plane and its side: then the faces round v0 cover
      // what they covered (v0's ring, in each plane it spans).
      const OmPoint n_old = OpenMesh::cross(old_p[1] - old_p[0], old_p[2] - old_p[0]);
      const OmPoint n_new = OpenMesh::cross(new_p[1] - new_p[0], new_p[2] - new_p[0]);
      const double lo = n_old.norm(), ln = n_new.norm();
      if (!(ln > 1e-12 * lo) || OpenMesh::dot(n_old, n_new) < cos_flat_ * lo * ln) return false;
      worst_after = std::max(worst_after, thinness(new_p[0], new_p[1], new_p[2]));
    }
    if (worst_after > worst_before) return false;
    m_.collapse(h);
    return true;
  }

 private:
  // a -> b -> c goes on in one direction (within the flat angle).
  bool straight(const OmPoint& a, const OmPoint& b, const OmPoint& c) const {
    const OmPoint u = b - a, w = c - b;
    return OpenMesh::dot(u, w) >= cos_flat_ * u.norm() * w.norm();
  }

  OmMesh& m_;
  double cos_flat_;
};

}  // namespace

PolyMesh collapse_slivers(const PolyMesh& mesh, const SliverCollapseOptions& options,
                          SliverCollapseStats* stats) {
  SliverCollapseStats st;
  auto done = [&](PolyMesh out) {
    if (stats) *stats = st;
    return out;
  };
  if (!(options.max_length > 0)) return done(mesh);
  for (std::size_t f = 0; f < mesh.num_faces(); ++f)
    if (mesh.face_size(f) != 3) return done(mesh);
  for (Index c : mesh.corner_vertex)
    if (c >= mesh.num_vertices()) return done(mesh);
  // Counted first on the mesh itself: most inputs have no sliver, and need
  // no half-edge copy.
  const double max2 = options.max_length * options.max_length;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index* v = mesh.face_vertices(f);
    const Vec3 &a = mesh.positions[v[0]], &b = mesh.positions[v[1]], &c = mesh.positions[v[2]];
    const double s2 = std::min({sqr_norm(b - a), sqr_norm(c - b), sqr_norm(a - c)});
    st.thin_faces_before += s2 < max2 && thinness(OmPoint(a.x, a.y, a.z), OmPoint(b.x, b.y, b.z),
                                                  OmPoint(c.x, c.y, c.z)) > kThinFace;
  }
  st.thin_faces_after = st.thin_faces_before;
  if (st.thin_faces_before == 0) return done(mesh);
  // OpenMesh reports a face it cannot add on its error stream; the answer is
  // to leave the mesh alone, which needs no message.
  static std::once_flag quiet;
  std::call_once(quiet, [] { omerr().disable(); });
  OmMesh m;
  m.request_vertex_status();
  m.request_edge_status();
  m.request_face_status();
  std::vector<OmMesh::VertexHandle> vh;
  vh.reserve(mesh.num_vertices());
  for (const Vec3& p : mesh.positions) vh.push_back(m.add_vertex(OmPoint(p.x, p.y, p.z)));
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index* v = mesh.face_vertices(f);
    const std::vector<OmMesh::VertexHandle> face{vh[v[0]], vh[v[1]], vh[v[2]]};
    if (!m.add_face(face).is_valid()) return done(mesh);
  }
  Collapser collapser(m, options.flat_deg);
  // Shortest first, either way along the edge; again while a round collapses
  // anything (a collapse can make a neighbour's edge collapsible).
  for (int round = 0; round < 32; ++round) {
    std::vector<std::pair<double, OmMesh::HalfedgeHandle>> todo = thin_edges(m, max2);
    std::sort(todo.begin(), todo.end(), [&](const auto& a, const auto& b) {
      return a.first != b.first ? a.first < b.first : a.second.idx() < b.second.idx();
    });
    std::size_t collapsed = 0;
    for (const auto& [l2, h] : todo) {
      (void)l2;
      // (A collapse this round may have removed the edge, or the face: a
      // deleted face's halfedges are left without one.)
      if (m.status(m.edge_handle(h)).deleted()) continue;
      const OmMesh::FaceHandle f = m.face_handle(h);
      if (!f.is_valid() || m.status(f).deleted()) continue;
      if (collapser.try_collapse(h) || collapser.try_collapse(m.opposite_halfedge_handle(h)))
        ++collapsed;
    }
    st.collapsed_edges += collapsed;
    if (collapsed == 0) break;
  }
  if (st.collapsed_edges == 0) return done(mesh);
  m.garbage_collection();
  st.thin_faces_after = thin_edges(m, max2).size();
  PolyMesh out;
  out.positions.reserve(m.n_vertices());
  for (OmMesh::VertexHandle v : m.vertices()) {
    const OmPoint& p = m.point(v);
    out.positions.push_back({p[0], p[1], p[2]});
  }
  for (OmMesh::FaceHandle f : m.faces()) {
    OmMesh::VertexHandle v[3];
    corners(m, f, v);
    out.add_face({Index(v[0].idx()), Index(v[1].idx()), Index(v[2].idx())});
  }
  return done(std::move(out));
}

}  // namespace qmap
