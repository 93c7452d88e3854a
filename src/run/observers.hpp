// What a run does between chunks of steps, one small type per concern: the hopper's events
// (opening, the discharge record, clogs), the energy watch, the diagnostics record, the snapshot
// and VTK series, the checkpoints, the signal stop and the progress line. The run loop (run.cpp)
// asks each observer for the next step it acts at, runs the engine up to the nearest one, then
// calls each in turn. A new output is a new Observer in the list; the loop does not change.
// Observers are called between chunks only (never inside a step), so virtual calls cost nothing.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <string>

#include "engine.hpp"
#include "io/checkpoint.hpp"
#include "io/durable.hpp"
#include "io/snapshot_io.hpp"
#include "scene/config.hpp"
#include "scene/scene.hpp"

namespace hf::run {

namespace fs = std::filesystem;

// log.txt, and stderr unless quiet (errors always); on a terminal the progress line is
// rewritten in place.
class RunLog {
 public:
  void open(const fs::path& file, bool quiet);
  void say(const std::string& line, bool error = false);
  void status(const std::string& line);  // the progress line: in place on a terminal
  bool tty() const { return tty_; }

 private:
  std::ofstream file_;
  bool quiet_ = false, tty_ = false;
};

// What the loop shares with its observers.
struct RunState {
  RunState(const SceneSpec& spec_, Engine& engine_, HopperController* hopper_,
           RunCounters& counters_, const fs::path& dir_, RunLog& log_)
      : spec(spec_), engine(engine_), hopper(hopper_), counters(counters_), dir(dir_), log(log_) {}
  const SceneSpec& spec;
  Engine& engine;
  HopperController* hopper;  // null for a scene without a hopper
  RunCounters& counters;     // the outputs' resume state, saved in every checkpoint
  const fs::path& dir;
  RunLog& log;
  int stop_code = -1;        // >= 0: the loop ends after this chunk, with this exit code
  bool interrupted = false;  // a signal: the loop returns at once (no end state, no summary)

  std::int64_t step() const { return engine.step_count; }
  // The grains and the diagnostics at the current step, made once for every observer that needs
  // them; forget() after moving grains by hand.
  const Snapshot& snapshot();
  const Diagnostics& diagnostics();
  void forget() { snapshot_.reset(), diagnostics_.reset(); }

 private:
  std::optional<Snapshot> snapshot_;
  std::optional<Diagnostics> diagnostics_;
  std::int64_t snapshot_step_ = -1, diagnostics_step_ = -1;
};

class Observer {
 public:
  static constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();
  virtual ~Observer() = default;
  // The first step after s at which this observer acts (kNever: none it knows in advance).
  virtual std::int64_t next_step(std::int64_t) const { return kNever; }
  // The first moment of a new run (not of a resume or a branch).
  virtual void at_start(RunState&) {}
  // After every chunk of steps; acts when due.
  virtual void after_chunk(RunState&) = 0;
  // The end of the run (its duration reached, or stopped by a clog).
  virtual void at_end(RunState&) {}
};

// Acts every `every` steps (at whole multiples of it).
class Periodic : public Observer {
 public:
  explicit Periodic(std::int64_t every) : every_(every) {}
  std::int64_t next_step(std::int64_t s) const override {
    return every_ > 0 ? (s / every_ + 1) * every_ : kNever;
  }
  bool due(std::int64_t s) const { return every_ > 0 && s % every_ == 0; }
  std::int64_t every() const { return every_; }

 private:
  std::int64_t every_;
};

// Contacts only dissipate and walls are static, so K + U_elastic + U_gravity can only fall,
// except when the hopper moves grains back on top (restart() then). A rise of half the mobile
// energy between two checks is an integrator adding energy: a blow-up (NumericalBlowup). The
// engine's own health check (non-finite or runaway state) comes first.
class EnergyWatch : public Periodic {
 public:
  using Periodic::Periodic;
  void at_start(RunState& st) override { check(st); }
  void after_chunk(RunState& st) override {
    if (due(st.step())) check(st);
  }
  void restart() { valid_ = false; }

