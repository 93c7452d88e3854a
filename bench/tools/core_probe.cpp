// Do the first two CPUs this process may run on share a last-level cache right now?
//
// A 2-vCPU VM does not say (lscpu shows no caches here), and the host moves its vCPUs: on this
// machine the two were on different last-level caches in some hours and on one in others, and
// hopperflow's 2-thread step was ~12 % slower in the first state (docs/performance.md, "Where
// the time goes"). So timings of 2 threads are only comparable in the same state; run this next
// to them.
//
// What it measures: a ring of 64-byte nodes in random order (4 MiB: beyond a core's L2, well
// within a last-level cache) is written by CPU a, then chased (one dependent load per node, so no
// prefetch helps) by CPU a itself and by CPU b. Own data comes from a's caches; a's data read by
// b comes from a shared last-level cache, or else across the chip from a's. Repeated both ways,
// median of 5.
//
//   build/hf_core_probe            one line: own and cross ns per line, and the verdict
//   build/hf_core_probe --json     the same as a JSON object
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <random>
#include <thread>
#include <vector>

namespace {

struct alignas(64) Node {
  Node* next;
  char pad[56];
};

bool pin(int cpu) {
  cpu_set_t s;
  CPU_ZERO(&s);
  CPU_SET(cpu, &s);
  return pthread_setaffinity_np(pthread_self(), sizeof s, &s) == 0;
}

template <class F>
void on_cpu(int cpu, F&& f) {
  std::thread t([&] {
    if (!pin(cpu)) {
      std::fprintf(stderr, "hf_core_probe: cannot run on CPU %d\n", cpu);
      std::exit(2);
    }
    f();
  });
  t.join();
}

}  // namespace

int main(int argc, char** argv) {
  const bool json = argc > 1 && std::strcmp(argv[1], "--json") == 0;
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  sched_getaffinity(0, sizeof allowed, &allowed);
  std::vector<int> cpus;
  for (int c = 0; c < CPU_SETSIZE && cpus.size() < 2; ++c)
    if (CPU_ISSET(c, &allowed)) cpus.push_back(c);
  if (cpus.size() < 2) {
    std::fprintf(stderr, "hf_core_probe: needs 2 CPUs, this process may use %zu\n", cpus.size());
    return 2;
  }
  const std::size_t n = (4u << 20) / sizeof(Node);
  std::vector<Node> ring(n);
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin() + 1, order.end(), std::mt19937(1));
  const auto write = [&] {
    for (std::size_t k = 0; k < n; ++k) ring[order[k]].next = &ring[order[(k + 1) % n]];
  };
  const auto chase = [&] {
    const auto t0 = std::chrono::steady_clock::now();
    const Node* p = &ring[0];
    for (std::size_t k = 0; k < n; ++k) p = p->next;
    const double ns =
        std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
    if (p != &ring[0]) std::abort();  // a whole ring, and the loads cannot be dropped
    return ns / static_cast<double>(n);
  };
  std::vector<double> own, cross;
  for (int rep = 0; rep < 5; ++rep)
    for (int w = 0; w < 2; ++w) {
      const int a = cpus[w], b = cpus[1 - w];
      double t = 0;
      on_cpu(a, write);
      on_cpu(a, [&] { t = chase(); });
      own.push_back(t);
      on_cpu(a, write);
      on_cpu(b, [&] { t = chase(); });
      cross.push_back(t);
    }
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double o = median(own), x = median(cross);
  const bool shared = x < 2.0 * o;
  if (json)
    std::printf("{\"cpus\": [%d, %d], \"own_ns\": %.1f, \"cross_ns\": %.1f, \"shared_llc\": %s}\n",
                cpus[0], cpus[1], o, x, shared ? "true" : "false");
  else
    std::printf("CPUs %d and %d: own line %.1f ns, the other's %.1f ns: %s\n", cpus[0], cpus[1], o,
                x, shared ? "one last-level cache" : "separate last-level caches");
  return 0;
}
