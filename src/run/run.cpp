#include "run/run.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/checkpoint.hpp"
#include "io/durable.hpp"
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"
#include "io/xdmf.hpp"
#include "run/observers.hpp"
#include "run/version.hpp"
#include "scene/config.hpp"
#include "scene/hopper_fill.hpp"
#include "scene/scene.hpp"
#include "step_profile.hpp"

namespace hf {
namespace fs = std::filesystem;

namespace {

using run::write_text_atomically;

nlohmann::json run_json(const SceneSpec& s) {
  nlohmann::json j;
  j["format"] = "hopperflow-run-1";
  j["hopperflow_build"] = build_id();  // the build that wrote this file (a resume rewrites it)
  j["scene"] = s.name;
  j["dt"] = s.engine.dt;
  j["gravity"] = {s.engine.gravity.x, s.engine.gravity.y, s.engine.gravity.z};
  j["snapshot_interval_s"] = s.output.snapshot_interval;
  j["integrator"] = integrator_name(s.engine.integrator);
  if (s.hopper) {
    const HopperSpec& h = *s.hopper;
    const double z_o = 0.5 * h.orifice * std::tan(h.alpha_deg * M_PI / 180);
    j["hopper"] = {{"alpha_deg", h.alpha_deg},
                   {"orifice_m", h.orifice},
                   {"z_orifice_m", z_o},
                   {"height_m", h.height},
                   {"grain_radius_m", h.radius},
                   {"radius_spread", h.radius_spread},
                   {"density_kg_m3", s.materials[h.material].density},
                   {"opening_time_s", h.opening_time},
                   {"reinsertion_interval_s", h.reinsertion_interval},
                   {"grains", h.grains}};
  }
  return j;
}

bool dir_holds_run(const fs::path& d) {
  return fs::exists(d / "scene.toml") || fs::exists(d / "checkpoint.h5") ||
         fs::exists(d / "checkpoint.prev.h5") || fs::exists(d / "snapshots");
}

class Runner {
 public:
  Runner(const RunOptions& o) : o_(o), dir_(o.out_dir) {}

  int run() {
    // 1. Everything that can be wrong with the input is found before anything is written.
    if (o_.resume) {
      const bool any_checkpoint =
          fs::exists(dir_ / "checkpoint.h5") || fs::exists(dir_ / "checkpoint.prev.h5");
      if (!any_checkpoint && !fs::exists(dir_ / "scene.toml"))
        throw ConfigError("--resume " + dir_.string() +
                          ": no checkpoint.h5 and no scene.toml there (was the run started with "
                          "hopperflow run?)");
      // Before anything of the directory is read: another engine may be running it.
      lock_ = durable::DirLock(dir_.string());
      // Killed before its first checkpoint: the run starts again from its scene.
      restart_ = !any_checkpoint;
      spec_ = load_scene((dir_ / "scene.toml").string());
    } else if (branch()) {
      const fs::path src(o_.branch_from);
      if (!fs::exists(src / "checkpoint.h5") || !fs::exists(src / "scene.toml"))
        throw ConfigError(
            "--branch " + src.string() +
            ": no checkpoint.h5 and scene.toml there (was it made by hopperflow run?)");
      spec_ = load_scene((src / "scene.toml").string());
      from_integrator_ = spec_.engine.integrator;
      if (o_.dt > 1e-3)
        throw ConfigError("--dt " + std::to_string(o_.dt) +
                          ": must be <= 1e-3 s for any DEM contact");
      if (dir_holds_run(dir_))
        throw ConfigError("--out " + dir_.string() +
                          ": this directory already holds a run; nothing was changed");
    } else {
      spec_ = load_scene(o_.scene);
      if (dir_holds_run(dir_))
        throw ConfigError("--out " + dir_.string() +
                          ": this directory already holds a run; nothing was changed. Continue "
                          "it with 'hopperflow run --resume " +
                          dir_.string() + "' or choose another --out");
    }
    if (spec_.hopper && spec_.hopper->reinsertion.empty())
      // A run directory's scene.toml without the key comes from before it existed, when grains
      // went back on top; a new scene gets the paper's procedure.
      spec_.hopper->reinsertion = o_.resume || branch() ? "top" : "surface";
    if (o_.until > 0) spec_.duration = o_.until;
    if (!o_.preset.empty() && !o_.resume) {
      spec_.preset = o_.preset;
      spec_.engine.dt = preset_dt(o_.preset);
      spec_.engine.integrator = preset_integrator(o_.preset);
    }
    // A branch's own --dt and --integrator (only a branch takes them: main.cpp) win.
    if (o_.dt > 0) spec_.engine.dt = o_.dt;
    if (!o_.integrator.empty()) spec_.engine.integrator = integrator_from_name(o_.integrator);
    if (o_.allow_unstable_dt) spec_.allow_unstable_dt = true;
    if (o_.threads > 0) spec_.threads = o_.threads;
    check_run_size(spec_, o_.until > 0 ? "--until" : "[scene] duration",
                   o_.dt > 0 ? "--dt" : "[scene] dt");
    e_.profile.on = o_.profile;
    if (spec_.threads > 0) omp_set_num_threads(spec_.threads);
    build_structure(spec_, e_);
    hopper_ = make_hopper_controller(spec_, e_);
    if (o_.resume && !restart_) {
      read_latest_good_checkpoint(dir_);
      verify_csv_prefixes();
      e_.resume();
    } else if (branch()) {
      adopt_branch_checkpoint();
    } else {
      PackingSpec packing;  // the [packing] as read: the run's scene.toml pins the file
      add_scene_grains(spec_, e_, &packing);
      if (spec_.packing) spec_.packing = packing;
      e_.init();
      e_.check_health();  // e.g. grains placed overlapping a wall
      spec_.engine.skin = e_.settings.skin;
    }
    check_time_step();
    // 2. Now the run directory.
    prepare_dir();
    return loop();
  }

