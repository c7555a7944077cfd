// `burdencal diagnose SESSION --out DIR`: the discrepancy diagnosis of a lab session (issue #12,
// calib/diagnosis.h, docs/cli.md). Writes DIR/diagnosis.json and DIR/card.json (the measured
// card extended by the diagnosed cause); exit 0 whatever the verdict, 2 for bad input. A session
// with heaps and materials is first calibrated (`burdencal fit` into DIR/fit/, with --db,
// --budget, --seeds), and its heaps are tested against our DEM at the fitted card.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "burdencal/calib/heap_candidates.h"
#include "fit_commands.h"

namespace burdencal::cli {

struct DiagnoseArgs {
  std::string session, out;
  int threads = 2;
  bool json = false, quiet = false;
  std::string db;  // the fit's run database (default DIR/fit/runs.h5)
  int budget = 40, seeds = 3;
  // The heap-side candidates fitted (DEM heap runs) and the clump kinds the shape tries.
  std::vector<std::string> heap_candidates = {"cohesion", "shape", "size_distribution",
                                              "wall_friction"};
  std::vector<std::string> shape_kinds = {"cone", "cylinder"};
  // The size_distribution candidate's upper bound of the width (relative sd by mass).
  double size_width_max = calib::HeapCandidateOptions().size_width_hi;
};
CLI::App* AddDiagnoseCommand(CLI::App& app, DiagnoseArgs& a);
// --heap-candidates, --shape-kinds and --size-width-max into `a` (diagnose's, and run's).
void AddHeapCandidateOptions(CLI::App* cmd, DiagnoseArgs& a);
// Those three options' combination: an InputError naming the option, before any DEM run.
void CheckHeapCandidateOptions(const DiagnoseArgs& a);
void RunDiagnose(const DiagnoseArgs& a);

// What the diagnosis's heap steps need of the fit stage (null stage: no heap calibration ran).
struct HeapStageContext {
  const FitStageResult* stage = nullptr;
  int budget = 40, seeds = 3;
};

// The diagnosis stage of `burdencal run`: writes OUT/diagnosis/ and returns what results.json
// records (verdict, cause, confounded_with); prints the verdict. `fit` is the fit stage's
// fit.json (null: the session has no heap calibration and its heaps are not tested). With the
// fit stage in `heaps`, a clip cause's extension is also rerun on the heaps it acts in (calib's
// ExtensionOnHeaps, into diagnosis.json's verification.heaps).
nlohmann::json RunDiagnoseStage(const std::string& session, const std::string& out, int threads,
                                const nlohmann::json& fit,
                                const nlohmann::json& heap_candidates = nullptr,
                                const HeapStageContext& heaps = {});

// After the heap fit (`fit`, written to `out`): the heap-side candidates (calib's
// FitHeapCandidates; DEM heaps only when a validating material's heaps fail the heap test), their
// runs in databases beside the fit's. The array for DiagnoseOptions::heap_candidates.
nlohmann::json HeapCandidatesStage(
    const FitStageResult& fit, const std::string& out, int budget, int threads, int seeds,
    bool progress, const std::vector<std::string>& causes = DiagnoseArgs().heap_candidates,
    const std::vector<std::string>& shape_kinds = DiagnoseArgs().shape_kinds,
    double size_width_max = DiagnoseArgs().size_width_max);

// `burdencal bench diagnose`: virtual sessions with a hidden effect picked by each seed
// (`hidden: random`), each diagnosed; writes OUT/benchmark.json (per seed, the confusion
// matrix hidden × named, accuracy, false discoveries among the controls) and prints the matrix.
// With `heaps`, the sessions are calib's SynthHeapSession (our DEM's pellet heaps of two sizes,
// cohesion, wall friction or nothing hidden), each diagnosed as `burdencal diagnose` does (the
// heap fit with `budget` runs, every heap candidate) into OUT/sessions/seed-N/out.
struct BenchDiagnoseArgs {
  int first_seed = 1, seeds = 20, threads = 2;
  double strength = 1.0;
  std::string out, cache;
  bool heaps = false;
  int budget = 24, repeats = 3;
  std::string engine = "ours";  // --heaps: the engine that builds the photographed heaps
  // What every session hides: random (the seed picks), none, or one effect by name.
  std::string hidden = "random";
  // --heaps: the heap-side candidates each session's diagnosis fits (as diagnose's option).
  std::vector<std::string> heap_candidates = DiagnoseArgs().heap_candidates;
  // --heaps: one run database for every session (empty: each session's own, SESSION/out/fit).
  std::string db;
  // --heaps: DEM fillings per condition in each diagnosis's verification and validation heaps
  // (diagnose's --seeds): the heap test's σ comes from them (docs/cli.md: three can read half
  // the fillings' spread).
  int verify_seeds = DiagnoseArgs().seeds;
};
CLI::App* AddBenchDiagnoseCommand(CLI::App& app, BenchDiagnoseArgs& a);
void RunBenchDiagnose(const BenchDiagnoseArgs& a);

}  // namespace burdencal::cli
