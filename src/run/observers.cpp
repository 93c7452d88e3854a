#include "run/observers.hpp"

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "io/xdmf.hpp"

namespace hf::run {

namespace {
std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) {
  g_signal.store(sig);
}
}  // namespace

std::string human_time(double s) {
  std::ostringstream o;
  if (s >= 3600)
    o << static_cast<long>(s / 3600) << "h" << std::setw(2) << std::setfill('0')
      << static_cast<long>(s / 60) % 60 << "m";
  else if (s >= 60)
    o << static_cast<long>(s / 60) << "m" << std::setw(2) << std::setfill('0')
      << static_cast<long>(s) % 60 << "s";
  else
    o << std::fixed << std::setprecision(1) << s << "s";
  return o.str();
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

void write_text_atomically(const fs::path& p, const std::string& text) {
  durable::write_file(p.string(), text, "text");
}

void write_vtk(const fs::path& p, const Snapshot& s) {
  std::ostringstream o;
  o << std::setprecision(9);
  o << "# vtk DataFile Version 3.0\nhopperflow grains t=" << s.time << "\nASCII\n"
    << "DATASET POLYDATA\nPOINTS " << s.size() << " double\n";
  for (const Vec3& x : s.position) o << x.x << ' ' << x.y << ' ' << x.z << '\n';
  o << "VERTICES " << s.size() << ' ' << 2 * s.size() << '\n';
  for (std::size_t k = 0; k < s.size(); ++k) o << "1 " << k << '\n';
  o << "POINT_DATA " << s.size() << "\nSCALARS radius double 1\nLOOKUP_TABLE default\n";
  for (double r : s.radius) o << r << '\n';
  o << "SCALARS id unsigned_int 1\nLOOKUP_TABLE default\n";
  for (auto id : s.id) o << id << '\n';
  o << "VECTORS velocity double\n";
  for (const Vec3& v : s.velocity) o << v.x << ' ' << v.y << ' ' << v.z << '\n';
  o << "VECTORS angular_velocity double\n";
  for (const Vec3& v : s.angular_velocity) o << v.x << ' ' << v.y << ' ' << v.z << '\n';
  write_text_atomically(p, o.str());
}

// ---- RunLog, RunState ----

void RunLog::open(const fs::path& file, bool quiet) {
  file_.open(file, std::ios::app);
  quiet_ = quiet;
  tty_ = ::isatty(STDERR_FILENO);
}

void RunLog::say(const std::string& line, bool error) {
  file_ << line << '\n';
  file_.flush();
  if (!quiet_ || error) {
    if (tty_) std::cerr << "\r\33[K";
    std::cerr << line << '\n';
  }
}

void RunLog::status(const std::string& line) {
  if (!quiet_) std::cerr << "\r\33[K" << line << std::flush;
}

const Snapshot& RunState::snapshot() {
  if (!snapshot_ || snapshot_step_ != step()) {
    snapshot_ = snapshot_of(engine.particles, engine.time(), step());
    snapshot_step_ = step();
  }
  return *snapshot_;
}

const Diagnostics& RunState::diagnostics() {
  if (!diagnostics_ || diagnostics_step_ != step()) {
    diagnostics_ = engine.diagnostics();
    diagnostics_step_ = step();
  }
  return *diagnostics_;
}

// ---- the observers ----

void EnergyWatch::check(RunState& st) {
  const Diagnostics& d = st.diagnostics();
  st.engine.check_health(d);
  const double E = d.kinetic + d.elastic + d.potential, mobile = d.kinetic + d.elastic;
  if (valid_ && E - energy_ > 0.5 * mobile_ + 1e-9) {
    std::ostringstream m;
    m << "numerical blow-up between t = " << time_ << " s and t = " << d.time
      << " s: the total energy rose from " << energy_ << " J to " << E
      << " J although contacts only dissipate";
    throw NumericalBlowup(m.str() + st.engine.blowup_advice(d.max_speed));
  }
  energy_ = E;
  mobile_ = mobile;
  time_ = d.time;
  valid_ = true;
}

void HopperEvents::after_chunk(RunState& st) {
  HopperController::Event ev;
  if (!st.hopper->after_step(st.engine, ev)) return;
  st.forget();        // grains were moved by hand
  energy_.restart();  // and the energy with them
  if (ev.opened_now) {
    st.log.say("t = " + std::to_string(ev.time) + " s: orifice opened");
  } else {
    std::ostringstream row;
    row << std::setprecision(10) << ev.time << ',' << ev.reinserted << ',' << ev.in_hopper << '\n';
    record_.append(row.str());
  }
  if (ev.clog_detected) {
    st.log.say("t = " + std::to_string(ev.time) + " s: CLOG - no grain has left for " +
               std::to_string(st.spec.hopper->clog_time) + " s");
    clogs_++;
    if (st.spec.hopper->stop_on_clog) st.stop_code = 4;
  }
}

void DiagnosticsRecord::write(RunState& st) {
  const Diagnostics& d = st.diagnostics();
  std::ostringstream row;
  row << std::setprecision(10) << d.time << ',' << d.kinetic << ',' << d.elastic << ','
      << d.potential << ',' << d.contacts << ',' << d.wall_contacts << ',' << d.max_overlap << ','
      << d.rebuilds << '\n';
  record_.append(row.str());
}

void SnapshotSeries::write(RunState& st) {
  write_snapshot((st.dir / "snapshots" / snapshot_name(st.counters.next_snapshot++)).string(),
                 st.snapshot(),
                 {st.spec.output.snapshot_single, st.spec.output.snapshot_compression});
}

void VtkSeries::write(RunState& st) {
  char name[40];
  std::snprintf(name, sizeof name, "grains_%06lld.vtk",
                static_cast<long long>(st.counters.next_vtk++));
  write_vtk(st.dir / "vtk" / name, st.snapshot());
}

void Checkpoints::after_chunk(RunState& st) {
  if (due(st.step()) || (wall_every_ > 0 && seconds_since(last_wall_) > wall_every_)) write(st);
}

void Checkpoints::write(RunState& st) {
  RunCounters& c = st.counters;
  c.diagnostics_bytes = diagnostics_.size();
  c.diagnostics_crc32 = diagnostics_.crc();
  c.discharge_bytes = discharge_ ? discharge_->size() : 0;
  c.discharge_crc32 = discharge_ ? discharge_->crc() : 0;
  c.wall_seconds = wall_before_ + seconds_since(start_);
  write_checkpoint((st.dir / "checkpoint.h5").string(), st.engine, st.hopper, c);
  last_wall_ = std::chrono::steady_clock::now();
  last_step_ = st.step();
}

void SignalStop::install() {
  g_signal.store(0);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

void SignalStop::after_chunk(RunState& st) {
  if (g_signal.load() == 0) return;
  checkpoints_.write(st);
  write_xdmf_index(st.dir.string());
  st.log.say("interrupted (signal " + std::to_string(g_signal.load()) +
             ") at t = " + std::to_string(st.engine.time()) +
             " s; checkpoint written. Continue with: hopperflow run --resume " + st.dir.string());
  st.stop_code = 130;
  st.interrupted = true;
}

void ProgressLine::after_chunk(RunState& st) {
  const double since = seconds_since(last_);
  if ((st.log.tty() && since > 0.5) || since > interval_) {
    show(st, false);
    last_ = std::chrono::steady_clock::now();
  }
}

void ProgressLine::show(RunState& st, bool as_line) {
  const Engine& e = st.engine;
  const double wall = seconds_since(start_);
  const double done_steps = static_cast<double>(e.step_count - first_step_);
  const double rate = wall > 0 ? done_steps * e.particles.size() / wall : 0;
  const double left = done_steps > 0 ? (end_step_ - e.step_count) * wall / done_steps : 0;
  std::ostringstream o;
  o << "t = " << std::fixed << std::setprecision(4) << e.time() << " s (" << std::setprecision(1)
    << 100.0 * e.step_count / std::max<std::int64_t>(1, end_step_) << "%)";
  if (st.hopper) o << ", in hopper " << st.hopper->grains_in_hopper(e);
  o << ", " << std::scientific << std::setprecision(3) << rate << " particle-steps/s"
    << ", ETA " << human_time(left);
  if (st.log.tty() && !as_line)
    st.log.status(o.str());
  else
    st.log.say(o.str());
}

}  // namespace hf::run