 private:
  void prepare_dir() {
    if (!o_.resume) {
      // A new run's directory is locked once it exists; another run may have started in it
      // since the check above.
      fs::create_directories(dir_);
      lock_ = durable::DirLock(dir_.string());
      if (dir_holds_run(dir_))
        throw ConfigError("--out " + dir_.string() +
                          ": another run was started in this directory meanwhile; nothing was "
                          "changed");
    }
    if (!o_.resume || restart_) {
      // scene.toml first: a run killed from here on restarts from it with --resume.
      fs::create_directories(dir_);
      write_text_atomically(dir_ / "scene.toml", scene_to_toml(spec_));
    }
    fs::create_directories(dir_ / "snapshots");
    if (spec_.output.vtk_interval > 0) fs::create_directories(dir_ / "vtk");
    if (!damaged_.empty()) {
      // Kept for inspection, and out of the way: the next checkpoint must not keep it as the
      // previous one.
      fs::rename(dir_ / "checkpoint.h5", dir_ / "checkpoint.damaged.h5");
    }
    if (branch()) {
      // The source's rows up to its checkpoint, then this run's.
      write_text_atomically(dir_ / "run.json", run_json(spec_).dump(2) + "\n");
      const fs::path src(o_.branch_from);
      copy_prefix(src / "diagnostics.csv", dir_ / "diagnostics.csv", c_.diagnostics_bytes);
      if (hopper_) copy_prefix(src / "discharge.csv", dir_ / "discharge.csv", c_.discharge_bytes);
    } else if (o_.resume && !restart_) {
      // Rows written after the checkpoint are replayed identically, so drop them first.
      truncate(dir_ / "diagnostics.csv", c_.diagnostics_bytes);
      if (hopper_) truncate(dir_ / "discharge.csv", c_.discharge_bytes);
      if (o_.until > 0) write_text_atomically(dir_ / "scene.toml", scene_to_toml(spec_));
    } else {
      write_text_atomically(dir_ / "run.json", run_json(spec_).dump(2) + "\n");
      write_text_atomically(dir_ / "diagnostics.csv", std::string(kDiagnosticsHeader) + "\n");
      if (hopper_)
        write_text_atomically(dir_ / "discharge.csv", std::string(kDischargeHeader) + "\n");
    }
    diag_.open((dir_ / "diagnostics.csv").string(), "csv");
    if (hopper_) discharge_.open((dir_ / "discharge.csv").string(), "csv");
    log_.open(dir_ / "log.txt", o_.quiet);
  }

