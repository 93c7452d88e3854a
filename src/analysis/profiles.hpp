// Analysis stage: the centre and wall speed profiles against rho, their power-law fits and local
// exponents, and the Local Mass Flow Index I_LMF = v_w / v_c with its error
// (docs/analysis.md, stage 6), from pass 2's profile accumulators.
#pragma once

#include <vector>

#include "analysis/field.hpp"
#include "analysis/fit.hpp"
#include "analysis/stats.hpp"

namespace hf::analysis {

struct Profiles {
  // Per profile bin; NaN where a bin has fewer than min_samples samples.
  std::vector<double> rho, v_c, v_c_err, v_w, v_w_err, lmf, lmf_err, n_local_c, n_local_w;
  PowerLawFit fit_c, fit_w;  // v = a rho^-n over [fit_lo, fit_hi]
  // I_LMF over the fit range: extremes (and where), sum over the bins.
  double lmf_min, lmf_max, lmf_rho_min, lmf_rho_max, lmf_sum = 0;
  int lmf_bins = 0;
};

// c, w: the centre and wall profiles (same bins); lmf_ratio: per bin, the ratio of the wall's
// to the centre's mean with its blocked error.
Profiles build_profiles(const ProfileAccumulator& c, const ProfileAccumulator& w,
                        const std::vector<RatioOfMeans>& lmf_ratio, int min_samples, double fit_lo,
                        double fit_hi);

}  // namespace hf::analysis
