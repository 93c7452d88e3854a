#include "scene/initial_overlap.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

namespace hf {

namespace {
constexpr int kBits = 21;  // cell coordinates per axis, packed three to a 64-bit key
constexpr std::int64_t kMaxCells = (std::int64_t{1} << kBits) - 2;

std::uint64_t key_of(std::int64_t cx, std::int64_t cy, std::int64_t cz) {
  return static_cast<std::uint64_t>(cx) | static_cast<std::uint64_t>(cy) << kBits |
         static_cast<std::uint64_t>(cz) << (2 * kBits);
}

// Open-addressing map from occupied cell key to its run [begin, end) in the sorted grain list.
class CellMap {
 public:
  explicit CellMap(std::size_t cells) {
    std::size_t cap = 16;
    shift_ = 60;
    while (cap < 2 * cells) {
      cap <<= 1;
      --shift_;
    }
    keys_.assign(cap, kEmpty);
    runs_.resize(cap);
    mask_ = cap - 1;
  }
  void insert(std::uint64_t key, std::uint32_t begin, std::uint32_t end) {
    std::size_t s = slot(key);
    while (keys_[s] != kEmpty) s = (s + 1) & mask_;
    keys_[s] = key;
    runs_[s] = {begin, end};
  }
  const std::pair<std::uint32_t, std::uint32_t>* find(std::uint64_t key) const {
    for (std::size_t s = slot(key);; s = (s + 1) & mask_) {
      if (keys_[s] == key) return &runs_[s];
      if (keys_[s] == kEmpty) return nullptr;
    }
  }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  std::size_t slot(std::uint64_t key) const {
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);  // top bits
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> runs_;
  std::size_t mask_ = 0;
  int shift_ = 60;
};
// The grains sorted into cells of side h over the bounding box [lo, hi]: idx in cell order
// (each occupied cell's grains a contiguous run), and a lookup of any cell's run: a dense grid
// (counting sort, array index) when the box holds no more than a few cells per grain, else a
// hash of the occupied cells (sparse or scattered grains).
class CellSort {
 public:
  struct Run {
    std::int64_t cx, cy, cz;
    std::uint32_t begin, end;
  };

  CellSort(const std::vector<Vec3>& x, Vec3 lo, Vec3 hi, double h) : lo_(lo), h_(h) {
    nx_ = cell(hi.x, lo.x) + 1;
    ny_ = cell(hi.y, lo.y) + 1;
    nz_ = cell(hi.z, lo.z) + 1;
    const double cells_total = static_cast<double>(nx_) * static_cast<double>(ny_) * nz_;
    idx.resize(x.size());
    dense_ = cells_total <= std::max(8.0 * static_cast<double>(x.size()), 4096.0);
    if (dense_)
      sort_dense(x);
    else
      sort_hashed(x);
  }

  std::vector<std::uint32_t> idx;  // grain of each sorted position
  std::vector<Run> runs;           // the occupied cells

  // The run of cell (ax, ay, az), false when it is outside the box or empty.
  bool run_of(std::int64_t ax, std::int64_t ay, std::int64_t az, std::uint32_t& b,
              std::uint32_t& e) const {
    if (dense_) {
      if (ax < 0 || ay < 0 || ax >= nx_ || ay >= ny_ || az >= nz_) return false;
      const std::size_t cn = static_cast<std::size_t>(ax + nx_ * (ay + ny_ * az));
      b = start_[cn];
      e = start_[cn + 1];
      return true;
    }
    if (ax < 0 || ay < 0) return false;
    const auto* run = map_->find(key_of(ax, ay, az));
    if (!run) return false;
    b = run->first;
    e = run->second;
    return true;
  }

 private:
  std::int64_t cell(double v, double l) const {
    return std::min<std::int64_t>(kMaxCells, static_cast<std::int64_t>((v - l) / h_));
  }

  void sort_dense(const std::vector<Vec3>& x) {
    const std::size_t n = x.size();
    const std::size_t nc = static_cast<std::size_t>(nx_ * ny_ * nz_);
    std::vector<std::uint32_t> c_of(n);
    start_.assign(nc + 1, 0);
    for (std::size_t k = 0; k < n; ++k) {
      c_of[k] = static_cast<std::uint32_t>(cell(x[k].x, lo_.x) +
                                           nx_ * (cell(x[k].y, lo_.y) + ny_ * cell(x[k].z, lo_.z)));
      ++start_[c_of[k] + 1];
    }
    for (std::size_t c = 0; c < nc; ++c) start_[c + 1] += start_[c];
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t k = 0; k < n; ++k) idx[fill[c_of[k]]++] = static_cast<std::uint32_t>(k);
    for (std::size_t c = 0; c < nc; ++c)
      if (start_[c + 1] > start_[c]) {
        const std::int64_t cc = static_cast<std::int64_t>(c);
        runs.push_back({cc % nx_, (cc / nx_) % ny_, cc / (nx_ * ny_), start_[c], start_[c + 1]});
      }
  }

