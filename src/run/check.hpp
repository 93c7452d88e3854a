// hopperflow check DIR: verifies every file of a run directory and reports what is damaged.
#pragma once

#include <ostream>
#include <string>

namespace hf {

// Checks DIR's scene.toml, both checkpoints (digests, and that they load into the scene's
// engine), every snapshot (digest, checksums, the index sequence and its times), and the CSV
// records (they parse, and the prefix each checkpoint covers has the CRC it recorded). Writes one
// line per file or finding to `out`. Returns 0 when all is sound, 1 when anything is damaged, 2
// when DIR is not a run directory.
int check_run_dir(const std::string& dir, std::ostream& out);

// hopperflow seal DIR: gives the HDF5 files of a run written before digests existed (the
// checkpoints and snapshots that start with HDF5's own signature, which every reader now refuses)
// their digest block. Each sealed copy is written beside the file first and must read as the
// readers read it (a snapshot: HDF5's Fletcher32 checksums and the grain arrays; a checkpoint:
// loading into the scene's engine); only then does it replace the file (durably, by rename).
// Files with a digest are left alone. Writes one line per file to `out`. Returns 0 when every
// file is sealed or had a digest, 1 when a file does not read (left as it was), 2 when DIR is not
// a run directory, 5 for a failed write.
int seal_run_dir(const std::string& dir, std::ostream& out);

// For a reader of a run's CSV record (`name`: "discharge.csv" or "diagnostics.csv"): verifies
// that the prefix the run's latest checkpoint covers has the CRC-32 it recorded. Does nothing
// for a run without a checkpoint or one from before the CRCs. Throws IoError naming the file.
void verify_record(const std::string& dir, const std::string& name);

}  // namespace hf
