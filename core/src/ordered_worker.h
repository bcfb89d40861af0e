#pragma once
// Internal: OrderedWorker (the simplifier's point tracking runs on one).

#include <array>
#include <atomic>
#include <cstdint>
#include <exception>
#include <functional>
#include <thread>
#include <utility>

namespace qmap::detail {

// A second thread that runs jobs of type Job in the order they are submitted
// (a single-producer, single-consumer ring of reused slots). The producer
// waits only when the ring is full or when it needs every job done (drain).
// A job that throws stops the rest from running; the exception is rethrown
// to the producer at its next submit or drain.
template <class Job>
class OrderedWorker {
 public:
  explicit OrderedWorker(std::function<void(Job&)> run) : run_(std::move(run)) {
    thread_ = std::thread([this] { loop(); });
  }
  OrderedWorker(const OrderedWorker&) = delete;
  OrderedWorker& operator=(const OrderedWorker&) = delete;
  ~OrderedWorker() {
    stop_.store(true);
    wake();
    thread_.join();
  }

  // Takes the job's contents (and gives back a used slot's, for reuse).
  void submit(Job& job) {
    const std::uint64_t h = head_.load(std::memory_order_relaxed);
    // Full: sleep until the worker has emptied half the ring (spinning here
    // would take the core, or its hyperthread, from the worker).
    if (h - tail_.load(std::memory_order_acquire) >= kSlots) wait_until_outstanding(h, kSlots / 2);
    rethrow_if_failed();
    std::swap(slots_[h % kSlots], job);
    head_.store(h + 1);
    if (sleeping_.load()) wake();
  }

  // Returns once every submitted job has run.
  void drain() {
    wait_until_outstanding(head_.load(std::memory_order_relaxed), 0);
    rethrow_if_failed();
  }

 private:
  static constexpr std::uint64_t kSlots = 256;

  // Blocks until at most `left` of the jobs up to `h` are still to run (or
  // the worker failed: it runs no more jobs then, but still counts them).
  void wait_until_outstanding(std::uint64_t h, std::uint64_t left) {
    for (;;) {
      producer_waiting_.store(true);
      const std::uint64_t t = tail_.load();
      if (h - t <= left) break;
      tail_.wait(t);
    }
    producer_waiting_.store(false);
  }

  void rethrow_if_failed() {
    if (failed_.load(std::memory_order_acquire)) std::rethrow_exception(error_);
  }
  void wake() {
    wake_.fetch_add(1);
    wake_.notify_one();
  }
  void loop() {
    std::uint64_t t = 0;
    for (;;) {
      std::uint64_t h = head_.load(std::memory_order_acquire);
      for (int spin = 0; h == t && spin < 4000 && !stop_.load(std::memory_order_relaxed); ++spin)
        h = head_.load(std::memory_order_acquire);
      if (h == t) {
        if (stop_.load()) return;
        // Sleep until the producer publishes (it wakes a sleeper) or stops.
        const std::uint32_t w = wake_.load();
        sleeping_.store(true);
        if (head_.load() == t && !stop_.load()) wake_.wait(w);
        sleeping_.store(false);
        continue;
      }
      for (; t < h; ++t) {
        if (!failed_.load(std::memory_order_relaxed)) {
          try {
            run_(slots_[t % kSlots]);
          } catch (...) {
            error_ = std::current_exception();
            failed_.store(true, std::memory_order_release);
          }
        }
        tail_.store(t + 1);
        // A waiting producer is woken every 32 jobs and at the last one it
        // has published (what drain waits for).
        if (((t + 1) % 32 == 0 || t + 1 == h) && producer_waiting_.load()) tail_.notify_one();
      }
    }
  }

  std::function<void(Job&)> run_;
  std::array<Job, kSlots> slots_;
  std::atomic<std::uint64_t> head_{0}, tail_{0};
  std::atomic<std::uint32_t> wake_{0};
  std::atomic<bool> sleeping_{false}, stop_{false}, failed_{false}, producer_waiting_{false};
  std::exception_ptr error_;
  std::thread thread_;
};

}  // namespace qmap::detail