 private:
  void check(RunState& st);
  bool valid_ = false;
  double energy_ = 0, mobile_ = 0, time_ = 0;
};

// The hopper's events: the orifice opening, a row of discharge.csv per reinsertion, clogs (the
// run stops with exit code 4 when the scene says so).
class HopperEvents : public Observer {
 public:
  HopperEvents(const HopperController& hopper, durable::AppendFile& record, EnergyWatch& energy)
      : hopper_(hopper), record_(record), energy_(energy) {}
  std::int64_t next_step(std::int64_t s) const override { return hopper_.next_event_step(s); }
  void after_chunk(RunState& st) override;
  int clogs() const { return clogs_; }

 private:
  const HopperController& hopper_;
  durable::AppendFile& record_;
  EnergyWatch& energy_;
  int clogs_ = 0;
};

// A row of diagnostics.csv every interval.
class DiagnosticsRecord : public Periodic {
 public:
  DiagnosticsRecord(std::int64_t every, durable::AppendFile& record)
      : Periodic(every), record_(record) {}
  void at_start(RunState& st) override { write(st); }
  void after_chunk(RunState& st) override {
    if (due(st.step())) write(st);
  }

 private:
  void write(RunState& st);
  durable::AppendFile& record_;
};

// snapshots/snapshot_NNNNNN.h5 every interval, and the end state whatever the interval.
class SnapshotSeries : public Periodic {
 public:
  using Periodic::Periodic;
  void at_start(RunState& st) override { write(st); }
  void after_chunk(RunState& st) override {
    if (due(st.step())) write(st);
  }
  // A duration that is not a whole number of intervals ends with one more, off the grid.
  void at_end(RunState& st) override {
    if (!due(st.step())) write(st);
  }

 private:
  void write(RunState& st);
};

// vtk/grains_NNNNNN.vtk (legacy ASCII, for old tools) every interval; off when 0.
class VtkSeries : public Periodic {
 public:
  using Periodic::Periodic;
  void at_start(RunState& st) override {
    if (every() > 0) write(st);
  }
  void after_chunk(RunState& st) override {
    if (due(st.step())) write(st);
  }

 private:
  void write(RunState& st);
};

// checkpoint.h5 (the previous one kept) every interval of simulated time and every interval of
// wall time, and at the end unless one was just written at that step (so that the previous
// checkpoint stays an earlier state to fall back to).
class Checkpoints : public Periodic {
 public:
  // wall_before: the wall time of the run's earlier sessions (s); discharge: null without a
  // hopper.
  Checkpoints(std::int64_t every, double wall_every, double wall_before,
              const durable::AppendFile& diagnostics, const durable::AppendFile* discharge)
      : Periodic(every),
        wall_every_(wall_every),
        wall_before_(wall_before),
        diagnostics_(diagnostics),
        discharge_(discharge) {}
  void at_start(RunState& st) override { write(st); }
  void after_chunk(RunState& st) override;
  void at_end(RunState& st) override {
    if (last_step_ != st.step()) write(st);
  }
  void write(RunState& st);

 private:
  double wall_every_, wall_before_;
  const durable::AppendFile& diagnostics_;
  const durable::AppendFile* discharge_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(),
                                        last_wall_ = start_;
  std::int64_t last_step_ = -1;
};

// SIGINT/SIGTERM: a checkpoint, the XDMF index, a message saying how to continue; exit 130.
class SignalStop : public Observer {
 public:
  explicit SignalStop(Checkpoints& checkpoints) : checkpoints_(checkpoints) { install(); }
  void after_chunk(RunState& st) override;

 private:
  static void install();
  Checkpoints& checkpoints_;
};

// The progress line: simulated time, grains in the hopper, speed, ETA.
class ProgressLine : public Observer {
 public:
  ProgressLine(double interval, std::int64_t first_step, std::int64_t end_step)
      : interval_(interval), first_step_(first_step), end_step_(end_step) {}
  void after_chunk(RunState& st) override;
  void at_end(RunState& st) override { show(st, true); }

 private:
  void show(RunState& st, bool as_line);
  double interval_;
  std::int64_t first_step_, end_step_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_ = start_;
};

std::string human_time(double seconds);
double seconds_since(std::chrono::steady_clock::time_point t);
void write_text_atomically(const fs::path& p, const std::string& text);
// Legacy VTK polydata (ParaView reads it): points, radius, velocity, angular velocity, id.
void write_vtk(const fs::path& p, const Snapshot& s);

}  // namespace hf::run
