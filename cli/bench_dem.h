// `burdencal bench dem`: our engine and LIGGGHTS on the same settled bed, side by side in one
// run; prints particle-steps per second for each and their ratio (a benchmark, not a test).
#pragma once

#include <CLI/CLI.hpp>

namespace burdencal::cli {

struct BenchArgs {
  std::string json_out, work_dir;
  int n = 10000;
  long steps = 20000;
  double settle_s = 0.3;
  bool skip_liggghts = false;  // our engine only (LIGGGHTS figures null)
};

CLI::App* AddBenchCommand(CLI::App& app, BenchArgs& args);
void RunBenchDem(const BenchArgs& args);

}  // namespace burdencal::cli
