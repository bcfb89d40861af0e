#pragma once
// Timing of surface_distance() for the benchmark program: the whole call
// (two BVH builds, sampling both surfaces, the point queries), default
// options (automatic sample counts, all cores).

#include <algorithm>
#include <chrono>
#include <vector>

#include "qmap/mesh.h"
#include "qmap/surface_distance.h"

// Median wall-clock seconds of `repeats` (at least 1) runs of
// surface_distance(a, b) with default options.
inline double bench_distance(const qmap::PolyMesh& a, const qmap::PolyMesh& b, int repeats) {
  std::vector<double> seconds;
  const int n = std::max(1, repeats);
  volatile double sink = 0;  // keeps the result observable
  for (int i = 0; i < n; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const qmap::SurfaceDistance d = qmap::surface_distance(a, b);
    const auto t1 = std::chrono::steady_clock::now();
    sink = sink + d.hausdorff;
    seconds.push_back(std::chrono::duration<double>(t1 - t0).count());
  }
  std::sort(seconds.begin(), seconds.end());
  const std::size_t m = seconds.size();
  return m % 2 ? seconds[m / 2] : 0.5 * (seconds[m / 2 - 1] + seconds[m / 2]);
}
