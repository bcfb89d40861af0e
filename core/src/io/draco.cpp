// Draco (.drc): the only file that sees Draco's headers.
//
// Read: triangle meshes with POSITION and, when present, TEX_COORD. Draco
// splits points on attribute seams, so points with the same position value are
// merged into one vertex; the uvs stay per corner. With the geometry metadata
// entry "qmap_quads" = 1 (written by write_draco for quad-only meshes),
// triangles 2k = (a,b,c) and 2k+1 = (a,c,d) are paired back into quads
// (a,b,c,d) if every pair has that shape.
//
// Write: one Draco point per distinct (vertex, uv) pair, sequential encoding
// (keeps the face order the quad pairing relies on), float32 attributes.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "draco/compression/decode.h"
#include "draco/compression/encode.h"
#include "draco/mesh/mesh.h"
#include "draco/metadata/geometry_metadata.h"
#include "io/formats.h"

namespace qmap::io {

namespace {

constexpr const char* kQuadsEntry = "qmap_quads";

[[noreturn]] void corrupt(const std::string& what) {
  fail("corrupt_draco", what);
}

template <class T>
struct BitsHash {
  std::size_t operator()(const T& k) const {
    std::uint64_t h = 0x9E3779B97F4A7C15ull;
    for (auto x : k) h = (h ^ x) * 0x100000001B3ull + (h >> 31);
    return static_cast<std::size_t>(h);
  }
};

std::uint64_t bits(double d) {
  return std::bit_cast<std::uint64_t>(d == 0.0 ? 0.0 : d);
}

std::unique_ptr<draco::Mesh> decode(std::string_view bytes, const ReadOptions& options) {
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) corrupt("not a valid Draco file: " + type.status().error_msg_string());
  if (type.value() == draco::POINT_CLOUD) {
    draco::Decoder decoder;
    auto pc = decoder.DecodePointCloudFromBuffer(&buffer);
    if (!pc.ok()) corrupt("cannot decode the Draco point cloud: " + pc.status().error_msg_string());
    fail("no_faces", "the Draco file is a point cloud: " +
                         std::to_string(pc.value()->num_points()) + " vertices but no faces");
  }
  if (type.value() != draco::TRIANGULAR_MESH)
    corrupt("the Draco file holds neither a triangle mesh nor a point cloud");
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok())
    corrupt("cannot decode the Draco mesh: " + decoded.status().error_msg_string());
  std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
  if (!mesh) corrupt("the Draco decoder returned no mesh");
  if (mesh->num_points() > options.max_elements || mesh->num_faces() > options.max_elements)
    fail("too_large", "the Draco mesh has " + std::to_string(mesh->num_points()) + " points and " +
                          std::to_string(mesh->num_faces()) +
                          " triangles, more than the limit of " +
                          std::to_string(options.max_elements));
  return mesh;
}

}  // namespace

