// `burdencal fit` and `burdencal runs`: the heap calibration of a lab session and the listing of
// its run database (issue #11; docs/cli.md).
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>

#include "burdencal/calib/calibration.h"

namespace burdencal::cli {

struct FitArgs {
  std::string session, out, db;
  int budget = 40, threads = 1, seeds = 3;
  bool json = false;
};
CLI::App* AddFitCommand(CLI::App& app, FitArgs& a);
// The fit of a session (shared by `fit` and `run`): loads the problem, opens the database
// (--db, or OUT/runs.h5 seeded from SESSION/runs.h5), calibrates, writes OUT/card.json and
// OUT/fit.json. `measured` is RunSession's result (its partial card, and the experiments whose
// sizes, speeds and slopes become the card's validity `scope`).
struct FitStageResult {
  calib::FitSummary summary;
  nlohmann::json fit;  // fit.json
  calib::CalibrationProblem problem;
  std::string db;  // the run database used
};
// `progress`: the fit's progress lines on stderr (runs done of the budget, best so far, ETA).
FitStageResult FitStage(const std::string& session, const nlohmann::json& measured,
                        const std::string& out, const std::string& db, int budget, int threads,
                        int seeds, bool progress = true);
// The lines of a free shape kind (fit.json's shape_kind), empty without one.
std::string KindReport(const nlohmann::json& fit);
// Returns the exit code: 0 converged | ambiguous, 3 budget_spent, 4 failed, 5 mismatch.
int RunFit(const FitArgs& a);

struct RunsArgs {
  std::string db;
  bool json = false;
  bool forget_failed = false;
};
CLI::App* AddRunsCommand(CLI::App& app, RunsArgs& a);
void RunRuns(const RunsArgs& a);

}  // namespace burdencal::cli
