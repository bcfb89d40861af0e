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

// The first exception of a parallel loop's workers, kept to rethrow, and
// the flag that tells the others to stop.
class FirstError {
 public:
  bool stopped() const { return stop_.load(std::memory_order_relaxed); }
  void stop() { stop_.store(true); }
  // work(), unless the loop has stopped; an exception it throws stops it.
  template <class Work>
  void run(Work&& work) {
    if (stopped()) return;
    try {
      work();
    } catch (...) {
      stop();
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
    }
  }
  void rethrow() const {
    if (error_) std::rethrow_exception(error_);
  }

 private:
  std::atomic<bool> stop_{false};
  std::exception_ptr error_;
  std::mutex mutex_;
};

template <class Fn>  // fn(begin, end)
void parallel_chunks(std::size_t n, std::size_t chunk, unsigned threads, Fn&& fn) {
  if (n == 0) return;
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t chunks = (n + chunk - 1) / chunk;
  threads = unsigned(std::min<std::size_t>(threads, chunks));
  std::atomic<std::size_t> next{0};
  FirstError failure;
  auto worker = [&] {
    while (!failure.stopped()) {
      const std::size_t c = next.fetch_add(1);
      if (c >= chunks) return;
      failure.run([&] { fn(c * chunk, std::min(n, (c + 1) * chunk)); });
    }
  };
  {
    std::vector<std::jthread> pool;
    try {
      pool.reserve(threads - 1);
      for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
    } catch (...) {
      failure.stop();
      throw;  // the started threads join on the way out
    }
    worker();
  }
  failure.rethrow();
}

// A barrier for short phases: the threads spin (then yield) instead of
// sleeping, whose wake-up can cost more than a phase's work. break_all()
// lets every wait, present and future, return at once.
class SpinBarrier {
 public:
  explicit SpinBarrier(std::size_t threads) : count_(threads), threads_(threads) {}
  void arrive_and_wait() {
    const std::size_t phase = phase_.load(std::memory_order_acquire);
    if (count_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      count_.store(threads_, std::memory_order_relaxed);
      phase_.fetch_add(1, std::memory_order_release);
      return;
    }
    for (unsigned spins = 0; phase_.load(std::memory_order_acquire) == phase &&
                             !broken_.load(std::memory_order_acquire);
         ++spins)
      if (spins >= 1024) std::this_thread::yield();
  }
  void break_all() { broken_.store(true, std::memory_order_release); }

 private:
  std::atomic<std::size_t> count_, phase_{0};
  std::atomic<bool> broken_{false};
  const std::size_t threads_;
};

// Groups 0, 1, ... of sizes[g] items, one group after another, each split
// among `threads` threads (0 = all cores): fn(g, begin, end). Every item of
// a group is done before any of the next begins. The threads are started
// once for all groups; a group under 2 * min_chunk items runs on the
// calling thread alone (no barrier). The first exception stops the work
// and is rethrown.
template <class Fn>  // fn(group, begin, end)
void parallel_groups(const std::vector<std::size_t>& sizes, std::size_t min_chunk, unsigned threads,
                     Fn&& fn) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  min_chunk = std::max<std::size_t>(min_chunk, 1);
  bool any_wide = false;
  for (std::size_t n : sizes) any_wide = any_wide || n >= 2 * min_chunk;
  if (threads <= 1 || !any_wide) {
    for (std::size_t g = 0; g < sizes.size(); ++g)
      if (sizes[g] > 0) fn(g, std::size_t(0), sizes[g]);
    return;
  }
  std::vector<std::atomic<std::size_t>> next(sizes.size());
  SpinBarrier sync(threads);
  FirstError failure;
  // Every thread passes the same barriers: two around each wide group,
  // none around the others (the calling thread's alone). A wide group goes
  // in four chunks a thread, taken in turn.
  const auto worker = [&](bool caller) {
    for (std::size_t g = 0; g < sizes.size(); ++g) {
      const std::size_t n = sizes[g];
      if (n < 2 * min_chunk) {
        if (caller && n > 0) failure.run([&] { fn(g, std::size_t(0), n); });
        continue;
      }
      const std::size_t pieces = 4 * std::size_t(threads);
      const std::size_t chunk = std::max(min_chunk / 2, (n + pieces - 1) / pieces);
      const std::size_t chunks = (n + chunk - 1) / chunk;
      sync.arrive_and_wait();
      for (;;) {
        const std::size_t c = next[g].fetch_add(1);
        if (c >= chunks || failure.stopped()) break;
        failure.run([&] { fn(g, c * chunk, std::min(n, (c + 1) * chunk)); });
      }
      sync.arrive_and_wait();
    }
  };
  {
    std::vector<std::jthread> pool;
    try {
      pool.reserve(threads - 1);
      for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker, false);
    } catch (...) {
      // The started threads pass their barriers at once, doing nothing,
      // and join on the way out.
      failure.stop();
      sync.break_all();
      throw;
    }
    worker(true);
  }
  failure.rethrow();
}

}  // namespace qmap::detail
