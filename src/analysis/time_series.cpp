#include "analysis/time_series.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>

#include "analysis/run_input.hpp"
#include "analysis/stats.hpp"

namespace hf::analysis {
namespace {

// Row order by id (snapshots are written sorted; this guards against other writers).
std::vector<std::size_t> id_order(const Snapshot& s) {
  std::vector<std::size_t> o(s.size());
  std::iota(o.begin(), o.end(), 0);
  if (!std::is_sorted(s.id.begin(), s.id.end()))
    std::sort(o.begin(), o.end(), [&](auto a, auto b) { return s.id[a] < s.id[b]; });
  return o;
}

// The grains' mean volume (the caller multiplies by the density) and mean diameter.
void grain_totals(const Snapshot& s, Pass1& p) {
  double m = 0, dsum = 0;
  for (double r : s.radius) {
    m += 4.0 / 3.0 * std::numbers::pi * r * r * r;
    dsum += 2 * r;
  }
  p.grains_first = s.size();
  if (s.size() > 0) {
    p.grain_mass = m / double(s.size());
    p.mean_diameter = dsum / double(s.size());
  }
}

// A snapshot's grains above the orifice plane: grains, mean and orifice-region speed, the free
// surface at the centre and the wall, the top of the pile, the coarse profiles.
void snapshot_series(const Snapshot& s, const Regions& R, Pass1& p) {
  double sum = 0, n = 0, osum = 0, on = 0;
  std::vector<double> rc, rw, rall;
  std::vector<std::array<double, 4>> cbins;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const Vec3 x = s.position[i];
    if (x.z < R.z_o) continue;
    const Spherical sp = to_spherical(x);
    const double v = norm(s.velocity[i]);
    sum += v;
    n += 1;
    if (x.z <= R.z_o + R.orifice_h) {
      osum += v;
      on += 1;
    }
    const bool in_c = axis_distance(x) <= R.center_w;
    const bool in_w = wall_distance(sp, R.phi_w) <= R.wall_w;
    if (in_c) rc.push_back(sp.rho);
    if (in_w) rw.push_back(sp.rho);
    if (in_c || in_w) {
      const std::size_t b = static_cast<std::size_t>(std::max(0.0, (sp.rho - R.z_o) / R.d));
      if (b < 10000) {
        if (b >= cbins.size()) cbins.resize(b + 1, {0, 0, 0, 0});
        if (in_c) {
          cbins[b][0] += v;
          cbins[b][1] += 1;
        }
        if (in_w) {
          cbins[b][2] += v;
          cbins[b][3] += 1;
        }
      }
    }
    rall.push_back(sp.rho);
  }
  p.t.push_back(s.time);
  p.n_hopper.push_back(n);
  p.speed.push_back(n > 0 ? sum / n : kNaN);
  p.orifice_speed.push_back(on > 0 ? osum / on : kNaN);
  p.surf_c.push_back(quantile(rc, 0.95));
  p.surf_w.push_back(quantile(rw, 0.95));
  p.rho_top.push_back(quantile(rall, 0.995));
  p.coarse.push_back(std::move(cbins));
}

// Grains crossing the orifice plane downwards since the previous snapshot (or crossing and
// reinserted in between: seen as a jump upwards of more than 5 d from inside the hopper).
class OrificeCrossings {
 public:
  // NaN for the first snapshot.
  double count(const Snapshot& s, const Regions& R) {
    const auto order = id_order(s);
    double c = first_ ? kNaN : 0;
    if (!first_) {
      std::size_t a = 0;
      for (std::size_t idx : order) {
        const std::uint32_t id = s.id[idx];
        while (a < prev_id_.size() && prev_id_[a] < id) ++a;
        if (a == prev_id_.size()) break;
        if (prev_id_[a] != id) continue;
        const double z0 = prev_z_[a], z1 = s.position[idx].z;
        if (z0 >= R.z_o && (z1 < R.z_o || z1 > z0 + 5 * R.d)) c += 1;
      }
    }
    first_ = false;
    prev_id_.resize(order.size());
    prev_z_.resize(order.size());
    for (std::size_t j = 0; j < order.size(); ++j) {
      prev_id_[j] = s.id[order[j]];
      prev_z_[j] = s.position[order[j]].z;
    }
    return c;
  }

 private:
  bool first_ = true;
  std::vector<std::uint32_t> prev_id_;
  std::vector<double> prev_z_;
};

}  // namespace

Pass1 first_pass(const SnapshotSource& source, std::size_t S, const Regions& R) {
  Pass1 p;
  OrificeCrossings crossings;
  source(0, S, [&](std::size_t k, const Snapshot& s) {
    if (k == 0) grain_totals(s, p);
    snapshot_series(s, R, p);
    p.flux_count.push_back(crossings.count(s, R));
    p.flux_dt.push_back(k == 0 ? kNaN : s.time - p.t[k - 1]);
  });
  return p;
}

}  // namespace hf::analysis
