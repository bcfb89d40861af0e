#pragma once
// The polygon mesh every stage of the core reads and writes: an indexed face
// list (positions + faces as vertex cycles) with optional per-corner texture
// coordinates. Connectivity queries live in free functions (topology.h), not
// here: this type is a plain container, cheap to copy, move and serialize.

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace qmap {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  constexpr Vec3() = default;
  constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  constexpr Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
  Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  Vec3& operator-=(const Vec3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  Vec3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
  constexpr bool operator==(const Vec3& o) const { return x == o.x && y == o.y && z == o.z; }
};

constexpr double dot(const Vec3& a, const Vec3& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double norm(const Vec3& a) {
  return std::sqrt(dot(a, a));
}
constexpr double sqr_norm(const Vec3& a) {
  return dot(a, a);
}
inline Vec3 normalized(const Vec3& a) {
  const double n = norm(a);
  return n > 0 ? a / n : Vec3{};
}
inline bool is_finite(const Vec3& a) {
  return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}

struct Vec2 {
  double u = 0, v = 0;
  constexpr bool operator==(const Vec2& o) const { return u == o.u && v == o.v; }
};

using Index = std::uint32_t;
inline constexpr Index kInvalidIndex = 0xffffffffu;

struct BoundingBox {
  Vec3 min{HUGE_VAL, HUGE_VAL, HUGE_VAL};
  Vec3 max{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  void extend(const Vec3& p);
  bool empty() const { return min.x > max.x; }
  double diagonal() const { return empty() ? 0.0 : norm(max - min); }
  Vec3 center() const { return (min + max) * 0.5; }
};

// Faces are stored flat: face f has corners face_start[f] .. face_start[f+1]-1,
// each corner naming a vertex in `corner_vertex`. Orientation is the order of
// the corners (counter-clockwise seen from outside, by convention).
// Texture coordinates, when present, are per corner: corner c uses
// uvs[corner_uv[c]], so seams are represented exactly as in OBJ.
struct PolyMesh {
  std::vector<Vec3> positions;
  std::vector<Index> face_start{0};
  std::vector<Index> corner_vertex;
  std::vector<Vec2> uvs;
  std::vector<Index> corner_uv;  // empty, or one entry per corner

  std::size_t num_vertices() const { return positions.size(); }
  std::size_t num_faces() const { return face_start.size() - 1; }
  std::size_t num_corners() const { return corner_vertex.size(); }
  bool has_uvs() const { return !corner_uv.empty(); }

  Index face_size(std::size_t f) const { return face_start[f + 1] - face_start[f]; }
  const Index* face_vertices(std::size_t f) const { return corner_vertex.data() + face_start[f]; }

  // Appends a face; `uv` is empty or has one entry per vertex.
  void add_face(const std::vector<Index>& vertices, const std::vector<Index>& uv = {});
  void clear();
  bool is_quad_only() const;
};

BoundingBox bounding_box(const PolyMesh& mesh);

// Vector area of a polygon (Newell's formula): its norm is the area of a planar
// polygon, its direction the normal by the right-hand rule.
Vec3 face_vector_area(const PolyMesh& mesh, std::size_t f);

}  // namespace qmap
