// Analysis stage: pass 2, the binning of the steady snapshots (docs/analysis.md, stage 5). Every
// grain above the orifice plane counts in its (rho, phi) field cell, in the centre and wall
// profiles where it is within their widths, in the Mass Flow Index regions, and in the bulk
// speed series; accumulators close an error unit every `error_block` snapshots, and the profiles
// also keep `jackknife_blocks` consecutive batches of the window for the jackknife of the fits.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "analysis/field.hpp"
#include "analysis/ranges.hpp"
#include "analysis/snapshot_source.hpp"
#include "analysis/stats.hpp"
#include "io/snapshot_io.hpp"

namespace hf::analysis {

struct Binned {
  FieldAccumulator field;
  ProfileAccumulator prof_c, prof_w;    // centre and wall profiles
  RatioAccumulator mfi_c, mfi_w;        // Mass Flow Index regions
  RatioOfMeans mfi_ratio;               // their ratio, with its blocked error
  std::vector<RatioOfMeans> lmf_ratio;  // per profile bin, wall over centre
  std::vector<double> bulk_speed;       // m/s per snapshot (NaN outside the window)
  long units = 0;                       // error units closed
  int jackknife_blocks = 0;             // batches the profiles kept (0: too few snapshots)
  std::vector<std::string> warnings;
};

// The source is read twice for quantity "velocity" (the directions first).
// quantity: "speed" (|v|), "radial" (-v_rho) or "velocity" (the paper's |<v>|: each grain's
// velocity along its cell's, bin's or region's mean direction over the window). S: snapshots in
// the run (bulk_speed's length).
Binned bin_steady(const SnapshotSource& source, std::size_t k0, std::size_t k1, std::size_t S,
                  const Regions& R, const Ranges& g, const std::string& quantity, int error_block,
                  int jackknife_blocks);

}  // namespace hf::analysis
