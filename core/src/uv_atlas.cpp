#include "qmap/uv_atlas.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace qmap {

namespace {

// Shelf-packs squares of the given sides (plus padding) into a strip of
// width `width`; returns the height used and writes the lower-left corners.
double shelf_pack(const std::vector<double>& side, const std::vector<std::size_t>& order,
                  double pad, double width, std::vector<ChartRect>& out) {
  double x = 0, y = 0, shelf = 0;
  for (std::size_t i : order) {
    const double s = side[i] + 2 * pad;
    if (x > 0 && x + s > width) {
      y += shelf;
      x = 0;
      shelf = 0;
    }
    out[i] = {x + pad, y + pad, side[i]};
    x += s;
    shelf = std::max(shelf, s);
  }
  return y + shelf;
}

}  // namespace

std::vector<ChartRect> pack_square_charts(const std::vector<double>& areas,
                                          const AtlasOptions& options) {
  const std::size_t n = areas.size();
  std::vector<ChartRect> out(n);
  if (n == 0) return out;
  std::vector<double> side(n);
  double max_side = 0;
  for (std::size_t i = 0; i < n; ++i) {
    side[i] = std::sqrt(std::max(areas[i], 0.0));
    max_side = std::max(max_side, side[i]);
  }
  if (max_side <= 0) {
    std::fill(side.begin(), side.end(), 1.0);
    max_side = 1;
  }
  // Charts far smaller than the largest would get no texels: give every chart
  // at least 1/8 of the largest side.
  for (double& s : side) s = std::max(s, max_side / 8);
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return side[a] > side[b]; });

  // The padding is a fraction of the final atlas side, which depends on the
  // packing: iterate on the strip width and keep the most square result.
  double total = 0;
  for (double s : side) total += s * s;
  double best_extent = HUGE_VAL;
  std::vector<ChartRect> trial(n), best(n);
  double best_pad = 0;
  for (double factor = 1.0; factor <= 1.6; factor += 0.05) {
    const double width = std::max(max_side, std::sqrt(total) * factor);
    double pad = options.gutter * width;
    double used_w = 0, height = 0;
    for (int it = 0; it < 3; ++it) {
      height = shelf_pack(side, order, pad, width + 2 * pad, trial);
      used_w = 0;
      for (const ChartRect& r : trial) used_w = std::max(used_w, r.u0 + r.size + pad);
      pad = options.gutter * std::max(used_w, height);
    }
    height = shelf_pack(side, order, pad, width + 2 * pad, trial);
    used_w = 0;
    for (const ChartRect& r : trial) used_w = std::max(used_w, r.u0 + r.size + pad);
    const double extent = std::max(used_w, height);
    if (extent < best_extent) {
      best_extent = extent;
      best = trial;
      best_pad = pad;
    }
  }
  (void)best_pad;
  for (ChartRect& r : best) {
    r.u0 /= best_extent;
    r.v0 /= best_extent;
    r.size /= best_extent;
  }
  return best;
}

UvCheck check_uvs(const PolyMesh& mesh, const std::vector<Index>& face_chart,
                  const std::vector<ChartRect>& charts) {
  UvCheck c;
  // Charts overlapping one another (closed squares sharing interior points).
  std::vector<bool> chart_overlaps(charts.size(), false);
  for (std::size_t i = 0; i < charts.size(); ++i)
    for (std::size_t j = i + 1; j < charts.size(); ++j) {
      const ChartRect &a = charts[i], &b = charts[j];
      if (a.u0 < b.u0 + b.size && b.u0 < a.u0 + a.size && a.v0 < b.v0 + b.size &&
          b.v0 < a.v0 + a.size)
        chart_overlaps[i] = chart_overlaps[j] = true;
    }
  std::vector<double> chart_area(charts.size(), 0.0);
  const double eps = 1e-12;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index n = mesh.face_size(f), s = mesh.face_start[f];
    const ChartRect& r = charts[face_chart[f]];
    double area = 0;
    bool outside = chart_overlaps[face_chart[f]];
    for (Index k = 0; k < n; ++k) {
      const Vec2 a = mesh.uvs[mesh.corner_uv[s + k]];
      const Vec2 b = mesh.uvs[mesh.corner_uv[s + (k + 1) % n]];
      area += a.u * b.v - a.v * b.u;
      if (a.u < r.u0 - eps || a.u > r.u0 + r.size + eps || a.v < r.v0 - eps ||
          a.v > r.v0 + r.size + eps)
        outside = true;
    }
    area *= 0.5;
    if (area <= 0) ++c.flipped_faces;
    chart_area[face_chart[f]] += std::fabs(area);
    if (outside) ++c.overlapping_faces;
  }
  // Inside one chart, faces that all keep their orientation overlap exactly
  // when their areas add up to more than the chart's square.
  std::vector<bool> chart_overfull(charts.size(), false);
  for (std::size_t i = 0; i < charts.size(); ++i)
    chart_overfull[i] = chart_area[i] > charts[i].size * charts[i].size * (1 + 1e-9) + eps;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f)
    if (chart_overfull[face_chart[f]] && !chart_overlaps[face_chart[f]]) ++c.overlapping_faces;
  return c;
}

}  // namespace qmap
