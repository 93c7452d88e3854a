// What it costs one CPU to write cache lines that the other CPU has just read.
//
// The 2-thread step hands data across at each range boundary (kernels/range_exchange.hpp): one
// thread reads a layer's state, the other then writes it. This measures that pattern alone, so
// the cost of each way of writing can be told apart from the rest of the step. CPU a reads n
// lines (a sum over them); then CPU b updates them, timed, in one of three ways:
//   plain    read-modify-write with ordinary stores (each store must first take the line back
//            from a's cache);
//   stream   the same values written with streaming (non-temporal) stores, which invalidate a's
//            copy without waiting for it;
//   copy     b updates lines a never reads (plain) and streams a copy of them, which a reads:
//            what range_exchange.hpp does.
// Alternating a and b, repeated 200 times, median per line. Run it next to hf_core_probe: with
// separate last-level caches (this VM, 2026-12-22 03:15 UTC) plain took 8.4 ns a line, stream
// 6.4-6.6 and copy 4.0 (the portable build: 16-byte stores; see docs/performance.md).
//
//   build/hf_line_handoff [lines]      default 1125 (the middle layer's positions, velocities
//                                      and spins in the peer hopper: 1000 grains x 72 B)
#include <emmintrin.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <vector>

namespace {

bool pin(int cpu) {
  cpu_set_t s;
  CPU_ZERO(&s);
  CPU_SET(cpu, &s);
  return pthread_setaffinity_np(pthread_self(), sizeof s, &s) == 0;
}

double now_ns() {
  return std::chrono::duration<double, std::nano>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

enum Mode { kPlain, kStream, kCopy };

// Median ns per line of b's update in the given mode.
double measure(int cpu_a, int cpu_b, std::size_t lines, Mode mode) {
  const std::size_t n = lines * 8;  // doubles
  auto* data = static_cast<double*>(std::aligned_alloc(64, n * sizeof(double)));
  auto* copy = static_cast<double*>(std::aligned_alloc(64, n * sizeof(double)));
  std::memset(data, 0, n * sizeof(double));
  std::memset(copy, 0, n * sizeof(double));
  const int reps = 200;
  std::vector<double> per_line;
  std::atomic<int> turn{0};
  std::atomic<bool> failed{false};
  volatile double sink = 0;
  std::thread a([&] {
    if (!pin(cpu_a)) failed = true;
    const double* src = mode == kCopy ? copy : data;
    for (int r = 0; r < reps; ++r) {
      while (turn.load(std::memory_order_acquire) != 2 * r + 1) {
      }
      double s = 0;
      for (std::size_t i = 0; i < n; i += 8) s += src[i];
      sink = sink + s;
      turn.store(2 * r + 2, std::memory_order_release);
    }
  });
  std::thread b([&] {
    if (!pin(cpu_b)) failed = true;
    for (int r = 0; r < reps; ++r) {
      turn.store(2 * r + 1, std::memory_order_release);
      while (turn.load(std::memory_order_acquire) != 2 * r + 2) {
      }
      const double t0 = now_ns();
      if (mode == kPlain) {
        for (std::size_t i = 0; i < n; ++i) data[i] += 1.0;
      } else if (mode == kStream) {
        for (std::size_t i = 0; i < n; i += 2)
          _mm_stream_pd(data + i, _mm_add_pd(_mm_load_pd(data + i), _mm_set1_pd(1.0)));
        _mm_sfence();
      } else {
        for (std::size_t i = 0; i < n; ++i) data[i] += 1.0;
        for (std::size_t i = 0; i < n; i += 2) _mm_stream_pd(copy + i, _mm_load_pd(data + i));
        _mm_sfence();
      }
      per_line.push_back((now_ns() - t0) / static_cast<double>(lines));
    }
  });
  a.join();
  b.join();
  std::free(data);
  std::free(copy);
  if (failed) {
    std::fprintf(stderr, "hf_line_handoff: cannot run on CPUs %d and %d\n", cpu_a, cpu_b);
    std::exit(2);
  }
  std::nth_element(per_line.begin(), per_line.begin() + reps / 2, per_line.end());
  return per_line[reps / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const long lines = argc > 1 ? std::atol(argv[1]) : 1125;
  if (lines < 1 || lines > (1L << 22)) {
    std::fprintf(stderr, "hf_line_handoff: lines must be 1 .. %ld, not '%s'\n", 1L << 22, argv[1]);
    return 2;
  }
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof allowed, &allowed) != 0 || CPU_COUNT(&allowed) < 2) {
    std::fprintf(stderr, "hf_line_handoff: needs two CPUs\n");
    return 2;
  }
  int cpu[2], k = 0;
  for (int c = 0; c < CPU_SETSIZE && k < 2; ++c)
    if (CPU_ISSET(c, &allowed)) cpu[k++] = c;
  const char* names[] = {"plain", "stream", "copy"};
  std::printf("CPU %d reads %ld lines, then CPU %d updates them: ns per line (median of 200)\n",
              cpu[0], lines, cpu[1]);
  for (Mode m : {kPlain, kStream, kCopy})
    std::printf("  %-7s %6.2f\n", names[m],
                measure(cpu[0], cpu[1], static_cast<std::size_t>(lines), m));
  return 0;
}
