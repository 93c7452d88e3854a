// Where the analysis stages get their snapshots from: the run's files (analyze.cpp), or snapshots
// made in memory (the stages' tests).
#pragma once

#include <cstddef>
#include <functional>

#include "io/snapshot_io.hpp"

namespace hf::analysis {

// Calls visit(k, snapshot) for the snapshots k in [k0, k1), in order.
using SnapshotSource = std::function<void(
    std::size_t k0, std::size_t k1, const std::function<void(std::size_t, const Snapshot&)>&)>;

}  // namespace hf::analysis
