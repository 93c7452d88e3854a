#include "analysis/profiles.hpp"

#include <cmath>
#include <limits>

namespace hf::analysis {

Profiles build_profiles(const ProfileAccumulator& c, const ProfileAccumulator& w,
                        const std::vector<RatioOfMeans>& lmf_ratio, int min_samples, double fit_lo,
                        double fit_hi) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const int n = c.bins();
  Profiles p;
  for (auto* v : {&p.rho, &p.v_c, &p.v_c_err, &p.v_w, &p.v_w_err, &p.lmf, &p.lmf_err})
    v->assign(n, kNaN);
  for (int i = 0; i < n; ++i) {
    p.rho[i] = c.rho_mid(i);
    const bool okc = c.bin(i).count() >= min_samples;
    const bool okw = w.bin(i).count() >= min_samples;
    p.v_c[i] = okc ? c.bin(i).mean() : kNaN;
    p.v_c_err[i] = okc ? c.bin(i).error() : kNaN;
    p.v_w[i] = okw ? w.bin(i).mean() : kNaN;
    p.v_w_err[i] = okw ? w.bin(i).error() : kNaN;
    p.lmf[i] = (okc && okw && p.v_c[i] != 0) ? p.v_w[i] / p.v_c[i] : kNaN;
    p.lmf_err[i] = (okc && okw) ? lmf_ratio[i].error() : kNaN;
  }
  p.fit_c = fit_power_law(p.rho, p.v_c, p.v_c_err, fit_lo, fit_hi);
  p.fit_w = fit_power_law(p.rho, p.v_w, p.v_w_err, fit_lo, fit_hi);
  // The jackknife over the window's batches, where binning kept them.
  const auto jackknife = [&](PowerLawFit& f, const ProfileAccumulator& a,
                             const std::vector<double>& err) {
    std::vector<std::vector<double>> out(a.batches());
    for (int b = 0; b < a.batches(); ++b) out[b] = a.leave_out_means(b, min_samples);
    add_jackknife(f, p.rho, out, err, fit_lo, fit_hi);
  };
  jackknife(p.fit_c, c, p.v_c_err);
  jackknife(p.fit_w, w, p.v_w_err);
  p.n_local_c = local_exponent(p.rho, p.v_c, p.v_c_err, 2);
  p.n_local_w = local_exponent(p.rho, p.v_w, p.v_w_err, 2);
  p.lmf_min = p.lmf_max = p.lmf_rho_min = p.lmf_rho_max = kNaN;
  for (int i = 0; i < n; ++i) {
    const bool in_fit = p.rho[i] >= fit_lo && p.rho[i] <= fit_hi;
    if (!in_fit || !std::isfinite(p.lmf[i])) continue;
    if (!(p.lmf[i] >= p.lmf_min)) {
      p.lmf_min = p.lmf[i];
      p.lmf_rho_min = p.rho[i];
    }
    if (!(p.lmf[i] <= p.lmf_max)) {
      p.lmf_max = p.lmf[i];
      p.lmf_rho_max = p.rho[i];
    }
    p.lmf_sum += p.lmf[i];
    ++p.lmf_bins;
  }
  return p;
}

}  // namespace hf::analysis
