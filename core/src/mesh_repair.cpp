#include "qmap/mesh_repair.h"

#include <algorithm>
#include <array>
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
  add(cut_edges, "non-manifold edges cut apart (the extra sheets detached along them)");
  add(bridging_faces, "faces dropped at non-manifold edges, joined to the surface on both sides");
  add(split_vertices, "vertices added by splitting non-manifold vertices and cut edges");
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

// The corner pairs to join at non-manifold edge e (three or more faces).
// Two faces that run the edge opposite ways continue each other with one
// orientation; of such pairs the flattest are taken first (the largest
// angle between them about the edge, so a sheet goes on past a fin or a
// wall standing on it, which is left over), and of two as flat the one
// whose wedge both faces turn their backs to (two solids touching along an
// edge stay apart; for a planar face the side its normal points to follows
// from which way it runs the edge), each face in one pair at most. When no
// two faces run the edge opposite ways, the flattest pair.
std::vector<std::array<Index, 2>> sheet_pairs(const PolyMesh& mesh, const EdgeIndex& ix,
                                              std::size_t e) {
  const auto [a, b] = ix.edge_vertices[e];
  const Vec3 pa = mesh.positions[a];
  const Vec3 t = normalized(mesh.positions[b] - pa);
  struct Sheet {
    Index corner;
    double angle;  // about t, from the first face
    bool forward;  // runs the edge from a to b
  };
  std::vector<Sheet> sheets;
  Vec3 u{}, w{};
  for (Index k = 0; k < ix.face_count(e); ++k) {
    const Index c = ix.corners(e)[k];
    const Index f = ix.corner_face[c];
    // The direction from the edge into the face: its corners' mean, off the
    // edge's line.
    Vec3 mid{};
    for (Index i = mesh.face_start[f]; i < mesh.face_start[f + 1]; ++i)
      mid = mid + mesh.positions[mesh.corner_vertex[i]];
    Vec3 d = mid * (1.0 / double(mesh.face_size(f))) - pa;
    d = d - t * dot(d, t);
    if (k == 0) {
      u = normalized(d);
      w = cross(t, u);
    }
    sheets.push_back({c, std::atan2(dot(d, w), dot(d, u)), mesh.corner_vertex[c] == a});
  }
  const double pi = std::acos(-1.0);
  // The counter-clockwise angle from sheet i to sheet j about t, and the
  // smaller of it and its complement (pi: the two continue each other flat).
  const auto ccw = [&](std::size_t i, std::size_t j) {
    return std::fmod(sheets[j].angle - sheets[i].angle + 4 * pi, 2 * pi);
  };
  const auto gap = [&](std::size_t i, std::size_t j) {
    return std::min(ccw(i, j), 2 * pi - ccw(i, j));
  };
  struct Candidate {
    double score;
    std::size_t i, j;
  };
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < sheets.size(); ++i)
    for (std::size_t j = i + 1; j < sheets.size(); ++j) {
      if (sheets[i].forward == sheets[j].forward) continue;
      // The smaller wedge between them lies behind both when the face it
      // starts from (counter-clockwise) runs the edge backward.
      const bool behind = ccw(i, j) <= pi ? !sheets[i].forward : !sheets[j].forward;
      candidates.push_back({gap(i, j) + (behind ? 0.01 : 0.0), i, j});
    }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& x, const Candidate& y) { return x.score > y.score; });
  std::vector<std::array<Index, 2>> out;
  std::vector<bool> used(sheets.size(), false);
  for (const Candidate& c : candidates) {
    if (used[c.i] || used[c.j]) continue;
    used[c.i] = used[c.j] = true;
    out.push_back({sheets[c.i].corner, sheets[c.j].corner});
  }
  if (!out.empty()) return out;
  double best = -1;
  std::array<Index, 2> pick{};
  for (std::size_t i = 0; i < sheets.size(); ++i)
    for (std::size_t j = i + 1; j < sheets.size(); ++j)
      if (gap(i, j) > best) {
        best = gap(i, j);
        pick = {sheets[i].corner, sheets[j].corner};
      }
  out.push_back(pick);
  return out;
}

