#include "qmap/mesh_repair.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <unordered_map>

#include "edge_index.h"
#include "qmap/errors.h"

namespace qmap {

using detail::DisjointSets;
using detail::EdgeIndex;

std::vector<std::string> RepairReport::describe() const {
  std::vector<std::string> out;
  auto add = [&](std::size_t n, const char* what) {
    if (n) out.push_back(std::to_string(n) + " " + what);
  };
  add(welded_vertices, "duplicate vertices welded");
  add(repeated_index_faces, "faces with fewer than 3 distinct vertices dropped");
  add(repeated_corners, "repeated consecutive corners removed");
  add(non_simple_faces, "non-simple faces (a vertex visited twice) dropped");
  add(zero_area_faces, "zero-area faces dropped");
  add(duplicate_faces, "duplicate faces dropped");
  add(split_vertices, "vertices added by splitting non-manifold vertices");
  add(flipped_faces, "faces flipped to make orientation consistent");
  add(reoriented_components, "closed components turned to face outward");
  add(unreferenced_vertices, "unreferenced vertices removed");
  return out;
}

namespace {

std::string fmt_point(const Vec3& p) {
  std::ostringstream s;
  s.precision(6);
  s << "(" << p.x << ", " << p.y << ", " << p.z << ")";
  return s.str();
}

void check_input(const PolyMesh& mesh) {
  if (mesh.num_faces() == 0)
    throw InvalidMeshError("no_faces", "the mesh has " + std::to_string(mesh.num_vertices()) +
                                           " vertices but no faces");
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v)
    if (!is_finite(mesh.positions[v]))
      throw InvalidMeshError("non_finite", "vertex " + std::to_string(v) +
                                               " has a non-finite coordinate (NaN or Inf)");
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (mesh.face_size(f) < 3)
      throw InvalidMeshError("face_too_small", "face " + std::to_string(f) + " has " +
                                                   std::to_string(mesh.face_size(f)) +
                                                   " vertices; a face needs at least 3");
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      if (mesh.corner_vertex[c] >= mesh.num_vertices())
        throw InvalidMeshError("index_out_of_range",
                               "face " + std::to_string(f) + " references vertex " +
                                   std::to_string(mesh.corner_vertex[c]) + " but the mesh has " +
                                   std::to_string(mesh.num_vertices()) + " vertices (0-based)");
      if (mesh.has_uvs() && mesh.corner_uv[c] >= mesh.uvs.size())
        throw InvalidMeshError("index_out_of_range",
                               "face " + std::to_string(f) + " references texture coordinate " +
                                   std::to_string(mesh.corner_uv[c]) + " but the mesh has " +
                                   std::to_string(mesh.uvs.size()));
    }
  }
}

// Maps every vertex to a representative within `tol` (grid hashing with cell
// size tol, looking in the 27 neighbouring cells). Representatives are the
// first vertex of each cluster in index order, so the result is deterministic.
std::vector<Index> weld_map(const std::vector<Vec3>& pts, double tol, std::size_t& welded) {
  const std::size_t n = pts.size();
  std::vector<Index> rep(n);
  welded = 0;
  struct Key {
    std::int64_t x, y, z;
    bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = std::uint64_t(k.x) * 0x9E3779B97F4A7C15ull;
      h ^= std::uint64_t(k.y) * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
      h ^= std::uint64_t(k.z) * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
      return static_cast<std::size_t>(h);
    }
  };
  if (tol <= 0) {
    struct PHash {
      std::size_t operator()(const Vec3& p) const {
        std::hash<double> h;
        return h(p.x) * 31 * 31 + h(p.y) * 31 + h(p.z);
      }
    };
    std::unordered_map<Vec3, Index, PHash> seen;
    seen.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      auto [it, inserted] = seen.try_emplace(pts[i], static_cast<Index>(i));
      rep[i] = it->second;
      welded += !inserted;
    }
    return rep;
  }
  // Cells much larger than the tolerance hold few vertices each; a vertex
  // looks into a neighbouring cell only when it lies within `tol` of that
  // side, so most vertices cost one lookup.
  const double h = 64 * tol, inv = 1.0 / h, tol2 = tol * tol;
  std::unordered_map<Key, Index, KeyHash> head;  // cell -> first representative
  head.reserve(n);
  std::vector<Index> next(n, kInvalidIndex);  // representatives in the same cell
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& p = pts[i];
    const double f[3] = {p.x * inv, p.y * inv, p.z * inv};
    std::int64_t k[3];
    int lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      k[d] = std::int64_t(std::floor(f[d]));
      const double frac = (f[d] - double(k[d])) * h;
      lo[d] = frac < tol ? -1 : 0;
      hi[d] = frac > h - tol ? 1 : 0;
    }
    Index found = kInvalidIndex;
    for (int dx = lo[0]; dx <= hi[0]; ++dx)
      for (int dy = lo[1]; dy <= hi[1]; ++dy)
        for (int dz = lo[2]; dz <= hi[2]; ++dz) {
          auto it = head.find(Key{k[0] + dx, k[1] + dy, k[2] + dz});
          if (it == head.end()) continue;
          for (Index j = it->second; j != kInvalidIndex; j = next[j])
            if (sqr_norm(pts[j] - p) <= tol2 && (found == kInvalidIndex || j < found)) found = j;
        }
    if (found == kInvalidIndex) {
      rep[i] = static_cast<Index>(i);
      auto [it, inserted] = head.try_emplace(Key{k[0], k[1], k[2]}, static_cast<Index>(i));
      if (!inserted) {
        next[i] = it->second;
        it->second = static_cast<Index>(i);
      }
    } else {
      rep[i] = found;
      ++welded;
    }
  }
  return rep;
}

