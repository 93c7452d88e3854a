// Particle state as a structure of arrays. Index order is the storage order (Morton-sorted at
// every neighbour rebuild); `id` is the persistent identity that survives re-sorts.
#pragma once

#include <cstdint>
#include <iterator>
#include <numeric>
#include <vector>

#include "aligned.hpp"
#include "vec3.hpp"

namespace hf {

// The higher time derivatives the integrators carry: acceleration, jerk and snap of the
// position (m/s^2, m/s^3, m/s^4) and of the angular velocity (rad/s^2, ^3, ^4).
enum class Deriv : int { kAcc, kJerk, kSnap, kAlpha, kAjerk, kAsnap };
constexpr int kDerivs = 6;

// One line (64 bytes) of each of the six derivatives, for 8 consecutive components of the flat
// arrays (x, y, z of grain after grain).
struct alignas(64) DerivBlock {
  double f[kDerivs][8];
};

// The six derivatives of every grain, interleaved by blocks of 8 components: component q of
// derivative d is blocks[q / 8].f[d][q % 8]. The integrator's pass then streams one array where
// it streamed six (a layer's Gear update on this VM, 20000 grains from the last-level cache:
// 6.0 instead of 9.0 ns per grain); Verlet, which reads acc and alpha only, touches only their
// lines.
struct GearDerivs {
  std::vector<DerivBlock> blocks;

  static std::size_t blocks_for(std::size_t n) { return (3 * n + 7) / 8; }
  // Grows or shrinks to n grains; new components are 0.
  void resize(std::size_t n) { blocks.resize(blocks_for(n)); }
  HF_INLINE double& at(Deriv d, std::size_t q) {
    return blocks[q >> 3].f[static_cast<int>(d)][q & 7];
  }
  HF_INLINE double at(Deriv d, std::size_t q) const {
    return blocks[q >> 3].f[static_cast<int>(d)][q & 7];
  }
  HF_INLINE Vec3 get(Deriv d, std::size_t k) const {
    return {at(d, 3 * k), at(d, 3 * k + 1), at(d, 3 * k + 2)};
  }
  HF_INLINE void set(Deriv d, std::size_t k, Vec3 v) {
    at(d, 3 * k) = v.x;
    at(d, 3 * k + 1) = v.y;
    at(d, 3 * k + 2) = v.z;
  }
  // One derivative of grains 0 .. n - 1 as a plain array (checkpoints, tests), and back.
  std::vector<Vec3> column(Deriv d, std::size_t n) const {
    std::vector<Vec3> v(n);
    for (std::size_t k = 0; k < n; ++k) v[k] = get(d, k);
    return v;
  }
  void set_column(Deriv d, const std::vector<Vec3>& v) {
    for (std::size_t k = 0; k < v.size(); ++k) set(d, k, v[k]);
  }
};

struct ParticleArrays {
  // Translation: position and velocity (m, m/s); rotation: angular velocity (rad/s). Their
  // higher derivatives are in `derivs` (Gear keeps all of them; Verlet uses acc and alpha only).
  // A sphere's orientation never enters a force, so the rotation angle itself is not integrated
  // (it would cost a fifth of the rotational Gear traffic for nothing).
  Vec3Array pos, vel, omega;
  GearDerivs derivs;
  Vec3Array force, torque;                                  // N, N m; accumulated each step
  std::vector<double> radius, mass, inv_mass, inv_inertia;  // m, kg, 1/kg, 1/(kg m^2)
  std::vector<std::uint32_t> id;
  std::vector<std::uint8_t> material;

  std::size_t size() const { return pos.size(); }

  // Adds a sphere of uniform density at rest unless velocities are given.
  void add(std::uint32_t pid, Vec3 x, Vec3 v, Vec3 w, double r, double density, std::uint8_t mat) {
    const double m = density * 4.0 / 3.0 * M_PI * r * r * r;
    const double inertia = 0.4 * m * r * r;
    const std::size_t k = pos.size();
    pos.push_back(x);
    vel.push_back(v);
    omega.push_back(w);
    derivs.resize(k + 1);
    for (int d = 0; d < kDerivs; ++d) derivs.set(static_cast<Deriv>(d), k, {});
    force.push_back({});
    torque.push_back({});
    radius.push_back(r);
    mass.push_back(m);
    inv_mass.push_back(1.0 / m);
    inv_inertia.push_back(1.0 / inertia);
    id.push_back(pid);
    material.push_back(mat);
  }

  // Applies a permutation: new index k holds old particle order[k]. Orphaned worksharing: inside
  // a parallel region the threads share the copy (one pass over every array into its own
  // scratch, then one swap), outside it runs serially. The scratch arrays persist, so a re-sort
  // allocates nothing once they have grown to size.
  void permute(const std::vector<std::uint32_t>& order) {
    const std::size_t n = order.size();
#pragma omp single
    {
      for (auto& v : scratch_v_) v.resize(n);
      for (auto& v : scratch_d_) v.resize(n);
      scratch_id_.resize(n);
      scratch_mat_.resize(n);
      scratch_derivs_.resize(n);
    }
#pragma omp for schedule(static)
    for (std::size_t k = 0; k < n; ++k) {
      const std::uint32_t o = order[k];
      for (std::size_t f = 0; f < std::size(kVec3Fields); ++f)
        scratch_v_[f][k] = (this->*kVec3Fields[f])[o];
      for (std::size_t f = 0; f < std::size(kDoubleFields); ++f)
        scratch_d_[f][k] = (this->*kDoubleFields[f])[o];
      for (int d = 0; d < kDerivs; ++d)
        scratch_derivs_.set(static_cast<Deriv>(d), k, derivs.get(static_cast<Deriv>(d), o));
      scratch_id_[k] = id[o];
      scratch_mat_[k] = material[o];
    }
#pragma omp single
    {
      for (std::size_t f = 0; f < std::size(kVec3Fields); ++f)
        (this->*kVec3Fields[f]).swap(scratch_v_[f]);
      for (std::size_t f = 0; f < std::size(kDoubleFields); ++f)
        (this->*kDoubleFields[f]).swap(scratch_d_[f]);
      id.swap(scratch_id_);
      material.swap(scratch_mat_);
      derivs.blocks.swap(scratch_derivs_.blocks);
    }
  }

  // Index of every persistent id (ids need not be contiguous); -1 where absent.
  std::vector<std::int64_t> index_of_ids() const {
    std::uint32_t max_id = 0;
    for (auto v : id) max_id = std::max(max_id, v);
    std::vector<std::int64_t> idx(size() ? max_id + 1 : 0, -1);
    for (std::size_t k = 0; k < size(); ++k) idx[id[k]] = static_cast<std::int64_t>(k);
    return idx;
  }

 private:
  using Vec3Field = Vec3Array ParticleArrays::*;
  using DoubleField = std::vector<double> ParticleArrays::*;
  static constexpr Vec3Field kVec3Fields[] = {&ParticleArrays::pos, &ParticleArrays::vel,
                                              &ParticleArrays::omega, &ParticleArrays::force,
                                              &ParticleArrays::torque};
  static constexpr DoubleField kDoubleFields[] = {&ParticleArrays::radius, &ParticleArrays::mass,
                                                  &ParticleArrays::inv_mass,
                                                  &ParticleArrays::inv_inertia};
  Vec3Array scratch_v_[std::size(kVec3Fields)];
  std::vector<double> scratch_d_[std::size(kDoubleFields)];
  std::vector<std::uint32_t> scratch_id_;
  std::vector<std::uint8_t> scratch_mat_;
  GearDerivs scratch_derivs_;
};

}  // namespace hf