ReadResult read_draco(std::string_view bytes, const ReadOptions& options) {
  std::unique_ptr<draco::Mesh> dm;
  try {
    dm = decode(bytes, options);
  } catch (const Error&) {
    throw;
  } catch (const std::bad_alloc&) {
    corrupt("the Draco decoder ran out of memory (corrupt counts?)");
  } catch (const std::exception& e) {
    corrupt(std::string("the Draco decoder failed: ") + e.what());
  }

  ReadResult result;
  PolyMesh& mesh = result.mesh;
  const draco::PointAttribute* pos = dm->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!pos) corrupt("the Draco mesh has no POSITION attribute");
  if (pos->num_components() < 3)
    corrupt("the Draco POSITION attribute has fewer than 3 components");
  const draco::PointAttribute* tex = dm->GetNamedAttribute(draco::GeometryAttribute::TEX_COORD);
  if (tex && tex->num_components() < 2) tex = nullptr;

  const std::uint32_t np = dm->num_points();
  const std::uint32_t nf = dm->num_faces();
  const auto value_index = [&](const draco::PointAttribute* att, std::uint32_t p) {
    const draco::AttributeValueIndex avi = att->mapped_index(draco::PointIndex(p));
    if (avi.value() >= att->size())
      corrupt("point " + std::to_string(p) + " has no attribute value");
    return avi;
  };

  // Points -> vertices (merged by position) and uvs (shared by value).
  std::vector<Index> point_vertex(np), point_uv;
  std::unordered_map<std::array<std::uint64_t, 3>, Index, BitsHash<std::array<std::uint64_t, 3>>>
      by_position;
  by_position.reserve(np);
  std::unordered_map<std::array<std::uint64_t, 2>, Index, BitsHash<std::array<std::uint64_t, 2>>>
      by_uv;
  if (tex) point_uv.resize(np);
  for (std::uint32_t p = 0; p < np; ++p) {
    double xyz[3] = {0, 0, 0};
    if (!pos->ConvertValue<double>(value_index(pos, p), 3, xyz))
      corrupt("cannot read the position of point " + std::to_string(p));
    const Vec3 v{xyz[0], xyz[1], xyz[2]};
    if (!is_finite(v))
      fail("non_finite", "Draco point " + std::to_string(p) + " has a non-finite position");
    const auto [it, inserted] = by_position.try_emplace({bits(v.x), bits(v.y), bits(v.z)},
                                                        static_cast<Index>(mesh.positions.size()));
    if (inserted) mesh.positions.push_back(v);
    point_vertex[p] = it->second;
    if (tex) {
      double uv[2] = {0, 0};
      if (!tex->ConvertValue<double>(value_index(tex, p), 2, uv))
        corrupt("cannot read the texture coordinate of point " + std::to_string(p));
      if (!std::isfinite(uv[0]) || !std::isfinite(uv[1]))
        fail("non_finite",
             "Draco point " + std::to_string(p) + " has a non-finite texture coordinate");
      const auto [jt, added] =
          by_uv.try_emplace({bits(uv[0]), bits(uv[1])}, static_cast<Index>(mesh.uvs.size()));
      if (added) mesh.uvs.push_back({uv[0], uv[1]});
      point_uv[p] = jt->second;
    }
  }

  // Triangles, as point triples.
  std::vector<std::array<std::uint32_t, 3>> tris(nf);
  for (std::uint32_t f = 0; f < nf; ++f) {
    const draco::Mesh::Face& face = dm->face(draco::FaceIndex(f));
    for (int j = 0; j < 3; ++j) {
      const std::uint32_t p = face[j].value();
      if (p >= np)
        corrupt("triangle " + std::to_string(f) + " references point " + std::to_string(p) +
                " of " + std::to_string(np));
      tris[f][j] = p;
    }
  }

  // Quads back from triangle pairs, if the writer said so and the pairs agree.
  bool quads = false;
  int32_t flag = 0;
  const draco::GeometryMetadata* md = dm->GetMetadata();
  if (options.restore_draco_quads && md && md->GetEntryInt(kQuadsEntry, &flag) && flag == 1) {
    quads = nf % 2 == 0 && nf > 0;
    const auto same = [&](std::uint32_t p, std::uint32_t q) {
      return point_vertex[p] == point_vertex[q] && (!tex || point_uv[p] == point_uv[q]);
    };
    std::uint32_t bad = 0;
    for (std::uint32_t k = 0; quads && k < nf / 2; ++k) {
      const auto& t0 = tris[2 * k];
      const auto& t1 = tris[2 * k + 1];
      if (!same(t0[0], t1[0]) || !same(t0[2], t1[1])) {
        quads = false;
        bad = k;
      }
    }
    if (!quads)
      result.warnings.push_back(
          nf % 2 != 0 || nf == 0
              ? "the Draco file is marked as quads (qmap_quads = 1) but has an odd number of "
                "triangles (" +
                    std::to_string(nf) + "); kept the triangles"
              : "the Draco file is marked as quads (qmap_quads = 1) but triangles " +
                    std::to_string(2 * bad) + " and " + std::to_string(2 * bad + 1) +
                    " do not form a quad (a,b,c)+(a,c,d); kept the triangles");
  }

  const auto corner = [&](std::uint32_t p) {
    mesh.corner_vertex.push_back(point_vertex[p]);
    if (tex) mesh.corner_uv.push_back(point_uv[p]);
  };
  if (quads) {
    mesh.face_start.reserve(nf / 2 + 1);
    mesh.corner_vertex.reserve(2 * static_cast<std::size_t>(nf));
    for (std::uint32_t k = 0; k < nf / 2; ++k) {
      const auto& t0 = tris[2 * k];
      const auto& t1 = tris[2 * k + 1];
      corner(t0[0]);
      corner(t0[1]);
      corner(t0[2]);
      corner(t1[2]);
      mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
    }
  } else {
    mesh.face_start.reserve(static_cast<std::size_t>(nf) + 1);
    mesh.corner_vertex.reserve(3 * static_cast<std::size_t>(nf));
    for (const auto& t : tris) {
      corner(t[0]);
      corner(t[1]);
      corner(t[2]);
      mesh.face_start.push_back(static_cast<Index>(mesh.corner_vertex.size()));
    }
  }
  return result;
}

std::string write_draco(const PolyMesh& mesh, const WriteOptions& options) {
  return write_draco_marked(mesh, options, mesh.is_quad_only());
}

