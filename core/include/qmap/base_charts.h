#pragma once
// The base domain as an atlas of unit squares, one per base quad, glued along
// their edges (base_grid.h fixes the frame of each quad). Points near a quad's
// border can be expressed in the frame of any quad that shares an edge or a
// vertex with theirs: the neighbour's square is unfolded next to the quad's
// own, rotated by a multiple of 90 degrees. Around a vertex of valence k the
// k squares do not lie flat when k != 4; each neighbour is unfolded the short
// way round, which is exact for everything that does not enclose the vertex.
//
// The mapping stage composes, checks and relaxes maps in these frames, and
// the resampling stage locates grid points of R^0 in them.

#include <optional>
#include <vector>

#include "qmap/base_grid.h"
#include "qmap/mesh.h"

namespace qmap {

// p -> R^rot p + t, R the rotation by 90 degrees counter-clockwise.
struct ChartTransform {
  int rot = 0;
  Vec2 t{0, 0};
  Vec2 apply(const Vec2& p) const;
  ChartTransform inverse() const;
  ChartTransform then(const ChartTransform& outer) const;  // outer(apply(p))
};

class BaseCharts {
 public:
  explicit BaseCharts(const PolyMesh& base);

  std::size_t num_quads() const { return neighbors_.size(); }

  // Coordinates of p in the frame of quad `a`: (u, v) itself when p lies in
  // a; through the unfolding of p's quad that lands closest to a's square
  // when p's quad touches a; nullopt otherwise.
  std::optional<Vec2> to_chart(Index a, const BasePoint& p) const;

  // The base point at `uv` given in a's frame: a itself when uv is in the
  // unit square, else the unfolded neighbour whose square holds it (or is
  // nearest, clamped onto it).
  BasePoint from_chart(Index a, const Vec2& uv) const;

  // The quads whose closed square holds p: its own, and for a point on an
  // edge or a corner of it, the quads sharing that edge or base vertex.
  std::vector<Index> quads_holding(const BasePoint& p) const;

  // Whether the edge k (corner k to k+1) of quad q is on the boundary.
  bool boundary_edge(Index q, int k) const { return boundary_[4 * q + k]; }

 private:
  struct Neighbor {
    Index quad;
    ChartTransform to_a;  // the neighbour's frame into a's
  };
  std::vector<std::vector<Neighbor>> neighbors_;
  std::vector<Index> corners_;  // 4 base vertices per quad
  std::vector<bool> boundary_;
};

// Squared distance from uv to the closed unit square.
double square_distance2(const Vec2& uv);

}  // namespace qmap