  // The latest checkpoint, or when it is damaged or missing the previous one (the message says
  // which, why, and what it costs).
  void read_latest_good_checkpoint(const fs::path& dir) {
    const std::string latest = (dir / "checkpoint.h5").string();
    const std::string prev = previous_checkpoint_path(latest);
    HopperController* h = hopper_ ? &*hopper_ : nullptr;
    std::string why;
    if (fs::exists(latest)) {
      try {
        read_checkpoint(latest, e_, h, c_);
        return;
      } catch (const IoError& err) {
        if (!fs::exists(prev)) throw;
        why = err.what();
        damaged_ = latest;
      }
    } else {
      why = latest + " is missing";
    }
    c_ = RunCounters{};
    try {
      read_checkpoint(prev, e_, h, c_);
    } catch (const IoError& err) {
      throw IoError("no sound checkpoint to resume from: " + why + "; and " + err.what());
    }
    const double every = spec_.output.checkpoint_interval;
    std::ostringstream m;
    m << "warning: " << why << ". Resuming from the previous checkpoint " << prev
      << " at t = " << static_cast<double>(e_.step_count) * spec_.engine.dt
      << " s; this costs the simulated time since then, at most one checkpoint interval";
    if (every > 0) m << " (" << every << " s)";
    if (spec_.output.checkpoint_wall_interval > 0)
      m << " or " << spec_.output.checkpoint_wall_interval << " s of wall time";
    if (!damaged_.empty()) m << ". The damaged file is kept as checkpoint.damaged.h5";
    fallback_note_ = m.str();  // said (log and stderr) once the run directory is open
  }

  // The CSV rows that the checkpoint covers must be the ones it saw: a damaged record is found
  // before anything is appended to it.
  void verify_csv_prefixes() const {
    if (!c_.has_csv_crc32) return;  // a checkpoint from before the digests
    durable::verify_prefix((dir_ / "diagnostics.csv").string(), c_.diagnostics_bytes,
                           c_.diagnostics_crc32, "the checkpoint");
    if (hopper_)
      durable::verify_prefix((dir_ / "discharge.csv").string(), c_.discharge_bytes,
                             c_.discharge_crc32, "the checkpoint");
  }

  bool branch() const { return !o_.branch_from.empty(); }

  // dt against the integrator's predicted limit for this scene's contacts at 3 m/s (a fast
  // hopper discharge): beyond it the run is refused (exit 2) unless the scene allows it; above
  // the safe step, a warning.
  void check_time_step() {
    const Engine::StepLimits L = e_.step_limits(3.0);
    const double dt = e_.settings.dt;
    const std::string key = branch() ? "--dt" : "[scene] dt";
    std::ostringstream m;
    m << key << " = " << dt << " s: ";
    if (dt > L.limit && !spec_.allow_unstable_dt) {
      m << "beyond the predicted stability limit " << L.limit << " s of the "
        << integrator_name(e_.settings.integrator) << " integrator, set by " << L.cause << ". Use "
        << key << " <= " << L.safe << " s"
        << (e_.settings.integrator == Integrator::kImplicitDamping
                ? ""
                : " or [scene] integrator = \"implicit_damping\"")
        << ", or set [scene] allow_unstable_dt = true to run anyway";
      throw ConfigError(m.str());
    }
    if (dt > L.safe)
      std::cerr << "warning: " << m.str() << "above the safe step " << L.safe << " s of the "
                << integrator_name(e_.settings.integrator) << " integrator (limit " << L.limit
                << " s, set by " << L.cause << ")\n";
  }

