#include "run/check.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>
#include <string_view>
#include <vector>

#include "engine.hpp"
#include "io/checkpoint.hpp"
#include "io/durable.hpp"
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"
#include "run/run.hpp"
#include "scene/config.hpp"
#include "scene/scene.hpp"

namespace hf {

namespace fs = std::filesystem;

namespace {

class Report {
 public:
  explicit Report(std::ostream& out) : out_(out) {}
  void ok(const std::string& what) { out_ << "ok       " << what << '\n'; }
  void note(const std::string& what) { out_ << "note     " << what << '\n'; }
  void damaged(const std::string& what) {
    out_ << "DAMAGED  " << what << '\n';
    ++damaged_;
  }
  int damaged_count() const { return damaged_; }

 private:
  std::ostream& out_;
  int damaged_ = 0;
};

struct CheckpointInfo {
  RunCounters counters;
  std::int64_t step = 0;
  std::size_t grains = 0;
};

// The checkpoint at p loaded into an engine built from the run's scene (throws IoError).
CheckpointInfo load_checkpoint(const fs::path& p, const SceneSpec& spec) {
  Engine e;
  build_structure(spec, e);
  auto hopper = make_hopper_controller(spec, e);
  CheckpointInfo info;
  read_checkpoint(p.string(), e, hopper ? &*hopper : nullptr, info.counters);
  info.step = e.step_count;
  info.grains = e.particles.size();
  return info;
}

std::optional<CheckpointInfo> check_checkpoint(const fs::path& p, const SceneSpec& spec,
                                               Report& r) {
  if (!fs::exists(p)) return std::nullopt;
  try {
    const CheckpointInfo info = load_checkpoint(p, spec);
    std::ostringstream m;
    m << p.filename().string() << " (t = " << static_cast<double>(info.step) * spec.engine.dt
      << " s, " << info.grains << " grains, digest verified)";
    r.ok(m.str());
    return info;
  } catch (const std::exception& err) {
    r.damaged(p.filename().string() + ": " + err.what());
    return std::nullopt;
  }
}

// A run directory's scene.toml (throws ConfigError); one from before the reinsertion key put
// grains back on top (as the run driver reads it on resume).
SceneSpec load_run_scene(const fs::path& dir) {
  SceneSpec spec = load_scene((dir / "scene.toml").string());
  if (spec.hopper && spec.hopper->reinsertion.empty()) spec.hopper->reinsertion = "top";
  return spec;
}

// What is wrong with a data row of a CSV record ("" when nothing): `cols` finite numbers, the
// first (time) not before last_t, which it then becomes.
std::string csv_row_problem(std::string_view line, std::size_t line_no, std::size_t cols,
                            double& last_t) {
  std::size_t fields = 0, f0 = 0;
  for (;;) {
    const std::size_t f1 = std::min(line.find(',', f0), line.size());
    double v = 0;
    const auto res = std::from_chars(line.data() + f0, line.data() + f1, v);
    if (res.ec != std::errc() || res.ptr != line.data() + f1 || !std::isfinite(v))
      return "line " + std::to_string(line_no) + ", field " + std::to_string(fields + 1) +
             " is not a finite number: '" + std::string(line.substr(f0, f1 - f0)) + "'";
    if (fields == 0) {
      if (v < last_t)
        return "line " + std::to_string(line_no) + ": time " + std::to_string(v) +
               " s is before the previous row's";
      last_t = v;
    }
    ++fields;
    if (f1 == line.size()) break;
    f0 = f1 + 1;
  }
  if (fields != cols)
    return "line " + std::to_string(line_no) + " has " + std::to_string(fields) +
           " fields, expected " + std::to_string(cols);
  return "";
}

// Whether the prefix of a CSV record each checkpoint covers is there with the CRC it recorded.
bool csv_prefixes_agree(const std::string& name, const std::string& text, Report& r,
                        const std::vector<std::pair<std::string, CheckpointInfo>>& checkpoints,
                        bool discharge) {
  bool ok = true;
  for (const auto& [cp, info] : checkpoints) {
    const std::uint64_t bytes =
        discharge ? info.counters.discharge_bytes : info.counters.diagnostics_bytes;
    const std::uint32_t want =
        discharge ? info.counters.discharge_crc32 : info.counters.diagnostics_crc32;
    if (text.size() < bytes) {
      r.damaged(name + ": " + std::to_string(text.size()) + " bytes, fewer than the " +
                std::to_string(bytes) + " that " + cp + " covers");
      ok = false;
    } else if (info.counters.has_csv_crc32 &&
               durable::crc32(0, std::string_view(text).substr(0, bytes)) != want) {
      r.damaged(name + ": its first " + std::to_string(bytes) + " bytes (covered by " + cp +
                ") do not have the CRC-32 the checkpoint recorded");
      ok = false;
    }
  }
  return ok;
}

// Parses a CSV record: header as expected, every row `cols` finite numbers, the first column
// (time) never decreasing, and the prefixes the checkpoints cover. Reports the first bad line.
void check_csv(const fs::path& p, const std::string& header, std::size_t cols, Report& r,
               const std::vector<std::pair<std::string, CheckpointInfo>>& checkpoints,
               bool discharge) {
  if (!fs::exists(p)) {
    r.damaged(p.filename().string() + ": missing");
    return;
  }
  std::string text;
  try {
    text = durable::read_file(p.string());
  } catch (const IoError& e) {
    r.damaged(e.what());
    return;
  }
  const std::string name = p.filename().string();
  std::size_t line_no = 0, pos = 0, rows = 0;
  double last_t = -INFINITY;
  bool bad = false;
  while (pos < text.size() && !bad) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) {
      r.damaged(name + ": line " + std::to_string(line_no + 1) +
                " has no end of line (a partly written row)");
      bad = true;
      break;
    }
    const std::string_view line(text.data() + pos, end - pos);
    ++line_no;
    if (line_no == 1) {
      if (line != header) {
        r.damaged(name + ": line 1 is not the header '" + header + "'");
        bad = true;
      }
    } else {
      const std::string problem = csv_row_problem(line, line_no, cols, last_t);
      if (!problem.empty()) {
        r.damaged(name + ": " + problem);
        bad = true;
      }
      ++rows;
    }
    pos = end + 1;
  }
  if (!csv_prefixes_agree(name, text, r, checkpoints, discharge)) bad = true;
  if (!bad) r.ok(name + " (" + std::to_string(rows) + " rows, agrees with the checkpoints)");
}