// Removes the faces marked in `drop` (vertices stay).
void drop_faces(PolyMesh& mesh, const std::vector<bool>& drop) {
  PolyMesh kept;
  kept.positions = std::move(mesh.positions);
  kept.uvs = std::move(mesh.uvs);
  const bool has_uv = !mesh.corner_uv.empty();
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

// Steps 3 and 4 of repair_mesh: joins the corners across every edge
// (sheet_pairs at a non-manifold one, counted in `cut`) and gives every
// fan of corners at a vertex that is not the first its own copy of the
// vertex (counted in `split`). Returns the edge index of the mesh before
// the split.
EdgeIndex join_and_split(PolyMesh& mesh, std::size_t& cut, std::size_t& split) {
  EdgeIndex ix = detail::build_edge_index(mesh);
  std::vector<std::array<Index, 2>> joins;
  joins.reserve(ix.num_edges());
  for (std::size_t e = 0; e < ix.num_edges(); ++e) {
    if (ix.face_count(e) == 2) {
      joins.push_back({ix.corners(e)[0], ix.corners(e)[1]});
    } else if (ix.face_count(e) > 2) {
      const std::vector<std::array<Index, 2>> pairs = sheet_pairs(mesh, ix, e);
      joins.insert(joins.end(), pairs.begin(), pairs.end());
      ++cut;
    }
  }

  {
    const std::size_t nc = mesh.num_corners();
    DisjointSets fans(nc);
    for (const auto& [c1, c2] : joins) {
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
          ++split;
        }
      }
      mesh.corner_vertex[c] = root_vertex[r];
    }
  }
  return ix;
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
    if (rep.duplicate_faces) drop_faces(mesh, drop);
  }
  if (mesh.num_faces() == 0)
    throw InvalidMeshError("no_faces", "all " + std::to_string(input_faces) +
                                           " faces are degenerate (repeated vertices or zero "
                                           "area); nothing is left to remesh");

  // 3. The corner pairs joined across each edge: an edge's two corners, and
  //    at a non-manifold edge (three or more faces) the sheets paired the way
  //    solids touching there would be (sheet_pairs), the faces left over cut
  //    loose along it.
  // 4. Split non-manifold vertices: corners at one vertex that are not joined
  //    through a joined edge form separate fans; each extra fan gets its own
  //    copy (so a cut face gets its own copies of the edge's vertices
  //    wherever nothing else joins it to the rest there).
  EdgeIndex ix = join_and_split(mesh, rep.cut_edges, rep.split_vertices);
  // Splitting never separates the two corners of a joined edge, so without
  // cuts the edge index stays valid for step 5. A face left over at a cut
  // edge that stays joined to the rest at both of its ends (through other
  // faces around each) still shares the edge: a face bridging two sheets
  // that overlap (beetle.obj has seven). Such faces are dropped, and the
  // joins and splits made again. (A wall inside a solid, joined to nothing
  // but along cut edges, comes loose whole instead.)
  if (rep.cut_edges > 0) {
    ix = detail::build_edge_index(mesh);
    std::vector<bool> drop(mesh.num_faces(), false);
    for (std::size_t e = 0; e < ix.num_edges(); ++e) {
      if (ix.face_count(e) <= 2) continue;
      std::vector<bool> paired(ix.face_count(e), false);
      for (const auto& pair : sheet_pairs(mesh, ix, e))
        for (Index k = 0; k < ix.face_count(e); ++k)
          if (ix.corners(e)[k] == pair[0] || ix.corners(e)[k] == pair[1]) paired[k] = true;
      for (Index k = 0; k < ix.face_count(e); ++k)
        if (!paired[k]) drop[ix.corner_face[ix.corners(e)[k]]] = true;
    }
    rep.bridging_faces = std::size_t(std::count(drop.begin(), drop.end(), true));
    if (rep.bridging_faces > 0) {
      drop_faces(mesh, drop);
      std::size_t cut_again = 0;
      join_and_split(mesh, cut_again, rep.split_vertices);
      ix = detail::build_edge_index(mesh);
    }
    std::size_t bad = 0, example = 0;
    for (std::size_t e = 0; e < ix.num_edges(); ++e)
      if (ix.face_count(e) > 2 && bad++ == 0) example = e;
    if (bad) {
      const auto [a, b] = ix.edge_vertices[example];
      throw TopologyError(
          "non_manifold_edge",
          std::to_string(bad) + " non-manifold edge" + (bad > 1 ? "s" : "") +
              " (shared by 3 or more faces) left after cutting the extra sheets loose; for "
              "example the edge between vertices " +
              std::to_string(a) + " " + fmt_point(mesh.positions[a]) + " and " + std::to_string(b) +
              " " + fmt_point(mesh.positions[b]) + " has " +
              std::to_string(ix.face_count(example)) +
              " faces. Separate or delete the extra sheets and upload again.");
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
