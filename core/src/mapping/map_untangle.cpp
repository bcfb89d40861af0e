#include "qmap/map_untangle.h"

#include <algorithm>
#include <optional>

#include "../incidence.h"
#include "qmap/progress.h"

namespace qmap {

namespace {

double signed_area2(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

// Signed area of triangle t in the chart of quad `a`, node `moved` at `at`
// (a's frame); nullopt when a node is not in a chart next to a.
std::optional<double> area_in(const BaseCharts& charts, const std::array<Index, 3>& t,
                              const std::vector<BasePoint>& nb, Index a, Index moved,
                              const Vec2& at) {
  Vec2 p[3];
  for (int k = 0; k < 3; ++k) {
    if (t[k] == moved) {
      p[k] = at;
      continue;
    }
    const std::optional<Vec2> c = charts.to_chart(a, nb[t[k]]);
    if (!c) return std::nullopt;
    p[k] = *c;
  }
  return signed_area2(p[0], p[1], p[2]);
}

}  // namespace

MapFlips count_map_flips(const BaseCharts& charts, const std::vector<std::array<Index, 3>>& tris,
                         const std::vector<BasePoint>& node_base) {
  MapFlips f;
  for (const auto& t : tris) {
    // In the frame of the quad whose square holds all three images when
    // there is one (exact there: an image on a shared edge or corner is
    // placed by the base vertices, base_charts.h), else of the first node's.
    Index a = node_base[t[0]].quad;
    bool placed = false;
    for (int j = 0; j < 3 && !placed && a != kInvalidIndex; ++j) {
      if (node_base[t[j]].quad == kInvalidIndex) continue;
      for (Index q : charts.quads_holding(node_base[t[j]])) {
        bool inside = true;
        for (int k = 0; k < 3 && inside; ++k) {
          const std::optional<Vec2> c = charts.to_chart(q, node_base[t[k]]);
          inside = c && square_distance2(*c) == 0;
        }
        if (inside) {
          a = q;
          placed = true;
          break;
        }
      }
    }
    if (a == kInvalidIndex) {
      ++f.unchecked;
      continue;
    }
    const std::optional<double> s = area_in(charts, t, node_base, a, kInvalidIndex, Vec2{0, 0});
    if (!s)
      ++f.unchecked;
    else
      f.flipped += *s < 0;
  }
  return f;
}

MapUntangleStats untangle_map(const BaseCharts& charts,
                              const std::vector<std::array<Index, 3>>& tris,
                              std::vector<BasePoint>& node_base, const std::vector<char>& fixed,
                              int max_sweeps, const std::atomic<bool>* cancel) {
  MapUntangleStats st;
  st.before = count_map_flips(charts, tris, node_base);
  st.after = st.before;
  if (st.before.flipped == 0) return st;
  const std::size_t n = node_base.size();
  // Node -> triangles (CSR) and node -> neighbours.
  const detail::Incidence incidence =
      detail::build_incidence(n, tris.size(), [&](std::size_t t, auto&& visit) {
        for (Index v : tris[t]) visit(v);
      });
  const std::vector<Index>& start = incidence.start;
  const std::vector<Index>& items = incidence.items;
  auto fan_state = [&](Index v, Index a, const Vec2& at, double& worst) -> std::optional<int> {
    int flipped = 0;
    worst = 1e300;
    for (Index k = start[v]; k < start[v + 1]; ++k) {
      const std::optional<double> s = area_in(charts, tris[items[k]], node_base, a, v, at);
      if (!s) return std::nullopt;
      flipped += *s < 0;
      worst = std::min(worst, *s);
    }
    return flipped;
  };

  // Folded flags per triangle, kept up to date as nodes move (a full
  // recount per sweep costs more than the sweep).
  std::vector<char> folded(tris.size(), 0);
  std::size_t folded_count = 0;
  // Every triangle that got folded (some may have unfolded since): the
  // sweeps start from these instead of scanning all triangles.
  std::vector<Index> folded_list;
  auto refresh = [&](std::size_t t) {
    const Index a = node_base[tris[t][0]].quad;
    bool f = false;
    if (a != kInvalidIndex) {
      const std::optional<double> s =
          area_in(charts, tris[t], node_base, a, kInvalidIndex, Vec2{0, 0});
      f = s && *s < 0;
    }
    folded_count += std::size_t(f) - std::size_t(folded[t]);
    if (f && !folded[t]) folded_list.push_back(Index(t));
    folded[t] = f;
  };
  for (std::size_t t = 0; t < tris.size(); ++t) refresh(t);

  std::size_t best_flipped = folded_count;
  int stalled = 0;
  // Nodes taken this sweep: in_near marks them (cleared after), `near`
  // lists each once.
  std::vector<char> in_near(n, 0);
  std::vector<Index> near;
  auto take = [&](Index v) {
    if (in_near[v]) return;
    in_near[v] = 1;
    near.push_back(v);
  };
  for (int sweep = 0; sweep < max_sweeps && folded_count > 0; ++sweep) {
    check_cancel(cancel);
    // Nodes of folded triangles, and after sweeps without progress their
    // surroundings too (a fold may need its neighbourhood to give way),
    // visited in increasing order.
    for (Index v : near) in_near[v] = 0;
    near.clear();
    // (A triangle unfolded since it was listed drops out; one folded again
    // is listed twice.)
    std::sort(folded_list.begin(), folded_list.end());
    folded_list.erase(std::unique(folded_list.begin(), folded_list.end()), folded_list.end());
    folded_list.erase(
        std::remove_if(folded_list.begin(), folded_list.end(), [&](Index t) { return !folded[t]; }),
        folded_list.end());
    for (Index t : folded_list)
      for (Index v : tris[t]) take(v);
    // Each ring: the neighbours of the last ring's nodes.
    std::size_t ring_start = 0;
    for (int ring = 0; ring < stalled / 2; ++ring) {
      const std::size_t ring_end = near.size();
      for (std::size_t i = ring_start; i < ring_end; ++i)
        for (Index k = start[near[i]]; k < start[near[i] + 1]; ++k)
          for (Index w : tris[items[k]]) take(w);
      ring_start = ring_end;
    }
    std::sort(near.begin(), near.end());
    for (const Index v : near) {
      if (!fixed.empty() && fixed[v]) continue;
      const Index a = node_base[v].quad;
      if (a == kInvalidIndex) continue;
      // The mean of the neighbours in v's chart.
      Vec2 target{0, 0};
      std::size_t count = 0;
      bool ok = true;
      for (Index k = start[v]; k < start[v + 1] && ok; ++k)
        for (Index w : tris[items[k]]) {
          if (w == v) continue;
          const std::optional<Vec2> c = charts.to_chart(a, node_base[w]);
          if (!c) {
            ok = false;
            break;
          }
          target.u += c->u;
          target.v += c->v;
          ++count;
        }
      if (!ok || count == 0) continue;
      target = {target.u / double(count), target.v / double(count)};
      const Vec2 here{node_base[v].u, node_base[v].v};
      double worst_before = 0;
      const std::optional<int> before = fan_state(v, a, here, worst_before);
      if (!before) continue;
      for (double step : {1.0, 0.5, 0.25}) {
        const Vec2 at{here.u + step * (target.u - here.u), here.v + step * (target.v - here.v)};
        double worst_after = 0;
        const std::optional<int> after = fan_state(v, a, at, worst_after);
        if (!after) continue;
        if (*after < *before || (*after == *before && worst_after > worst_before)) {
          node_base[v] = charts.from_chart(a, at);
          ++st.moves;
          for (Index k = start[v]; k < start[v + 1]; ++k) refresh(items[k]);
          break;
        }
      }
    }
    st.sweeps = sweep + 1;
    if (folded_count < best_flipped) {
      best_flipped = folded_count;
      stalled = 0;
    } else if (++stalled >= 16) {
      break;
    }
  }
  st.after = count_map_flips(charts, tris, node_base);
  return st;
}

}  // namespace qmap
