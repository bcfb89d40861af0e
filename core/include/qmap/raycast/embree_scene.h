#pragma once
// Closest-point and ray queries on a triangulated surface, backed by an Embree
// BVH. This header and raycast/embree_scene.cpp are the only places that see
// Embree (heavy dependencies stay behind one header each): the BVH lives behind a pimpl.
//
// Embree stores and traverses in float; every answer here is recomputed in
// double from the double positions the object keeps, so distances are exact
// point-to-triangle distances up to double rounding. Polygons are triangulated
// as a fan from corner 0 (a quad v0 v1 v2 v3 splits along the diagonal v0-v2
// into (v0 v1 v2) and (v0 v2 v3)); fan_triangulate() is the one definition of
// that split, shared with surface sampling.
//
// Queries on a built TriangleBvh are const and thread-safe: any number of
// threads may call closest_point() and intersect() concurrently.

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

// Fan triangulation of a polygon mesh. Triangle t is
// (v[0], v[fan[t] + 1], v[fan[t] + 2]) of face face[t]; faces with fewer than 3
// corners give no triangle. Triangles are listed face by face, in fan order.
struct FanTriangulation {
  std::vector<std::array<Index, 3>> triangles;
  std::vector<Index> face;  // triangle -> polygon face
  std::vector<Index> fan;   // triangle -> which fan triangle of its face (0 .. n-3)
  std::size_t size() const { return triangles.size(); }
};

// Throws InvalidMeshError("bad_index") when a corner names a vertex out of range.
FanTriangulation fan_triangulate(const PolyMesh& mesh);

// Exact closest point of `p` on the triangle (a, b, c), in double. Robust for
// degenerate triangles (zero area, collinear corners, repeated corners): they
// are treated as the union of their edges. `barycentric` are the weights of
// a, b, c (non-negative, summing to 1) of `point`.
struct TrianglePoint {
  Vec3 point;
  std::array<double, 3> barycentric{};
  double sq_distance = 0;
};
TrianglePoint closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

struct ClosestHit {
  Vec3 point;                                                    // on the surface
  double sq_distance = std::numeric_limits<double>::infinity();  // |p - point|^2
  Index face = kInvalidIndex;           // polygon face (raw triangles: the triangle index)
  Index triangle = kInvalidIndex;       // triangle index in the BVH
  std::array<double, 3> barycentric{};  // weights of the triangle's 3 corners
  bool found() const { return triangle != kInvalidIndex; }
  double distance() const { return std::sqrt(sq_distance); }
};

struct RayHit {
  double t = 0;  // hit = origin + t * dir (dir as given, not normalised)
  Vec3 point;    // on the hit triangle (barycentric combination of its corners)
  Index face = kInvalidIndex;
  Index triangle = kInvalidIndex;
  std::array<double, 3> barycentric{};
  Vec3 normal;  // unit geometric normal of the triangle (right-hand rule), or 0
};

class TriangleBvh {
 public:
  // Fan-triangulates the polygons (see above). Throws InvalidMeshError
  // ("bad_index", "invalid_position": non-finite or beyond float range) and
  // qmap::Error("embree_error") when Embree cannot build (out of memory) or its
  // device cannot be created ("embree_device").
  explicit TriangleBvh(const PolyMesh& mesh);
  // Raw triangles: triangle t has face() == t and fan index 0.
  TriangleBvh(std::vector<Vec3> positions, std::vector<std::array<Index, 3>> triangles);
  // Movable, not copyable; a moved-from TriangleBvh may only be destroyed or assigned to.
  ~TriangleBvh();
  TriangleBvh(TriangleBvh&&) noexcept;
  TriangleBvh& operator=(TriangleBvh&&) noexcept;
  TriangleBvh(const TriangleBvh&) = delete;
  TriangleBvh& operator=(const TriangleBvh&) = delete;

  std::size_t num_triangles() const;
  const std::vector<Vec3>& positions() const;
  const std::array<Index, 3>& triangle(std::size_t t) const;
  Index triangle_face(std::size_t t) const;
  Index triangle_fan_index(std::size_t t) const;
  const FanTriangulation& triangulation() const;
  BoundingBox bounds() const;

  // The closest point of the surface to `p` within distance `max_dist`
  // (inclusive); !found() when there is none, when the BVH is empty or `p` is
  // not finite. Ties between triangles at the same distance go to the lowest
  // triangle index, so the answer does not depend on traversal order or on
  // max_dist (as long as a hit lies within it).
  ClosestHit closest_point(const Vec3& p,
                           double max_dist = std::numeric_limits<double>::infinity()) const;

  // The first hit of the ray origin + t * dir for t in [tnear, tfar], both
  // sides of triangles; nullopt for a miss, a zero or non-finite direction.
  // Embree finds the triangle in float (watertight, so a ray through an edge
  // hits one of its triangles; of two hits closer than float precision either
  // may come first); t, the point and the barycentrics are then recomputed in
  // double on that triangle.
  std::optional<RayHit> intersect(const Vec3& origin, const Vec3& dir, double tnear = 0,
                                  double tfar = std::numeric_limits<double>::infinity()) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Sets flush-to-zero and denormals-are-zero for the current thread (faster
// Embree traversal) and restores the previous mode on destruction. A no-op on
// targets without SSE.
class ScopedFlushDenormals {
 public:
  ScopedFlushDenormals();
  ~ScopedFlushDenormals();
  ScopedFlushDenormals(const ScopedFlushDenormals&) = delete;
  ScopedFlushDenormals& operator=(const ScopedFlushDenormals&) = delete;

 private:
  unsigned int saved_ = 0;
};

}  // namespace qmap
