// Neighbour search: a cell grid builds a Verlet list with a skin; the list is rebuilt only when
// some grain has moved more than half the skin since the last build. At each build the grains are
// re-sorted and every contact history is carried across through the ContactTable (keyed by
// persistent ids), so the re-sort loses nothing.
//
// Layers. Space is cut into layers along the longest axis, each at least one cutoff thick, and
// the grains are stored layer by layer (within a layer cell by cell along a 2-D Morton curve,
// within a cell by id). A pair spans at most two adjacent layers. Block b holds the pairs (i, j),
// i < j, whose lower grain i lies in layer b (so j lies in layer b or b + 1), sorted by (i, j).
// Every grain therefore receives contributions from exactly two blocks: its own layer's block
// ("up" side) and the block below ("down" side, from layer b - 1). The kernel keeps the two sums
// apart (ForceAccumulators) and adds them at the end, so the result does not depend on which
// thread ran which block or in which order: 1 and N threads agree to the bit, and no two blocks
// ever write the same accumulator, so blocks run in parallel without atomics or colouring.
// Because layers are contiguous in memory, two threads working on different layers share at most
// the cache line at a layer boundary.
//
// Wall candidates. At each build every grain within radius + skin of an enabled wall is listed
// with that wall; grains move at most skin/2 between builds and a wall's distance function is
// 1-Lipschitz, so no other grain can touch a wall before the next build. Wall contacts are
// evaluated only for candidates.
//
// The build is orphaned worksharing: called by every thread of a parallel region the threads
// share it; called outside one it runs serially. Its result depends on the state only.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "contact_table.hpp"
#include "particles.hpp"
#include "vec3.hpp"
#include "walls.hpp"

namespace hf {

struct Pair {
  std::uint32_t i, j;
  friend bool operator==(Pair a, Pair b) { return a.i == b.i && a.j == b.j; }
};

// Grain-wall contact candidates with their springs, sorted by (grain, wall).
struct WallContacts {
  std::vector<std::uint32_t> grain;        // storage index
  std::vector<std::uint16_t> wall;         // index into the WallSet
  std::vector<Vec3> zeta;                  // m, tangential spring
  std::vector<std::uint8_t> touching;      // ContactState
  std::vector<std::uint32_t> layer_begin;  // candidates of layer L: [layer_begin[L], [L + 1])

  std::size_t size() const { return grain.size(); }
  std::size_t active() const {
    std::size_t c = 0;
    for (auto t : touching) c += t != kApart;
    return c;
  }
  // Index of the candidate (grain k, wall w), or -1 if the grain is not a candidate there.
  std::ptrdiff_t find(std::uint32_t k, int w) const {
    auto it = std::lower_bound(grain.begin(), grain.end(), k);
    for (; it != grain.end() && *it == k; ++it) {
      const auto c = it - grain.begin();
      if (wall[c] == w) return c;
    }
    return -1;
  }
};

// Per-grain force and torque sums of the two blocks a grain belongs to: index k holds the sum
// from the grain's own layer's block, index n + k the sum from the block below. Zero between
// steps (whoever reads a sum clears it).
struct ForceAccumulators {
  std::vector<Vec3a> force, torque;  // 2n each, N and N m (padded: one 256-bit access each)
  // 2n normal-damping blocks (kg/s), only for the implicit-damping integrator (with_damping).
  std::vector<Sym3> damping;
  bool with_damping = false;
  void resize(std::size_t n) {
    force.assign(2 * n, Vec3a{});
    torque.assign(2 * n, Vec3a{});
    if (with_damping)
      damping.assign(2 * n, Sym3{});
    else
      damping.clear();
  }
};

class NeighborList {
 public:
  double skin = 0;  // m

  // Pairs in block order; zeta/touching hold each pair's history while the list lives
  // (touching is a ContactState: apart, sticking or sliding). sqrt_reff is the pair's
  // sqrt(r_i r_j / (r_i + r_j)) (m^0.5), a constant of the list.
  std::vector<Pair> pairs;
  std::vector<double> sqrt_reff;
  std::vector<Vec3> zeta;
  std::vector<std::uint8_t> touching;
  std::vector<std::uint32_t> block_begin;  // layers() + 1 offsets into pairs
  std::vector<std::uint32_t> layer_begin;  // layers() + 1 offsets into the particle arrays
  Vec3Array ref_pos;                       // positions at the last build (m)
  ForceAccumulators acc;
  long rebuilds = 0;

