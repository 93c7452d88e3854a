// Power-law fits v = a rho^-n by weighted linear least squares in log-log space (Eigen).
#pragma once

#include <limits>
#include <string>
#include <vector>

namespace hf::analysis {

struct PowerLawFit {
  bool ok = false;
  std::string message;  // why the fit was not done, when !ok
  int points = 0;
  double rho_min = 0, rho_max = 0;  // abscissae actually used
  double a = 0, a_err = 0;          // prefactor (units of v times m^n)
  double n = 0;                     // exponent
  // The reported standard error: the larger of n_err_fit and n_err_jackknife (when there is one).
  double n_err = 0;
  double n_err_fit = 0;       // the fit's, scaled by sqrt(chi2/dof)
  double n_err_unscaled = 0;  // from the input errors alone
  // Block jackknife over the window (NaN when not done): it sees what the fit cannot, the
  // profile's shape fluctuating as a whole (neighbouring bins move together, so the residuals
  // stay small) and over times longer than the per-bin blocking reaches.
  double n_err_jackknife = std::numeric_limits<double>::quiet_NaN();
  int jackknife_blocks = 0;
  double chi2 = 0, chi2_red = 0;
  // (n - 2) / n_err: distance from the incompressible exponent in standard errors.
  double sigma_from_2 = 0;
};

// Fits ln v = ln a - n ln rho to the points with rho in [rho_min, rho_max], finite v > 0 and,
// when any error is positive, weights 1/(err/v)^2; points with non-positive or missing error get
// the smallest positive relative error present. With no errors at all the fit is unweighted
// and the scaled error comes from the residual scatter alone. Needs >= 3 points.
PowerLawFit fit_power_law(const std::vector<double>& rho, const std::vector<double>& v,
                          const std::vector<double>& v_err, double rho_min, double rho_max);

// Block jackknife of the exponent: n_b is the fit with the same abscissae, errors and range to
// the profile without block b (leave_out[b]); Var = (B-1)/B sum_b (n_b - mean n_b)^2. Sets
// n_err_jackknife, jackknife_blocks and the reported n_err = max(n_err_fit, n_err_jackknife) of
// a successful fit `f`; leaves it unchanged when B < 2 or any leave-one-out fit fails.
void add_jackknife(PowerLawFit& f, const std::vector<double>& rho,
                   const std::vector<std::vector<double>>& leave_out,
                   const std::vector<double>& v_err, double rho_min, double rho_max);

// Local exponent -d ln v / d ln rho at each point from a weighted linear fit over the
// `half_width` neighbours on either side (NaN where fewer than 3 valid points are in reach).
std::vector<double> local_exponent(const std::vector<double>& rho, const std::vector<double>& v,
                                   const std::vector<double>& v_err, int half_width);

}  // namespace hf::analysis
