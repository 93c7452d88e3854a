// Work distribution of a step over the threads, without locks and without a barrier between the
// pair forces and the integration.
//
// The step's work is one pair block per layer (neighbor.hpp) followed by the finish of each
// layer's grains (wall contacts, correction, prediction of the next step). A layer can be
// finished once both blocks that touch it are done: its own and the one below. Each layer keeps
// a count of its unfinished blocks; the thread that completes the last one finishes the layer.
// So the integration of a layer follows its forces while they are still in cache, and a thread
// that runs out of blocks never waits for the others' pair forces.
//
// Blocks are handed out from per-thread ranges of consecutive layers, balanced by an estimate of
// their cost at each rebuild. A thread takes its own range from its costlier end; when it is
// empty it takes blocks from the cheaper end of the range with the most left (a machine shared
// with other jobs slows one thread unpredictably). So the last blocks of a step, the ones that
// decide how long the others wait at its barrier, are the cheap ones: in a hopper cut into
// vertical slabs the middle slabs hold 40 times the grains of the outer ones.
// Claims and counts are the only atomics; they decide who does a block, never what it computes:
// results are the same for any thread count and any timing.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

namespace hf {

class StepSchedule {
 public:
  StepSchedule() = default;
  // Atomics are not copyable; a copy starts unplanned and is planned on its first step.
  StepSchedule(const StepSchedule&) {}
  StepSchedule& operator=(const StepSchedule&) {
    threads_ = 0;
    return *this;
  }

  int threads() const { return threads_; }
  int blocks() const { return blocks_; }
  // Whether the owners that can take their first two blocks swapped do. Only between steps.
  void set_swap(bool on) { swap_on_ = on; }

  // The block thread t takes first at every step, or -1 if its range is empty.
  int first_block(int t) const {
    if (t >= threads_ || range_[t] >= range_[t + 1]) return -1;
    return mapped(t, from_top_[t] ? range_[t + 1] - 1 : range_[t]);
  }
  // The last block of each range that another range follows: each reads the layer above it,
  // which another thread finishes (range_exchange.hpp).
  std::vector<int> boundaries() const {
    std::vector<int> b;
    for (int r = 0; r + 1 < threads_; ++r)
      if (range_[r] < range_[r + 1] && range_[r + 1] < range_[r + 2])
        b.push_back(range_[r + 1] - 1);
    return b;
  }

  // Plans for `nthreads` threads over blocks with the given costs (any non-negative units).
  void plan(const std::vector<double>& cost, int nthreads) {
    blocks_ = static_cast<int>(cost.size());
    threads_ = nthreads;
    range_.assign(nthreads + 1, blocks_);
    range_[0] = 0;
    double total = 0;
    for (double c : cost) total += c;
    double run = 0;
    int t = 1;
    for (int b = 0; b < blocks_ && t < nthreads; ++b) {
      run += cost[b];
      while (t < nthreads && run >= total * t / nthreads) range_[t++] = b + 1;
    }
    // One thread climbs from the bottom: each layer is finished right after its own block.
    from_top_.assign(nthreads, 0);
    for (int r = 0; r < nthreads && nthreads > 1; ++r)
      if (range_[r + 1] - range_[r] > 1) from_top_[r] = cost[range_[r + 1] - 1] > cost[range_[r]];
    // Where two owners start at the same boundary, the layer they share was finished by whichever
    // completed its block last, a coin toss at each step that moved the layer's data between the
    // threads' caches. With the range boundary copies on (set_swap), the upper owner takes its
    // first two blocks in swapped order, so that it finishes that layer itself at (nearly) every
    // step; without them it did not pay (docs/performance.md).
    can_swap_.assign(nthreads, 0);
    for (int r = 0; r + 1 < nthreads; ++r)
      if (from_top_[r] && !from_top_[r + 1] && range_[r + 2] - range_[r + 1] >= 3)
        can_swap_[r + 1] = 1;
    for (int s = 0; s < 2; ++s) {
      if (claim_cap_ < nthreads) claims_[s] = std::make_unique<Claim[]>(nthreads);
      reset_claims(s);
    }
    claim_cap_ = std::max(claim_cap_, nthreads);
    if (pending_cap_ < blocks_) {
      pending_ = std::make_unique<std::atomic<int>[]>(blocks_);
      pending_cap_ = blocks_;
    }
    for (int L = 0; L < blocks_; ++L) pending_[L].store(initial(L), std::memory_order_relaxed);
  }