  // The source run's checkpoint as this run's start: the state, springs and hopper state as
  // saved, the step counts rescaled to this run's dt (the time must be a whole number of new
  // steps). From Verlet-type state to Gear the higher derivatives start at zero.
  void adopt_branch_checkpoint() {
    const fs::path src(o_.branch_from);
    double dt_old = 0;
    read_checkpoint((src / "checkpoint.h5").string(), e_, hopper_ ? &*hopper_ : nullptr, c_,
                    &dt_old);
    const double dt = e_.settings.dt, t = static_cast<double>(e_.step_count) * dt_old;
    const std::int64_t steps = std::llround(t / dt);
    if (std::fabs(static_cast<double>(steps) * dt - t) > 1e-9 * std::max(t, dt))
      throw ConfigError("--dt " + std::to_string(dt) + ": the checkpoint's time t = " +
                        std::to_string(t) + " s is not a whole number of steps of it");
    e_.step_count = steps;
    if (hopper_) {
      HopperController::State st = hopper_->state();
      st.last_exit_step = std::llround(static_cast<double>(st.last_exit_step) * dt_old / dt);
      hopper_->restore(st);
    }
    ParticleArrays& P = e_.particles;
    if (spec_.engine.integrator == Integrator::kGear && from_integrator_ != Integrator::kGear)
      for (Deriv d : {Deriv::kJerk, Deriv::kSnap, Deriv::kAjerk, Deriv::kAsnap})
        for (std::size_t k = 0; k < P.size(); ++k) P.derivs.set(d, k, Vec3{});
    e_.resume();
  }

  static void copy_prefix(const fs::path& from, const fs::path& to, std::uintmax_t bytes) {
    std::ifstream in(from, std::ios::binary);
    if (!in) throw IoError("cannot read " + from.string());
    std::string data(bytes, '\0');
    if (!in.read(data.data(), static_cast<std::streamsize>(bytes)))
      throw IoError(from.string() + " is shorter than its checkpoint says (" +
                    std::to_string(bytes) + " bytes)");
    write_text_atomically(to, data);
  }

  static void truncate(const fs::path& p, std::uintmax_t bytes) {
    if (fs::exists(p) && fs::file_size(p) > bytes) fs::resize_file(p, bytes);
  }

  std::int64_t steps_of(double t) const { return std::llround(t / spec_.engine.dt); }
  std::int64_t every(double interval) const {
    return interval > 0 ? std::max<std::int64_t>(1, steps_of(interval)) : 0;
  }