  // The near list. `pairs` (with sqrt_reff, zeta, touching, block_begin) is what the kernels run
  // over: the pairs of the Verlet list that were closer than r_i + r_j + 2 delta at the last
  // filter, delta = kNearFraction x skin, in the Verlet list's order. The list is filtered again
  // when a grain has moved more than delta since, so every pair left out is apart at every step
  // until then. A pair apart adds +0 to both sums and keeps no history, so forces, springs and
  // bits are those of the whole Verlet list, which is only the list to filter from (in a flowing
  // hopper about 28 % of the listed pairs are apart; docs/performance.md).
  static constexpr double kNearFraction = 0.1;
  bool near_list = true;  // false: the kernels run over the whole Verlet list (tests)
  Vec3Array filter_pos;   // positions at the last filter (m)
  long filters = 0;
  long version = 0;  // changes at every build and filter (schedules are planned per version)
  double near_delta() const { return kNearFraction * skin; }

  // The skin check's bits: what grain k's move to x since the list asks for. kRebuild: more than
  // skin/2 since the build (lim2 = rebuild_lim2()); kRefilter: more than delta since the last
  // filter (near2 = refilter_lim2()).
  static constexpr int kRebuild = 1, kRefilter = 2;
  double rebuild_lim2() const { return 0.25 * skin * skin; }
  double refilter_lim2() const { return near_delta() * near_delta(); }
  HF_INLINE int moved_past_skin(std::size_t k, const Vec3& x, double lim2) const {
    return norm2(x - ref_pos[k]) > lim2 ? kRebuild : 0;
  }
  HF_INLINE int moved_past_near(std::size_t k, const Vec3& x, double near2) const {
    return norm2(x - filter_pos[k]) > near2 ? kRefilter : 0;
  }
  bool filtered() const { return filtered_; }
  std::size_t listed_pairs() const { return filtered_ ? full_pairs_.size() : pairs.size(); }

  // Filters the Verlet list into the near list at the current positions, carrying the springs of
  // the pairs that stay. All threads of a region call it (or none is running).
  void refilter(const ParticleArrays& P) { filter(P); }

  // f(pair, spring, state) for every pair of the Verlet list in its order; spring and state are
  // those of the near list, none for a pair left out (apart, so without a history).
  template <class F>
  void for_each_listed(F&& f) const {
    const std::vector<Pair>& all = filtered_ ? full_pairs_ : pairs;
    std::size_t c = 0;
    for (const Pair& q : all) {
      const bool match = c < pairs.size() && pairs[c] == q;
      const bool live = match && c < zeta.size() && c < touching.size();
      f(q, live ? zeta[c] : Vec3{}, live ? touching[c] : std::uint8_t{kApart});
      c += match;
    }
  }

  // The whole Verlet list with every pair's history, as a checkpoint stores it; restoring puts
  // it back as the kernels' list (derive_constants).
  struct Listed {
    std::vector<Pair> pairs;
    std::vector<Vec3> zeta;
    std::vector<std::uint8_t> touching;
    std::vector<std::uint32_t> block_begin;
  };
  Listed listed() const {
    Listed L;
    L.block_begin = filtered_ ? full_block_begin_ : block_begin;
    for_each_listed([&](Pair q, Vec3 z, std::uint8_t t) {
      L.pairs.push_back(q);
      L.zeta.push_back(z);
      L.touching.push_back(t);
    });
    return L;
  }

  // The next needs_rebuild() answers true (after grains were moved or added by hand).
  void invalidate() { ref_pos.clear(); }

  int layers() const { return layer_begin.empty() ? 0 : static_cast<int>(layer_begin.size()) - 1; }
  int blocks() const { return layers(); }

  std::size_t active_contacts() const {
    std::size_t c = 0;
    for (auto t : touching) c += t != kApart;
    return c;
  }

  // True when some grain has moved more than skin/2 since the last build (or never built).
  bool needs_rebuild(const ParticleArrays& P) const {
    const std::size_t n = P.size();
    if (ref_pos.size() != n) return true;
    const double lim2 = rebuild_lim2();
    for (std::size_t k = 0; k < n; ++k)
      if (moved_past_skin(k, P.pos[k], lim2)) return true;
    return false;
  }

