#pragma once
// Nearest point of a fixed point set, exactly, by a uniform grid: the cells
// around the query are searched in growing cubic shells until the nearest
// point found is closer than anything outside the searched cube can be.
// For many queries against points spread over a surface at about the cell
// size (the Lloyd step's samples against the grid vertices), a few cells
// per query instead of a BVH descent.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "qmap/mesh.h"

namespace qmap::detail {

class PointGrid {
 public:
  // `cell`: the cell side (> 0), raised when the box would need more than
  // `max_cells` cells. `box` must hold every point and every later query.
  PointGrid(const std::vector<Vec3>& points, const BoundingBox& box, double cell,
            std::size_t max_cells = std::size_t(1) << 23)
      : points_(points), lo_(box.min) {
    const Vec3 extent = box.max - box.min;
    const auto cells_for = [&](double h) {
      return double(cells_along(extent.x, h)) * double(cells_along(extent.y, h)) *
             double(cells_along(extent.z, h));
    };
    cell_ = cell > 0 ? cell : 1.0;
    while (cells_for(cell_) > double(max_cells)) cell_ *= 1.25;
    n_[0] = cells_along(extent.x, cell_);
    n_[1] = cells_along(extent.y, cell_);
    n_[2] = cells_along(extent.z, cell_);
    start_.assign(std::size_t(n_[0]) * n_[1] * n_[2] + 1, 0);
    std::vector<std::uint32_t> key(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      key[i] = std::uint32_t(cell_of(points[i]));
      ++start_[key[i] + 1];
    }
    for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    items_.resize(points.size());
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i) items_[fill[key[i]]++] = Index(i);
  }

  // The index of the point nearest `p` (the lowest index among equally near
  // ones); kInvalidIndex for an empty set.
  Index nearest(const Vec3& p) const {
    if (points_.empty()) return kInvalidIndex;
    int c[3];
    coords(p, c);
    Index best = kInvalidIndex;
    double best_d2 = HUGE_VAL;
    const int reach = std::max({n_[0], n_[1], n_[2]});
    const auto visit = [&](int x, int y, int z) {
      const std::size_t cell = index(x, y, z);
      for (std::uint32_t k = start_[cell]; k < start_[cell + 1]; ++k) {
        const Index i = items_[k];
        const double d2 = sqr_norm(points_[i] - p);
        if (d2 < best_d2 || (d2 == best_d2 && i < best)) {
          best_d2 = d2;
          best = i;
        }
      }
    };
    for (int r = 0; r <= reach; ++r) {
      // The shell of cells at Chebyshev distance r from p's cell.
      for (int z = std::max(0, c[2] - r); z <= std::min(n_[2] - 1, c[2] + r); ++z)
        for (int y = std::max(0, c[1] - r); y <= std::min(n_[1] - 1, c[1] + r); ++y) {
          if (z == c[2] - r || z == c[2] + r || y == c[1] - r || y == c[1] + r) {
            for (int x = std::max(0, c[0] - r); x <= std::min(n_[0] - 1, c[0] + r); ++x)
              visit(x, y, z);
          } else {
            if (c[0] - r >= 0) visit(c[0] - r, y, z);
            if (c[0] + r <= n_[0] - 1) visit(c[0] + r, y, z);
          }
        }
      // Every point outside the searched cube is at least r cells away.
      const double bound = double(r) * cell_;
      if (best != kInvalidIndex && best_d2 <= bound * bound) break;
    }
    return best;
  }

 private:
  static int cells_along(double extent, double h) {
    return std::max(1, int(std::floor(std::max(0.0, extent) / h)) + 1);
  }
  void coords(const Vec3& p, int c[3]) const {
    const double d[3] = {p.x - lo_.x, p.y - lo_.y, p.z - lo_.z};
    for (int k = 0; k < 3; ++k) c[k] = std::clamp(int(std::floor(d[k] / cell_)), 0, n_[k] - 1);
  }
  std::size_t cell_of(const Vec3& p) const {
    int c[3];
    coords(p, c);
    return index(c[0], c[1], c[2]);
  }
  std::size_t index(int x, int y, int z) const {
    return (std::size_t(z) * std::size_t(n_[1]) + std::size_t(y)) * std::size_t(n_[0]) +
           std::size_t(x);
  }

  const std::vector<Vec3>& points_;
  Vec3 lo_;
  double cell_ = 1;
  int n_[3] = {1, 1, 1};
  std::vector<std::uint32_t> start_;
  std::vector<Index> items_;
};

}  // namespace qmap::detail
