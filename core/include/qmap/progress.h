#pragma once
// Progress reporting and cancellation for long stages (every long algorithm takes both).

#include <atomic>
#include <functional>
#include <string_view>

#include "qmap/errors.h"

namespace qmap {

// Called with the stage name and the fraction of that stage done, in [0, 1].
using ProgressFn = std::function<void(std::string_view stage, double fraction)>;

// Throws CancelledError when `cancel` is set. Long loops call this every few
// thousand iterations so that a job stops within a fraction of a second.
inline void check_cancel(const std::atomic<bool>* cancel) {
  if (cancel && cancel->load(std::memory_order_relaxed)) throw CancelledError();
}

}  // namespace qmap