  // Makes the claims of step parity s ready for its next use (all claims on it are over).
  void reset_claims(int s) {
    for (int t = 0; t < threads_; ++t)
      claims_[s][t].v.store(pack(range_[t], range_[t + 1]), std::memory_order_relaxed);
  }

  // The next block for thread t at step parity s, or -1 when every block of the step is taken.
  int claim(int s, int t) {
    if (int b = take(claims_[s][t].v, from_top_[t]); b >= 0) return mapped(t, b);
    for (;;) {  // steal from the cheaper end of the range with the most left
      int best = -1;
      std::uint32_t most = 0;
      for (int r = 0; r < threads_; ++r) {
        const std::uint64_t v = claims_[s][r].v.load(std::memory_order_relaxed);
        const std::uint32_t left = hi(v) > lo(v) ? hi(v) - lo(v) : 0;
        if (left > most) {
          most = left;
          best = r;
        }
      }
      if (best < 0) return -1;
      if (int b = take(claims_[s][best].v, !from_top_[best]); b >= 0) return mapped(best, b);
    }
  }

  // Block b or b - 1 of layer L is done; true for the caller that completed the layer's last
  // one (it finishes the layer). The count is re-armed for the next step at once: nobody else
  // touches it again in this step.
  bool arrive(int L) {
    if (pending_[L].fetch_sub(1, std::memory_order_acq_rel) != 1) return false;
    pending_[L].store(initial(L), std::memory_order_relaxed);
    return true;
  }

 private:
  struct alignas(64) Claim {  // one cache line each: owners and thieves of different ranges
    std::atomic<std::uint64_t> v{0};
  };
  static std::uint64_t pack(std::uint32_t lo, std::uint32_t hi) {
    return std::uint64_t(lo) << 32 | hi;
  }
  static std::uint32_t lo(std::uint64_t v) { return static_cast<std::uint32_t>(v >> 32); }
  static std::uint32_t hi(std::uint64_t v) { return static_cast<std::uint32_t>(v); }
  static int take_low(std::atomic<std::uint64_t>& a) {
    std::uint64_t v = a.load(std::memory_order_relaxed);
    while (lo(v) < hi(v))
      if (a.compare_exchange_weak(v, pack(lo(v) + 1, hi(v)), std::memory_order_relaxed))
        return static_cast<int>(lo(v));
    return -1;
  }
  static int take_high(std::atomic<std::uint64_t>& a) {
    std::uint64_t v = a.load(std::memory_order_relaxed);
    while (lo(v) < hi(v))
      if (a.compare_exchange_weak(v, pack(lo(v), hi(v) - 1), std::memory_order_relaxed))
        return static_cast<int>(hi(v) - 1);
    return -1;
  }
  static int take(std::atomic<std::uint64_t>& a, bool top) {
    return top ? take_high(a) : take_low(a);
  }
  // Range r's claims are positions in it; the block at a position is the position itself, except
  // for the first two of a range that swaps them.
  int mapped(int r, int pos) const {
    if (!swap_on_ || !can_swap_[r]) return pos;
    const int lo = range_[r];
    return pos == lo ? lo + 1 : (pos == lo + 1 ? lo : pos);
  }
  static int initial(int L) { return L == 0 ? 1 : 2; }

  int threads_ = 0, blocks_ = 0, claim_cap_ = 0, pending_cap_ = 0;
  std::vector<int> range_;
  std::vector<char> from_top_;  // per range: its owner starts at its top (costlier) end
  std::vector<char> can_swap_;  // per range: its bottom meets an owner's start (swap if swap_on_)
  bool swap_on_ = true;
  std::unique_ptr<Claim[]> claims_[2];
  std::unique_ptr<std::atomic<int>[]> pending_;
};

}  // namespace hf