  // Histories of every touching contact, keyed by persistent ids. The table is refilled from the
  // live list, so it holds exactly the contacts touching now and never grows without bound.
  void save_histories(const ParticleArrays& P, const WallContacts& W, ContactTable& T) const {
    T.clear();
    T.reserve(active_contacts() + W.active());
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      if (!touching[p]) continue;
      const auto a = P.id[pairs[p].i], b = P.id[pairs[p].j];
      // Stored in the sense "spring of the larger id relative to the smaller".
      if (a < b)
        T.insert(pair_key(a, b), zeta[p], touching[p]);
      else
        T.insert(pair_key(b, a), -zeta[p], touching[p]);
    }
    for (std::size_t c = 0; c < W.size(); ++c)
      if (W.touching[c])
        T.insert(pair_key(P.id[W.grain[c]], kWallKeyBase + W.wall[c]), W.zeta[c], W.touching[c]);
  }

  // Restores histories from the table into the (new) list and wall candidates. Read-only on the
  // table, so the threads share it.
  void load_histories(const ParticleArrays& P, WallContacts& W, const ContactTable& T) {
    const std::size_t np = pairs.size(), nw = W.size();
#pragma omp for schedule(static) nowait
    for (std::size_t p = 0; p < np; ++p) {
      const auto a = P.id[pairs[p].i], b = P.id[pairs[p].j];
      const ContactHistory* h = a < b ? T.find(pair_key(a, b)) : T.find(pair_key(b, a));
      zeta[p] = h ? (a < b ? h->zeta : Vec3{} - h->zeta) : Vec3{};  // 0 - z: no -0 springs
      touching[p] = h ? h->state : std::uint8_t{kApart};
    }
#pragma omp for schedule(static)
    for (std::size_t c = 0; c < nw; ++c) {
      const ContactHistory* h = T.find(pair_key(P.id[W.grain[c]], kWallKeyBase + W.wall[c]));
      W.zeta[c] = h ? h->zeta : Vec3{};
      W.touching[c] = h ? h->state : std::uint8_t{kApart};
    }
  }

  // Recomputes the list's per-pair constants from the radii (after a checkpoint restored the
  // list), by the same expression as the build, so they are bit-identical.
  void derive_constants(const ParticleArrays& P) {
    filtered_ = false;  // a checkpoint restores the whole Verlet list; the first step filters it
    filter_pos.clear();
    sqrt_reff.resize(pairs.size());
    for (std::size_t p = 0; p < pairs.size(); ++p) sqrt_reff[p] = pair_sqrt_reff(P, pairs[p]);
    acc.resize(P.size());
  }

  // Ends the histories of every contact of the flagged grains (grains moved by hand).
  void forget_grains(const std::vector<std::uint8_t>& moved, WallContacts& W) {
    for (std::size_t p = 0; p < pairs.size(); ++p)
      if (moved[pairs[p].i] || moved[pairs[p].j]) {
        touching[p] = kApart;
        zeta[p] = Vec3{};
      }
    for (std::size_t c = 0; c < W.size(); ++c)
      if (moved[W.grain[c]]) {
        W.touching[c] = kApart;
        W.zeta[c] = Vec3{};
      }
  }

