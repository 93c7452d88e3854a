#include "analysis/ranges.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "analysis/stats.hpp"

namespace hf::analysis {

Ranges find_ranges(const AnalyzeOptions& o, const HopperGeometry& H, const Regions& R,
                   const PileSeries& p) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const std::size_t k0 = p.k0, k1 = p.k1;
  const double d = R.d;
  Ranges g;
  std::vector<std::string>& warnings = g.warnings;
  std::vector<double> sc(p.surf_c.begin() + k0, p.surf_c.begin() + k1),
      sw(p.surf_w.begin() + k0, p.surf_w.begin() + k1),
      st(p.rho_top.begin() + k0, p.rho_top.begin() + k1);
  auto finite_only = [](std::vector<double> v) {
    v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }),
            v.end());
    return v;
  };
  g.surf_c = median(finite_only(sc));
  g.surf_w = median(finite_only(sw));
  std::vector<double> stf = finite_only(st);
  g.rho_top = stf.empty() ? kNaN : *std::max_element(stf.begin(), stf.end());
  if (!std::isfinite(g.rho_top))
    throw AnalysisError("no grains inside the hopper (z >= z_orifice) in the steady window");

  PolarGrid& grid = g.grid;
  grid.rho_lo = o.rho_min.set() ? o.rho_min.metres(d) : H.rho_orifice_axis();
  const double rho_hi_req = o.rho_max.set() ? o.rho_max.metres(d) : g.rho_top + 0.5 * d;
  if (!(rho_hi_req > grid.rho_lo)) throw AnalysisError("--rho-max must exceed --rho-min");
  if (o.rho_bins > 0 && o.rho_cell.set())
    throw AnalysisError("give either --rho-bins or --rho-cell, not both");
  if (o.rho_bins > 0) {
    grid.nr = o.rho_bins;
    grid.drho = (rho_hi_req - grid.rho_lo) / grid.nr;
  } else {
    grid.drho = o.rho_cell.set() ? o.rho_cell.metres(d) : d;
    if (!(grid.drho > 0)) throw AnalysisError("--rho-cell must be positive");
    grid.nr =
        std::max(1, static_cast<int>(std::ceil((rho_hi_req - grid.rho_lo) / grid.drho - 1e-9)));
  }
  if (grid.nr > 100000) throw AnalysisError("grid too fine (more than 100000 rho bins)");
  if (o.phi_bins > 0) {
    grid.np = o.phi_bins;
  } else {
    const double rho_mid = grid.rho_lo + 0.5 * grid.nr * grid.drho;
    grid.np = std::max(12, static_cast<int>(std::lround(R.phi_w * rho_mid / grid.drho)));
  }
  grid.dphi = R.phi_w / grid.np;

  g.prof_bin = o.profile_bin.set() ? o.profile_bin.metres(d) : grid.drho;
  if (!(g.prof_bin > 0)) throw AnalysisError("--profile-bin must be positive");
  g.prof_bins = std::max(
      1, static_cast<int>(
             std::ceil((grid.rho_lo + grid.nr * grid.drho - grid.rho_lo) / g.prof_bin - 1e-9)));

  g.surface = std::isfinite(std::min(g.surf_c, g.surf_w))
                  ? std::min(g.surf_c, g.surf_w)
                  : (std::isfinite(g.surf_c) ? g.surf_c : g.rho_top);
  g.fit_lo = o.fit_rho_min.set() ? o.fit_rho_min.metres(d) : H.rho_orifice_wall() + 3 * d;
  // Upturn guard: above the pile, grains falling from the reinsertion are fast again. The fit
  // range ends one bin below the minimum of a coarse profile (steady snapshots) when the profile
  // rises by more than 10 % above that minimum further up.
  g.upturn = {kNaN, kNaN};
  {
    std::vector<std::array<double, 4>> tot;
    for (std::size_t k = k0; k < k1; ++k) {
      if (p.coarse[k].size() > tot.size()) tot.resize(p.coarse[k].size(), {0, 0, 0, 0});
      for (std::size_t b = 0; b < p.coarse[k].size(); ++b)
        for (int q = 0; q < 4; ++q) tot[b][q] += p.coarse[k][b][q];
    }
    for (int r = 0; r < 2; ++r) {
      double vmin_r = kNaN, rmin_r = kNaN;
      bool rises = false;
      for (std::size_t b = 0; b < tot.size(); ++b) {
        const double rho_b = R.z_o + (double(b) + 0.5) * R.d;
        const double n = tot[b][2 * r + 1];
        if (rho_b < g.fit_lo || n < o.min_samples) continue;
        const double v = tot[b][2 * r] / n;
        if (!(v >= vmin_r)) {
          vmin_r = v;
          rmin_r = rho_b;
          rises = false;
        } else if (v > 1.1 * vmin_r) {
          rises = true;
        }
      }
      if (rises) g.upturn[r] = rmin_r - R.d;
    }
  }
  g.fit_hi = o.fit_rho_max.set() ? o.fit_rho_max.metres(d) : g.surface - 3 * d;
  if (!o.fit_rho_max.set())
    for (double u : g.upturn)
      if (std::isfinite(u)) g.fit_hi = std::min(g.fit_hi, u);
  if (!(g.fit_hi > g.fit_lo))
    warnings.push_back("fit range is empty (rho " + fmt(g.fit_lo) + " .. " + fmt(g.fit_hi) +
                       " m): the pile is too shallow for the default; set --fit-rho-min/max");
  g.mfi_lo = o.mfi_rho_min.set() ? o.mfi_rho_min.metres(d) : g.fit_lo;
  g.mfi_hi = o.mfi_rho_max.set() ? o.mfi_rho_max.metres(d) : g.fit_hi;
  g.mfi_cw = o.mfi_center_width.set() ? o.mfi_center_width.metres(d) : R.center_w;
  g.mfi_ww = o.mfi_wall_width.set() ? o.mfi_wall_width.metres(d) : R.wall_w;
  g.bulk_lo =
      o.bulk_rho_min.set() ? o.bulk_rho_min.metres(d) : g.fit_lo + (g.fit_hi - g.fit_lo) / 3;
  g.bulk_hi =
      o.bulk_rho_max.set() ? o.bulk_rho_max.metres(d) : g.fit_lo + 2 * (g.fit_hi - g.fit_lo) / 3;
  return g;
}

}  // namespace hf::analysis
