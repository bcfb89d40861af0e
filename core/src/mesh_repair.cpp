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
        throw InvalidMeshError(
            "index_out_of_range",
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
  std::unordered_map<Key, std::vector<Index>, KeyHash> grid;
  grid.reserve(n);
  const double inv = 1.0 / tol, tol2 = tol * tol;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& p = pts[i];
    const Key k{std::int64_t(std::floor(p.x * inv)), std::int64_t(std::floor(p.y * inv)),
                std::int64_t(std::floor(p.z * inv))};
    Index found = kInvalidIndex;
    for (int dx = -1; dx <= 1 && found == kInvalidIndex; ++dx)
      for (int dy = -1; dy <= 1 && found == kInvalidIndex; ++dy)
        for (int dz = -1; dz <= 1 && found == kInvalidIndex; ++dz) {
          auto it = grid.find(Key{k.x + dx, k.y + dy, k.z + dz});
          if (it == grid.end()) continue;
          for (Index j : it->second)
            if (sqr_norm(pts[j] - p) <= tol2 && (found == kInvalidIndex || j < found)) found = j;
        }
    if (found == kInvalidIndex) {
      rep[i] = static_cast<Index>(i);
      grid[k].push_back(static_cast<Index>(i));
    } else {
      rep[i] = found;
      ++welded;
    }
  }
  return rep;
}

// Rebuilds the face list keeping faces for which keep[f] is true.
void filter_faces(PolyMesh& mesh, const std::vector<std::vector<Index>>& verts,
                  const std::vector<std::vector<Index>>& uvs, const std::vector<bool>& keep) {
  const bool has_uv = mesh.has_uvs();
  mesh.face_start.assign(1, 0);
  mesh.corner_vertex.clear();
  mesh.corner_uv.clear();
  for (std::size_t f = 0; f < verts.size(); ++f) {
    if (!keep[f]) continue;
    mesh.add_face(verts[f], has_uv ? uvs[f] : std::vector<Index>{});
  }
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
  //    corners, non-simple faces, zero-area faces and duplicates.
  const std::size_t nf = mesh.num_faces();
  std::vector<std::vector<Index>> verts(nf), uvs(nf);
  std::vector<bool> keep(nf, true);
  const double min_area = std::pow(options.area_tolerance * diag, 2);
  std::unordered_map<std::string, Index> seen_faces;
  for (std::size_t f = 0; f < nf; ++f) {
    const Index b = mesh.face_start[f], n = mesh.face_size(f);
    auto& fv = verts[f];
    auto& fu = uvs[f];
    for (Index i = 0; i < n; ++i) {
      const Index v = mesh.corner_vertex[b + i];
      if (!fv.empty() && fv.back() == v) {
        ++rep.repeated_corners;
        continue;
      }
      fv.push_back(v);
      if (mesh.has_uvs()) fu.push_back(mesh.corner_uv[b + i]);
    }
    while (fv.size() > 1 && fv.back() == fv.front()) {
      fv.pop_back();
      if (!fu.empty()) fu.pop_back();
      ++rep.repeated_corners;
    }
    if (fv.size() < 3) {
      keep[f] = false;
      ++rep.repeated_index_faces;
      rep.repeated_corners -= n - fv.size();  // counted as a dropped face instead
      continue;
    }
    std::vector<Index> sorted = fv;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) {
      keep[f] = false;
      ++rep.non_simple_faces;
      continue;
    }
    Vec3 area;
    for (std::size_t i = 0; i < fv.size(); ++i)
      area += cross(mesh.positions[fv[i]], mesh.positions[fv[(i + 1) % fv.size()]]);
    if (norm(area) * 0.5 <= min_area) {
      keep[f] = false;
      ++rep.zero_area_faces;
      continue;
    }
    std::string key(reinterpret_cast<const char*>(sorted.data()), sorted.size() * sizeof(Index));
    if (!seen_faces.emplace(std::move(key), static_cast<Index>(f)).second) {
      keep[f] = false;
      ++rep.duplicate_faces;
    }
  }
  filter_faces(mesh, verts, uvs, keep);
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
              std::to_string(a) + " " + fmt_point(mesh.positions[a]) + " and " +
              std::to_string(b) + " " + fmt_point(mesh.positions[b]) + " has " +
              std::to_string(ix.face_count(example)) +
              " faces. Separate or delete the extra sheets and upload again.");
    }
  }

  // 4. Orientation: propagate across edges; a neighbour that runs the shared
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
    ix = detail::build_edge_index(mesh);
  }

  // 5. Split non-manifold vertices: corners at one vertex that are not joined
  //    through shared edges form separate fans; each extra fan gets its own copy.
  {
    const std::size_t nc = mesh.num_corners();
    DisjointSets fans(nc);
    for (std::size_t e = 0; e < ix.num_edges(); ++e) {
      if (ix.face_count(e) != 2) continue;
      const Index c1 = ix.corners(e)[0], c2 = ix.corners(e)[1];
      // Consistent orientation: c1 runs a->b, c2 runs b->a.
      fans.unite(c1, ix.next_corner[c2]);
      fans.unite(ix.next_corner[c1], c2);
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
