#pragma once
// Internal: a blocking parallel loop over [0, n) in chunks, on `threads`
// threads (0 = all cores), the calling thread included. The first exception
// thrown by a chunk stops the others and is rethrown.

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace qmap::detail {

template <class Fn>  // fn(begin, end)
void parallel_chunks(std::size_t n, std::size_t chunk, unsigned threads, Fn&& fn) {
  if (n == 0) return;
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t chunks = (n + chunk - 1) / chunk;
  threads = unsigned(std::min<std::size_t>(threads, chunks));
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto worker = [&] {
    try {
      for (;;) {
        if (stop.load(std::memory_order_relaxed)) return;
        const std::size_t c = next.fetch_add(1);
        if (c >= chunks) return;
        fn(c * chunk, std::min(n, (c + 1) * chunk));
      }
    } catch (...) {
      stop.store(true);
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  };
  {
    std::vector<std::jthread> pool;
    try {
      pool.reserve(threads - 1);
      for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
    } catch (...) {
      stop.store(true);
      throw;  // the started threads join on the way out
    }
    worker();
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace qmap::detail