  int loop() {
    using namespace hf::run;
    start_ = std::chrono::steady_clock::now();
    wall_before_ = c_.wall_seconds;
    first_step_ = e_.step_count;
    const std::int64_t end_step = steps_of(spec_.duration);
    const OutputSpec& out = spec_.output;
    // The observers, in the order they act after a chunk (observers.hpp).
    EnergyWatch energy(every(out.diagnostics_interval));
    std::optional<HopperEvents> hopper_events;
    if (hopper_) hopper_events.emplace(*hopper_, discharge_, energy);
    DiagnosticsRecord diagnostics(every(out.diagnostics_interval), diag_);
    SnapshotSeries snapshots(every(out.snapshot_interval));
    VtkSeries vtk(every(out.vtk_interval));
    Checkpoints checkpoints(every(out.checkpoint_interval), out.checkpoint_wall_interval,
                            wall_before_, diag_, hopper_ ? &discharge_ : nullptr);
    SignalStop signal_stop(checkpoints);
    ProgressLine progress(out.progress_interval, first_step_, end_step);
    std::vector<Observer*> observers;
    if (hopper_events) observers.push_back(&*hopper_events);
    for (Observer* o : std::initializer_list<Observer*>{&energy, &diagnostics, &snapshots, &vtk,
                                                        &checkpoints, &signal_stop, &progress})
      observers.push_back(o);
    RunState st{spec_, e_, hopper_ ? &*hopper_ : nullptr, c_, dir_, log_};

    if (!fallback_note_.empty()) log_.say(fallback_note_, true);
    if (restart_)
      log_.say("no checkpoint in " + dir_.string() + ": starting again from its scene.toml");
    log_.say(std::string(o_.resume && !restart_ ? "resuming " : "running ") + spec_.name + " (" +
             std::to_string(e_.particles.size()) + " grains, " +
             std::to_string(omp_get_max_threads()) +
             " threads) from t = " + std::to_string(e_.time()) + " s to " +
             std::to_string(spec_.duration) + " s in " + dir_.string());
    try {
      if (branch())
        checkpoints.write(
            st);  // resumable from its first moment; its outputs continue the source's
      else if (!o_.resume || restart_)
        for (Observer* o : observers) o->at_start(st);
      // The engine runs in chunks up to the next step at which an observer acts (or the end),
      // at most about a quarter of a second of wall time each, so that signals, wall-clock
      // checkpoints and progress are looked at often. Chunking changes no result: a step's
      // numbers do not depend on where a chunk ends.
      double step_seconds = 1e-3;  // wall time per step, measured as we go
      while (e_.step_count < end_step && st.stop_code < 0) {
        const std::int64_t s0 = e_.step_count;
        std::int64_t target = end_step;
        for (const Observer* o : observers) target = std::min(target, o->next_step(s0));
        const auto cap = static_cast<std::int64_t>(std::clamp(0.25 / step_seconds, 1.0, 4096.0));
        target = std::min(target, s0 + cap);
        const auto t0 = std::chrono::steady_clock::now();
        e_.run(target - s0);
        step_seconds = std::max(1e-7, run::seconds_since(t0) / double(target - s0));
        for (Observer* o : observers) {
          o->after_chunk(st);
          if (st.stop_code >= 0) break;
        }
      }
      if (st.interrupted) return st.stop_code;
      for (Observer* o : observers) o->at_end(st);
      write_summary(std::max(st.stop_code, 0), hopper_events ? hopper_events->clogs() : 0);
      write_xdmf_index(dir_.string());
    } catch (const NumericalBlowup& b) {
      log_.say(std::string("error: ") + b.what(), true);
      log_.say("the last good checkpoint is " + (dir_ / "checkpoint.h5").string() +
                   " (the blown-up state was not saved)",
               true);
      return 3;
    } catch (const durable::WriteError& w) {
      // The file being written was never put under its final name; the checkpoints on disk are
      // whole, so the run continues from the last of them once the fault is gone.
      log_.say(std::string("error: ") + w.what(), true);
      log_.say("stopped at t = " + std::to_string(e_.time()) +
                   " s; nothing damaged was kept. Once there is space: hopperflow run --resume " +
                   dir_.string(),
               true);
      return 5;
    }
    return std::max(st.stop_code, 0);
  }

  void write_summary(int code, int clogs) {
    const double wall = run::seconds_since(start_);
    const double rate =
        wall > 0 ? double(e_.step_count - first_step_) * e_.particles.size() / wall : 0;
    nlohmann::json j;
    j["scene"] = spec_.name;
    j["steps"] = e_.step_count;
    j["time_s"] = e_.time();
    j["grains"] = e_.particles.size();
    j["threads"] = omp_get_max_threads();
    j["wall_seconds_this_session"] = wall;
    j["wall_seconds_total"] = wall_before_ + wall;
    j["particle_steps_per_second"] = rate;
    if (e_.profile.on) {
      const StepProfile& pr = e_.profile.data;
      nlohmann::json ph;
      std::ostringstream table;
      table << "step profile (ms per step, " << pr.steps << " steps):";
      for (int q = 0; q < StepProfile::kPhases; ++q) {
        std::vector<double> per_thread;
        for (const auto& th : pr.threads)
          per_thread.push_back(pr.steps ? 1e3 * th.seconds[q] / pr.steps : 0.0);
        ph[StepProfile::kNames[q]] = per_thread;
        table << "\n  " << std::left << std::setw(10) << StepProfile::kNames[q];
        for (double v : per_thread) table << ' ' << std::fixed << std::setprecision(4) << v;
      }
      j["step_profile"] = {
          {"unit", "ms per step, per thread"}, {"steps", pr.steps}, {"phases", ph}};
      log_.say(table.str());
    }
    j["neighbor_rebuilds"] = e_.neighbors.rebuilds;
    // The range boundary copies (kernels/range_exchange.hpp), chosen by measurement.
    const ExchangeChooser& xc = e_.exchange_choice();
    j["range_exchange"] = {{"steps_with_copies", e_.exchange_steps()},
                           {"switches", e_.exchange_switches()},
                           {"last_trial_median_ms_per_step_with", 1e3 * xc.median_on()},
                           {"last_trial_median_ms_per_step_without", 1e3 * xc.median_off()}};
    j["stopped_by_clog"] = code == 4;
    if (hopper_) {
      const auto st = hopper_->state();
      j["hopper"] = {{"discharged_grains", st.discharged},
                     {"clogged_at_end", st.clogged},
                     {"clog_events", clogs},
                     {"grains_in_hopper", hopper_->grains_in_hopper(e_)}};
    }
    write_text_atomically(dir_ / "summary.json", j.dump(2) + "\n");
    log_.say("done: " + std::to_string(e_.step_count) + " steps, " + run::human_time(wall) +
             " wall, " + std::to_string(rate) + " particle-steps/s; results in " + dir_.string());
  }

