#include "qmap/backproject.h"

#include <algorithm>
#include <cmath>

namespace qmap {

namespace {

constexpr double kLo = -0.5, kHi = 1.5;  // the chart's frame around its square

double cross2(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

}  // namespace

BaseLocator::BaseLocator(const PolyMesh& base, const BaseCharts& charts, std::vector<Vec3> node_pos,
                         const std::vector<BasePoint>& node_base,
                         const std::vector<std::array<Index, 3>>& tris)
    : node_pos_(std::move(node_pos)), charts_(base.num_faces()) {
  // Quads sharing a vertex with each base quad: a triangle may cover a chart
  // none of its nodes lies in.
  std::vector<std::vector<Index>> vq(base.num_vertices()), near(base.num_faces());
  for (std::size_t f = 0; f < base.num_faces(); ++f)
    for (int k = 0; k < 4; ++k) vq[base.face_vertices(f)[k]].push_back(Index(f));
  for (std::size_t f = 0; f < base.num_faces(); ++f) {
    for (int k = 0; k < 4; ++k)
      for (Index g : vq[base.face_vertices(f)[k]]) near[f].push_back(g);
    std::sort(near[f].begin(), near[f].end());
    near[f].erase(std::unique(near[f].begin(), near[f].end()), near[f].end());
  }
  std::vector<Index> candidates;
  const auto strictly_inside = [](const BasePoint& p) {
    return p.u > 0 && p.u < 1 && p.v > 0 && p.v < 1;
  };
  for (const auto& t : tris) {
    // Nearly every triangle has its three nodes inside one base quad: it
    // covers that square and no other (in a neighbour's chart it lies past
    // the shared edge or, unfolded round a base vertex of valence 5 or
    // more, where that chart's square would overlap its own).
    const BasePoint &b0 = node_base[t[0]], &b1 = node_base[t[1]], &b2 = node_base[t[2]];
    if (b0.quad != kInvalidIndex && b1.quad == b0.quad && b2.quad == b0.quad &&
        strictly_inside(b0) && strictly_inside(b1) && strictly_inside(b2)) {
      const Tri tri{t, {Vec2{b0.u, b0.v}, Vec2{b1.u, b1.v}, Vec2{b2.u, b2.v}}};
      if (cross2(tri.uv[0], tri.uv[1], tri.uv[2]) > 0) charts_[b0.quad].tris.push_back(tri);
      continue;
    }
    candidates.clear();
    for (Index n : t)
      if (node_base[n].quad != kInvalidIndex)
        for (Index g : near[node_base[n].quad]) candidates.push_back(g);
    std::sort(candidates.begin(), candidates.end());
    candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
    for (Index c : candidates) {
      Tri tri{t, {}};
      bool ok = true;
      for (int j = 0; j < 3 && ok; ++j) {
        const auto uv = charts.to_chart(c, node_base[t[j]]);
        ok = uv.has_value();
        if (ok) tri.uv[j] = *uv;
      }
      if (!ok || !(cross2(tri.uv[0], tri.uv[1], tri.uv[2]) > 0)) continue;
      const double umin = std::min({tri.uv[0].u, tri.uv[1].u, tri.uv[2].u});
      const double umax = std::max({tri.uv[0].u, tri.uv[1].u, tri.uv[2].u});
      const double vmin = std::min({tri.uv[0].v, tri.uv[1].v, tri.uv[2].v});
      const double vmax = std::max({tri.uv[0].v, tri.uv[1].v, tri.uv[2].v});
      if (umax < 0 || umin > 1 || vmax < 0 || vmin > 1) continue;  // misses the square
      charts_[c].tris.push_back(tri);
    }
  }
  for (Chart& ch : charts_) {
    const int G = ch.grid = std::max(1, int(std::sqrt(double(ch.tris.size()))));
    auto cell = [G](double x) { return std::clamp(int((x - kLo) / (kHi - kLo) * G), 0, G - 1); };
    std::vector<Index> count(std::size_t(G) * G + 1, 0);
    auto for_cells = [&](const Tri& t, auto&& fn) {
      const int x0 = cell(std::min({t.uv[0].u, t.uv[1].u, t.uv[2].u}));
      const int x1 = cell(std::max({t.uv[0].u, t.uv[1].u, t.uv[2].u}));
      const int y0 = cell(std::min({t.uv[0].v, t.uv[1].v, t.uv[2].v}));
      const int y1 = cell(std::max({t.uv[0].v, t.uv[1].v, t.uv[2].v}));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) fn(std::size_t(y) * G + x);
    };
    for (const Tri& t : ch.tris) for_cells(t, [&](std::size_t c) { ++count[c]; });
    ch.cell_start.assign(std::size_t(G) * G + 1, 0);
    for (std::size_t c = 0; c < std::size_t(G) * G; ++c)
      ch.cell_start[c + 1] = ch.cell_start[c] + count[c];
    ch.cell_items.resize(ch.cell_start.back());
    std::vector<Index> fill(ch.cell_start.begin(), ch.cell_start.end() - 1);
    for (std::size_t i = 0; i < ch.tris.size(); ++i)
      for_cells(ch.tris[i], [&](std::size_t c) { ch.cell_items[fill[c]++] = Index(i); });
  }
}

BaseLocator::Hit BaseLocator::locate(const BasePoint& p) const {
  const Chart& ch = charts_[p.quad];
  Hit hit;
  if (ch.tris.empty()) return hit;
  const Vec2 x{p.u, p.v};
  const int G = ch.grid;
  auto cell = [G](double t) { return std::clamp(int((t - kLo) / (kHi - kLo) * G), 0, G - 1); };
  double best = -HUGE_VAL;
  std::array<double, 3> best_w{1, 0, 0};
  const Tri* best_t = &ch.tris.front();
  auto test = [&](const Tri& t) {
    const double d = cross2(t.uv[0], t.uv[1], t.uv[2]);
    const double l0 = cross2(x, t.uv[1], t.uv[2]) / d, l1 = cross2(t.uv[0], x, t.uv[2]) / d;
    const double l2 = 1 - l0 - l1, m = std::min({l0, l1, l2});
    if (m > best) {
      best = m;
      best_w = {l0, l1, l2};
      best_t = &t;
    }
  };
  const std::size_t c = std::size_t(cell(x.v)) * G + cell(x.u);
  for (Index i = ch.cell_start[c]; i < ch.cell_start[c + 1]; ++i) test(ch.tris[ch.cell_items[i]]);
  if (best < -1e-9)
    for (const Tri& t : ch.tris) test(t);
  hit.inside = best >= -1e-9;
  double w0 = std::max(0.0, best_w[0]), w1 = std::max(0.0, best_w[1]),
         w2 = std::max(0.0, best_w[2]);
  const double sum = w0 + w1 + w2;
  w0 /= sum;
  w1 /= sum;
  w2 /= sum;
  hit.position = node_pos_[best_t->node[0]] * w0 + node_pos_[best_t->node[1]] * w1 +
                 node_pos_[best_t->node[2]] * w2;
  return hit;
}

}  // namespace qmap
