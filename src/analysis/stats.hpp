// Small statistics used by the analysis: pooled means with between-snapshot standard errors,
// quantiles, the MSER truncation rule and value(error) formatting.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace hf::analysis {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Pooled mean M = sum(q) / count over all samples, with a standard error from the scatter
// between "units" (a unit is one snapshot, or a fixed block of consecutive snapshots):
//   SE^2 = U/(U-1) * sum_u (S_u - M N_u)^2 / (sum_u N_u)^2
// (the ratio estimator of cluster sampling; S_u, N_u = sum and count in unit u; units without
// samples count as units). Consecutive snapshots are correlated (grains take many snapshot
// intervals to cross a cell), so the same estimate is also formed for blocks of 2, 4, 8, ...
// units (Flyvbjerg-Petersen blocking); error() is the largest of these among the block
// lengths that still give at least kMinBlocks blocks - a conservative estimate that reaches
// the plateau of the blocking curve once the block length exceeds the correlation time.
// Call add() for samples of the current unit and close_unit() after each unit.
class RatioAccumulator {
 public:
  static constexpr int kLevels = 16;
  static constexpr long kMinBlocks = 16;

  void add(double q) {
    s_ += q;
    n_ += 1;
  }
  void add(double sum, double count) {
    s_ += sum;
    n_ += count;
  }
  void close_unit() {
    S_ += s_;
    N_ += n_;
    double s = s_, n = n_;
    s_ = n_ = 0;
    for (int L = 0; L < kLevels; ++L) {
      Level& l = lv_[L];
      l.Sss += s * s;
      l.Ssn += s * n;
      l.Snn += n * n;
      l.S += s;
      l.N += n;
      ++l.units;
      if (L + 1 == kLevels) break;
      Level& up = lv_[L + 1];
      up.ps += s;
      up.pn += n;
      if (++up.pending < 2) break;
      s = up.ps;
      n = up.pn;
      up.ps = up.pn = 0;
      up.pending = 0;
    }
    ++units_;
  }
  double count() const { return N_; }
  double sum() const { return S_; }
  long units() const { return units_; }
  double mean() const { return N_ > 0 ? S_ / N_ : kNaN; }
  // Standard error at block length 2^level units (NaN with fewer than 2 blocks).
  double error_at(int level) const {
    const Level& l = lv_[level];
    if (N_ <= 0 || l.units < 2 || l.N <= 0) return kNaN;
    const double M = S_ / N_;
    const double ss = std::max(0.0, l.Sss - 2 * M * l.Ssn + M * M * l.Snn);
    return std::sqrt(double(l.units) / double(l.units - 1) * ss) / l.N;
  }
  double error() const {
    double e = error_at(0);
    if (!std::isfinite(e)) return e;
    for (int L = 1; L < kLevels && lv_[L].units >= kMinBlocks; ++L) {
      const double x = error_at(L);
      if (std::isfinite(x)) e = std::max(e, x);
    }
    return e;
  }
  // Error from single units only (no blocking), for comparison.
  double naive_error() const { return error_at(0); }
  // Sum and count of the unit being filled (before close_unit()).
  double unit_sum() const { return s_; }
  double unit_count() const { return n_; }

 private:
  struct Level {
    double Sss = 0, Ssn = 0, Snn = 0, S = 0, N = 0;
    long units = 0;
    double ps = 0, pn = 0;  // partial block being filled (from the level below)
    int pending = 0;
  };
  double s_ = 0, n_ = 0;
  double S_ = 0, N_ = 0;
  long units_ = 0;
  Level lv_[kLevels];
};

