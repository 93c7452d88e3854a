#include "analysis/field.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hf::analysis {

int PolarGrid::index(double rho, double phi, double phi_slack) const {
  if (!(rho >= rho_lo) || !(phi >= 0)) return -1;
  const int i = static_cast<int>(std::floor((rho - rho_lo) / drho));
  if (i >= nr) return -1;
  int j = static_cast<int>(std::floor(phi / dphi));
  if (j >= np) {
    if (phi < np * dphi + phi_slack)
      j = np - 1;
    else
      return -1;
  }
  return i * np + j;
}

FieldAccumulator::FieldAccumulator(const PolarGrid& g) : g_(g) {
  const std::size_t n = g.cells();
  cur_s_.assign(n, 0.0);
  cur_n_.assign(n, 0.0);
  for (auto& v : cur_v_) v.assign(n, 0.0);
  for (auto& v : vsum_) v.assign(n, 0.0);
  vcount_.assign(n, 0.0);
  own_.resize(n);
  smooth_.resize(n);
}

void FieldAccumulator::add(int c, double q, double vr, double vp, double vt) {
  cur_s_[c] += q;
  cur_n_[c] += 1;
  cur_v_[0][c] += vr;
  cur_v_[1][c] += vp;
  cur_v_[2][c] += vt;
}

void FieldAccumulator::close_unit() {
  for (int c = 0; c < g_.cells(); ++c) {
    own_[c].add(cur_s_[c], cur_n_[c]);
    own_[c].close_unit();
    double s = 0, n = 0, v[3] = {0, 0, 0};
    g_.for_block(c, [&](int k) {
      s += cur_s_[k];
      n += cur_n_[k];
      for (int m = 0; m < 3; ++m) v[m] += cur_v_[m][k];
    });
    if (!block_dir_.empty())
      s = v[0] * block_dir_[c].x + v[1] * block_dir_[c].y + v[2] * block_dir_[c].z;
    smooth_[c].add(s, n);
    smooth_[c].close_unit();
    for (int m = 0; m < 3; ++m) vsum_[m][c] += v[m];
    vcount_[c] += n;
  }
  std::fill(cur_s_.begin(), cur_s_.end(), 0.0);
  std::fill(cur_n_.begin(), cur_n_.end(), 0.0);
  for (auto& v : cur_v_) std::fill(v.begin(), v.end(), 0.0);
}

double FieldAccumulator::mean_component(int c, int k) const {
  return vcount_[c] > 0 ? vsum_[k][c] / vcount_[c] : kNaN;
}

ProfileAccumulator::ProfileAccumulator(double rho_lo, double drho, int bins)
    : rho_lo_(rho_lo), drho_(drho), acc_(std::max(0, bins)) {}

int ProfileAccumulator::bin_of(double rho) const {
  if (!(rho >= rho_lo_)) return -1;
  const double x = std::floor((rho - rho_lo_) / drho_);
  return x < bins() ? static_cast<int>(x) : -1;
}

void ProfileAccumulator::add(double rho, double q) {
  const int i = bin_of(rho);
  if (i < 0) return;
  acc_[i].add(q);
  if (batch_ >= 0 && batch_ < batches_) {
    const std::size_t k = std::size_t(batch_) * acc_.size() + std::size_t(i);
    batch_sum_[k] += q;
    batch_count_[k] += 1;
  }
}

void ProfileAccumulator::set_batches(int count) {
  batches_ = std::max(0, count);
  batch_ = -1;
  batch_sum_.assign(std::size_t(batches_) * acc_.size(), 0.0);
  batch_count_.assign(batch_sum_.size(), 0.0);
}

std::vector<double> ProfileAccumulator::leave_out_means(int b, double min_samples) const {
  std::vector<double> m(acc_.size(), std::numeric_limits<double>::quiet_NaN());
  if (b < 0 || b >= batches_) return m;
  for (std::size_t i = 0; i < acc_.size(); ++i) {
    const double N = acc_[i].count();
    const std::size_t k = std::size_t(b) * acc_.size() + i;
    const double n = N - batch_count_[k];
    if (N >= min_samples && n > 0) m[i] = (acc_[i].sum() - batch_sum_[k]) / n;
  }
  return m;
}

void ProfileAccumulator::close_unit() {
  for (auto& a : acc_) a.close_unit();
}

}  // namespace hf::analysis
