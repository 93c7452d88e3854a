// An XDMF index of a run's snapshots: DIR/snapshots.xmf, one temporal collection over the HDF5
// files, so that ParaView (its XDMF reader) or VisIt opens one file and plays the discharge with
// radius, id, velocity and angular velocity as point data. The HDF5 files are referenced, not
// copied; the index is small (about 1.5 kB per snapshot).
#pragma once

#include <cstddef>
#include <string>

namespace hf {

// Writes DIR/snapshots.xmf (durably: durable.hpp) listing every snapshot file in DIR/snapshots/,
// each with its time, grain count and precision read from the file (its digest verified).
// Returns the number of snapshots listed. Throws IoError.
std::size_t write_xdmf_index(const std::string& run_dir);

}  // namespace hf
