#include <catch2/catch.hpp>
#include <stdexcept>
#include <vector>

#include "../../core/src/ordered_worker.h"

using qmap::detail::OrderedWorker;

namespace {
struct Job {
  int value = -1;
};
}  // namespace

TEST_CASE("OrderedWorker runs every job once, in order, past a full ring", "[worker]") {
  std::vector<int> seen;
  OrderedWorker<Job> worker([&](Job& j) {
    // Slower than the producer, so the ring (256 slots) fills and submit sleeps.
    volatile double x = 0;
    for (int i = 0; i < 2000; ++i) x = x + i;
    seen.push_back(j.value);
  });
  const int n = 5000;
  for (int i = 0; i < n; ++i) {
    Job j;
    j.value = i;
    worker.submit(j);
  }
  worker.drain();
  REQUIRE(seen.size() == std::size_t(n));
  bool in_order = true;
  for (int i = 0; i < n; ++i) in_order = in_order && seen[i] == i;
  CHECK(in_order);
  // drain again with nothing pending returns at once; more jobs still run.
  worker.drain();
  Job j;
  j.value = n;
  worker.submit(j);
  worker.drain();
  CHECK(seen.size() == std::size_t(n + 1));
  CHECK(seen.back() == n);
}

TEST_CASE("OrderedWorker hands a job's exception to the producer and runs no more", "[worker]") {
  int ran = 0;
  OrderedWorker<Job> worker([&](Job& j) {
    if (j.value == 300) throw std::runtime_error("job 300 failed");
    ++ran;
  });
  bool thrown = false;
  try {
    for (int i = 0; i < 2000; ++i) {
      Job j;
      j.value = i;
      worker.submit(j);
    }
    worker.drain();
  } catch (const std::runtime_error& e) {
    thrown = std::string(e.what()) == "job 300 failed";
  }
  CHECK(thrown);
  CHECK(ran == 300);  // the jobs before the failing one, none after
}
