// Wall time of the engine's stages, as the reports give it (seconds per step).
#pragma once

#include <chrono>

namespace surfalign::detail {

using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace surfalign::detail
