#include "scene/scene.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "contact_table.hpp"
#include "io/packing.hpp"
#include "scene/hopper_fill.hpp"
#include "scene/initial_overlap.hpp"

namespace hf {

namespace {
constexpr double kDeg = M_PI / 180.0;

// In a hopper scene wall 0 is the plug (a plane at the orifice), the last wall is the cone.
bool is_hopper(const SceneSpec& s) {
  return s.hopper.has_value();
}
}  // namespace

void build_structure(const SceneSpec& s, Engine& e) {
  e.settings = s.engine;
  const int nm = static_cast<int>(s.materials.size());
  e.params = ParamTable(nm);
  for (int a = 0; a < nm; ++a)
    for (int b = a; b < nm; ++b) e.params.set(a, b, combine(s.materials[a], s.materials[b]));
  e.walls = WallSet{};
  if (is_hopper(s)) {
    const HopperSpec& h = *s.hopper;
    ConeWall cone{h.alpha_deg * kDeg, h.orifice, h.height, h.wall_material, true};
    e.walls.planes.push_back({{0, 0, cone.z_orifice()}, {0, 0, 1}, h.wall_material, true});
    e.walls.cones.push_back(cone);
  }
  for (const PlaneSpec& p : s.planes) e.walls.planes.push_back({p.point, p.normal, p.material});
  for (const ConeSpec& c : s.cones)
    e.walls.cones.push_back({c.alpha_deg * kDeg, c.orifice, c.height, c.material, true});
}

namespace {

// Ids count on from the largest so far; n more must stay below the wall keys.
void check_id_room(const SceneSpec& s, std::uint64_t next, std::size_t n, const std::string& what) {
  if (next + n > kWallKeyBase) {
    std::ostringstream m;
    m << s.source_path << ": " << what << ": grain ids would pass 4294901759 (2^32 - 65537; "
      << "wall keys live above): the packing file's ids leave no room for " << n << " more";
    throw ConfigError(m.str());
  }
}

// The [packing] file's grains, with their own ids; *resolved gets the file as read.
PackingGrains add_packing_grains(const SceneSpec& s, ParticleArrays& P, std::uint64_t& next,
                                 PackingSpec* resolved) {
  const PackingSpec& ps = *s.packing;
  PackingGrains pk = read_packing(ps, s.materials[ps.material], s.source_path);
  const double density = s.materials[ps.material].density;
  for (std::size_t k = 0; k < pk.size(); ++k) {
    P.add(pk.id[k], pk.pos[k], pk.vel[k], pk.omega[k], pk.radius[k], density,
          static_cast<std::uint8_t>(ps.material));
    next = std::max<std::uint64_t>(next, pk.id[k] + 1ull);
  }
  if (resolved) {
    *resolved = ps;
    resolved->format = pk.format;
    if (pk.format == "csv") resolved->time = pk.time;
    resolved->digest = pk.digest;
  }
  return pk;
}

// [lattice]: count grains on a cubic lattice in the box, radii and velocities jittered.
void add_lattice_grains(const SceneSpec& s, ParticleArrays& P, std::uint64_t& next) {
  const LatticeSpec& l = *s.lattice;
  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double rmax = l.radius * (1 + l.radius_spread);
  const int nx = static_cast<int>((l.hi.x - l.lo.x - 2 * rmax) / l.spacing) + 1;
  const int ny = static_cast<int>((l.hi.y - l.lo.y - 2 * rmax) / l.spacing) + 1;
  const int nz = static_cast<int>((l.hi.z - l.lo.z - 2 * rmax) / l.spacing) + 1;
  const std::size_t fit = nx > 0 && ny > 0 && nz > 0 ? std::size_t(nx) * ny * nz : 0;
  if (fit < l.count) {
    std::ostringstream m;
    m << s.source_path << ": key 'lattice.count' = " << l.count << ": only " << fit
      << " sites of spacing " << l.spacing << " m fit in the box; enlarge box_max or lower "
      << "lattice.spacing";
    throw ConfigError(m.str());
  }
  check_id_room(s, next, l.count, "[lattice]");
  for (std::size_t k = 0; k < l.count; ++k) {
    const int ix = k % nx, iy = (k / nx) % ny, iz = static_cast<int>(k / (std::size_t(nx) * ny));
    const Vec3 x{l.lo.x + rmax + ix * l.spacing, l.lo.y + rmax + iy * l.spacing,
                 l.lo.z + rmax + iz * l.spacing};
    const double r = l.radius * (1 + l.radius_spread * u(rng));
    const Vec3 v{l.velocity * u(rng), l.velocity * u(rng), l.velocity * u(rng)};
    P.add(static_cast<std::uint32_t>(next++), x, v, {}, r, s.materials[l.material].density,
          static_cast<std::uint8_t>(l.material));
  }
}

// Explicit grains [first, end) (the packing file's from first, the [[particle]] tables' from
// first_table) may start in contact (a settled packing), up to max_initial_overlap of the
// smaller radius; a deeper overlap is a scene error naming both grains, not physics. (Overlaps
// with walls are the run's check_health after init.)
void check_start_overlaps(const SceneSpec& s, const ParticleArrays& P, std::size_t first,
                          std::size_t first_table, std::size_t end,
                          const std::optional<PackingGrains>& pk) {
  const std::vector<Vec3> x(P.pos.begin() + first, P.pos.begin() + end);
  const std::vector<double> r(P.radius.begin() + first, P.radius.begin() + end);
  const auto f = find_excess_overlap(x, r, s.max_initial_overlap);
  if (!f) return;
  auto grain = [&](std::size_t k) {
    std::ostringstream o;
    const std::size_t at = first + k;
    o << "grain " << at << " (id " << P.id[at] << ", ";
    if (at < first_table) {
      o << pk->origin(at - first);
    } else {
      const std::size_t t = at - first_table;
      o << "particle[" << t << "]";
      if (s.particles[t].line) o << " at line " << s.particles[t].line;
    }
    return o.str() + ")";
  };
  std::ostringstream m;
  m.precision(6);
  const double d = norm(x[f->i] - x[f->j]);
  m << s.source_path << ": " << grain(f->i) << " and " << grain(f->j) << " start overlapping by "
    << f->overlap << " m, " << f->relative << " of the smaller radius "
    << std::min(r[f->i], r[f->j]) << " m (centres " << d << " m apart, radii sum "
    << r[f->i] + r[f->j] << " m); key 'scene.max_initial_overlap' allows " << s.max_initial_overlap
    << " of the smaller radius";
  if (f->pairs > 1) m << " (" << f->pairs << " pairs exceed it; this is the deepest)";
  m << ". Move the grains apart or raise scene.max_initial_overlap (below 0.2)";
  throw ConfigError(m.str());
}

}  // namespace

void add_scene_grains(const SceneSpec& s, Engine& e, PackingSpec* resolved) {
  ParticleArrays& P = e.particles;
  // Ids count on from the largest so far: 0..N-1 in order when there is no packing file.
  std::uint64_t next = 0;
  for (const std::uint32_t id : P.id) next = std::max<std::uint64_t>(next, id + 1ull);
  const std::size_t first = P.size();
  std::optional<PackingGrains> pk;
  if (s.packing) pk = add_packing_grains(s, P, next, resolved);
  const std::size_t first_table = P.size();
  check_id_room(s, next, s.particles.size(), "[[particle]] tables");
  for (const ParticleSpec& p : s.particles)
    P.add(static_cast<std::uint32_t>(next++), p.position, p.velocity, p.angular_velocity, p.radius,
          s.materials[p.material].density, static_cast<std::uint8_t>(p.material));
  const std::size_t explicit_end = P.size();
  if (s.lattice) add_lattice_grains(s, P, next);
  if (s.hopper) {
    const HopperSpec& h = *s.hopper;
    const ConeWall& cone = e.walls.cones.front();
    const auto sites =
        cone_lattice(cone, h.lattice_spacing, h.radius * (1 + h.radius_spread), h.grains);
    add_hopper_grains(e, sites, h.radius, h.radius_spread, s.materials[h.material].density,
                      h.fill_velocity, s.seed, static_cast<std::uint8_t>(h.material));
  }
  check_start_overlaps(s, P, first, first_table, explicit_end, pk);
}

std::optional<HopperController> make_hopper_controller(const SceneSpec& s, const Engine& e) {
  if (!s.hopper) return std::nullopt;
  return HopperController(s, 0, static_cast<int>(e.walls.planes.size()));
}

HopperController::HopperController(const SceneSpec& s, int plug_wall, int cone_wall)
    : h_(*s.hopper),
      dt_(s.engine.dt),
      plug_wall_(plug_wall),
      cone_wall_(cone_wall),
      rng_(s.seed ^ 0x5EED5EEDull) {
  const double ta = std::tan(h_.alpha_deg * kDeg);
  z_o_ = 0.5 * h_.orifice * ta;
  z_top_ = z_o_ + h_.height;
  opening_step_ = std::llround(h_.opening_time / dt_);
  period_steps_ = std::max<std::int64_t>(1, std::llround(h_.reinsertion_interval / dt_));
  clog_steps_ = std::max<std::int64_t>(1, std::llround(h_.clog_time / dt_));
  // Not opened yet even when opening_step_ == 0: after_step() opens at the first step, removing
  // the plug (marking it opened here left the plug in place for the whole run).
  st_.last_exit_step = opening_step_;
}

std::size_t HopperController::grains_in_hopper(const Engine& e) const {
  std::size_t n = 0;
  for (const Vec3& x : e.particles.pos) n += x.z >= z_o_;
  return n;
}

bool HopperController::after_step(Engine& e, Event& ev) {
  const std::int64_t s = e.step_count;
  if (!st_.opened && s >= opening_step_) {
    st_.opened = true;
    e.walls.planes[plug_wall_].enabled = false;
    ev = {};
    ev.time = e.time();
    ev.opened_now = true;
    return true;
  }
  if (!st_.opened || s <= opening_step_ || (s - opening_step_) % period_steps_ != 0) return false;
  ev = {};
  ev.time = e.time();
  ev.reinserted = reinsert(e);
  st_.discharged += ev.reinserted;
  if (ev.reinserted > 0) st_.last_exit_step = s;
  if (!st_.clogged && s - st_.last_exit_step >= clog_steps_) {
    st_.clogged = true;
    ev.clog_detected = true;
  }
  if (ev.reinserted > 0) st_.clogged = false;  // flow resumed
  ev.in_hopper = grains_in_hopper(e);
  return true;
}

std::int64_t HopperController::next_event_step(std::int64_t step) const {
  if (!st_.opened) return std::max(step + 1, opening_step_);
  if (step < opening_step_ + period_steps_) return opening_step_ + period_steps_;
  return step + period_steps_ - (step - opening_step_) % period_steps_;
}

// Every grain more than one diameter below the orifice goes back to the material (on its local
// surface, or above its highest grain: HopperSpec::reinsertion), at rest, with no contact
// history.
int HopperController::reinsert(Engine& e) {
  ParticleArrays& P = e.particles;
  const std::size_t n = P.size();
  std::vector<std::size_t> out, solid;
  double z_surf = z_o_;
  for (std::size_t k = 0; k < n; ++k) {
    if (P.pos[k].z < z_o_ - 2 * h_.radius) {
      out.push_back(k);
    } else {
      z_surf = std::max(z_surf, P.pos[k].z);
      solid.push_back(k);
    }
  }
  if (out.empty()) return 0;
  if (h_.reinsertion == "top")
    place_on_top(e, out, z_surf);
  else
    place_on_surface(e, out, std::move(solid), z_surf);
  for (std::size_t k : out) {
    P.vel[k] = P.omega[k] = Vec3{};
    for (int d = 0; d < kDerivs; ++d) P.derivs.set(static_cast<Deriv>(d), k, Vec3{});
    P.derivs.set(Deriv::kAcc, k, e.settings.gravity);
  }
  // Histories of moved grains end here: their contacts no longer exist.
  std::vector<std::uint8_t> moved(n, 0);
  for (std::size_t k : out) moved[k] = 1;
  e.forget_grains(moved);
  return static_cast<int>(out.size());
}

namespace {
[[noreturn]] void no_place(double t, std::uint32_t id, double z_top) {
  std::ostringstream m;
  m << "reinsertion at t = " << t << " s: no free place for grain " << id
    << " on top of the material below the hopper top (z = " << z_top
    << " m); raise hopper.height or lower hopper.grains";
  throw GeometryError(m.str());
}
}  // namespace

// "top": at a random spot of a band above the highest grain that overlaps nothing.
void HopperController::place_on_top(Engine& e, const std::vector<std::size_t>& out, double z_surf) {
  ParticleArrays& P = e.particles;
  const std::size_t n = P.size();
  const double rmax = h_.radius * (1 + h_.radius_spread);
  // Grains near the top are the only ones a new grain could touch.
  std::vector<std::size_t> near;
  for (std::size_t k = 0; k < n; ++k)
    if (P.pos[k].z >= z_o_ - 2 * h_.radius && P.pos[k].z > z_surf - 4 * rmax) near.push_back(k);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double ta = std::tan(h_.alpha_deg * kDeg);
  double band = z_surf;  // lowest height of the band new grains go into
  for (std::size_t k : out) {
    const double r = P.radius[k];
    bool placed = false;
    for (int attempt = 0; attempt < 20000 && !placed; ++attempt) {
      if (attempt > 0 && attempt % 500 == 0) band += rmax;  // this layer is full: go up
      // Give up only when the whole band is above the top: a draw that pokes out says nothing
      // about the lower part of the band.
      if (band > z_top_ - r) break;
      const double z = band + 2 * rmax * u(rng_);
      if (z > z_top_ - r) continue;
      const double rc = z / ta - rmax * 1.5;  // keep clear of the wall
      if (rc <= 0) continue;
      const double rr = rc * std::sqrt(u(rng_)), th = 2 * M_PI * u(rng_);
      const Vec3 x{rr * std::cos(th), rr * std::sin(th), z};
      // 1.5 rmax horizontally is less than r along the wall's normal below ~42 degrees.
      if (e.walls.gap(cone_wall_, x).d < r) continue;
      bool free = true;
      for (std::size_t m : near)
        if (norm2(P.pos[m] - x) < (P.radius[m] + r) * (P.radius[m] + r)) {
          free = false;
          break;
        }
      if (!free) continue;
      P.pos[k] = x;
      near.push_back(k);
      placed = true;
    }
    if (!placed) no_place(e.time(), P.id[k], z_top_);
  }
}

// "surface": a random point (x, y), uniform over the cross-section at the height of the highest
// grain, dropped vertically onto the material: the grain is placed at the height where it first
// touches a grain below (just clear of it, 1e-6 r), and the point is drawn again when the drop
// would meet the wall first or leave the hopper's top. Each placed grain is material for the
// next.
void HopperController::place_on_surface(Engine& e, const std::vector<std::size_t>& out,
                                        std::vector<std::size_t> solid, double z_surf) {
  ParticleArrays& P = e.particles;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double ta = std::tan(h_.alpha_deg * kDeg);
  for (std::size_t k : out) {
    const double r = P.radius[k];
    const double rc = z_surf / ta - r;  // the cone's radius at z_surf, less the grain's
    bool placed = false;
    for (int attempt = 0; attempt < 20000 && !placed && rc > 0; ++attempt) {
      const double rr = rc * std::sqrt(u(rng_)), th = 2 * M_PI * u(rng_);
      const double x = rr * std::cos(th), y = rr * std::sin(th);
      double z = -1.0;  // m; the landing height of the centre, < 0: nothing below
      for (std::size_t m : solid) {
        const double dx = P.pos[m].x - x, dy = P.pos[m].y - y, s = P.radius[m] + r;
        const double h2 = s * s - (dx * dx + dy * dy);
        if (h2 > 0) z = std::max(z, P.pos[m].z + std::sqrt(h2));
      }
      if (z < 0) continue;  // nothing below this point (a hole down to the orifice)
      z += 1e-6 * r;
      if (z > z_top_ - r) continue;
      if (rr >= z / ta) continue;  // below the cone's wall at this radius: it meets the wall first
      const Vec3 pos{x, y, z};
      if (e.walls.gap(cone_wall_, pos).d < r) continue;  // the wall is met before the material
      P.pos[k] = pos;
      solid.push_back(k);
      placed = true;
    }
    if (!placed) no_place(e.time(), P.id[k], z_top_);
  }
}

HopperController::State HopperController::state() const {
  State s = st_;
  std::ostringstream o;
  o << rng_;
  s.rng = o.str();
  return s;
}

void HopperController::restore(const State& st) {
  st_ = st;
  std::istringstream i(st.rng);
  i >> rng_;
}

}  // namespace hf
