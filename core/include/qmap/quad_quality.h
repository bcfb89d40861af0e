#pragma once
// Element quality of a quad mesh, as Table 1 of the paper reports it and as
// the README defines it (section "Metrics"): scaled Jacobians, corner angles, valences and
// extraordinary vertices.

#include <array>
#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

// Knupp's scaled Jacobian of the quad p0 p1 p2 p3: the minimum over the four
// corners of ((L_{i-1} x L_i) . n) / (|L_{i-1}| |L_i|), L_i = p_{i+1} - p_i,
// n the unit normal of X1 x X2 with X1 = (p1-p0)+(p2-p3), X2 = (p2-p1)+(p3-p0).
// 1 for a rectangle, 0 with three collinear corners, negative when a corner
// is reflex or the quad is folded. A quad with a zero-length edge or no
// defined normal scores 0.
double quad_scaled_jacobian(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3);

struct ExtraordinaryCount {
  std::size_t interior = 0;  // interior vertices with valence != 4
  std::size_t boundary = 0;  // boundary vertices with valence != 3, corners excluded
  std::size_t corners = 0;   // boundary vertices with valence 2
  std::size_t total() const { return interior + boundary; }
};

struct Statistics {
  double median = 0, mean = 0, stddev = 0, min = 0, max = 0;
  std::size_t count = 0;
};
// Median (mean of the middle two for an even count), mean, population stddev.
Statistics statistics(std::vector<double> values);

struct MeshQuality {
  std::size_t vertices = 0;
  std::size_t faces = 0;
  bool quad_only = false;
  ExtraordinaryCount extraordinary;
  std::size_t max_valence = 0;
  Statistics scaled_jacobian;  // over quads only
  std::size_t inverted = 0;    // quads with scaled Jacobian <= 0
  Statistics angle_deg;        // every corner angle of every face, degrees
  // Every side of every face (an edge between two faces twice), lengths.
  Statistics edge_length;
  // Faces with a side shorter than kCrushedEdgeFraction of the median
  // side: crushed into a groove or a sliver, whatever their shape says
  // (the scaled Jacobian sees directions only).
  std::size_t crushed_faces = 0;
};

inline constexpr double kCrushedEdgeFraction = 0.02;

MeshQuality mesh_quality(const PolyMesh& mesh);

}  // namespace qmap
