#include "analysis/binning.hpp"

#include <cmath>
#include <limits>

namespace hf::analysis {

namespace {

// Where a grain above the orifice plane counts, shared by both passes: its field cell and
// profile bin (-1: none) and its centre, wall and Mass Flow Index regions.
struct Place {
  Spherical sp;
  Vec3 vs;  // spherical velocity components
  int cell, bin;
  bool centre, wall, mfi_c, mfi_w;
};

Place place(Vec3 x, Vec3 v, const Regions& R, const Ranges& rg, const ProfileAccumulator& prof) {
  const Spherical sp = to_spherical(x);
  const double ax = axis_distance(x), wd = wall_distance(sp, R.phi_w);
  const bool in_mfi = sp.rho >= rg.mfi_lo && sp.rho <= rg.mfi_hi;
  return Place{sp,
               spherical_components(x, v),
               rg.grid.index(sp.rho, sp.phi, R.phi_slack),
               prof.bin_of(sp.rho),
               ax <= R.center_w,
               wd <= R.wall_w,
               in_mfi && ax <= rg.mfi_cw,
               in_mfi && wd <= rg.mfi_ww};
}

// Quantity "velocity": the mean direction (unit, spherical components) of every field cell, of
// every cell's 3x3 block, profile bin and Mass Flow Index region over the window.
struct Directions {
  std::vector<Vec3> cell, block, c, w;
  Vec3 mfi_c{}, mfi_w{};
};

Directions mean_directions(const SnapshotSource& source, std::size_t k0, std::size_t k1,
                           const Regions& R, const Ranges& rg, const ProfileAccumulator& prof) {
  const PolarGrid& grid = rg.grid;
  Directions d;
  d.cell.assign(grid.cells(), Vec3{});
  d.c.assign(rg.prof_bins, Vec3{});
  d.w.assign(rg.prof_bins, Vec3{});
  source(k0, k1, [&](std::size_t, const Snapshot& s) {
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (s.position[i].z < R.z_o) continue;
      const Place g = place(s.position[i], s.velocity[i], R, rg, prof);
      if (g.cell >= 0) d.cell[g.cell] += g.vs;
      if (g.bin >= 0 && g.centre) d.c[g.bin] += g.vs;
      if (g.bin >= 0 && g.wall) d.w[g.bin] += g.vs;
      if (g.mfi_c) d.mfi_c += g.vs;
      if (g.mfi_w) d.mfi_w += g.vs;
    }
  });
  auto unit = [](Vec3 v) {
    const double n = norm(v);
    return n > 0 ? (1.0 / n) * v : Vec3{};
  };
  d.block.resize(grid.cells());
  for (int c = 0; c < grid.cells(); ++c) {
    Vec3 sum{};
    grid.for_block(c, [&](int k) { sum += d.cell[k]; });
    d.block[c] = unit(sum);
  }
  for (Vec3& u : d.cell) u = unit(u);
  for (Vec3& u : d.c) u = unit(u);
  for (Vec3& u : d.w) u = unit(u);
  d.mfi_c = unit(d.mfi_c);
  d.mfi_w = unit(d.mfi_w);
  return d;
}

// Ends an error unit of every accumulator (the ratios first: they read the units' sums).
void close_unit(Binned& b, int prof_bins) {
  b.field.close_unit();
  for (int i = 0; i < prof_bins; ++i)
    b.lmf_ratio[i].close_unit(b.prof_w.bin(i).unit_sum(), b.prof_w.bin(i).unit_count(),
                              b.prof_c.bin(i).unit_sum(), b.prof_c.bin(i).unit_count());
  b.mfi_ratio.close_unit(b.mfi_w.unit_sum(), b.mfi_w.unit_count(), b.mfi_c.unit_sum(),
                         b.mfi_c.unit_count());
  b.prof_c.close_unit();
  b.prof_w.close_unit();
  b.mfi_c.close_unit();
  b.mfi_w.close_unit();
}

}  // namespace

