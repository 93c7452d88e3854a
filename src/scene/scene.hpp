// The one scene builder: a SceneSpec (from TOML) becomes an Engine, plus the hopper procedure of
// the paper when the scene has a [hopper] table (plugged fill, opening, reinsertion on top).
#pragma once

#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "engine.hpp"
#include "scene/config.hpp"

namespace hf {

// Materials, walls and settings: everything but the grains (a resumed run loads those).
void build_structure(const SceneSpec& s, Engine& e);

// Adds the scene's grains: the [packing] file's (with their file ids), then the [[particle]]
// tables, the lattice and the hopper fill (ids counting on from the largest so far). Throws
// ConfigError/GeometryError when they do not fit, a packing file is bad, or explicit grains
// (packing and [[particle]]) overlap by more than scene.max_initial_overlap. When the scene has
// a packing and `resolved` is given, it receives the packing table as read: the format found,
// the CSV time chosen and the file's digest (for the run's scene.toml).
void add_scene_grains(const SceneSpec& s, Engine& e, PackingSpec* resolved = nullptr);

// The hopper procedure during a run. All decisions happen on whole step numbers, so a resumed
// run makes them at exactly the same steps.
class HopperController {
 public:
  struct State {
    bool opened = false;
    bool clogged = false;
    std::int64_t last_exit_step = 0;  // step of the last reinsertion event that moved a grain
    std::int64_t discharged = 0;      // grains reinserted in all
    std::string rng;                  // mt19937_64 state (text)
  };
  struct Event {
    double time = 0;
    int reinserted = 0;
    std::size_t in_hopper = 0;
    bool clog_detected = false;
    bool opened_now = false;
  };

  HopperController(const SceneSpec& s, int plug_wall, int cone_wall);

  // Call after every step. Returns true when something happened (opening or reinsertion).
  bool after_step(Engine& e, Event& ev);

  // The first step number after `step` at which after_step() may act (the opening or a
  // reinsertion event): a run may go from `step` to it without calling after_step() between.
  std::int64_t next_event_step(std::int64_t step) const;

  State state() const;
  void restore(const State& st);
  double z_orifice() const { return z_o_; }
  std::size_t grains_in_hopper(const Engine& e) const;

 private:
  int reinsert(Engine& e);
  // The two placements (HopperSpec::reinsertion) of the grains `out`; `solid`: every other grain.
  void place_on_top(Engine& e, const std::vector<std::size_t>& out, double z_surf);
  void place_on_surface(Engine& e, const std::vector<std::size_t>& out,
                        std::vector<std::size_t> solid, double z_surf);
  HopperSpec h_;
  double dt_, z_o_, z_top_;
  int plug_wall_, cone_wall_;
  std::int64_t opening_step_, period_steps_, clog_steps_;
  State st_;
  std::mt19937_64 rng_;
};

// Builds the controller for a hopper scene (the walls must come from build_structure).
std::optional<HopperController> make_hopper_controller(const SceneSpec& s, const Engine& e);

}  // namespace hf