  // Full rebuild: save histories, re-sort by layer and cell, list pairs by block and wall
  // candidates by layer, restore histories. All threads of the region must call it.
  void build(ParticleArrays& P, const WallSet& walls, WallContacts& W, ContactTable& T) {
    const std::size_t n = P.size();
#pragma omp single
    {
      ++rebuilds;
      // Histories come from the live list. Only a list never built takes T as it stands (a table
      // filled by hand); a built list without contacts must still empty T, or the spring of a
      // contact that has ended would come back at the next touch.
      if (built_ || !pairs.empty() || W.active() > 0) save_histories(P, W, T);
      make_grid(P);
      cell_key_.resize(n);
    }
#pragma omp for schedule(static)
    for (std::size_t k = 0; k < n; ++k) cell_key_[k] = cell_index(P.pos[k]);
#pragma omp single
    sort_by_cell(P);
    P.permute(order_);
#pragma omp single
    {
      ref_pos.resize(n);
      acc.resize(n);
      layer_begin.resize(nlayers_ + 1);
      for (int L = 0; L <= nlayers_; ++L) layer_begin[L] = cell_start_[std::size_t(L) * nuv_];
      if (layer_pairs_.size() < std::size_t(nlayers_)) layer_pairs_.resize(nlayers_);
      if (layer_walls_.size() < std::size_t(nlayers_)) layer_walls_.resize(nlayers_);
      if (scratch_.size() < std::size_t(omp_get_num_threads()))
        scratch_.resize(omp_get_num_threads());
    }
#pragma omp for schedule(static) nowait
    for (std::size_t k = 0; k < n; ++k) ref_pos[k] = P.pos[k];
#pragma omp for schedule(dynamic, 1)
    for (int L = 0; L < nlayers_; ++L) {
      list_layer_pairs(P, L, scratch_[omp_get_thread_num()]);
      list_layer_walls(P, walls, L);
    }
#pragma omp single
    {
      block_begin.resize(nlayers_ + 1);
      W.layer_begin.resize(nlayers_ + 1);
      block_begin[0] = W.layer_begin[0] = 0;
      for (int L = 0; L < nlayers_; ++L) {
        block_begin[L + 1] = block_begin[L] + static_cast<std::uint32_t>(layer_pairs_[L].size());
        W.layer_begin[L + 1] =
            W.layer_begin[L] + static_cast<std::uint32_t>(layer_walls_[L].size());
      }
      pairs.resize(block_begin[nlayers_]);
      sqrt_reff.resize(pairs.size());
      zeta.resize(pairs.size());
      touching.resize(pairs.size());
      const std::size_t nw = W.layer_begin[nlayers_];
      W.grain.resize(nw);
      W.wall.resize(nw);
      W.zeta.resize(nw);
      W.touching.resize(nw);
    }
#pragma omp for schedule(dynamic, 1)
    for (int L = 0; L < nlayers_; ++L) {
      std::uint32_t p = block_begin[L];
      for (const Pair& q : layer_pairs_[L]) {
        pairs[p] = q;
        sqrt_reff[p++] = pair_sqrt_reff(P, q);
      }
      std::uint32_t c = W.layer_begin[L];
      for (const WallCandidate& q : layer_walls_[L]) {
        W.grain[c] = q.grain;
        W.wall[c++] = q.wall;
      }
    }
    load_histories(P, W, T);
#pragma omp single
    {
      built_ = true;
      filtered_ = false;
      ++version;
    }
    filter(P);
  }

  // The same expression everywhere, so a constant derived again is the same double.
  static double pair_sqrt_reff(const ParticleArrays& P, Pair q) {
    const double ri = P.radius[q.i], rj = P.radius[q.j];
    return std::sqrt(ri * rj / (ri + rj));
  }

