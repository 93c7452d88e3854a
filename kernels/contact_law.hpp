// The paper's contact laws (Model section of the reference paper; Poeschel & Schwager):
//   normal:     f_n = E_eff sqrt(R_eff) sqrt(xi) (xi + A dxi/dt),  F_n = max(0, f_n)
//   tangential: f_0 = -k_t zeta - gamma_t v_t (Cundall-Strack spring zeta);
//               static while |f_0| <= mu_s F_n, else dynamic |F_t| = mu_d F_n along f_0.
// Laws are policy types so a kernel templated on them pays nothing for disabled physics.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "contact_table.hpp"
#include "vec3.hpp"

namespace hf {

// Interaction parameters of one material pair (grain-grain or grain-wall), SI units.
struct PairParams {
  double E_eff = 0;    // Pa, effective elastic coefficient (E_i^-1 + E_j^-1)^-1
  double A = 0;        // s, normal dissipation constant
  double k_t = 0;      // N/m, tangential spring stiffness
  double gamma_t = 0;  // kg/s, tangential damping
  double mu_s = 0;     // static friction coefficient
  double mu_d = 0;     // dynamic friction coefficient
};

// Dense table of PairParams over material indices.
class ParamTable {
 public:
  ParamTable() = default;
  explicit ParamTable(int n) : n_(n), p_(static_cast<std::size_t>(n) * n) {}
  int materials() const { return n_; }
  const PairParams& get(int a, int b) const { return p_[static_cast<std::size_t>(a) * n_ + b]; }
  void set(int a, int b, const PairParams& p) {
    p_[static_cast<std::size_t>(a) * n_ + b] = p;
    p_[static_cast<std::size_t>(b) * n_ + a] = p;
  }

