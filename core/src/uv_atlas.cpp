#include "qmap/uv_atlas.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace qmap {

namespace {

// Shelf-packs rectangles of the given sizes (plus padding) into a strip of
// width `width`; returns the height used and writes the lower-left corners.
double shelf_pack(const std::vector<std::array<double, 2>>& size,
                  const std::vector<std::size_t>& order, double pad, double width,
                  std::vector<ChartRect>& out) {
  double x = 0, y = 0, shelf = 0;
  for (std::size_t i : order) {
    const double w = size[i][0] + 2 * pad, h = size[i][1] + 2 * pad;
    if (x > 0 && x + w > width) {
      y += shelf;
      x = 0;
      shelf = 0;
    }
    out[i] = {x + pad, y + pad, size[i][0], size[i][1]};
    x += w;
    shelf = std::max(shelf, h);
  }
  return y + shelf;
}

}  // namespace

std::vector<ChartRect> pack_charts(const std::vector<std::array<double, 2>>& sizes,
                                   const AtlasOptions& options) {
  const std::size_t n = sizes.size();
  std::vector<ChartRect> out(n);
  if (n == 0) return out;
  std::vector<std::array<double, 2>> size(n);
  double longest = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 2; ++k)
      size[i][k] = std::isfinite(sizes[i][k]) ? std::max(sizes[i][k], 0.0) : 0.0;
    longest = std::max({longest, size[i][0], size[i][1]});
  }
  if (longest <= 0) {
    for (auto& s : size) s = {1.0, 1.0};
    longest = 1;
  }
  // Charts far smaller than the largest would get no texels: a chart whose
  // longer side is under 1/8 of the longest is scaled up to it (keeping its
  // proportions), and no side is under 1/64 of the longest.
  for (auto& s : size) {
    const double m = std::max(s[0], s[1]);
    const double grow = m > 0 ? std::max(1.0, longest / 8 / m) : 0.0;
    for (double& x : s) x = std::max(x * grow, longest / 64);
  }
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) {
    return size[a][1] != size[b][1] ? size[a][1] > size[b][1] : size[a][0] > size[b][0];
  });
  double widest = 0, total = 0;
  for (const auto& s : size) {
    widest = std::max(widest, s[0]);
    total += s[0] * s[1];
  }

  // The padding is a fraction of the final atlas side, which depends on the
  // packing: iterate on the strip width and keep the most square result.
  double best_extent = HUGE_VAL;
  std::vector<ChartRect> trial(n), best(n);
  for (double factor = 1.0; factor <= 1.6; factor += 0.05) {
    const double width = std::max(widest, std::sqrt(total) * factor);
    double pad = options.gutter * width;
    double used_w = 0, height = 0;
    for (int it = 0; it < 3; ++it) {
      height = shelf_pack(size, order, pad, width + 2 * pad, trial);
      used_w = 0;
      for (const ChartRect& r : trial) used_w = std::max(used_w, r.u0 + r.width + pad);
      pad = options.gutter * std::max(used_w, height);
    }
    height = shelf_pack(size, order, pad, width + 2 * pad, trial);
    used_w = 0;
    for (const ChartRect& r : trial) used_w = std::max(used_w, r.u0 + r.width + pad);
    const double extent = std::max(used_w, height);
    if (extent < best_extent) {
      best_extent = extent;
      best = trial;
    }
  }
  for (ChartRect& r : best) {
    r.u0 /= best_extent;
    r.v0 /= best_extent;
    r.width /= best_extent;
    r.height /= best_extent;
  }
  return best;
}

std::vector<ChartRect> pack_square_charts(const std::vector<double>& areas,
                                          const AtlasOptions& options) {
  std::vector<std::array<double, 2>> sizes(areas.size());
  for (std::size_t i = 0; i < areas.size(); ++i) {
    const double side = std::sqrt(std::max(areas[i], 0.0));
    sizes[i] = {side, side};
  }
  return pack_charts(sizes, options);
}

TexelAnisotropy texel_anisotropy(const PolyMesh& mesh) {
  std::vector<double> ratio;
  ratio.reserve(mesh.num_faces());
  if (mesh.corner_uv.size() != mesh.num_corners()) return {};
  const Vec3* P = mesh.positions.data();
  auto uv_dist = [&](Index a, Index b) {
    const Vec2 &x = mesh.uvs[mesh.corner_uv[a]], &y = mesh.uvs[mesh.corner_uv[b]];
    return std::hypot(x.u - y.u, x.v - y.v);
  };
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (mesh.face_size(f) != 4) continue;
    const Index* q = mesh.face_vertices(f);
    const Index c = mesh.face_start[f];
    const double su = norm(P[q[1]] - P[q[0]]) + norm(P[q[2]] - P[q[3]]);
    const double sv = norm(P[q[2]] - P[q[1]]) + norm(P[q[3]] - P[q[0]]);
    const double tu = uv_dist(c + 1, c) + uv_dist(c + 2, c + 3);
    const double tv = uv_dist(c + 2, c + 1) + uv_dist(c + 3, c);
    if (!(su > 0 && sv > 0 && tu > 0 && tv > 0)) continue;
    const double a = (tu / tv) / (su / sv);
    ratio.push_back(std::max(a, 1 / a));
  }
  TexelAnisotropy t;
  if (ratio.empty()) return t;
  auto at = [&](double fraction) {
    const std::size_t k =
        std::min(ratio.size() - 1, std::size_t(fraction * double(ratio.size() - 1) + 0.5));
    std::nth_element(ratio.begin(), ratio.begin() + std::ptrdiff_t(k), ratio.end());
    return ratio[k];
  };
  t.median = at(0.5);
  t.p95 = at(0.95);
  return t;
}

UvCheck check_uvs(const PolyMesh& mesh, const std::vector<Index>& face_chart,
                  const std::vector<ChartRect>& charts) {
  UvCheck c;
  // Charts overlapping one another (closed squares sharing interior points).
  std::vector<bool> chart_overlaps(charts.size(), false);
  for (std::size_t i = 0; i < charts.size(); ++i)
    for (std::size_t j = i + 1; j < charts.size(); ++j) {
      const ChartRect &a = charts[i], &b = charts[j];
      if (a.u0 < b.u0 + b.width && b.u0 < a.u0 + a.width && a.v0 < b.v0 + b.height &&
          b.v0 < a.v0 + a.height)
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
      if (a.u < r.u0 - eps || a.u > r.u0 + r.width + eps || a.v < r.v0 - eps ||
          a.v > r.v0 + r.height + eps)
        outside = true;
    }
    area *= 0.5;
    if (area <= 0) ++c.flipped_faces;
    chart_area[face_chart[f]] += std::fabs(area);
    if (outside) ++c.overlapping_faces;
  }
  // Inside one chart, faces that all keep their orientation overlap exactly
  // when their areas add up to more than the chart's rectangle.
  std::vector<bool> chart_overfull(charts.size(), false);
  for (std::size_t i = 0; i < charts.size(); ++i)
    chart_overfull[i] = chart_area[i] > charts[i].width * charts[i].height * (1 + 1e-9) + eps;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f)
    if (chart_overfull[face_chart[f]] && !chart_overlaps[face_chart[f]]) ++c.overlapping_faces;
  return c;
}

}  // namespace qmap