 private:
  // The near list from the Verlet list (see near_list above); the pairs that stay keep their
  // springs. All threads of a region call it. Block by block: the current near list is a
  // subsequence of the Verlet list with the same blocks, so each block's springs are carried by
  // walking the two alongside; one pass counts the pairs kept, a second writes them.
  void filter(const ParticleArrays& P) {
    const int nb = std::max(0, static_cast<int>(block_begin.size()) - 1);
#pragma omp single
    {
      if (near_list) {
        ++filters;
        ++version;
        if (!filtered_) {
          full_pairs_.assign(pairs.begin(), pairs.end());
          full_sqrt_reff_.assign(sqrt_reff.begin(), sqrt_reff.end());
          full_block_begin_.assign(block_begin.begin(), block_begin.end());
        }
        keep_.resize(full_pairs_.size());
        next_block_begin_.resize(nb + 1);
      }
      filter_pos.resize(P.size());
    }
#pragma omp for schedule(static) nowait
    for (std::size_t k = 0; k < P.size(); ++k) filter_pos[k] = P.pos[k];
    if (!near_list) {
#pragma omp barrier
      return;
    }
    // Left out only when d^2 >= (r_i + r_j + 2 delta)^2 (1 + 1e-9): the factor covers the
    // rounding of this test and of the kernels' (relative 1e-15 at most, here 5e-10).
    const double reach = 2.0 * near_delta();
#pragma omp for schedule(dynamic, 8)
    for (int b = 0; b < nb; ++b) {
      std::uint32_t kept = 0;
      for (std::uint32_t p = full_block_begin_[b]; p < full_block_begin_[b + 1]; ++p) {
        const Pair q = full_pairs_[p];
        const double lim = P.radius[q.i] + P.radius[q.j] + reach;
        keep_[p] = norm2(P.pos[q.j] - P.pos[q.i]) < lim * lim * (1.0 + 1e-9);
        kept += keep_[p];
      }
      next_block_begin_[b + 1] = kept;
    }
#pragma omp single
    {
      next_block_begin_[0] = 0;
      for (int b = 0; b < nb; ++b) next_block_begin_[b + 1] += next_block_begin_[b];
      const std::size_t m = next_block_begin_[nb];
      next_pairs_.resize(m);
      next_sqrt_reff_.resize(m);
      next_zeta_.resize(m);
      next_touching_.resize(m);
    }
#pragma omp for schedule(dynamic, 8)
    for (int b = 0; b < nb; ++b) {
      std::uint32_t c = block_begin[b], out = next_block_begin_[b];
      const std::uint32_t c_end = block_begin[b + 1];
      for (std::uint32_t p = full_block_begin_[b]; p < full_block_begin_[b + 1]; ++p) {
        const Pair q = full_pairs_[p];
        const bool live = c < c_end && pairs[c] == q;
        if (keep_[p]) {
          next_pairs_[out] = q;
          next_sqrt_reff_[out] = full_sqrt_reff_[p];
          next_zeta_[out] = live ? zeta[c] : Vec3{};
          next_touching_[out] = live ? touching[c] : std::uint8_t{kApart};
          ++out;
        }
        c += live;
      }
    }
#pragma omp single
    {
      pairs.swap(next_pairs_);
      sqrt_reff.swap(next_sqrt_reff_);
      zeta.swap(next_zeta_);
      touching.swap(next_touching_);
      block_begin.swap(next_block_begin_);
      filtered_ = true;
    }
  }

  struct WallCandidate {
    std::uint32_t grain;
    std::uint16_t wall;
  };

  static std::uint32_t spread_bits2(std::uint32_t v) {  // 16 bits -> every second bit
    v &= 0xffff;
    v = (v | v << 8) & 0x00ff00ffu;
    v = (v | v << 4) & 0x0f0f0f0fu;
    v = (v | v << 2) & 0x33333333u;
    v = (v | v << 1) & 0x55555555u;
    return v;
  }

  // Grid: layers along the longest axis (a), square cells across it (u, v), every cell edge at
  // least one cutoff; grown if a stray grain would make the grid huge.
  void make_grid(const ParticleArrays& P) {
    const std::size_t n = P.size();
    double rmax = 0;
    for (double r : P.radius) rmax = std::max(rmax, r);
    cutoff_ = 2.0 * rmax + skin;
    Vec3 lo = n ? P.pos[0] : Vec3{}, hi = lo;
    for (const Vec3& x : P.pos) {
      lo = {std::min(lo.x, x.x), std::min(lo.y, x.y), std::min(lo.z, x.z)};
      hi = {std::max(hi.x, x.x), std::max(hi.y, x.y), std::max(hi.z, x.z)};
    }
    const double e[3] = {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z};
    axis_ = e[2] >= e[0] && e[2] >= e[1] ? 2 : (e[1] >= e[0] ? 1 : 0);
    ua_ = (axis_ + 1) % 3;
    va_ = (axis_ + 2) % 3;
    lo_[0] = lo.x;
    lo_[1] = lo.y;
    lo_[2] = lo.z;
    const double cap = 8.0 * static_cast<double>(n) + 64.0;
    for (double grow = 1.0;; grow *= 1.5) {
      const double c = cutoff_ * grow;
      nlayers_ = std::max(1, static_cast<int>(e[axis_] / c));
      width_ = e[axis_] > 0 ? e[axis_] / nlayers_ : 1.0;
      cell_ = c;
      nu_ = 1 + static_cast<int>(e[ua_] / c);
      nv_ = 1 + static_cast<int>(e[va_] / c);
      if (static_cast<double>(nlayers_) * nu_ * nv_ <= cap) break;
    }
    // Morton ranks of the cells of a layer, for this grid's shape (not only its cell count: a
    // 4 x 6 grid after a 6 x 4 one would keep the old order, and a resumed run, which starts
    // without tables, would order the cells differently from the straight run).
    if (nu_ != morton_nu_ || nv_ != morton_nv_) {
      morton_nu_ = nu_;
      morton_nv_ = nv_;
      nuv_ = nu_ * nv_;
      std::vector<std::uint64_t> code(nuv_);
      for (int u = 0; u < nu_; ++u)
        for (int v = 0; v < nv_; ++v)
          code[u * nv_ + v] = (std::uint64_t(spread_bits2(u) | spread_bits2(v) << 1) << 32) |
                              std::uint32_t(u * nv_ + v);
      std::sort(code.begin(), code.end());
      rank_.resize(nuv_);
      for (int r = 0; r < nuv_; ++r) rank_[static_cast<std::uint32_t>(code[r])] = r;
      cell_uv_.resize(nuv_);
      for (int r = 0; r < nuv_; ++r) cell_uv_[r] = static_cast<std::uint32_t>(code[r]);
    }
  }

