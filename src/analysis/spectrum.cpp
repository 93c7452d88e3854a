#include "analysis/spectrum.hpp"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "analysis/stats.hpp"

namespace hf::analysis {

void detrend_linear(std::vector<double>& x) {
  const std::size_t n = x.size();
  if (n < 2) {
    if (n == 1) x[0] = 0;
    return;
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = double(i);
    sx += t;
    sy += x[i];
    sxx += t * t;
    sxy += t * x[i];
  }
  const double N = double(n);
  const double slope = (N * sxy - sx * sy) / (N * sxx - sx * sx);
  const double icpt = (sy - slope * sx) / N;
  for (std::size_t i = 0; i < n; ++i) x[i] -= icpt + slope * double(i);
}

namespace {

constexpr int kGuard = 2;  // bins either side of k left out of its background, and a peak's width
// Adjacent Hann-windowed ordinates of white noise are correlated (power correlation 4/9 at lag
// 1, 1/36 at lag 2), so n ordinates carry about n / 1.94 independent ones.
constexpr double kHannDofFactor = 1.0 + 2 * (4.0 / 9.0) + 2 * (1.0 / 36.0);

// s.frequency and s.psd: the one-sided PSD of the detrended, Hann-windowed series (FFTW).
void periodogram(const std::vector<double>& input, double dt, Spectrum& s) {
  const int N = s.n;
  std::vector<double> x = input;
  detrend_linear(x);
  double sw2 = 0;
  for (int i = 0; i < N; ++i) {
    const double w = 0.5 * (1 - std::cos(2 * std::numbers::pi * i / double(N - 1)));
    x[i] *= w;
    sw2 += w * w;
  }
  const int K = N / 2 + 1;
  fftw_complex* out = fftw_alloc_complex(K);
  fftw_plan plan = fftw_plan_dft_r2c_1d(N, x.data(), out, FFTW_ESTIMATE);
  fftw_execute(plan);
  s.df = 1.0 / (N * dt);
  s.nyquist = 0.5 / dt;
  s.frequency.resize(K);
  s.psd.resize(K);
  for (int k = 0; k < K; ++k) {
    const double p = out[k][0] * out[k][0] + out[k][1] * out[k][1];
    const bool edge = k == 0 || (N % 2 == 0 && k == N / 2);
    s.frequency[k] = k * s.df;
    s.psd[k] = (edge ? 1.0 : 2.0) * p * dt / sw2;
  }
  fftw_destroy_plan(plan);
  fftw_free(out);
}

struct Background {
  double level = kNaN;  // S-hat at the bin
  double nu = 0;        // its equivalent number of independent ordinates (0: none)
};

// The background at bin k of the tested band [lo, hi], from a window of 2W+1 bins about k
// (shifted, not cut, at the ends of the band so that the edge bins get as many points as the
// others), without the kGuard bins either side of k. wx, wy, wp: scratch.
Background background_at(const Spectrum& s, int k, int lo, int hi, int W, std::vector<double>& wx,
                         std::vector<double>& wy, std::vector<double>& wp) {
  wx.clear();
  wy.clear();
  wp.clear();
  int j0 = k - W, j1 = k + W;
  if (j0 < lo) {
    j1 = std::min(hi, j1 + (lo - j0));
    j0 = lo;
  }
  if (j1 > hi) {
    j0 = std::max(lo, j0 - (j1 - hi));
    j1 = hi;
  }
  for (int j = j0; j <= j1; ++j)
    if (std::abs(j - k) > kGuard && s.psd[j] > 0) {
      wx.push_back(std::log(s.frequency[j]));
      wy.push_back(std::log(s.psd[j]));
      wp.push_back(s.psd[j]);
    }
  // Shape: straight line in (ln f, ln P), refitted once without the points more than 3 above
  // it (other peaks). Level: mean of P / shape over the points kept.
  double a = 0, b = 0;
  bool ok = false;
  for (int pass = 0; pass < 2; ++pass) {
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t q = 0; q < wx.size(); ++q) {
      if (pass == 1 && wy[q] > a + b * wx[q] + 3) continue;
      sw += 1;
      sx += wx[q];
      sy += wy[q];
      sxx += wx[q] * wx[q];
      sxy += wx[q] * wy[q];
    }
    if (sw < 4) break;
    const double det = sw * sxx - sx * sx;
    if (det > 1e-12 * sw * sw) {
      b = (sw * sxy - sx * sy) / det;
      a = (sy - b * sx) / sw;
    } else {
      b = 0;
      a = sy / sw;
    }
    ok = true;
  }
  if (!ok) return {};
  double level = 0, n = 0, sx = 0, sxx = 0;
  for (std::size_t q = 0; q < wx.size(); ++q) {
    if (wy[q] > a + b * wx[q] + 3) continue;
    level += wp[q] / std::exp(a + b * wx[q]);
    n += 1;
    sx += wx[q];
    sxx += wx[q] * wx[q];
  }
  if (n < 4) return {};
  const double xk = std::log(s.frequency[k]);
  // Relative variance of the estimate: the level (mean of n ordinates) plus the slope's
  // uncertainty carried to x_k (Var ln P = pi^2/6), both inflated by the correlation of
  // neighbouring ordinates. nu = 1 / relative variance: n / 1.94 mid-window, fewer where
  // the line is extrapolated towards the band ends.
  const double xm = sx / n, Sxx = sxx - n * xm * xm;
  double rel = 1.0 / n;
  if (Sxx > 1e-12) rel += (std::numbers::pi * std::numbers::pi / 6) * (xk - xm) * (xk - xm) / Sxx;
  return {level / n * std::exp(a + b * xk), 1.0 / (kHannDofFactor * rel)};
}

// P / S-hat, S-hat an average of nu independent exponential ordinates, follows F(2, 2 nu):
// Prob(ratio > r) = (1 + r/nu)^-nu.
double tail(double r, double nu) {
  return std::exp(-nu * std::log1p(r / nu));
}

// The local maxima of the band above their threshold, strongest first; M: the bins tested.
void find_peaks(Spectrum& s, const std::vector<double>& nu, int lo, int hi, double M) {
  const int K = static_cast<int>(s.psd.size());
  for (int k = lo; k <= hi; ++k) {
    const double b = s.background[k];
    if (!(b > 0) || !(s.psd[k] > s.threshold[k])) continue;
    if (k > 0 && s.psd[k - 1] > s.psd[k]) continue;
    if (k + 1 < K && s.psd[k + 1] > s.psd[k]) continue;
    SpectralPeak p;
    p.bin = k;
    p.psd = s.psd[k];
    p.background = b;
    p.ratio = s.psd[k] / b;
    p.false_alarm_probability = -std::expm1(M * std::log1p(-tail(p.ratio, nu[k])));
    double delta = 0;
    if (k - 1 >= 0 && k + 1 < K && s.psd[k - 1] > 0 && s.psd[k + 1] > 0) {
      const double a = std::log(s.psd[k - 1]), c = std::log(s.psd[k]), d = std::log(s.psd[k + 1]);
      const double den = a - 2 * c + d;
      if (den < 0) delta = std::clamp(0.5 * (a - d) / den, -0.5, 0.5);
    }
    p.frequency_hz = (k + delta) * s.df;
    double excess = 0;
    for (int j = std::max(0, k - kGuard); j <= std::min(K - 1, k + kGuard); ++j) {
      const double bj = std::isfinite(s.background[j]) ? s.background[j] : b;
      excess += s.psd[j] - bj;
    }
    p.amplitude = std::sqrt(2 * std::max(0.0, excess) * s.df);
    s.peaks.push_back(p);
  }
  std::sort(s.peaks.begin(), s.peaks.end(),
            [](const SpectralPeak& a, const SpectralPeak& b) { return a.ratio > b.ratio; });
}

}  // namespace

