// Accumulators of the velocity field over the (rho, phi) grid and of the radial profiles.
#pragma once

#include <vector>

#include "analysis/stats.hpp"
#include "vec3.hpp"

namespace hf::analysis {

// Regular grid over (rho, phi): rho in [rho_lo, rho_lo + nr drho), phi in [0, np dphi).
struct PolarGrid {
  double rho_lo = 0, drho = 0;
  int nr = 0;
  double dphi = 0;
  int np = 0;
  int cells() const { return nr * np; }
  // Cell index of (rho, phi) or -1 outside. phi beyond the last bin by less than `phi_slack`
  // (grains overlapping the wall) is put into the last bin.
  int index(double rho, double phi, double phi_slack = 0) const;
  int ir(int c) const { return c / np; }
  int ip(int c) const { return c % np; }
  // Calls f(k) for every cell k of the 3x3 block around cell c inside the grid (the paper's
  // smoothing), row by row.
  template <class F>
  void for_block(int c, F&& f) const {
    const int i = ir(c), j = ip(c);
    for (int di = -1; di <= 1; ++di)
      for (int dj = -1; dj <= 1; ++dj) {
        const int a = i + di, b = j + dj;
        if (a >= 0 && a < nr && b >= 0 && b < np) f(a * np + b);
      }
  }
};

// Per cell: the analysed quantity q of every grain visiting the cell (pooled over snapshots)
// for the cell alone and for the 3x3 block of the cell and its neighbours (the paper's
// smoothing); mean spherical velocity components of the block. Standard errors are between
// units (snapshots or blocks of snapshots).
class FieldAccumulator {
 public:
  explicit FieldAccumulator(const PolarGrid& g);
  void add(int cell, double q, double v_rho, double v_phi, double v_theta);
  void close_unit();

  const PolarGrid& grid() const { return g_; }
  const RatioAccumulator& own(int c) const { return own_[c]; }
  const RatioAccumulator& smoothed(int c) const { return smooth_[c]; }
  // Mean velocity components over the 3x3 block (NaN where no samples).
  double mean_component(int c, int k) const;
  // Quantity "velocity" (|<v>|): the smoothed value of block c is its mean spherical velocity
  // along u[c], the block's mean direction over the window (a unit vector or 0), which is
  // exactly |<v>| of the block; without directions it is the mean of the grains' q.
  void set_block_directions(std::vector<Vec3> u) { block_dir_ = std::move(u); }

 private:
  PolarGrid g_;
  std::vector<double> cur_s_, cur_n_, cur_v_[3];
  std::vector<RatioAccumulator> own_, smooth_;
  std::vector<double> vsum_[3], vcount_;
  std::vector<Vec3> block_dir_;
};

// Radial profile of q in one region: bins of width drho from rho_lo.
class ProfileAccumulator {
 public:
  ProfileAccumulator(double rho_lo, double drho, int bins);
  void add(double rho, double q);
  void close_unit();
  // Jackknife batches: the window cut into `count` consecutive batches (0 = none); samples
  // added after set_batch(b) also count in batch b's per-bin sums.
  void set_batches(int count);
  void set_batch(int b) { batch_ = b; }
  int batches() const { return batches_; }
  // Per bin, the mean over every sample outside batch b (NaN where the whole window has fewer
  // than min_samples samples or nothing is left).
  std::vector<double> leave_out_means(int b, double min_samples) const;
  // Bin of rho, or -1 outside the profile.
  int bin_of(double rho) const;
  int bins() const { return static_cast<int>(acc_.size()); }
  double rho_lo(int i) const { return rho_lo_ + i * drho_; }
  double rho_hi(int i) const { return rho_lo_ + (i + 1) * drho_; }
  double rho_mid(int i) const { return rho_lo_ + (i + 0.5) * drho_; }
  const RatioAccumulator& bin(int i) const { return acc_[i]; }

 private:
  double rho_lo_, drho_;
  std::vector<RatioAccumulator> acc_;
  int batches_ = 0, batch_ = -1;
  std::vector<double> batch_sum_, batch_count_;  // [batch * bins + bin]
};

}  // namespace hf::analysis