  static double coord(Vec3 x, int axis) {
    return axis == 0 ? x.x : (axis == 1 ? x.y : x.z);
  }
  int layer_of(Vec3 x) const {
    return std::min(nlayers_ - 1, static_cast<int>((coord(x, axis_) - lo_[axis_]) / width_));
  }
  int u_of(Vec3 x) const {
    return std::min(nu_ - 1, static_cast<int>((coord(x, ua_) - lo_[ua_]) / cell_));
  }
  int v_of(Vec3 x) const {
    return std::min(nv_ - 1, static_cast<int>((coord(x, va_) - lo_[va_]) / cell_));
  }
  // Position of a grain's cell in storage order: layer-major, then Morton rank in the layer.
  std::uint32_t cell_index(Vec3 x) const {
    return static_cast<std::uint32_t>(layer_of(x)) * nuv_ + rank_[u_of(x) * nv_ + v_of(x)];
  }

  // Counting sort by cell, ties by id, so the order depends on the state only.
  void sort_by_cell(const ParticleArrays& P) {
    const std::size_t n = P.size(), ncell = static_cast<std::size_t>(nlayers_) * nuv_;
    cell_start_.assign(ncell + 1, 0);
    for (std::size_t k = 0; k < n; ++k) ++cell_start_[cell_key_[k] + 1];
    for (std::size_t c = 0; c < ncell; ++c) cell_start_[c + 1] += cell_start_[c];
    fill_.assign(cell_start_.begin(), cell_start_.end() - 1);
    order_.resize(n);
    for (std::size_t k = 0; k < n; ++k)
      order_[fill_[cell_key_[k]]++] = static_cast<std::uint32_t>(k);
    for (std::size_t c = 0; c < ncell; ++c)
      if (cell_start_[c + 1] - cell_start_[c] > 1)
        std::sort(order_.begin() + cell_start_[c], order_.begin() + cell_start_[c + 1],
                  [&](std::uint32_t a, std::uint32_t b) { return P.id[a] < P.id[b]; });
  }

  // Per thread: the cells around a cell, and their grains as columns (index, x, y, z, radius).
  struct PairScratch {
    std::vector<std::uint32_t> cells, j;
    std::vector<double> x, y, z, r;
  };

