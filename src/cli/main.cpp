// hopperflow command line: run a scene, resume a run, export snapshots, analyse runs.
#include <malloc.h>
#include <omp.h>
#include <sched.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "analysis/cli.hpp"
#include "io/h5util.hpp"
#include "io/xdmf.hpp"
#include "run/check.hpp"
#include "run/run.hpp"
#include "run/version.hpp"

namespace {

// With OMP_PROC_BIND or OMP_PLACES set, libgomp binds the initial thread to the first place when
// it loads, and exec keeps that mask: the restarted program saw one CPU, put every thread on it
// and ran 2 threads at 23.6 M particle-steps/s instead of 39 M (the peer scene). The places,
// which libgomp made from the mask the program started with, give that mask back.
void unbind_for_exec() {
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  bool any = false;
  for (int p = 0; p < omp_get_num_places(); ++p) {
    std::vector<int> ids(static_cast<std::size_t>(omp_get_place_num_procs(p)));
    omp_get_place_proc_ids(p, ids.data());
    for (const int id : ids)
      if (id >= 0 && id < CPU_SETSIZE) {
        CPU_SET(id, &cpus);
        any = true;
      }
  }
  if (any) ::sched_setaffinity(0, sizeof cpus, &cpus);  // on failure: go on as we are
}

}  // namespace

