#include "analysis/fit.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace hf::analysis {

namespace {

struct LogPoints {
  std::vector<double> x, y, w;  // ln rho, ln v, weight 1/sigma_lnv^2
  bool weighted = false;
};

LogPoints log_points(const std::vector<double>& rho, const std::vector<double>& v,
                     const std::vector<double>& v_err, std::size_t lo, std::size_t hi,
                     double rho_min, double rho_max) {
  LogPoints p;
  double min_rel = std::numeric_limits<double>::infinity();
  std::vector<double> rel;
  for (std::size_t i = lo; i < hi; ++i) {
    if (!(rho[i] >= rho_min && rho[i] <= rho_max)) continue;
    if (!(std::isfinite(v[i]) && v[i] > 0 && rho[i] > 0)) continue;
    const double e = i < v_err.size() ? v_err[i] : std::numeric_limits<double>::quiet_NaN();
    const double r = (std::isfinite(e) && e > 0) ? e / v[i] : 0.0;
    if (r > 0) min_rel = std::min(min_rel, r);
    p.x.push_back(std::log(rho[i]));
    p.y.push_back(std::log(v[i]));
    rel.push_back(r);
  }
  p.weighted = std::isfinite(min_rel);
  for (double r : rel) {
    const double s = p.weighted ? (r > 0 ? r : min_rel) : 1.0;
    p.w.push_back(1.0 / (s * s));
  }
  return p;
}

}  // namespace

PowerLawFit fit_power_law(const std::vector<double>& rho, const std::vector<double>& v,
                          const std::vector<double>& v_err, double rho_min, double rho_max) {
  PowerLawFit f;
  const LogPoints p = log_points(rho, v, v_err, 0, rho.size(), rho_min, rho_max);
  const int m = static_cast<int>(p.x.size());
  f.points = m;
  if (m < 3) {
    f.message = "fewer than 3 valid points in the fit range";
    return f;
  }
  Eigen::MatrixXd X(m, 2);
  Eigen::VectorXd y(m), w(m);
  for (int i = 0; i < m; ++i) {
    X(i, 0) = 1.0;
    X(i, 1) = p.x[i];
    y(i) = p.y[i];
    w(i) = p.w[i];
  }
  const Eigen::MatrixXd XtW = X.transpose() * w.asDiagonal();
  const Eigen::Matrix2d A = XtW * X;
  if (std::fabs(A.determinant()) < 1e-300) {
    f.message = "degenerate fit (all points at one rho)";
    return f;
  }
  const Eigen::Vector2d beta = A.ldlt().solve(XtW * y);
  const Eigen::Matrix2d cov = A.inverse();
  const Eigen::VectorXd r = y - X * beta;
  f.chi2 = (r.array().square() * w.array()).sum();
  f.chi2_red = f.chi2 / double(m - 2);
  // Scaled errors (gnuplot's "asymptotic standard errors", scipy's absolute_sigma=False): the
  // covariance is multiplied by chi2/dof, which absorbs scatter the input errors do not cover.
  // Without input errors that factor is the residual variance, the only estimate there is.
  const double scale = f.chi2_red;
  f.n = -beta(1);
  f.a = std::exp(beta(0));
  f.n_err_unscaled = p.weighted ? std::sqrt(cov(1, 1)) : std::sqrt(cov(1, 1) * scale);
  f.n_err_fit = f.n_err = std::sqrt(cov(1, 1) * scale);
  f.a_err = f.a * std::sqrt(cov(0, 0) * scale);
  f.rho_min = std::exp(*std::min_element(p.x.begin(), p.x.end()));
  f.rho_max = std::exp(*std::max_element(p.x.begin(), p.x.end()));
  f.sigma_from_2 = f.n_err > 0 ? (f.n - 2.0) / f.n_err : 0.0;
  f.ok = true;
  return f;
}

void add_jackknife(PowerLawFit& f, const std::vector<double>& rho,
                   const std::vector<std::vector<double>>& leave_out,
                   const std::vector<double>& v_err, double rho_min, double rho_max) {
  const int B = static_cast<int>(leave_out.size());
  if (!f.ok || B < 2) return;
  std::vector<double> n(B);
  for (int b = 0; b < B; ++b) {
    const PowerLawFit fb = fit_power_law(rho, leave_out[b], v_err, rho_min, rho_max);
    if (!fb.ok) return;
    n[b] = fb.n;
  }
  double mean = 0;
  for (double x : n) mean += x / B;
  double ss = 0;
  for (double x : n) ss += (x - mean) * (x - mean);
  f.n_err_jackknife = std::sqrt(double(B - 1) / B * ss);
  f.jackknife_blocks = B;
  f.n_err = std::max(f.n_err_fit, f.n_err_jackknife);
  f.sigma_from_2 = f.n_err > 0 ? (f.n - 2.0) / f.n_err : 0.0;
}

std::vector<double> local_exponent(const std::vector<double>& rho, const std::vector<double>& v,
                                   const std::vector<double>& v_err, int half_width) {
  std::vector<double> out(rho.size(), std::numeric_limits<double>::quiet_NaN());
  const auto inf = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < rho.size(); ++i) {
    if (!(std::isfinite(v[i]) && v[i] > 0)) continue;
    const std::size_t lo = i >= std::size_t(half_width) ? i - half_width : 0;
    const std::size_t hi = std::min(rho.size(), i + half_width + 1);
    const LogPoints p = log_points(rho, v, v_err, lo, hi, -inf, inf);
    if (p.x.size() < 3) continue;
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t k = 0; k < p.x.size(); ++k) {
      sw += p.w[k];
      sx += p.w[k] * p.x[k];
      sy += p.w[k] * p.y[k];
      sxx += p.w[k] * p.x[k] * p.x[k];
      sxy += p.w[k] * p.x[k] * p.y[k];
    }
    const double det = sw * sxx - sx * sx;
    if (det <= 0) continue;
    out[i] = -(sw * sxy - sx * sy) / det;
  }
  return out;
}

}  // namespace hf::analysis
