#include <atomic>
#include <catch2/catch.hpp>
#include <stdexcept>
#include <vector>

#include "../../core/src/parallel.h"

using qmap::detail::parallel_groups;

TEST_CASE("parallel_groups does every item once, each group after the one before", "[parallel]") {
  // Wide groups (split among the threads) between narrow ones (the calling
  // thread's alone), and an empty one.
  const std::vector<std::size_t> sizes = {3, 1000, 0, 700, 1, 5000, 2};
  std::vector<std::vector<std::atomic<int>>> done;
  for (std::size_t n : sizes) done.emplace_back(n);
  std::atomic<bool> out_of_order{false};
  for (unsigned threads : {1u, 2u, 4u}) {
    for (auto& g : done)
      for (auto& d : g) d = 0;
    out_of_order = false;
    parallel_groups(sizes, 64, threads, [&](std::size_t g, std::size_t b, std::size_t e) {
      // Every item of the groups before is done already.
      for (std::size_t h = 0; h < g; ++h)
        for (const auto& d : done[h])
          if (d.load() != 1) out_of_order = true;
      for (std::size_t i = b; i < e; ++i) done[g][i].fetch_add(1);
    });
    CHECK_FALSE(out_of_order.load());
    for (const auto& g : done)
      for (const auto& d : g) CHECK(d.load() == 1);
  }
}

TEST_CASE("parallel_groups stops at an exception and rethrows it", "[parallel]") {
  const std::vector<std::size_t> sizes = {500, 500, 500};
  std::atomic<std::size_t> after{0};
  CHECK_THROWS_AS(parallel_groups(sizes, 16, 2,
                                  [&](std::size_t g, std::size_t b, std::size_t) {
                                    if (g == 1 && b == 0) throw std::runtime_error("stop");
                                    if (g == 2) ++after;
                                  }),
                  std::runtime_error);
  CHECK(after.load() == 0);  // nothing of the group after it ran
}