void check_snapshots(const fs::path& dir, const SceneSpec& spec,
                     const std::optional<CheckpointInfo>& latest, Report& r) {
  const auto files = list_snapshots(dir.string());
  if (files.empty()) {
    r.damaged("snapshots/: no snapshot files");
    return;
  }
  std::optional<std::int64_t> first_index, prev_index, prev_step;
  std::size_t grains = 0, good = 0;
  for (const auto& f : files) {
    const std::string name = "snapshots/" + fs::path(f).filename().string();
    const std::string stem = fs::path(f).stem().string();  // snap_NNNNNNNN
    std::int64_t index = -1;
    const auto res = std::from_chars(stem.data() + 5, stem.data() + stem.size(), index);
    if (stem.size() != 13 || res.ec != std::errc() || res.ptr != stem.data() + stem.size()) {
      r.damaged(name + ": not a snapshot name (snap_NNNNNNNN.h5)");
      continue;
    }
    if (prev_index && index != *prev_index + 1)
      r.damaged("snapshots/: " + std::to_string(index - *prev_index - 1) + " missing before " +
                name);
    if (!first_index) first_index = index;
    prev_index = index;
    try {
      const Snapshot s = read_snapshot(f);
      if (grains == 0) grains = s.size();
      for (std::size_t k = 1; k < s.size(); ++k)
        if (s.id[k] <= s.id[k - 1]) throw IoError("grain ids not strictly increasing");
      if (prev_step && s.step <= *prev_step)
        throw IoError("step " + std::to_string(s.step) + " does not follow the previous one's " +
                      std::to_string(*prev_step));
      if (std::fabs(s.time - static_cast<double>(s.step) * spec.engine.dt) >
          1e-9 * std::max(1.0, s.time))
        throw IoError("time " + std::to_string(s.time) + " s is not step x dt");
      prev_step = s.step;
      ++good;
    } catch (const std::exception& e) {
      r.damaged(std::string(e.what()));
    }
  }
  std::ostringstream m;
  m << "snapshots/ (" << good << " of " << files.size() << " files sound, indices "
    << first_index.value_or(0) << ".." << prev_index.value_or(0) << ", " << grains << " grains)";
  if (good == files.size()) r.ok(m.str());
  if (latest && prev_index && *prev_index + 1 < latest->counters.next_snapshot)
    r.damaged("snapshots/: the checkpoint counts " +
              std::to_string(latest->counters.next_snapshot) + " snapshots, the last file is " +
              std::to_string(*prev_index));
  if (latest && prev_index && *prev_index + 1 > latest->counters.next_snapshot)
    r.note("snapshots/: " + std::to_string(*prev_index + 1 - latest->counters.next_snapshot) +
           " written after the latest checkpoint (a resume writes them again, the same)");
}

}  // namespace

void verify_record(const std::string& dir, const std::string& name) {
  const fs::path ckpt = fs::path(dir) / "checkpoint.h5";
  const fs::path record = fs::path(dir) / name;
  if (!fs::exists(ckpt) || !fs::exists(record)) return;
  const std::string key = name == "discharge.csv" ? "discharge" : "diagnostics";
  std::int64_t bytes = 0, crc = 0;
  {
    h5::Handle f = h5::open_file(ckpt.string());  // its digest verified
    if (!h5::has_attr(f, key + "_crc32")) return;
    bytes = h5::read_attr_int(f, key + "_bytes");
    crc = h5::read_attr_int(f, key + "_crc32");
  }
  durable::verify_prefix(record.string(), static_cast<std::uint64_t>(bytes),
                         static_cast<std::uint32_t>(crc), ckpt.string());
}

