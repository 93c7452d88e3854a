#include "analysis/ranges.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "analysis/stats.hpp"

namespace hf::analysis {

namespace {

std::vector<double> finite_in(const std::vector<double>& v, std::size_t k0, std::size_t k1) {
  std::vector<double> out(v.begin() + k0, v.begin() + k1);
  out.erase(std::remove_if(out.begin(), out.end(), [](double x) { return !std::isfinite(x); }),
            out.end());
  return out;
}

// The free surface at the centre and the wall (medians over the window) and the top of the pile.
void free_surface(const PileSeries& p, Ranges& g) {
  g.surf_c = median(finite_in(p.surf_c, p.k0, p.k1));
  g.surf_w = median(finite_in(p.surf_w, p.k0, p.k1));
  const std::vector<double> stf = finite_in(p.rho_top, p.k0, p.k1);
  g.rho_top = stf.empty() ? kNaN : *std::max_element(stf.begin(), stf.end());
  if (!std::isfinite(g.rho_top))
    throw AnalysisError("no grains inside the hopper (z >= z_orifice) in the steady window");
}

// The (rho, phi) grid: from --rho-min (default the orifice centre) to --rho-max (default half a
// diameter above the pile), cells of --rho-cell (default d) or --rho-bins; phi bins square at
// the grid's middle rho unless --phi-bins.
PolarGrid polar_grid(const AnalyzeOptions& o, const HopperGeometry& H, const Regions& R,
                     double rho_top) {
  const double d = R.d;
  PolarGrid grid;
  grid.rho_lo = o.rho_min.set() ? o.rho_min.metres(d) : H.rho_orifice_axis();
  const double rho_hi_req = o.rho_max.set() ? o.rho_max.metres(d) : rho_top + 0.5 * d;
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
  return grid;
}

// Upturn guard: above the pile, grains falling from the reinsertion are fast again. The fit
// range ends one bin below the minimum of a coarse profile (steady snapshots) when the profile
// rises by more than 10 % above that minimum further up. Per region (centre, wall); NaN: none.
std::array<double, 2> upturns(const PileSeries& p, const Regions& R, double fit_lo,
                              int min_samples) {
  std::array<double, 2> up = {kNaN, kNaN};
  std::vector<std::array<double, 4>> tot;
  for (std::size_t k = p.k0; k < p.k1; ++k) {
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
      if (rho_b < fit_lo || n < min_samples) continue;
      const double v = tot[b][2 * r] / n;
      if (!(v >= vmin_r)) {
        vmin_r = v;
        rmin_r = rho_b;
        rises = false;
      } else if (v > 1.1 * vmin_r) {
        rises = true;
      }
    }
    if (rises) up[r] = rmin_r - R.d;
  }
  return up;
}

}  // namespace

Ranges find_ranges(const AnalyzeOptions& o, const HopperGeometry& H, const Regions& R,
                   const PileSeries& p) {
  const double d = R.d;
  Ranges g;
  free_surface(p, g);
  g.grid = polar_grid(o, H, R, g.rho_top);
  const PolarGrid& grid = g.grid;
  g.prof_bin = o.profile_bin.set() ? o.profile_bin.metres(d) : grid.drho;
  if (!(g.prof_bin > 0)) throw AnalysisError("--profile-bin must be positive");
  g.prof_bins = std::max(
      1, static_cast<int>(
             std::ceil((grid.rho_lo + grid.nr * grid.drho - grid.rho_lo) / g.prof_bin - 1e-9)));
  g.surface = std::isfinite(std::min(g.surf_c, g.surf_w))
                  ? std::min(g.surf_c, g.surf_w)
                  : (std::isfinite(g.surf_c) ? g.surf_c : g.rho_top);
  g.fit_lo = o.fit_rho_min.set() ? o.fit_rho_min.metres(d) : H.rho_orifice_wall() + 3 * d;
  g.upturn = upturns(p, R, g.fit_lo, o.min_samples);
  g.fit_hi = o.fit_rho_max.set() ? o.fit_rho_max.metres(d) : g.surface - 3 * d;
  if (!o.fit_rho_max.set())
    for (double u : g.upturn)
      if (std::isfinite(u)) g.fit_hi = std::min(g.fit_hi, u);
  if (!(g.fit_hi > g.fit_lo))
    g.warnings.push_back("fit range is empty (rho " + fmt(g.fit_lo) + " .. " + fmt(g.fit_hi) +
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