void reverse_face(PolyMesh& mesh, std::size_t f) {
  // Keep corner 0 in place and reverse the rest: (a b c d) -> (a d c b).
  const Index b = mesh.face_start[f] + 1, e = mesh.face_start[f + 1];
  std::reverse(mesh.corner_vertex.begin() + b, mesh.corner_vertex.begin() + e);
  if (mesh.has_uvs()) std::reverse(mesh.corner_uv.begin() + b, mesh.corner_uv.begin() + e);
}

}  // namespace

RepairReport repair_mesh(PolyMesh& mesh, const RepairOptions& options) {
  RepairReport rep;
  check_input(mesh);
  const std::size_t input_faces = mesh.num_faces();
  const double diag = bounding_box(mesh).diagonal();

  // 1. Weld duplicate vertices; remember each representative's input index.
  const std::vector<Index> weld =
      weld_map(mesh.positions, options.weld_tolerance * diag, rep.welded_vertices);
  for (Index& v : mesh.corner_vertex) v = weld[v];

  // 2. Clean faces: remove consecutive repeats, drop faces left with < 3
  //    corners, non-simple faces, zero-area faces and duplicates. The kept
  //    faces are compacted in place (a face never grows).
  const bool has_uv = mesh.has_uvs();
  const std::size_t nf = mesh.num_faces();
  const double min_area = std::pow(options.area_tolerance * diag, 2);
  std::vector<Index> fv, fu, sorted;
  std::vector<std::pair<std::uint64_t, Index>> face_keys;  // (hash of vertex set, kept face)
  std::vector<Index> kept_start{0};
  Index write = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    const Index b = mesh.face_start[f], n = mesh.face_size(f);
    fv.clear();
    fu.clear();
    for (Index i = 0; i < n; ++i) {
      const Index v = mesh.corner_vertex[b + i];
      if (!fv.empty() && fv.back() == v) {
        ++rep.repeated_corners;
        continue;
      }
      fv.push_back(v);
      if (has_uv) fu.push_back(mesh.corner_uv[b + i]);
    }
    while (fv.size() > 1 && fv.back() == fv.front()) {
      fv.pop_back();
      if (has_uv) fu.pop_back();
      ++rep.repeated_corners;
    }
    if (fv.size() < 3) {
      ++rep.repeated_index_faces;
      rep.repeated_corners -= n - fv.size();  // counted as a dropped face instead
      continue;
    }
    sorted = fv;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) {
      ++rep.non_simple_faces;
      continue;
    }
    // (Relative to the first corner, so that a model far from the origin
    // keeps its small faces: the products of large coordinates cancel to
    // noise of the order of those faces' areas.)
    Vec3 area;
    const Vec3& o = mesh.positions[fv[0]];
    for (std::size_t i = 1; i + 1 < fv.size(); ++i)
      area += cross(mesh.positions[fv[i]] - o, mesh.positions[fv[i + 1]] - o);
    if (norm(area) * 0.5 <= min_area) {
      ++rep.zero_area_faces;
      continue;
    }
    std::uint64_t hash = 1469598103934665603ull;
    for (Index v : sorted) hash = (hash ^ v) * 1099511628211ull;
    face_keys.push_back({hash, Index(kept_start.size() - 1)});
    std::copy(fv.begin(), fv.end(), mesh.corner_vertex.begin() + write);
    if (has_uv) std::copy(fu.begin(), fu.end(), mesh.corner_uv.begin() + write);
    write += Index(fv.size());
    kept_start.push_back(write);
  }
  mesh.corner_vertex.resize(write);
  if (has_uv) mesh.corner_uv.resize(write);
  mesh.face_start = std::move(kept_start);

  // Duplicates: faces with the same vertex set; the first one is kept.
  {
    std::sort(face_keys.begin(), face_keys.end());
    auto same_set = [&](Index f, Index g) {
      if (mesh.face_size(f) != mesh.face_size(g)) return false;
      std::vector<Index> x(mesh.face_vertices(f), mesh.face_vertices(f) + mesh.face_size(f));
      std::vector<Index> y(mesh.face_vertices(g), mesh.face_vertices(g) + mesh.face_size(g));
      std::sort(x.begin(), x.end());
      std::sort(y.begin(), y.end());
      return x == y;
    };
    std::vector<bool> drop(mesh.num_faces(), false);
    for (std::size_t i = 0; i < face_keys.size();) {
      std::size_t j = i + 1;
      while (j < face_keys.size() && face_keys[j].first == face_keys[i].first) ++j;
      for (std::size_t x = i; x < j; ++x)
        for (std::size_t y = i; y < x; ++y)
          if (!drop[face_keys[y].second] && same_set(face_keys[x].second, face_keys[y].second)) {
            drop[face_keys[x].second] = true;
            break;
          }
      i = j;
    }
    rep.duplicate_faces = std::size_t(std::count(drop.begin(), drop.end(), true));
    if (rep.duplicate_faces) {
      PolyMesh kept;
      kept.positions = std::move(mesh.positions);
      kept.uvs = std::move(mesh.uvs);
      for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
        if (drop[f]) continue;
        const Index b = mesh.face_start[f], e = mesh.face_start[f + 1];
        kept.corner_vertex.insert(kept.corner_vertex.end(), mesh.corner_vertex.begin() + b,
                                  mesh.corner_vertex.begin() + e);
        if (has_uv)
          kept.corner_uv.insert(kept.corner_uv.end(), mesh.corner_uv.begin() + b,
                                mesh.corner_uv.begin() + e);
        kept.face_start.push_back(Index(kept.corner_vertex.size()));
      }
      mesh = std::move(kept);
    }
  }
  if (mesh.num_faces() == 0)
    throw InvalidMeshError("no_faces", "all " + std::to_string(input_faces) +
                                           " faces are degenerate (repeated vertices or zero "
                                           "area); nothing is left to remesh");

  // 3. Non-manifold edges cannot be repaired without guessing which sheets
  //    belong together: refuse them.
  EdgeIndex ix = detail::build_edge_index(mesh);
  {
    std::size_t bad = 0, example = 0;
    for (std::size_t e = 0; e < ix.num_edges(); ++e)
      if (ix.face_count(e) > 2 && bad++ == 0) example = e;
    if (bad) {
      const auto [a, b] = ix.edge_vertices[example];
      throw TopologyError(
          "non_manifold_edge",
          std::to_string(bad) + " non-manifold edge" + (bad > 1 ? "s" : "") +
              " (shared by 3 or more faces); for example the edge between vertices " +
              std::to_string(a) + " " + fmt_point(mesh.positions[a]) + " and " + std::to_string(b) +
              " " + fmt_point(mesh.positions[b]) + " has " +
              std::to_string(ix.face_count(example)) +
              " faces. Separate or delete the extra sheets and upload again.");
    }
  }

  // 4. Split non-manifold vertices: corners at one vertex that are not joined
  //    through shared edges form separate fans; each extra fan gets its own copy. Splitting never
  //    separates the two corners of an edge, so the edge index stays valid for step 5.
  {
    const std::size_t nc = mesh.num_corners();
    DisjointSets fans(nc);
    for (std::size_t e = 0; e < ix.num_edges(); ++e) {
      if (ix.face_count(e) != 2) continue;
      const Index c1 = ix.corners(e)[0], c2 = ix.corners(e)[1];
      // Orientation is not consistent yet: match the corners by vertex.
      if (mesh.corner_vertex[c1] == mesh.corner_vertex[c2]) {
        fans.unite(c1, c2);
        fans.unite(ix.next_corner[c1], ix.next_corner[c2]);
      } else {
        fans.unite(c1, ix.next_corner[c2]);
        fans.unite(ix.next_corner[c1], c2);
      }
    }
    std::vector<Index> root_vertex(nc, kInvalidIndex);  // fan root -> vertex used
    std::vector<Index> first_root(mesh.num_vertices(), kInvalidIndex);
    for (std::size_t c = 0; c < nc; ++c) {
      const Index v = mesh.corner_vertex[c];
      const Index r = fans.find(static_cast<Index>(c));
      if (root_vertex[r] == kInvalidIndex) {
        if (first_root[v] == kInvalidIndex) {
          first_root[v] = r;
          root_vertex[r] = v;
        } else {
          root_vertex[r] = static_cast<Index>(mesh.positions.size());
          mesh.positions.push_back(mesh.positions[v]);
          ++rep.split_vertices;
        }
      }
      mesh.corner_vertex[c] = root_vertex[r];
    }
  }

  // 5. Orientation: propagate across edges; a neighbour that runs the shared
  //    edge in the same direction is flipped relative to its parent.
  const std::size_t nfk = mesh.num_faces();
  {
    std::vector<std::uint8_t> flip(nfk, 2);  // 2 = unvisited
    std::vector<Index> stack, comp_faces;
    for (std::size_t seed = 0; seed < nfk; ++seed) {
      if (flip[seed] != 2) continue;
      comp_faces.clear();
      flip[seed] = 0;
      stack.push_back(static_cast<Index>(seed));
      bool closed = true;
      while (!stack.empty()) {
        const Index f = stack.back();
        stack.pop_back();
        comp_faces.push_back(f);
        for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
          const Index e = ix.edge_of_corner[c];
          if (ix.face_count(e) == 1) closed = false;
          if (ix.face_count(e) != 2) continue;
          const Index d = ix.corners(e)[0] == c ? ix.corners(e)[1] : ix.corners(e)[0];
          const Index g = ix.corner_face[d];
          const bool same_dir = mesh.corner_vertex[c] == mesh.corner_vertex[d];
          const std::uint8_t want = flip[f] ^ (same_dir ? 1 : 0);
          if (flip[g] == 2) {
            flip[g] = want;
            stack.push_back(g);
          } else if (flip[g] != want) {
            const auto [a, b] = ix.edge_vertices[e];
            throw TopologyError(
                "non_orientable",
                "the component containing face " + std::to_string(seed) +
                    " is not orientable (like a Moebius strip): no consistent orientation "
                    "exists around the edge between vertices " +
                    std::to_string(a) + " " + fmt_point(mesh.positions[a]) + " and " +
                    std::to_string(b) + " " + fmt_point(mesh.positions[b]));
          }
        }
      }
      // Flip the smaller side, so that a mostly consistent mesh keeps its normals.
      std::size_t flipped = 0;
      for (Index f : comp_faces) flipped += flip[f];
      const bool invert = 2 * flipped > comp_faces.size();
      for (Index f : comp_faces) flip[f] ^= invert ? 1 : 0;
      if (closed && options.orient_outward) {
        // Signed volume of the component as oriented after the flips.
        double volume = 0;
        for (Index f : comp_faces) {
          const Index b = mesh.face_start[f], n = mesh.face_size(f);
          const Vec3& p0 = mesh.positions[mesh.corner_vertex[b]];
          for (Index i = 1; i + 1 < n; ++i) {
            const double v = dot(p0, cross(mesh.positions[mesh.corner_vertex[b + i]],
                                           mesh.positions[mesh.corner_vertex[b + i + 1]]));
            volume += flip[f] ? -v : v;
          }
        }
        if (volume < 0) {
          for (Index f : comp_faces) flip[f] ^= 1;
          ++rep.reoriented_components;
        }
      }
      for (Index f : comp_faces) {
        if (flip[f] == 1) {
          reverse_face(mesh, f);
          ++rep.flipped_faces;
        }
      }
    }
  }

  // 6. Remove vertices no face uses, keeping order.
  {
    std::vector<Index> remap(mesh.num_vertices(), kInvalidIndex);
    for (Index v : mesh.corner_vertex) remap[v] = 0;
    std::vector<Vec3> kept;
    kept.reserve(mesh.num_vertices());
    for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
      if (remap[v] == kInvalidIndex) {
        ++rep.unreferenced_vertices;
      } else {
        remap[v] = static_cast<Index>(kept.size());
        kept.push_back(mesh.positions[v]);
      }
    }
    // Welded-away vertices are unreferenced now; they were counted as welded.
    rep.unreferenced_vertices -= std::min(rep.unreferenced_vertices, rep.welded_vertices);
    mesh.positions = std::move(kept);
    for (Index& v : mesh.corner_vertex) v = remap[v];
  }
  return rep;
}

}  // namespace qmap