// long: one CLI11 declaration per subcommand and option, then one dispatch per subcommand, read
// top to bottom as the command's reference; splitting it would scatter the options' help.
int main(int argc, char** argv) {
  // OpenMP threads that busy-wait without bound at the step's barriers collapse when another
  // process takes a core (measured here: a 2-thread step 66 ms instead of 5 ms), and threads
  // that sleep at once pay a futex wake-up at every step's barrier. libgomp reads its settings
  // when it loads, so when neither OMP_WAIT_POLICY nor GOMP_SPINCOUNT is set the program sets a
  // bounded spin (GOMP_SPINCOUNT=50000, some tens of microseconds, then sleep) and restarts
  // itself once. Measured on the peer state, 2 threads: 5.3 M particle-steps/s passive, 5.7-7.3 M
  // with the bounded spin on a quiet machine; with a CPU hog on one core 3.3-3.5 M against
  // 2.8-3.4 M. OMP_WAIT_POLICY=passive or active overrides it.
  if (!std::getenv("OMP_WAIT_POLICY") && !std::getenv("GOMP_SPINCOUNT")) {
    ::setenv("GOMP_SPINCOUNT", "50000", 1);
    unbind_for_exec();
    ::execv("/proc/self/exe", argv);  // returns only on failure: then go on as we are
  }
  // Checkpoints and snapshots build each file in memory (9 MB for 20000 grains, with the HDF5
  // image and the copies it is made from) and free it. glibc maps blocks that large afresh at
  // each allocation and unmaps them at free, so every write touched fresh pages: ~9000 page
  // faults per checkpoint, 80 of its 93 ms on this VM. Blocks up to 32 MiB (glibc's largest
  // threshold) now come from the heap, and up to 1 GiB of freed heap is kept for the next write:
  // a checkpoint of the peer state takes ~20 ms (docs/performance.md, "Outside the step").
  // Larger files (1e6 grains) are still mapped afresh; no result depends on this.
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);
  ::mallopt(M_TRIM_THRESHOLD, 1 << 30);
  hf::h5::configure_error_printing();  // HDF5's stack only with HOPPERFLOW_HDF5_ERRORS=1
  CLI::App app{"hopperflow: DEM of granular discharge through conical hoppers, with analysis"};
  app.require_subcommand(1);
  app.set_version_flag(
      "--version", std::string("hopperflow ") + hf::version() + " (build " + hf::build_id() + ")");

  hf::RunOptions ro;
  std::string resume_dir;
  CLI::App* run = app.add_subcommand("run", "run a scene (or --resume a run directory)");
  run->add_option("scene", ro.scene, "scene file (TOML)")->check(CLI::ExistingFile);
  run->add_option("--out,-o", ro.out_dir, "run directory to create (must not hold a run)");
  run->add_option("--resume", resume_dir, "continue the run in this directory from its checkpoint")
      ->check(CLI::ExistingDirectory);
  run->add_option("--threads,-t", ro.threads, "OpenMP threads (default: scene's, else all)")
      ->check(CLI::Range(1, 1024));
  run->add_option("--until", ro.until,
                  "simulate up to this time (s), overriding the scene's duration")
      ->check(CLI::PositiveNumber);
  run->add_option("--branch", ro.branch_from,
                  "start a new run (--out) from this run directory's checkpoint, e.g. with "
                  "another --dt or --integrator, to compare settings from one state")
      ->check(CLI::ExistingDirectory);
  run->add_option("--dt", ro.dt, "with --branch: the new time step (s)")
      ->check(CLI::PositiveNumber);
  run->add_option("--integrator", ro.integrator, "with --branch: the new integrator")
      ->check(CLI::IsMember({"gear", "verlet", "implicit_damping"}));
  run->add_option("--preset", ro.preset,
                  "paper (Gear, 1e-6 s) or fast (implicit_damping, 1e-5 s): the preset's time step "
                  "and integrator instead of the scene's (docs/trade.md)")
      ->check(CLI::IsMember({"paper", "fast"}));
  run->add_flag("--allow-unstable-dt", ro.allow_unstable_dt,
                "run even beyond the integrator's predicted time-step limit (as the scene key "
                "allow_unstable_dt), e.g. to map where it blows up");
  run->add_flag("--quiet,-q", ro.quiet, "no progress output");
  run->add_flag("--profile", ro.profile,
                "time the step's phases (pairs, walls, integration, rebuild, waiting) per thread; "
                "printed at the end and kept in summary.json");

  std::string export_dir, export_out;
  bool csv = false;
  CLI::App* exp = app.add_subcommand("export", "export the snapshots of a run");
  exp->add_option("dir", export_dir, "run directory")->required()->check(CLI::ExistingDirectory);
  exp->add_flag("--csv", csv, "CSV: t,id,x,y,z,vx,vy,vz,wx,wy,wz,r")->required();
  exp->add_option("--output", export_out, "output file (default DIR/snapshots.csv; - = stdout)");

  std::string check_dir;
  CLI::App* chk = app.add_subcommand(
      "check",
      "verify every file of a run directory (digests, checksums, the snapshot sequence, "
      "the CSV records against the checkpoints); exit 0 only when all is sound, 1 when "
      "anything is damaged");
  chk->add_option("dir", check_dir, "run directory")->required()->check(CLI::ExistingDirectory);

  std::string seal_dir;
  CLI::App* seal = app.add_subcommand(
      "seal",
      "give the HDF5 files of a run written before digests existed their digest (each must "
      "read soundly first); exit 0 when every file is sealed, 1 when one does not read");
  seal->add_option("dir", seal_dir, "run directory")->required()->check(CLI::ExistingDirectory);

  std::string xdmf_dir;
  CLI::App* xdmf = app.add_subcommand(
      "xdmf",
      "write DIR/snapshots.xmf, the XDMF index of a run's snapshots (ParaView opens it "
      "as one time series; run writes it at its end)");
  xdmf->add_option("dir", xdmf_dir, "run directory")->required()->check(CLI::ExistingDirectory);

  hf::analysis::register_analysis_commands(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help exits 0; any other command-line error (missing scene file, bad option) is bad
    // input, exit code 2 as documented (CLI11's own codes are 100+).
    return app.exit(e) == 0 ? 0 : 2;
  }

  if (run->parsed()) {
    if ((ro.dt > 0 || !ro.integrator.empty()) && ro.branch_from.empty()) {
      std::cerr << "error: --dt and --integrator go with --branch SRC (a scene sets them itself)\n";
      return 2;
    }
    if (!ro.branch_from.empty()) {
      if (!ro.scene.empty() || !resume_dir.empty() || ro.out_dir.empty()) {
        std::cerr << "error: 'hopperflow run --branch SRC --out DIR' takes no scene file and no "
                     "--resume\n";
        return 2;
      }
      return hf::run_command(ro);
    }
    if (!resume_dir.empty()) {
      if (!ro.preset.empty()) {
        std::cerr << "error: --preset goes with a scene file or --branch; a resumed run keeps its "
                     "own (use --branch to change it)\n";
        return 2;
      }
      if (!ro.scene.empty() || !ro.out_dir.empty()) {
        std::cerr << "error: --resume DIR takes no scene file and no --out (the run directory "
                     "holds its scene)\n";
        return 2;
      }
      ro.resume = true;
      ro.out_dir = resume_dir;
    } else if (ro.scene.empty() || ro.out_dir.empty()) {
      std::cerr << "error: 'hopperflow run SCENE.toml --out DIR' needs both a scene file and "
                   "--out (or --resume DIR)\n";
      return 2;
    }
    return hf::run_command(ro);
  }
  if (exp->parsed()) return hf::export_csv_command(export_dir, export_out);
  if (chk->parsed()) return hf::check_run_dir(check_dir, std::cout);
  if (seal->parsed()) return hf::seal_run_dir(seal_dir, std::cout);
  if (xdmf->parsed()) {
    try {
      const std::size_t n = hf::write_xdmf_index(xdmf_dir);
      std::cerr << "wrote " << xdmf_dir << "/snapshots.xmf (" << n << " snapshots)\n";
      return 0;
    } catch (const hf::durable::WriteError& e) {
      std::cerr << "error: " << e.what() << '\n';
      return 5;
    } catch (const std::runtime_error& e) {
      std::cerr << "error: " << e.what() << '\n';
      return 2;
    }
  }
  return 0;
}