 private:
  int n_ = 0;
  std::vector<PairParams> p_;
};

// Hertz normal force with sqrt(xi) dxi/dt damping, clamped at zero (no attraction).
template <bool kDamped>
struct HertzNormal {
  static constexpr bool kHasDamping = kDamped;
  // xi: overlap (m) > 0; xi_dot: d(xi)/dt (m/s); sqrt_reff: sqrt(R_eff) (m^0.5). Returns F_n >= 0
  // (N).
  static HF_INLINE double force(const PairParams& p, double xi, double xi_dot, double sqrt_reff) {
    const double s = p.E_eff * sqrt_reff * std::sqrt(xi);
    const double fn = kDamped ? s * (xi + p.A * xi_dot) : s * xi;
    return fn > 0.0 ? fn : 0.0;
  }
  // The dashpot's coefficient c (kg/s) of the implicit-damping integrator over the step's cell
  // (integrators.hpp). The dashpot force is kE sqrt(xi) A dxi/dt = dG/dt with
  // G(x) = (2/3) A kE x^(3/2), so its impulse over any motion is the change of G, whatever the
  // velocity did on the way. The kick at a step's node (overlap xi, approach rate xi_dot at the
  // half step before it) stands for the cell [lo, hi] between the midpoints of the drifts on
  // either side: lo = xi - (dt/2) xi_dot, hi = xi + (dt/2) u with u the rate after the kick.
  // c is the secant (G(hi) - G(lo)) / (hi - lo), so the kicks' dashpot impulses sum to the exact
  // G differences; u comes from two trapezoidal steps of the contact as an isolated pair
  // (inv_meff = 1/m_i + 1/m_j, 1/m for a wall). For a contact that starts at this step (fresh)
  // G(lo) is taken as G(0) = 0: the onset between the nodes is in this cell. rx = sqrt(xi),
  // s = kE rx. c is bounded by 2 A kE sqrt(max(xi, lo, hi)) (an inconsistent fresh cell, such
  // as two grains placed in contact, can have hi - lo -> 0); the secant of the convex G never
  // exceeds A kE sqrt(max(lo, hi)) otherwise.
  // The secant over [lo, hi] of G = g x^(3/2) (g = (2/3) A kE), with a = sqrt(hi), b = sqrt(lo)
  // (0 where lo does not count: lo_in false), capped at 3 g max(a, root_floor).
  static HF_INLINE double cell_secant(double g, double root_floor, double lo, double hi, double b,
                                      bool lo_in) {
    const bool hi_in = hi > 0.0;
    const double a = hi_in ? std::sqrt(hi) : 0.0;
    const double r = lo_in && hi_in ? g * ((a * a + a * b + b * b) / (a + b))
                                    : g * ((a * a * a - b * b * b) / (hi - lo));
    const double rp = r > 0.0 ? r : 0.0;  // also NaN -> 0
    const double m = a > root_floor ? a : root_floor;
    const double lim = (3.0 * g) * m;
    return rp < lim ? rp : lim;
  }
  static HF_INLINE double cell_damping(const PairParams& p, double kE, double xi, double rx,
                                       double xi_dot, double dt, double inv_meff, bool fresh) {
    const double g = (2.0 / 3.0) * p.A * kE;
    const double hdt = 0.5 * dt;
    const double lo = xi - hdt * xi_dot;
    const bool lo_in = lo > 0.0 && !fresh;  // a fresh contact takes G(lo) = G(0) = 0
    const double b = lo_in ? std::sqrt(lo) : 0.0;
    const double root_floor = rx > b ? rx : b;  // max(sqrt(xi), b) for the cap
    const double fel = (kE * rx) * xi;
    const double c1 = cell_secant(g, root_floor, lo, xi + hdt * xi_dot, b, lo_in);
    const double f1 = fel + c1 * xi_dot;
    const double u1 =
        f1 > 0.0 ? xi_dot - (dt * f1 * inv_meff) / (1.0 + hdt * c1 * inv_meff) : xi_dot;
    return cell_secant(g, root_floor, lo, xi + hdt * u1, b, lo_in);
  }
  // Elastic energy stored in the contact (J): integral of the elastic part.
  static inline double energy(const PairParams& p, double xi, double sqrt_reff) {
    return 0.4 * p.E_eff * sqrt_reff * xi * xi * std::sqrt(xi);
  }
};

// Cundall-Strack tangential spring with static and dynamic friction.
// zeta is the spring of the contact, kept in the current tangent plane: before each update it is
// projected onto the plane normal to n and rescaled to its old length (the contact turns, the
// spring turns with it).
// Static and dynamic regimes with hysteresis, as two coefficients mean: a sticking contact starts
// to slide when |f_0| > mu_s F_n; a sliding contact slides on, with |F_t| = mu_d F_n along f_0,
// until |f_0| <= mu_d F_n (the slip has stopped or reversed), when it sticks again. While
// sliding the spring is shortened so that the static formula gives exactly the sliding force,
// zeta = -(F_t + gamma_t v_t) / k_t (MercuryDPM's and LAMMPS's rule). Without the sliding state a
// contact would re-stick every step after the shortening and slide at (mu_s + mu_d) / 2 on
// average, not mu_d.
struct CundallStrack {
  static constexpr bool kHasFriction = true;
  // n: unit normal; v_t: tangential relative velocity (m/s); fn: clamped normal force (N);
  // dt: time step (s). Updates zeta (m) and state (ContactState); returns the tangential force
  // F_t (N) in the sense of f_0.
  static HF_INLINE Vec3 force(const PairParams& p, Vec3 n, Vec3 v_t, double fn, double dt,
                              Vec3& zeta, std::uint8_t& state) {
    const double old_len2 = norm2(zeta);
    if (old_len2 > 0.0) {
      Vec3 zt = zeta - dot(zeta, n) * n;
      const double new_len2 = norm2(zt);
      zeta = new_len2 > 0.0 ? std::sqrt(old_len2 / new_len2) * zt : Vec3{};
    }
    zeta += dt * v_t;
    Vec3 f0 = -p.k_t * zeta - p.gamma_t * v_t;
    const double f0_len2 = norm2(f0);
    const double limit = (state == kSliding ? p.mu_d : p.mu_s) * fn;
    if (f0_len2 <= limit * limit) {  // static regime
      state = kSticking;
      return f0;
    }
    state = kSliding;  // dynamic regime
    const double f0_len = std::sqrt(f0_len2);
    const Vec3 ft = (p.mu_d * fn / f0_len) * f0;
    zeta = (-1.0 / p.k_t) * (ft + p.gamma_t * v_t);
    return ft;
  }
};

// No tangential force at all (frictionless grains): the kernel skips torques and history.
struct Frictionless {
  static constexpr bool kHasFriction = false;
  static HF_INLINE Vec3 force(const PairParams&, Vec3, Vec3, double, double, Vec3&,
                              std::uint8_t& state) {
    state = kSticking;
    return {};
  }
};

template <class Normal, class Tangential>
struct ContactLaw {
  using NormalLaw = Normal;
  using TangentialLaw = Tangential;
};

using PaperLaw = ContactLaw<HertzNormal<true>, CundallStrack>;

// Result of one contact, the force acting on the "j" side (the partner the normal points to).
struct ContactForce {
  Vec3 force;  // N, on j; -force acts on i
  Vec3 ft;     // N, tangential part (for torques)
  double fn;   // N, clamped normal magnitude
};

// Evaluates one contact between i and j. n: unit vector from i to j; xi: overlap (m);
// v_rel: velocity of j's contact point relative to i's (m/s). zeta and state are the contact's
// history (state kApart for a contact that starts now); both are updated.
// The tangential part of a contact whose clamped normal force is c.fn (vn = v_rel . n).
template <class Law>
HF_INLINE void add_tangential(ContactForce& c, const PairParams& p, Vec3 n, Vec3 v_rel, double vn,
                              double dt, Vec3& zeta, std::uint8_t& state) {
  c.force = c.fn * n;
  if constexpr (Law::TangentialLaw::kHasFriction) {
    const Vec3 v_t = v_rel - vn * n;
    c.ft = Law::TangentialLaw::force(p, n, v_t, c.fn, dt, zeta, state);
    c.force += c.ft;
  } else {
    state = kSticking;
  }
}

template <class Law>
HF_INLINE ContactForce contact_force(const PairParams& p, Vec3 n, double xi, Vec3 v_rel,
                                     double sqrt_reff, double dt, Vec3& zeta, std::uint8_t& state) {
  const double vn = dot(v_rel, n);
  const double xi_dot = -vn;  // approaching (vn < 0) increases the overlap
  ContactForce c;
  c.fn = Law::NormalLaw::force(p, xi, xi_dot, sqrt_reff);
  add_tangential<Law>(c, p, n, v_rel, vn, dt, zeta, state);
  return c;
}

// The same for the implicit-damping integrator: the normal force's dashpot takes the cell's
// coefficient (HertzNormal::cell_damping), F_n = max(0, s xi + c xi_dot), and c is returned in
// cd for the damping block (0 where F_n is clamped, or without damping). inv_meff: 1/m_i + 1/m_j
// (1/m for a wall). A contact whose state is kApart starts at this step.
template <class Law>
HF_INLINE ContactForce contact_force_implicit(const PairParams& p, Vec3 n, double xi, Vec3 v_rel,
                                              double sqrt_reff, double dt, double inv_meff,
                                              Vec3& zeta, std::uint8_t& state, double& cd) {
  const double vn = dot(v_rel, n);
  const double xi_dot = -vn;
  ContactForce c;
  if constexpr (Law::NormalLaw::kHasDamping) {
    const double kE = p.E_eff * sqrt_reff, rx = std::sqrt(xi);
    const double cc =
        Law::NormalLaw::cell_damping(p, kE, xi, rx, xi_dot, dt, inv_meff, state == kApart);
    const double f = (kE * rx) * xi + cc * xi_dot;
    c.fn = f > 0.0 ? f : 0.0;
    cd = c.fn > 0.0 ? cc : 0.0;  // a clamped force does not depend on the velocity
  } else {
    c.fn = Law::NormalLaw::force(p, xi, xi_dot, sqrt_reff);
    cd = 0.0;
  }
  add_tangential<Law>(c, p, n, v_rel, vn, dt, zeta, state);
  return c;
}

}  // namespace hf