// Ratio R = M_a / M_b of two pooled means (e.g. wall and centre speeds) whose samples come
// from the same units, with the first-order error including their covariance:
//   (SE_R / R)^2 = Var_a / M_a^2 + Var_b / M_b^2 - 2 Cov_ab / (M_a M_b),
// the (co)variances estimated between units as in RatioAccumulator, with the same blocking
// (largest error among block lengths giving at least 16 blocks). Common-mode fluctuations
// (the whole flow speeding up and slowing down) cancel in the ratio instead of adding up.
class RatioOfMeans {
 public:
  static constexpr int kLevels = RatioAccumulator::kLevels;
  void close_unit(double sa, double na, double sb, double nb) {
    Sa_ += sa;
    Na_ += na;
    Sb_ += sb;
    Nb_ += nb;
    double u[4] = {sa, na, sb, nb};
    for (int L = 0; L < kLevels; ++L) {
      Level& l = lv_[L];
      for (int i = 0; i < 4; ++i) {
        l.tot[i] += u[i];
        for (int j = i; j < 4; ++j) l.m[i][j] += u[i] * u[j];
      }
      ++l.units;
      if (L + 1 == kLevels) break;
      Level& up = lv_[L + 1];
      for (int i = 0; i < 4; ++i) up.part[i] += u[i];
      if (++up.pending < 2) break;
      for (int i = 0; i < 4; ++i) {
        u[i] = up.part[i];
        up.part[i] = 0;
      }
      up.pending = 0;
    }
  }
  double ratio() const {
    return (Na_ > 0 && Nb_ > 0 && Sb_ != 0) ? (Sa_ / Na_) / (Sb_ / Nb_) : kNaN;
  }
  double error_at(int level) const {
    const Level& l = lv_[level];
    const double R = ratio();
    if (!std::isfinite(R) || l.units < 2 || l.tot[1] <= 0 || l.tot[3] <= 0) return kNaN;
    const double Ma = Sa_ / Na_, Mb = Sb_ / Nb_;
    const double f = double(l.units) / double(l.units - 1);
    const double va =
        f * (l.m[0][0] - 2 * Ma * l.m[0][1] + Ma * Ma * l.m[1][1]) / (l.tot[1] * l.tot[1]);
    const double vb =
        f * (l.m[2][2] - 2 * Mb * l.m[2][3] + Mb * Mb * l.m[3][3]) / (l.tot[3] * l.tot[3]);
    const double cab = f * (l.m[0][2] - Mb * l.m[0][3] - Ma * l.m[1][2] + Ma * Mb * l.m[1][3]) /
                       (l.tot[1] * l.tot[3]);
    const double rel2 = va / (Ma * Ma) + vb / (Mb * Mb) - 2 * cab / (Ma * Mb);
    return std::fabs(R) * std::sqrt(std::max(0.0, rel2));
  }
  double error() const {
    double e = error_at(0);
    if (!std::isfinite(e)) return e;
    for (int L = 1; L < kLevels && lv_[L].units >= RatioAccumulator::kMinBlocks; ++L) {
      const double x = error_at(L);
      if (std::isfinite(x)) e = std::max(e, x);
    }
    return e;
  }

 private:
  struct Level {
    double m[4][4] = {};  // upper triangle of sum u_i u_j, u = (s_a, n_a, s_b, n_b)
    double tot[4] = {};
    long units = 0;
    double part[4] = {};
    int pending = 0;
  };
  double Sa_ = 0, Na_ = 0, Sb_ = 0, Nb_ = 0;
  Level lv_[kLevels];
};

// q-quantile (0..1) by linear interpolation; NaN for an empty input. Reorders `v`.
double quantile(std::vector<double>& v, double q);
double median(std::vector<double> v);

// Error of a ratio a/b of independent quantities (first-order propagation).
inline double ratio_error(double a, double ea, double b, double eb) {
  const double r = a / b;
  return std::fabs(r) * std::sqrt((ea / a) * (ea / a) + (eb / b) * (eb / b));
}

// MSER-m truncation (White 1997): the series is cut into batches of m values; the truncation
// d* minimises MSER(d) = sum_{i>=d} (y_i - mean_d)^2 / (B - d)^2 over the batch means y,
// searched over d <= B - 5 batches. `reached` is false when d* lies in the second half of the
// series (no clear steady state; index is then clamped to the half).
struct Truncation {
  std::size_t index = 0;  // first sample of the steady part
  bool reached = false;
  std::size_t batch = 1;
};
Truncation mser_truncation(const std::vector<double>& x, std::size_t batch);

// "1.868(3)": value with its standard error in the last digits (one significant digit of the
// error, two when the leading one is 1). Falls back to "v +- e" for non-finite errors.
std::string format_uncertainty(double value, double error);

// Compact number formatting for human output ("%.4g").
std::string fmt(double v, int precision = 4);

}  // namespace hf::analysis