Spectrum power_spectrum(const std::vector<double>& input, double dt, const SpectrumOptions& o) {
  Spectrum s;
  s.n = static_cast<int>(input.size());
  s.dt = dt;
  if (s.n < 16 || !(dt > 0)) {
    s.message = "series too short for a spectrum (" + std::to_string(s.n) + " samples)";
    return s;
  }
  periodogram(input, dt, s);
  const int N = s.n, K = N / 2 + 1;
  // Tested bins: min_bin .. last bin below Nyquist.
  const int lo = std::max(1, o.min_bin);
  const int hi = (N % 2 == 0) ? N / 2 - 1 : N / 2;  // inclusive
  s.tested_bins = std::max(0, hi - lo + 1);
  if (s.tested_bins < 1) return s;
  const int W =
      o.background_half_width > 0 ? o.background_half_width : std::max(8, s.tested_bins / 16);
  s.background.assign(K, kNaN);
  std::vector<double> nu(K, 0.0);
  std::vector<double> wx, wy, wp;
  for (int k = lo; k <= hi; ++k) {
    const Background bg = background_at(s, k, lo, hi, W, wx, wy, wp);
    if (bg.nu == 0) continue;
    s.background[k] = bg.level;
    nu[k] = bg.nu;
  }
  const double M = s.tested_bins;
  const double F = std::clamp(o.false_alarm, 1e-12, 0.5);
  // Per-bin probability p such that 1 - (1 - p)^M = F; the threshold R* = nu (p^(-1/nu) - 1)
  // solves tail(R*, nu) = p.
  const double p_bin = -std::expm1(std::log1p(-F) / M);
  auto threshold = [&](double v) { return v * std::expm1(-std::log(p_bin) / v); };
  double nu_sum = 0;
  int cnt = 0;
  s.threshold.assign(K, kNaN);
  for (int k = lo; k <= hi; ++k)
    if (nu[k] > 0) {
      nu_sum += nu[k];
      ++cnt;
      s.threshold[k] = threshold(nu[k]) * s.background[k];
    }
  s.threshold_ratio = cnt ? threshold(nu_sum / cnt) : kNaN;
  find_peaks(s, nu, lo, hi, M);
  return s;
}

}  // namespace hf::analysis