Binned bin_steady(const SnapshotSource& source, std::size_t k0, std::size_t k1, std::size_t S,
                  const Regions& R, const Ranges& rg, const std::string& quantity, int error_block,
                  int jackknife_blocks) {
  const PolarGrid& grid = rg.grid;
  const int prof_bins = rg.prof_bins;
  Binned out{FieldAccumulator(grid),
             ProfileAccumulator(grid.rho_lo, rg.prof_bin, prof_bins),
             ProfileAccumulator(grid.rho_lo, rg.prof_bin, prof_bins),
             {},
             {},
             {},
             std::vector<RatioOfMeans>(prof_bins),
             std::vector<double>(S, kNaN),
             0,
             0,
             {}};
  // Jackknife batches: snapshot k of the window goes to batch (k - k0) B / (k1 - k0), so the
  // batches are consecutive and differ in length by at most one snapshot.
  const std::size_t window = k1 > k0 ? k1 - k0 : 0;
  const int B =
      jackknife_blocks > 0 && window >= std::size_t(jackknife_blocks) ? jackknife_blocks : 0;
  if (jackknife_blocks > 0 && B == 0)
    out.warnings.push_back("fewer snapshots in the steady window than jackknife blocks (" +
                           std::to_string(jackknife_blocks) +
                           "): the fits' errors are theirs alone");
  out.jackknife_blocks = B;
  out.prof_c.set_batches(B);
  out.prof_w.set_batches(B);
  // Quantity "velocity", the paper's |<v>| (the modulus of the mean velocity of a cell's or a
  // bin's grains): a first pass over the window finds the mean direction u of every field cell,
  // profile bin and Mass Flow Index region; each grain then counts with its velocity along its
  // cell's or bin's u. The mean of that is exactly <v> . u = |<v>|, and every error and ratio
  // below applies unchanged (to first order, the delta method's error of the modulus).
  const bool velocity = quantity == "velocity", radial = quantity == "radial";
  Directions dir;
  if (velocity) {
    dir = mean_directions(source, k0, k1, R, rg, out.prof_c);
    out.field.set_block_directions(std::move(dir.block));
  }
  int in_unit = 0;
  source(k0, k1, [&](std::size_t k, const Snapshot& s) {
    if (B > 0) {
      const int b = static_cast<int>((k - k0) * std::size_t(B) / window);
      out.prof_c.set_batch(b);
      out.prof_w.set_batch(b);
    }
    double bsum = 0, bn = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (s.position[i].z < R.z_o) continue;
      const Place g = place(s.position[i], s.velocity[i], R, rg, out.prof_c);
      const Vec3 vs = g.vs;
      const double q = radial ? -vs.x : norm(s.velocity[i]);
      // The grain's q in a cell, bin or region of mean direction u (velocity: its component
      // along u; the directions exist only then).
      auto along = [&](const std::vector<Vec3>& dirs, int k) {
        return velocity && k >= 0 ? dot(vs, dirs[k]) : q;
      };
      if (g.cell >= 0) out.field.add(g.cell, along(dir.cell, g.cell), vs.x, vs.y, vs.z);
      if (g.centre) out.prof_c.add(g.sp.rho, along(dir.c, g.bin));
      if (g.wall) out.prof_w.add(g.sp.rho, along(dir.w, g.bin));
      if (g.mfi_c) out.mfi_c.add(velocity ? dot(vs, dir.mfi_c) : q);
      if (g.mfi_w) out.mfi_w.add(velocity ? dot(vs, dir.mfi_w) : q);
      if (g.sp.rho >= rg.bulk_lo && g.sp.rho <= rg.bulk_hi) {
        bsum += norm(s.velocity[i]);
        bn += 1;
      }
    }
    out.bulk_speed[k] = bn > 0 ? bsum / bn : kNaN;
    if (++in_unit == error_block) {
      close_unit(out, prof_bins);
      in_unit = 0;
    }
  });
  if (in_unit > 0) close_unit(out, prof_bins);
  out.units = out.mfi_c.units();
  if (out.units < 2)
    out.warnings.push_back("fewer than 2 error units in the steady window: no standard errors");
  return out;
}

}  // namespace hf::analysis