int check_run_dir(const std::string& dir_s, std::ostream& out) {
  const fs::path dir(dir_s);
  Report r(out);
  if (!fs::exists(dir / "scene.toml")) {
    out << "error: " << dir_s << " is not a run directory (no scene.toml)\n";
    return 2;
  }
  SceneSpec spec;
  try {
    spec = load_run_scene(dir);
    r.ok("scene.toml");
  } catch (const std::exception& e) {
    r.damaged(std::string("scene.toml: ") + e.what());
    return 1;
  }
  std::vector<std::pair<std::string, CheckpointInfo>> cps;
  std::optional<CheckpointInfo> latest;
  for (const char* name : {"checkpoint.h5", "checkpoint.prev.h5"}) {
    auto info = check_checkpoint(dir / name, spec, r);
    if (info) {
      if (!latest || info->step > latest->step) latest = info;
      cps.emplace_back(name, *info);
    }
  }
  if (!fs::exists(dir / "checkpoint.h5") && !fs::exists(dir / "checkpoint.prev.h5"))
    r.note("no checkpoint: the run stopped before its first one ('run --resume' starts it again)");
  else if (cps.empty())
    r.damaged("no sound checkpoint: the run cannot be resumed");
  if (fs::exists(dir / "checkpoint.damaged.h5"))
    r.note("checkpoint.damaged.h5: a damaged checkpoint that a resume set aside");
  check_snapshots(dir, spec, latest, r);
  check_csv(dir / "diagnostics.csv", kDiagnosticsHeader, 8, r, cps, false);
  if (spec.hopper) check_csv(dir / "discharge.csv", kDischargeHeader, 3, r, cps, true);
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().extension() == ".tmp")
      r.note(fs::relative(e.path(), dir).string() +
             ": a temporary file left by a write that never finished (ignored; removed by the "
             "next write of that file)");
  if (r.damaged_count() == 0) {
    out << "sound: every file of " << dir_s << " verified\n";
    return 0;
  }
  out << r.damaged_count() << " damaged\n";
  return 1;
}

int seal_run_dir(const std::string& dir_s, std::ostream& out) {
  const fs::path dir(dir_s);
  if (!fs::exists(dir / "scene.toml")) {
    out << "error: " << dir_s << " is not a run directory (no scene.toml)\n";
    return 2;
  }
  // A running engine replaces its checkpoint and snapshots meanwhile: no sealing beside it.
  durable::DirLock lock;
  try {
    lock = durable::DirLock(dir_s);
  } catch (const IoError& e) {
    out << "error: " << e.what() << "\n";
    return 2;
  }
  SceneSpec spec;
  try {
    spec = load_run_scene(dir);
  } catch (const std::exception& e) {
    out << "error: scene.toml: " << e.what() << "\n";
    return 2;
  }
  std::vector<fs::path> files;
  for (const char* name : {"checkpoint.h5", "checkpoint.prev.h5"})
    if (fs::exists(dir / name)) files.push_back(dir / name);
  for (const auto& f : list_snapshots(dir.string())) files.emplace_back(f);
  int sealed = 0, had = 0, failed = 0;
  for (const fs::path& f : files) {
    const std::string name = fs::relative(f, dir).string();
    const bool is_checkpoint = f.parent_path() == dir;
    const std::string site = is_checkpoint ? "checkpoint" : "snapshot";
    const std::string sealing = f.string() + ".sealing";
    try {
      std::string bytes = durable::read_file(f.string());
      if (bytes.size() < 8 || bytes.compare(0, 4, "\x89HDF") != 0) {
        ++had;
        continue;
      }
      bytes.insert(0, durable::kUserBlock, '\0');
      durable::seal(bytes);
      durable::write_file(sealing, bytes, site);
      if (is_checkpoint)
        load_checkpoint(sealing, spec);
      else
        read_snapshot(sealing);
      durable::write_file(f.string(), bytes, site);
      fs::remove(sealing);
      out << "sealed   " << name << '\n';
      ++sealed;
    } catch (const durable::WriteError& e) {
      std::error_code ec;
      fs::remove(sealing, ec);
      out << "error: " << name << ": " << e.what() << '\n';
      return 5;
    } catch (const std::exception& e) {
      std::error_code ec;
      fs::remove(sealing, ec);
      out << "DAMAGED  " << name << ": " << e.what() << " (left as it was)\n";
      ++failed;
    }
  }
  out << sealed << " sealed, " << had << " had a digest already, " << failed << " damaged\n";
  return failed ? 1 : 0;
}

}  // namespace hf
