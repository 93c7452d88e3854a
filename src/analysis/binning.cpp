#include "analysis/binning.hpp"

#include <cmath>
#include <limits>

namespace hf::analysis {

Binned bin_steady(const SnapshotSource& source, std::size_t k0, std::size_t k1, std::size_t S,
                  const Regions& R, const Ranges& rg, const std::string& quantity,
                  int error_block) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const PolarGrid& grid = rg.grid;
  const int prof_bins = rg.prof_bins;
  const double mfi_lo = rg.mfi_lo, mfi_hi = rg.mfi_hi, mfi_cw = rg.mfi_cw, mfi_ww = rg.mfi_ww;
  const double bulk_lo = rg.bulk_lo, bulk_hi = rg.bulk_hi;
  Binned out{FieldAccumulator(grid),
             ProfileAccumulator(grid.rho_lo, rg.prof_bin, prof_bins),
             ProfileAccumulator(grid.rho_lo, rg.prof_bin, prof_bins),
             {},
             {},
             {},
             std::vector<RatioOfMeans>(prof_bins),
             std::vector<double>(S, kNaN),
             0,
             {}};
  FieldAccumulator& field = out.field;
  ProfileAccumulator &prof_c = out.prof_c, &prof_w = out.prof_w;
  RatioAccumulator &mfi_c = out.mfi_c, &mfi_w = out.mfi_w;
  RatioOfMeans& mfi_ratio = out.mfi_ratio;
  std::vector<RatioOfMeans>& lmf_ratio = out.lmf_ratio;
  std::vector<double>& bulk_speed = out.bulk_speed;
  // Quantity "velocity", the paper's |<v>| (the modulus of the mean velocity of a cell's or a
  // bin's grains): a first pass over the window finds the mean direction u (spherical
  // components) of every field cell, profile bin and Mass Flow Index region; each grain then
  // counts with its velocity along its cell's or bin's u. The mean of that is exactly
  // <v> . u = |<v>|, and every error and ratio below applies unchanged (to first order, the
  // delta method's error of the modulus).
  const bool velocity = quantity == "velocity";
  // Where a grain above the orifice plane counts, shared by both passes: its field cell and
  // profile bin (-1: none) and its centre, wall and Mass Flow Index regions.
  struct Place {
    Spherical sp;
    Vec3 vs;  // spherical velocity components
    int cell, bin;
    bool centre, wall, mfi_c, mfi_w;
  };
  auto place = [&](Vec3 x, Vec3 v) {
    const Spherical sp = to_spherical(x);
    const double ax = axis_distance(x), wd = wall_distance(sp, R.phi_w);
    const bool in_mfi = sp.rho >= mfi_lo && sp.rho <= mfi_hi;
    return Place{sp,
                 spherical_components(x, v),
                 grid.index(sp.rho, sp.phi, R.phi_slack),
                 prof_c.bin_of(sp.rho),
                 ax <= R.center_w,
                 wd <= R.wall_w,
                 in_mfi && ax <= mfi_cw,
                 in_mfi && wd <= mfi_ww};
  };
  std::vector<Vec3> dir_cell, dir_c(velocity ? prof_bins : 0), dir_w(velocity ? prof_bins : 0);
  Vec3 dir_mfi_c{}, dir_mfi_w{};
  if (velocity) {
    dir_cell.assign(grid.cells(), Vec3{});
    {
      source(k0, k1, [&](std::size_t, const Snapshot& s) {
        for (std::size_t i = 0; i < s.size(); ++i) {
          if (s.position[i].z < R.z_o) continue;
          const Place g = place(s.position[i], s.velocity[i]);
          if (g.cell >= 0) dir_cell[g.cell] += g.vs;
          if (g.bin >= 0 && g.centre) dir_c[g.bin] += g.vs;
          if (g.bin >= 0 && g.wall) dir_w[g.bin] += g.vs;
          if (g.mfi_c) dir_mfi_c += g.vs;
          if (g.mfi_w) dir_mfi_w += g.vs;
        }
      });
    }
    auto unit = [](Vec3 v) {
      const double n = norm(v);
      return n > 0 ? (1.0 / n) * v : Vec3{};
    };
    std::vector<Vec3> block(grid.cells());
    for (int c = 0; c < grid.cells(); ++c) {
      Vec3 sum{};
      grid.for_block(c, [&](int k) { sum += dir_cell[k]; });
      block[c] = unit(sum);
    }
    field.set_block_directions(std::move(block));
    for (Vec3& u : dir_cell) u = unit(u);
    for (Vec3& u : dir_c) u = unit(u);
    for (Vec3& u : dir_w) u = unit(u);
    dir_mfi_c = unit(dir_mfi_c);
    dir_mfi_w = unit(dir_mfi_w);
  }
  const bool radial = quantity == "radial";
  int in_unit = 0;
  auto close_all = [&] {
    field.close_unit();
    for (int i = 0; i < prof_bins; ++i)
      lmf_ratio[i].close_unit(prof_w.bin(i).unit_sum(), prof_w.bin(i).unit_count(),
                              prof_c.bin(i).unit_sum(), prof_c.bin(i).unit_count());
    mfi_ratio.close_unit(mfi_w.unit_sum(), mfi_w.unit_count(), mfi_c.unit_sum(),
                         mfi_c.unit_count());
    prof_c.close_unit();
    prof_w.close_unit();
    mfi_c.close_unit();
    mfi_w.close_unit();
    in_unit = 0;
  };
  {
    source(k0, k1, [&](std::size_t k, const Snapshot& s) {
      double bsum = 0, bn = 0;
      for (std::size_t i = 0; i < s.size(); ++i) {
        if (s.position[i].z < R.z_o) continue;
        const Place g = place(s.position[i], s.velocity[i]);
        const Vec3 vs = g.vs;
        const double q = radial ? -vs.x : norm(s.velocity[i]);
        // The grain's q in a cell, bin or region of mean direction u (velocity: its component
        // along u; the directions exist only then).
        auto along = [&](const std::vector<Vec3>& dirs, int k) {
          return velocity && k >= 0 ? dot(vs, dirs[k]) : q;
        };
        if (g.cell >= 0) field.add(g.cell, along(dir_cell, g.cell), vs.x, vs.y, vs.z);
        if (g.centre) prof_c.add(g.sp.rho, along(dir_c, g.bin));
        if (g.wall) prof_w.add(g.sp.rho, along(dir_w, g.bin));
        if (g.mfi_c) mfi_c.add(velocity ? dot(vs, dir_mfi_c) : q);
        if (g.mfi_w) mfi_w.add(velocity ? dot(vs, dir_mfi_w) : q);
        const Spherical& sp = g.sp;
        if (sp.rho >= bulk_lo && sp.rho <= bulk_hi) {
          bsum += norm(s.velocity[i]);
          bn += 1;
        }
      }
      bulk_speed[k] = bn > 0 ? bsum / bn : kNaN;
      if (++in_unit == error_block) close_all();
    });
  }
  if (in_unit > 0) close_all();
  out.units = mfi_c.units();
  if (out.units < 2)
    out.warnings.push_back("fewer than 2 error units in the steady window: no standard errors");
  return out;
}

}  // namespace hf::analysis
