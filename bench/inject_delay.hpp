// A deliberately slowed benchmark, to test the performance regression check (scripts/perf-ab).
//
// The step benchmarks call hf_bench_inject_delay() once per iteration, inside
// `for (auto _ : state)`. In a normal build it is empty and costs nothing. When the build
// defines HOPPERFLOW_BENCH_INJECT_DELAY_US (CMake: -DHOPPERFLOW_BENCH_INJECT_DELAY_US=200 for
// hf_bench; the test target hf_bench_slow always has it) it busy-waits that many microseconds on
// the calling thread (serially, outside the step's parallel region), so the timed step gets
// slower by a known amount. In such a build only, the environment variable
// HF_BENCH_INJECT_DELAY_US overrides the compiled value at run time (the end-to-end test chooses
// the delay from a measured step time), and HF_BENCH_INJECT_DELAY_REPORT=1 makes the program
// print "hf_bench_inject_delay: N calls, D us each" to stderr at exit, so the test can tell
// whether the benchmark it times calls the hook at all.
//
// CMake force-includes this header into the hf_bench sources (-include), so the benchmark needs
// only the call; an explicit #include "inject_delay.hpp" is harmless.
#pragma once

#ifdef HOPPERFLOW_BENCH_INJECT_DELAY_US
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>

namespace hf_bench_detail {

inline double delay_us() {
  static const double us = [] {
    const char* s = std::getenv("HF_BENCH_INJECT_DELAY_US");
    return s && *s ? std::atof(s) : static_cast<double>(HOPPERFLOW_BENCH_INJECT_DELAY_US);
  }();
  return us;
}

struct CallReport {
  std::atomic<long> calls{0};
  ~CallReport() {
    const char* s = std::getenv("HF_BENCH_INJECT_DELAY_REPORT");
    if (s && *s && *s != '0')
      std::fprintf(stderr, "hf_bench_inject_delay: %ld calls, %g us each\n", calls.load(),
                   delay_us());
  }
};
inline CallReport call_report;

}  // namespace hf_bench_detail

inline void hf_bench_inject_delay() {
  hf_bench_detail::call_report.calls.fetch_add(1, std::memory_order_relaxed);
  const auto end = std::chrono::steady_clock::now() +
                   std::chrono::duration<double, std::micro>(hf_bench_detail::delay_us());
  while (std::chrono::steady_clock::now() < end) {
  }
}
#else
inline void hf_bench_inject_delay() {}
#endif
