// What two threads pass each other where their block ranges meet, sent through copies that
// only one side writes.
//
// At a boundary between two threads' ranges, block B (the lower range's last) reads the grains
// of layer B + 1, which the upper range's thread finishes, and adds into their down sums, which
// that thread reads at the finish. Through the shared arrays every such line is written on one
// core while the other holds a copy, and each write then waits for the other core to drop it: on
// this VM, when the two vCPUs sit on separate last-level caches, finishing the 1000-grain middle
// layer of the peer hopper took 3-4 times as long as on one thread, and blocks B and B + 1 1.5
// times as long (docs/performance.md, "Two threads: one last-level cache or two").
//
// So here each direction has its own copy, written by one thread and read by the other:
// - the state (positions, velocities, spins) of layers B and B + 1 as block B reads it for its
//   upper grains: layer B + 1's written by its finisher with streaming stores (they invalidate
//   the reader's old lines without waiting for them), layer B's, which block B's own thread
//   finishes, with plain stores;
// - block B's down sums of layer B + 1, streamed out after the block, its own sums cleared (lines
//   that no other thread touches); layer B + 1's finish reads the copy and leaves it.
// The copies hold the same numbers as the arrays, so every result is the same to the bit, and
// any thread may do any of these steps (a thief's block B sends its sums like the owner's).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "aligned.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "vec3.hpp"

namespace hf {

// Where a pair kernel reads its upper grains' state (j side); the particle arrays unless the
// block sits at a range boundary.
struct UpperState {
  const Vec3 *pos, *vel, *omega;
};

// Copies cnt doubles with streaming stores where the destination is 16-byte aligned. No fence:
// the caller's release (the schedule's layer count, the step's barrier) must follow an sfence,
// which stream_fence() gives.
inline void stream_copy(double* dst, const double* src, std::size_t cnt) {
  std::size_t i = 0;
#if defined(__SSE2__)
  if (cnt > 0 && (reinterpret_cast<std::uintptr_t>(dst) & 15)) {
    dst[0] = src[0];
    i = 1;
  }
  for (; i + 2 <= cnt; i += 2) _mm_stream_pd(dst + i, _mm_loadu_pd(src + i));
#endif
  for (; i < cnt; ++i) dst[i] = src[i];
}
inline void stream_fence() {
#if defined(__SSE2__)
  _mm_sfence();
#endif
}

// Whether the copies pay on this machine now. They do when the two threads' cores have separate
// last-level caches, and cost when they share one (the streamed lines must then come back from
// memory): on this VM, which moves its vCPUs between the two, +4 % and -4 % for the peer hopper's
// 2-thread step. So it is measured as the run goes: a window of kWindow steps with the copies,
// one without, then the faster for kKeep windows, and again. A window's figure is the median of
// its step times (a mean let one stall of the machine decide a whole cycle); the steps that
// rebuilt or filtered the list (or switched) are left out. Either choice gives the same bits.
class ExchangeChooser {
 public:
  static constexpr long kWindow = 256;  // steps
  static constexpr int kKeep = 6;       // windows

  bool use() const { return use_; }
  // The wall time (s) of a step that neither rebuilt nor filtered.
  void add(double seconds) {
    if (count_ < kWindow) times_[count_++] = seconds;
  }
  // At the start of each window (every thread knows when from the step index; one calls it):
  // closes the window that ended and says whether the choice changed.
  bool next_window() {
    double median = 0;
    if (count_ > 0) {
      std::nth_element(times_.begin(), times_.begin() + count_ / 2, times_.begin() + count_);
      median = times_[count_ / 2];
    }
    if (phase_ == 0) median_on_ = median;
    if (phase_ == 1) median_off_ = median;
    count_ = 0;
    phase_ = (phase_ + 1) % (kKeep + 2);
    const bool was = use_;
    if (phase_ == 0)
      use_ = true;
    else if (phase_ == 1)
      use_ = false;
    else
      use_ = !(median_on_ > 0 && median_off_ > 0) || median_on_ <= median_off_;
    return use_ != was;
  }
  // Medians (s per step) of the last two trial windows, 0 until measured.
  double median_on() const { return median_on_; }
  double median_off() const { return median_off_; }

 private:
  bool use_ = true;
  int phase_ = kKeep + 1;  // 0: trying with the copies, 1: without, 2 ..: keeping the faster
  double median_on_ = 0, median_off_ = 0;
  long count_ = 0;
  std::array<double, kWindow> times_{};
};

class RangeExchange {
 public:
  bool active() const { return !boundary_.empty(); }

