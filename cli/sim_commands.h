// `burdencal sim drop|roll|tilt|heap`: the thesis's experiments in the embedded DEM.
#pragma once

#include <CLI/CLI.hpp>

namespace burdencal::cli {

struct SimArgs {
  std::string experiment, params, out, material, surface, emit_liggghts;
  double height_m = 1.0, slope_deg = 30.0, tilt_start_deg = -1, tilt_rate_deg_s = 2.0;
  double youngs_scale = 1.0, rayleigh_fraction = 0,  // 0: the scenario's default step
      sample_fps = 800;
  int n = 5000, threads = 1;
  uint64_t seed = 1;
  bool progress = false;               // heap: progress lines on stderr
  std::string checkpoint;              // heap: state file to write and to continue from
  std::string session, experiment_id;  // heap: simulate exactly this experiment of a session
  double checkpoint_every_s = 0.5, stop_at_s = 0;
  double max_time_s = 12.0;
};

CLI::App* AddSimCommand(CLI::App& app, SimArgs& args);
// Runs it; throws InputError on bad input.
void RunSim(const SimArgs& args);

}  // namespace burdencal::cli