std::string write_draco_marked(const PolyMesh& mesh, const WriteOptions& options, bool mark_quads) {
  const std::size_t nv = mesh.num_vertices();
  const bool uv = mesh.has_uvs();

  // Points: one per distinct (vertex, uv value), ordered by vertex so that a
  // reader merging by position gets the vertices back in order. Vertices no
  // face uses still get a point, so the vertex count survives.
  std::vector<std::uint32_t> corner_point(mesh.num_corners());
  std::vector<std::uint32_t> point_vertex;
  std::vector<Vec2> point_uv;
  if (!uv) {
    point_vertex.resize(nv);
    for (std::size_t v = 0; v < nv; ++v) point_vertex[v] = static_cast<std::uint32_t>(v);
    for (std::size_t c = 0; c < mesh.num_corners(); ++c) corner_point[c] = mesh.corner_vertex[c];
  } else {
    struct Key {
      std::uint32_t vertex;
      std::uint64_t u, v;
      std::int64_t corner;  // -1: a vertex without corners
    };
    std::vector<Key> keys;
    keys.reserve(mesh.num_corners() + 16);
    std::vector<char> used(nv, 0);
    for (std::size_t c = 0; c < mesh.num_corners(); ++c) {
      const Vec2 t = mesh.uvs[mesh.corner_uv[c]];
      used[mesh.corner_vertex[c]] = 1;
      keys.push_back({mesh.corner_vertex[c], bits(t.u), bits(t.v), static_cast<std::int64_t>(c)});
    }
    for (std::size_t v = 0; v < nv; ++v)
      if (!used[v]) keys.push_back({static_cast<std::uint32_t>(v), bits(0.0), bits(0.0), -1});
    std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
      if (a.vertex != b.vertex) return a.vertex < b.vertex;
      if (a.u != b.u) return a.u < b.u;
      if (a.v != b.v) return a.v < b.v;
      return a.corner < b.corner;
    });
    for (std::size_t i = 0; i < keys.size(); ++i) {
      const Key& k = keys[i];
      if (i == 0 || k.vertex != keys[i - 1].vertex || k.u != keys[i - 1].u ||
          k.v != keys[i - 1].v) {
        point_vertex.push_back(k.vertex);
        point_uv.push_back({std::bit_cast<double>(k.u), std::bit_cast<double>(k.v)});
      }
      if (k.corner >= 0)
        corner_point[static_cast<std::size_t>(k.corner)] =
            static_cast<std::uint32_t>(point_vertex.size() - 1);
    }
  }
  const std::size_t np = point_vertex.size();

  draco::Mesh dm;
  dm.set_num_points(static_cast<std::uint32_t>(np));
  {
    auto att = std::make_unique<draco::PointAttribute>();
    att->Init(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32, false, np);
    for (std::size_t p = 0; p < np; ++p) {
      const Vec3& x = mesh.positions[point_vertex[p]];
      const float xyz[3] = {static_cast<float>(x.x), static_cast<float>(x.y),
                            static_cast<float>(x.z)};
      att->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(p)), xyz);
    }
    dm.AddAttribute(std::move(att));
  }
  if (uv) {
    auto att = std::make_unique<draco::PointAttribute>();
    att->Init(draco::GeometryAttribute::TEX_COORD, 2, draco::DT_FLOAT32, false, np);
    for (std::size_t p = 0; p < np; ++p) {
      const float t[2] = {static_cast<float>(point_uv[p].u), static_cast<float>(point_uv[p].v)};
      att->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(p)), t);
    }
    dm.AddAttribute(std::move(att));
  }

  // Triangles: quad k -> 2k = (a,b,c), 2k+1 = (a,c,d); other polygons fanned.
  // The fan starts at the first corner whose diagonals are not edges of the
  // mesh already (or diagonals of an earlier face): a diagonal that is also
  // an edge would give an edge with four triangles, which readers that keep
  // the triangles reject as non-manifold. For quads that rotates the quad's
  // first corner only (the same quad when read back).
  const auto point = [&](Index c) { return draco::PointIndex(corner_point[c]); };
  const auto key = [&](Index c0, Index c1) {
    const Index a = mesh.corner_vertex[c0], b = mesh.corner_vertex[c1];
    return (std::uint64_t(std::min(a, b)) << 32) | std::max(a, b);
  };
  std::unordered_set<std::uint64_t> used;
  used.reserve(2 * mesh.num_corners());
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index s = mesh.face_start[f], n = mesh.face_size(f);
    for (Index k = 0; k < n; ++k) used.insert(key(s + k, s + (k + 1) % n));
  }
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index s = mesh.face_start[f], n = mesh.face_size(f);
    Index start = 0;
    for (Index r = 0; r < n && n > 3; ++r) {
      bool fresh = true;
      for (Index k = 2; k + 1 < n && fresh; ++k) fresh = !used.count(key(s + r, s + (r + k) % n));
      if (fresh) {
        start = r;
        break;
      }
    }
    for (Index k = 2; k + 1 < n; ++k) used.insert(key(s + start, s + (start + k) % n));
    const auto c = [&](Index k) { return point(s + (start + k) % n); };
    for (Index k = 1; k + 1 < n; ++k) dm.AddFace({c(0), c(k), c(k + 1)});
  }
  if (mark_quads) {
    auto md = std::make_unique<draco::GeometryMetadata>();
    md->AddEntryInt(kQuadsEntry, 1);
    dm.AddMetadata(std::move(md));
  }

  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  if (options.draco_position_bits > 0)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION,
                                     options.draco_position_bits);
  if (uv && options.draco_uv_bits > 0)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, options.draco_uv_bits);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  if (!status.ok())
    throw Error("draco_encode_failed", "the Draco encoder failed: " + status.error_msg_string());
  return std::string(buffer.data(), buffer.size());
}

}  // namespace qmap::io
