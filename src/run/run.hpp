// The run driver: validates everything, then steps the engine and writes the run directory
// (scene.toml, run.json, snapshots/, diagnostics.csv, discharge.csv, checkpoint.h5, vtk/,
// summary.json). Resumable from its last checkpoint, to the bit.
#pragma once

#include <string>

namespace hf {

struct RunOptions {
  std::string scene;     // scene file (fresh run)
  std::string out_dir;   // run directory
  bool resume = false;   // continue out_dir from its checkpoint
  int threads = 0;       // 0 = the scene's setting
  double until = 0;      // s; > 0 overrides the scene's duration (e.g. to extend a resumed run)
  bool quiet = false;    // no progress output
  bool profile = false;  // time the step's phases per thread (summary.json "step_profile")
  // A new run in out_dir that continues another run's checkpoint (branch_from: its directory),
  // optionally with another time step (dt > 0, s) and integrator (a scene name, "" = keep).
  std::string branch_from;
  double dt = 0;
  std::string integrator;
  bool allow_unstable_dt = false;  // as the scene key: run beyond the predicted dt limit
  // "paper" or "fast" (config.hpp): sets the preset, its dt and integrator over the scene's
  // (a fresh run or a branch; --dt and --integrator of a branch apply after it). "" = the scene's.
  std::string preset;
};

// The headers of a run's CSV records (the writer here, `check` and the analysis read them).
inline constexpr const char* kDiagnosticsHeader =
    "time,kinetic,elastic,potential,contacts,wall_contacts,max_overlap,rebuilds";
inline constexpr const char* kDischargeHeader = "time,reinserted,in_hopper";

// Returns the process exit code: 0 done, 2 bad input, 3 numerical blow-up, 4 clog (stopped),
// 130 interrupted (checkpoint written).
int run_command(const RunOptions& o);

// Writes every snapshot of a run as CSV: t,id,x,y,z,vx,vy,vz,wx,wy,wz,r. `out` "-" = stdout.
int export_csv_command(const std::string& run_dir, const std::string& out);

}  // namespace hf