  RunOptions o_;
  fs::path dir_;
  durable::DirLock lock_;  // held from the first read of the run directory to the end
  SceneSpec spec_;
  Engine e_;
  std::optional<HopperController> hopper_;
  RunCounters c_;
  durable::AppendFile diag_, discharge_;
  run::RunLog log_;
  bool restart_ = false;       // --resume of a run killed before its first checkpoint
  std::string damaged_;        // the latest checkpoint when it was damaged (resumed from prev)
  std::string fallback_note_;  // what the fallback to the previous checkpoint cost
  std::chrono::steady_clock::time_point start_;
  double wall_before_ = 0;
  std::int64_t first_step_ = 0;
  Integrator from_integrator_ = Integrator::kGear;  // a branch's source integrator
};

}  // namespace

int run_command(const RunOptions& o) {
  try {
    Runner r(o);
    return r.run();
  } catch (const durable::WriteError& e) {  // e.g. the disk full while preparing the directory
    std::cerr << "error: " << e.what() << '\n';
    return 5;
  } catch (const NumericalBlowup& e) {
    std::cerr << "error: " << e.what() << '\n';
    return 3;
  } catch (const std::runtime_error& e) {  // ConfigError, GeometryError, IoError: bad input
    std::cerr << "error: " << e.what() << '\n';
    return 2;
  }
}

int export_csv_command(const std::string& run_dir, const std::string& out) {
  try {
    const auto files = list_snapshots(run_dir);
    if (files.empty())
      throw IoError(run_dir + ": no snapshots (expected " + run_dir + "/snapshots/snap_*.h5)");
    std::ofstream file;
    const std::string path = out.empty() ? (fs::path(run_dir) / "snapshots.csv").string() : out;
    if (path != "-") file.open(path);
    std::ostream& os = path == "-" ? std::cout : file;
    if (!os) throw IoError("cannot write " + path);
    os << "t,id,x,y,z,vx,vy,vz,wx,wy,wz,r\n";
    // Shortest text that reads back as the same double: the CSV holds the snapshot's values
    // exactly (12 significant digits did not).
    auto num = [&os](double d) -> std::ostream& {
      char buf[32];
      const auto res = std::to_chars(buf, buf + sizeof buf, d);
      return os.write(buf, res.ptr - buf);
    };
    for (const auto& f : files) {
      const Snapshot s = read_snapshot(f);
      for (std::size_t k = 0; k < s.size(); ++k) {
        const Vec3 &x = s.position[k], &v = s.velocity[k], &w = s.angular_velocity[k];
        num(s.time) << ',' << s.id[k];
        for (double c : {x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z, s.radius[k]}) {
          os << ',';
          num(c);
        }
        os << '\n';
      }
    }
    if (path != "-") std::cerr << "wrote " << files.size() << " snapshots to " << path << '\n';
    return 0;
  } catch (const IoError& e) {
    std::cerr << "error: " << e.what() << '\n';
    return 2;
  }
}

}  // namespace hf
