// Wall and CPU time of the engine's stages, as the reports give them (seconds per step).
#pragma once

#include <chrono>
#include <ctime>

namespace surfalign::detail {

using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// CPU seconds the calling thread has used: on a shared machine the wall time says what
// the other processes left, this what the work itself cost.
inline double thread_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace surfalign::detail
