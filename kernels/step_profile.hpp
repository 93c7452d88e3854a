// Where a step's wall time goes, per thread and phase, when profiling is switched on
// (Engine::profile). Off, it costs one predictable branch per layer; on, a few clock reads per
// layer (about 45 a step for a 20000-grain hopper).
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace hf {

struct StepProfile {
  enum Phase : int {
    kPredict,    // the first prediction of a run() call (later ones are fused into integrate)
    kRebuild,    // neighbour list build and schedule
    kPairs,      // grain-grain contacts (pair blocks)
    kSums,       // adding each grain's two block sums
    kWalls,      // grain-wall contacts
    kIntegrate,  // correction, prediction of the next step, skin check
    kWait,       // waiting at the end-of-step barrier (and the rebuild's)
    kPhases
  };
  static constexpr const char* kNames[kPhases] = {"predict", "rebuild",   "pairs", "sums",
                                                  "walls",   "integrate", "wait"};
  struct alignas(64) Thread {
    std::array<double, kPhases> seconds{};
  };
  std::vector<Thread> threads;
  long steps = 0;

  void reset(int nthreads) {
    threads.assign(nthreads, Thread{});
    steps = 0;
  }
  static double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }
};

// Adds the time since `t` to a phase and moves `t` on (nothing when prof is null).
inline void profile_mark(StepProfile::Thread* prof, StepProfile::Phase ph, double& t) {
  if (!prof) return;
  const double now = StepProfile::now();
  prof->seconds[ph] += now - t;
  t = now;
}

}  // namespace hf