  // Pairs of block L: i in layer L (ascending), partners j > i within reach in the 3 x 3 cells
  // around i's in layers L and L + 1, ascending. The grains of the cells around a cell are
  // gathered once into columns, in storage order, so each grain of the cell tests one contiguous
  // run of candidates (its partners are a suffix of it) without a branch per test, instead of
  // up to 18 loops of one or two grains, each ending in a mispredicted branch. The same tests in
  // the same order, so the same list.
  void list_layer_pairs(const ParticleArrays& P, int L, PairScratch& s) {
    std::vector<Pair>& out = layer_pairs_[L];
    out.clear();
    std::size_t n = 0;  // pairs listed
    const std::size_t base = std::size_t(L) * nuv_;
    for (int r = 0; r < nuv_; ++r) {
      const std::uint32_t s0 = cell_start_[base + r], s1 = cell_start_[base + r + 1];
      if (s0 == s1) continue;
      const int u = static_cast<int>(cell_uv_[r]) / nv_, v = static_cast<int>(cell_uv_[r]) % nv_;
      // The up to 18 cells around (u, v) in layers L and L + 1, in storage order: each cell is
      // one contiguous range of grains, so walking them in order lists partners ascending.
      s.cells.clear();
      for (int layer = L; layer <= std::min(L + 1, nlayers_ - 1); ++layer)
        for (int du = -1; du <= 1; ++du) {
          const int uu = u + du;
          if (uu < 0 || uu >= nu_) continue;
          for (int dv = -1; dv <= 1; ++dv) {
            const int vv = v + dv;
            if (vv < 0 || vv >= nv_) continue;
            const std::size_t c = std::size_t(layer) * nuv_ + rank_[uu * nv_ + vv];
            if (cell_start_[c] < cell_start_[c + 1])
              s.cells.push_back(static_cast<std::uint32_t>(c));
          }
        }
      std::sort(s.cells.begin(), s.cells.end());
      std::size_t m = 0;
      for (std::uint32_t c : s.cells) m += cell_start_[c + 1] - cell_start_[c];
      if (s.j.size() < m) {  // the columns only grow (no allocation once they are large enough)
        for (auto* col : {&s.x, &s.y, &s.z, &s.r}) col->resize(m);
        s.j.resize(m);
      }
      std::uint32_t* cj = s.j.data();
      double *cx = s.x.data(), *cy = s.y.data(), *cz = s.z.data(), *cr = s.r.data();
      std::size_t k = 0;
      for (std::uint32_t c : s.cells)
        for (std::uint32_t j = cell_start_[c]; j < cell_start_[c + 1]; ++j, ++k) {
          cj[k] = j;
          cx[k] = P.pos[j].x;
          cy[k] = P.pos[j].y;
          cz[k] = P.pos[j].z;
          cr[k] = P.radius[j];
        }
      // Room for every test of this cell; `n` is the list's end, out.resize(n) below.
      const std::size_t need = n + std::size_t(s1 - s0) * m;
      if (out.size() < need) out.resize(std::max(need, 2 * out.size()));
      Pair* o = out.data();
      std::size_t first = 0;  // the first candidate above i (the cell's own grains are in it)
      for (std::uint32_t i = s0; i < s1; ++i) {
        while (first < m && cj[first] <= i) ++first;
        const Vec3 xi = P.pos[i];
        const double ri = P.radius[i];
        for (std::size_t q = first; q < m; ++q) {
          // norm2(P.pos[j] - xi) < (ri + r_j + skin)^2, the operations in the same order
          const double dx = cx[q] - xi.x, dy = cy[q] - xi.y, dz = cz[q] - xi.z;
          const double reach = ri + cr[q] + skin;
          o[n] = Pair{i, cj[q]};
          n += (dx * dx + dy * dy + dz * dz) < reach * reach;
        }
      }
    }
    out.resize(n);
  }

  void list_layer_walls(const ParticleArrays& P, const WallSet& walls, int L) {
    std::vector<WallCandidate>& out = layer_walls_[L];
    out.clear();
    const int nw = walls.count();
    for (std::uint32_t k = cell_start_[std::size_t(L) * nuv_];
         k < cell_start_[std::size_t(L + 1) * nuv_]; ++k)
      for (int w = 0; w < nw; ++w)
        if (walls.enabled(w) && walls.gap(w, P.pos[k]).d < P.radius[k] + skin)
          out.push_back({k, static_cast<std::uint16_t>(w)});
  }

  std::vector<std::uint32_t> cell_key_, order_, cell_start_, fill_, rank_, cell_uv_;
  std::vector<std::vector<Pair>> layer_pairs_;
  std::vector<std::vector<WallCandidate>> layer_walls_;
  std::vector<PairScratch> scratch_;  // per thread
  double lo_[3] = {0, 0, 0};
  double cutoff_ = 0, width_ = 1, cell_ = 1;
  bool built_ = false;
  // The Verlet list while the kernels run over the near list, and the next near list's arrays
  // (kept, so a filter allocates only while the list grows).
  bool filtered_ = false;
  std::vector<Pair> full_pairs_, next_pairs_;
  std::vector<double> full_sqrt_reff_, next_sqrt_reff_;
  std::vector<std::uint32_t> full_block_begin_, next_block_begin_;
  std::vector<Vec3> next_zeta_;
  std::vector<std::uint8_t> next_touching_, keep_;
  int axis_ = 2, ua_ = 0, va_ = 1, nlayers_ = 1, nu_ = 1, nv_ = 1, nuv_ = 0;
  int morton_nu_ = 0, morton_nv_ = 0;  // the shape the Morton tables were made for
};

}  // namespace hf