  void sort_hashed(const std::vector<Vec3>& x) {
    const std::size_t n = x.size();
    std::vector<std::pair<std::uint64_t, std::uint32_t>> order(n);
    for (std::size_t k = 0; k < n; ++k)
      order[k] = {key_of(cell(x[k].x, lo_.x), cell(x[k].y, lo_.y), cell(x[k].z, lo_.z)),
                  static_cast<std::uint32_t>(k)};
    std::sort(order.begin(), order.end());
    const std::uint64_t mask = (std::uint64_t{1} << kBits) - 1;
    for (std::uint32_t k = 0; k < n; ++k) {
      idx[k] = order[k].second;
      if (k == 0 || order[k].first != order[k - 1].first) {
        const std::uint64_t key = order[k].first;
        if (!runs.empty()) runs.back().end = k;
        runs.push_back({static_cast<std::int64_t>(key & mask),
                        static_cast<std::int64_t>((key >> kBits) & mask),
                        static_cast<std::int64_t>(key >> (2 * kBits)), k, 0});
      }
    }
    runs.back().end = static_cast<std::uint32_t>(n);
    map_.emplace(runs.size());
    for (const Run& c : runs) map_->insert(key_of(c.cx, c.cy, c.cz), c.begin, c.end);
  }

  Vec3 lo_;
  double h_;
  std::int64_t nx_ = 0, ny_ = 0, nz_ = 0;
  bool dense_ = true;
  std::vector<std::uint32_t> start_;  // dense: first grain of each cell, nx ny nz + 1 entries
  std::optional<CellMap> map_;
};

}  // namespace

std::optional<OverlapFinding> find_excess_overlap(const std::vector<Vec3>& x,
                                                  const std::vector<double>& r,
                                                  double max_relative) {
  const std::size_t n = x.size();
  if (n < 2) return std::nullopt;
  Vec3 lo = x[0], hi = x[0];
  double rmax = 0;
  for (std::size_t k = 0; k < n; ++k) {
    lo = {std::min(lo.x, x[k].x), std::min(lo.y, x[k].y), std::min(lo.z, x[k].z)};
    hi = {std::max(hi.x, x[k].x), std::max(hi.y, x[k].y), std::max(hi.z, x[k].z)};
    rmax = std::max(rmax, r[k]);
  }
  // Two grains can touch only if their centres are less than 2 rmax apart: cells that wide need
  // only the 26 neighbours. Wider cells stay correct; they are used when the grains spread over
  // more than 2^21 cells along an axis.
  double h = 2 * rmax;
  for (double extent : {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z})
    h = std::max(h, extent / static_cast<double>(kMaxCells));
  if (!(h > 0)) h = 1;  // all grains at one point (then every pair overlaps anyway)
  const CellSort cs(x, lo, hi, h);
  const std::vector<std::uint32_t>& idx = cs.idx;
  // Copies in cell order, so each cell's grains are contiguous in memory.
  std::vector<Vec3> xs(n);
  std::vector<double> rs(n);
  for (std::size_t k = 0; k < n; ++k) {
    xs[k] = x[idx[k]];
    rs[k] = r[idx[k]];
  }
  std::optional<OverlapFinding> worst;
  std::size_t count = 0;
  auto test = [&](std::uint32_t p, std::uint32_t q) {
    const Vec3 d = xs[p] - xs[q];
    const double sum = rs[p] + rs[q];
    const double d2 = dot(d, d);
    if (d2 >= sum * sum) return;
    const double ov = sum - std::sqrt(d2), rmin = std::min(rs[p], rs[q]);
    if (!(ov > max_relative * rmin + 1e-12)) return;
    ++count;
    const std::size_t i = std::min(idx[p], idx[q]), j = std::max(idx[p], idx[q]);
    const double rel = ov / rmin;
    if (!worst || rel > worst->relative ||
        (rel == worst->relative && std::make_pair(i, j) < std::make_pair(worst->i, worst->j)))
      worst = OverlapFinding{i, j, ov, rel, 0};
  };
  // Half of the 26 neighbours, so each pair of cells is visited once.
  static constexpr int kHalf[13][3] = {{1, 0, 0},  {-1, 1, 0}, {0, 1, 0},  {1, 1, 0}, {-1, -1, 1},
                                       {0, -1, 1}, {1, -1, 1}, {-1, 0, 1}, {0, 0, 1}, {1, 0, 1},
                                       {-1, 1, 1}, {0, 1, 1},  {1, 1, 1}};
  for (const CellSort::Run& c : cs.runs) {
    for (std::uint32_t p = c.begin; p < c.end; ++p)
      for (std::uint32_t q = p + 1; q < c.end; ++q) test(p, q);
    for (const auto& o : kHalf) {
      std::uint32_t b, e;
      if (!cs.run_of(c.cx + o[0], c.cy + o[1], c.cz + o[2], b, e)) continue;
      for (std::uint32_t p = c.begin; p < c.end; ++p)
        for (std::uint32_t q = b; q < e; ++q) test(p, q);
    }
  }
  if (worst) worst->pairs = count;
  return worst;
}

}  // namespace hf