  // Serial, after the schedule is planned (and at every run's start: the state may have
  // changed between runs): takes the boundary blocks and fills the state copies from the arrays.
  void setup(const ParticleArrays& P, const NeighborList& nl, const std::vector<int>& boundaries) {
    const int nb = nl.blocks();
    boundary_.clear();
    role_.assign(nb + 1, kNone);
    for (int b : boundaries)
      if (b >= 0 && b + 1 < nb && role_[b] == kNone && role_[b + 1] == kNone) {
        boundary_.push_back(b);
        role_[b] = kBlock;
        role_[b + 1] = kUpper;
      }
    if (boundary_.empty()) return;
    const std::size_t n = P.size();
    if (pos_.size() != n) {
      pos_.resize(n);
      vel_.resize(n);
      omega_.resize(n);
      down_f_.assign(n, Vec3a{});
      down_t_.assign(n, Vec3a{});
    }
    upper_ = {pos_.data(), vel_.data(), omega_.data()};
    for (int b : boundary_) {
      send_state(P, nl, b);
      send_state(P, nl, b + 1);
    }
    stream_fence();
  }

  // The state block b reads its upper grains from, or null for the particle arrays.
  const UpperState* upper_state(int b) const {
    return role_.size() > std::size_t(b) && role_[b] == kBlock ? &upper_ : nullptr;
  }
  // The down sums layer L's finish reads (indexed by grain), or null for the accumulators'.
  const Vec3a* down_force(int L) const { return is_upper(L) ? down_f_.data() : nullptr; }
  const Vec3a* down_torque(int L) const { return is_upper(L) ? down_t_.data() : nullptr; }

  // After block b: a boundary block streams its down sums of layer b + 1 out and clears its own.
  void after_block(NeighborList& nl, std::size_t n, int b) {
    if (role_.size() <= std::size_t(b) || role_[b] != kBlock) return;
    const std::size_t k0 = nl.layer_begin[b + 1], k1 = nl.layer_begin[b + 2];
    Vec3a* f = nl.acc.force.data() + n;
    Vec3a* t = nl.acc.torque.data() + n;
    stream_copy(flat(down_f_.data() + k0), flat(f + k0), 4 * (k1 - k0));
    stream_copy(flat(down_t_.data() + k0), flat(t + k0), 4 * (k1 - k0));
    stream_fence();
    std::fill(f + k0, f + k1, Vec3a{});
    std::fill(t + k0, t + k1, Vec3a{});
  }

  // After layer L's finish: its new state into the copy if a boundary block reads it.
  void after_finish(const ParticleArrays& P, const NeighborList& nl, int L) {
    if (role_.size() <= std::size_t(L) || role_[L] == kNone) return;
    send_state(P, nl, L);
    stream_fence();
  }

  // Before the step's barrier, by the thread whose first block of the next step is b: pulls
  // the streamed copy of layer b + 1 into this core's caches while it would only wait.
  void prefetch(const NeighborList& nl, int b) const {
    if (b < 0 || role_.size() <= std::size_t(b) || role_[b] != kBlock) return;
    const std::size_t k0 = nl.layer_begin[b + 1], k1 = nl.layer_begin[b + 2];
    for (const Vec3Array* a : {&pos_, &vel_, &omega_}) {
      const char* p = reinterpret_cast<const char*>(a->data() + k0);
      const char* end = reinterpret_cast<const char*>(a->data() + k1);
      for (; p < end; p += 64) __builtin_prefetch(p, 0, 3);
    }
  }

  const std::vector<int>& boundaries() const { return boundary_; }

 private:
  enum Role : std::uint8_t { kNone, kBlock, kUpper };
  bool is_upper(int L) const { return role_.size() > std::size_t(L) && role_[L] == kUpper; }

  void send_state(const ParticleArrays& P, const NeighborList& nl, int L) {
    const std::size_t k0 = nl.layer_begin[L], k1 = nl.layer_begin[L + 1];
    if (role_[L] == kBlock) {  // finished by block L's own thread as a rule: plain stores
      std::copy(P.pos.begin() + k0, P.pos.begin() + k1, pos_.begin() + k0);
      std::copy(P.vel.begin() + k0, P.vel.begin() + k1, vel_.begin() + k0);
      std::copy(P.omega.begin() + k0, P.omega.begin() + k1, omega_.begin() + k0);
      return;
    }
    stream_copy(flat(pos_.data() + k0), flat(P.pos.data() + k0), 3 * (k1 - k0));
    stream_copy(flat(vel_.data() + k0), flat(P.vel.data() + k0), 3 * (k1 - k0));
    stream_copy(flat(omega_.data() + k0), flat(P.omega.data() + k0), 3 * (k1 - k0));
  }

  std::vector<int> boundary_;
  std::vector<std::uint8_t> role_;  // per layer: a boundary block's own, its upper, or neither
  Vec3Array pos_, vel_, omega_;     // indexed by grain; only the boundary layers are kept
  std::vector<Vec3a, CacheAligned<Vec3a>> down_f_, down_t_;
  UpperState upper_{nullptr, nullptr, nullptr};
};

}  // namespace hf
