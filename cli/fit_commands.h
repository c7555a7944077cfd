// `burdencal fit` and `burdencal runs`: the heap calibration of a lab session and the listing of
// its run database (issue #11; docs/cli.md).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace burdencal::cli {

struct FitArgs {
  std::string session, out, db;
  int budget = 40, threads = 1, seeds = 3;
  bool json = false;
};
CLI::App* AddFitCommand(CLI::App& app, FitArgs& a);
// Returns the exit code: 0 converged | ambiguous, 3 budget_spent, 4 failed.
int RunFit(const FitArgs& a);

struct RunsArgs {
  std::string db;
  bool json = false;
};
CLI::App* AddRunsCommand(CLI::App& app, RunsArgs& a);
void RunRuns(const RunsArgs& a);

}  // namespace burdencal::cli
