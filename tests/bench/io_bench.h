#pragma once
// Read-speed benchmark for the mesh readers: header-only, for the benchmark
// program and the tests.

#include <algorithm>
#include <chrono>
#include <string>
#include <vector>

#include "qmap/io/read_mesh.h"

// Reads `path` with qmap::read_mesh_file `repeats` times (at least once) and
// returns the median wall-clock seconds of one read (file read + parse).
// Throws what read_mesh_file throws.
inline double bench_read(const std::string& path, int repeats) {
  if (repeats < 1) repeats = 1;
  std::vector<double> times;
  times.reserve(static_cast<std::size_t>(repeats));
  for (int i = 0; i < repeats; ++i) {
    const auto start = std::chrono::steady_clock::now();
    const qmap::ReadResult r = qmap::read_mesh_file(path);
    (void)r;
    const auto stop = std::chrono::steady_clock::now();
    times.push_back(std::chrono::duration<double>(stop - start).count());
  }
  std::sort(times.begin(), times.end());
  const std::size_t n = times.size();
  const double median = n % 2 ? times[n / 2] : 0.5 * (times[n / 2 - 1] + times[n / 2]);
  return median;
}
