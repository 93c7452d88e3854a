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

// For a reader of a run's CSV record (`name`: "discharge.csv" or "diagnostics.csv"): verifies
// that the prefix the run's latest checkpoint covers has the CRC-32 it recorded. Does nothing
// for a run without a checkpoint or one from before the CRCs. Throws IoError naming the file.
void verify_record(const std::string& dir, const std::string& name);

}  // namespace hf
