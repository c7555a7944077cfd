// `burdencal diagnose`: see diagnose_command.h.
#include "diagnose_command.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>

#include "burdencal/calib/diagnosis.h"
#include "burdencal/calib/heap_candidates.h"
#include "burdencal/calib/heap_session.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/session.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "fit_commands.h"

namespace burdencal::cli {

namespace fs = std::filesystem;
using json = nlohmann::json;

CLI::App* AddDiagnoseCommand(CLI::App& app, DiagnoseArgs& a) {
  auto* cmd = app.add_subcommand(
      "diagnose",
      "what the base model gets wrong in a lab session, its cause, and the extension's gain");
  cmd->add_option("SESSION", a.session, "session folder with manifest.json")->required();
  cmd->add_option("--out", a.out, "output folder (diagnosis.json, card.json)")->required();
  cmd->add_option("--threads", a.threads, "clips measured in parallel")->capture_default_str();
  cmd->add_flag("--json", a.json, "print diagnosis.json to stdout instead of the report");
  cmd->add_flag("--quiet", a.quiet, "no progress lines on stderr");
  cmd->add_option("--db", a.db, "heap fit: run database (default OUT/fit/runs.h5)");
  cmd->add_option("--budget", a.budget, "heap fit: DEM heap runs it may use")
      ->capture_default_str();
  cmd->add_option("--seeds", a.seeds, "heap fit: seeds of the DEM verification")
      ->capture_default_str();
  AddHeapCandidateOptions(cmd, a);
  return cmd;
}

void AddHeapCandidateOptions(CLI::App* cmd, DiagnoseArgs& a) {
  cmd->add_option("--heap-candidates", a.heap_candidates,
                  "heap-side candidates fitted with DEM heaps (comma-separated; none: no "
                  "DEM runs beyond the fit)")
      ->delimiter(',')
      ->check(CLI::IsMember({"cohesion", "shape", "size_distribution", "wall_friction", "none"}))
      ->capture_default_str();
  cmd->add_option("--shape-kinds", a.shape_kinds,
                  "clump kinds the shape candidate tries (comma-separated)")
      ->delimiter(',')
      ->check(CLI::IsMember({"cone", "cylinder"}))
      ->capture_default_str();
  cmd->add_option("--size-width-max", a.size_width_max,
                  "size_distribution candidate: the width's upper bound (relative sd of the "
                  "diameter by mass, at most 0.5)")
      ->capture_default_str();
}

namespace {
// The heap candidates and shape kinds from the command line, their DEM runs' side views in
// OUT/.candidate-runs (the fit's other options at their defaults); a bad combination is an
// InputError naming the option, raised before any DEM run.
calib::HeapCandidateOptions CandidateOptions(const std::string& out,
                                             const std::vector<std::string>& causes,
                                             const std::vector<std::string>& shape_kinds,
                                             double size_width_max) {
  calib::HeapCandidateOptions o;
  if (!(size_width_max > 0 && size_width_max <= 0.5))
    throw InputError("--size-width-max",
                     fmt::format("{} is not in (0, 0.5]: the smallest of the three classes, "
                                 "d (1 - sqrt(3) w), must stay above 0.13 d",
                                 size_width_max));
  o.size_width_hi = size_width_max;
  o.causes.clear();
  for (const auto& c : causes)
    if (c != "none") o.causes.push_back(c);
  if (o.causes.size() != causes.size() && !o.causes.empty())
    throw InputError("--heap-candidates", "'none' cannot be combined with a candidate");
  o.shape_kinds = shape_kinds;
  o.fit.scratch = (fs::path(out) / ".candidate-runs").string();
  std::string err;
  if (!o.IsValid(&err))
    throw InputError(o.shape_kinds.empty() ? "--shape-kinds" : "--heap-candidates", err);
  return o;
}
}  // namespace

void CheckHeapCandidateOptions(const DiagnoseArgs& a) {
  CandidateOptions(a.out, a.heap_candidates, a.shape_kinds, a.size_width_max);
}

json HeapCandidatesStage(const FitStageResult& fit, const std::string& out, int budget, int threads,
                         int seeds, bool progress, const std::vector<std::string>& causes,
                         const std::vector<std::string>& shape_kinds, double size_width_max) {
  calib::HeapCandidateOptions o = CandidateOptions(out, causes, shape_kinds, size_width_max);
  o.fit.budget = budget, o.fit.threads = threads, o.fit.verify_seeds = seeds;
  if (progress)
    o.fit.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  // Beside the fit's database: OUT/fit/runs.h5 → OUT/fit/runs-cohesion-MATERIAL.h5,
  // runs-shape-MATERIAL-sphere.h5 and runs-shape-MATERIAL-KIND.h5.
  const fs::path db(fit.db);
  const std::string prefix = (db.parent_path() / db.stem()).string();
  json c = calib::FitHeapCandidates(fit.problem, fit.fit, prefix, o);
  fs::remove_all(o.fit.scratch);
  // Every fold's photos and beakers against its DEM heaps, kept: the diagnosis judges from them,
  // and anyone can judge again from the file.
  io::WriteJsonAtomic(fs::path(out) / "heap_candidates.json", c);
  return c;
}

namespace {
// Step 4 of a clip cause on the heaps: its extension rerun in the heaps it acts in (runs in
// OUT/fit/runs-extension-CAUSE.h5 beside the fit's database; calib's ExtensionOnHeaps leaves
// heap causes, verified in DEM heaps already, alone).
void ExtensionOnHeapsStage(const HeapStageContext& heaps, int threads, bool progress,
                           const std::string& scratch, calib::Diagnosis* d) {
  if (!heaps.stage) return;
  calib::HeapCandidateOptions o;
  o.fit.budget = heaps.budget, o.fit.threads = threads, o.fit.verify_seeds = heaps.seeds;
  o.fit.scratch = scratch;
  if (progress)
    o.fit.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  const fs::path db(heaps.stage->db);
  try {
    const json r = calib::ExtensionOnHeaps(heaps.stage->problem, heaps.stage->fit, d->card,
                                           d->cause, (db.parent_path() / db.stem()).string(), o);
    if (!r.is_null()) d->verification["heaps"] = r;
  } catch (const InputError& e) {
    // A heap rerun that cannot run leaves the clips' verification standing, said so.
    d->verification["heaps"] = {{"skipped", e.what()}};
  }
  fs::remove_all(scratch);
}

calib::Diagnosis DiagnoseAndWrite(const std::string& session, const std::string& out, int threads,
                                  bool progress, const json& fit, const json& heap_candidates,
                                  const HeapStageContext& heaps) {
  calib::DiagnoseOptions o;
  o.threads = threads;
  o.fit = fit;
  o.heap_candidates = heap_candidates;
  if (progress) o.progress = [](const std::string& line) { std::cerr << line << "\n"; };
  std::string err;
  if (!o.IsValid(&err)) throw InputError("diagnose", err);
  calib::Diagnosis d = calib::Diagnose(session, o);
  ExtensionOnHeapsStage(heaps, threads, progress, (fs::path(out) / ".extension-runs").string(), &d);
  // With a heap fit, card.json is its complete card extended by the diagnosis (sim and export
  // take it as it is); without one, the diagnosis's own estimates of the clips' pairs.
  if (heaps.stage && heaps.stage->summary.card.contains("materials")) {
    try {
      d.card = calib::ExtendedCard(heaps.stage->summary.card, d.card,
                                   (fs::path(out) / "card.json").string());
    } catch (const InputError& e) {
      std::cerr << "burdencal: warning: " << e.what()
                << "; card.json holds the diagnosis's values alone\n";
    }
  }
  fs::create_directories(out);
  io::WriteJsonAtomic(fs::path(out) / "diagnosis.json", d.ToJson());
  io::WriteJsonAtomic(fs::path(out) / "card.json", d.card);
  return d;
}

// Step 1 for heaps: a session whose manifest describes the materials a DEM heap needs and
// holds heap photos is calibrated first (the fit of `burdencal fit`, reusing the database).
struct HeapStage {
  json fit = nullptr, candidates = nullptr;
  std::shared_ptr<FitStageResult> stage;  // null when no heap fit ran
};
HeapStage HeapFit(const DiagnoseArgs& a) {
  if (a.budget < 1) throw InputError(a.session, "--budget must be >= 1");
  // Bad options are refused here, not recorded as a heap fit that could not run.
  CheckHeapCandidateOptions(a);
  const json manifest = io::ReadJsonFile(fs::path(a.session) / "manifest.json");
  bool heaps = false;
  if (manifest.contains("experiments") && manifest["experiments"].is_array())
    for (const auto& e : manifest["experiments"])
      heaps |= e.is_object() && e.value("type", "") == "heap";
  if (!heaps || !manifest.contains("materials")) return {};
  // A heap fit that cannot run (a photo that cannot be measured, a bad funnel) leaves the
  // clips' diagnosis standing: the reason is recorded, the heaps are not tested.
  try {
    const json measured = imaging::RunSession(a.session);
    const std::string out = (fs::path(a.out) / "fit").string();
    auto r = std::make_shared<FitStageResult>(
        FitStage(a.session, measured, out, a.db, a.budget, a.threads, a.seeds, !a.quiet));
    return {r->fit,
            HeapCandidatesStage(*r, out, a.budget, a.threads, a.seeds, !a.quiet, a.heap_candidates,
                                a.shape_kinds, a.size_width_max),
            r};
  } catch (const InputError& e) {
    if (!a.quiet) std::cerr << "burdencal: heap fit skipped: " << e.what() << "\n";
    return {{{"error", e.what()}}, nullptr, nullptr};
  }
}
}  // namespace

void RunDiagnose(const DiagnoseArgs& a) {
  const HeapStage heaps = HeapFit(a);
  const calib::Diagnosis d =
      DiagnoseAndWrite(a.session, a.out, a.threads, !a.quiet, heaps.fit, heaps.candidates,
                       {heaps.stage.get(), a.budget, a.seeds});
  if (a.json)
    std::cout << d.ToJson().dump(2) << "\n";
  else
    std::cout << d.BriefReport() << "wrote " << (fs::path(a.out) / "diagnosis.json").string()
              << " and card.json\n";
}

json RunDiagnoseStage(const std::string& session, const std::string& out, int threads,
                      const json& fit, const json& heap_candidates, const HeapStageContext& heaps) {
  const fs::path dir = fs::path(out) / "diagnosis";
  const calib::Diagnosis d =
      DiagnoseAndWrite(session, dir.string(), threads, false, fit, heap_candidates, heaps);
  std::cout << d.BriefReport();
  return {{"verdict", d.verdict},
          {"cause", d.cause.empty() ? json(nullptr) : json(d.cause)},
          {"confounded_with", d.confounded_with},
          {"file", (dir / "diagnosis.json").string()}};
}

CLI::App* AddBenchDiagnoseCommand(CLI::App& app, BenchDiagnoseArgs& a) {
  CLI::App* bench = app.get_subcommand("bench");
  auto* cmd = bench->add_subcommand(
      "diagnose", "virtual sessions with a hidden effect picked by the seed, each diagnosed");
  cmd->add_option("--out", a.out, "output folder (benchmark.json, sessions/, truth/)")->required();
  cmd->add_option("--first-seed", a.first_seed, "first seed")->capture_default_str();
  cmd->add_option("--seeds", a.seeds, "number of sessions")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--strength", a.strength, "effect strength (1: the documented default)")
      ->capture_default_str();
  cmd->add_option("--threads", a.threads, "clips measured in parallel (--heaps: DEM threads)")
      ->capture_default_str();
  cmd->add_option("--cache", a.cache, "clips' render cache (default OUT/cache)");
  cmd->add_flag("--heaps", a.heaps,
                "heap sessions (our DEM's heaps of 300 and 600 pellets) hiding cohesion, wall "
                "friction or nothing, diagnosed with the heap fit and every heap candidate");
  cmd->add_option("--repeats", a.repeats, "with --heaps: photos per heap size (1-5)")
      ->capture_default_str();
  cmd->add_option("--engine", a.engine,
                  "with --heaps: the engine whose heaps are photographed (liggghts: each filling "
                  "run again by LIGGGHTS on 2 MPI ranks; the diagnosis runs ours)")
      ->capture_default_str()
      ->check(CLI::IsMember({"ours", "liggghts"}));
  cmd->add_option("--budget", a.budget, "with --heaps: DEM heap runs per fit")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--hidden", a.hidden,
                  "what every session hides: random (the seed picks), none, or an effect by "
                  "name (with --heaps: cohesion, wall_friction, size_distribution)")
      ->capture_default_str();
  cmd->add_option("--heap-candidates", a.heap_candidates,
                  "with --heaps: the heap-side candidates each diagnosis fits (as diagnose's)")
      ->delimiter(',')
      ->check(CLI::IsMember({"cohesion", "shape", "size_distribution", "wall_friction", "none"}))
      ->capture_default_str();
  cmd->add_option("--db", a.db,
                  "with --heaps: one run database for every session's heap fit (the candidates' "
                  "beside it), so sessions of one design share their DEM runs (default: each "
                  "session's own)");
  cmd->add_option("--verify-seeds", a.verify_seeds,
                  "with --heaps: DEM fillings per condition that verify and validate each "
                  "session's heaps (diagnose's --seeds; 2-20)")
      ->capture_default_str();
  return cmd;
}

void RunBenchDiagnose(const BenchDiagnoseArgs& a) {
  const fs::path out(a.out);
  // Bad options are refused before any session is built (a heap session costs DEM runs).
  std::vector<std::string> hidden_names =
      a.heaps ? calib::HeapSessionNamedEffects() : datasets::SessionEffects();
  hidden_names.insert(hidden_names.begin(), {"random", "none"});
  if (std::find(hidden_names.begin(), hidden_names.end(), a.hidden) == hidden_names.end())
    throw InputError("--hidden",
                     fmt::format("'{}' is not one of {}{}", a.hidden, fmt::join(hidden_names, ", "),
                                 a.heaps ? "" : " (heap effects need --heaps)"));
  if (a.heaps)
    CandidateOptions((out / "candidates").string(), a.heap_candidates, DiagnoseArgs().shape_kinds,
                     DiagnoseArgs().size_width_max);
  if (a.verify_seeds < 2 || a.verify_seeds > 20)
    throw InputError("--verify-seeds",
                     fmt::format("{} is not in [2, 20]: the heap test needs two fillings of a "
                                 "condition at least",
                                 a.verify_seeds));
  const std::string cache = a.cache.empty() ? (out / "cache").string() : a.cache;
  fs::create_directories(out / "truth");
  if (!a.heaps) fs::create_directories(cache);
  json rows = json::array();
  std::map<std::string, std::map<std::string, int>> confusion;
  int correct = 0, controls = 0, false_discoveries = 0, wrong_names = 0, missed = 0, errors = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < a.seeds; ++k) {
    const int seed = a.first_seed + k;
    const fs::path dir = out / "sessions" / fmt::format("seed-{}", seed);
    fs::remove_all(dir);
    json spec = {{"seed", seed}, {"hidden", a.hidden}, {"strength", a.strength}};
    json truth;
    if (a.heaps) {
      spec["threads"] = a.threads;
      spec["repeats"] = a.repeats;
      spec["engine"] = a.engine;
      truth = calib::SynthHeapSession(spec, dir.string(), "bench diagnose --heaps");
      std::cerr << fmt::format("[{}/{}] seed {}: {} heaps built, diagnosing\n", k + 1, a.seeds,
                               seed, truth["heaps"].size());
    } else {
      truth = datasets::SynthSession(spec, dir.string(), "bench", cache);
    }
    // What was hidden leaves the session before it is diagnosed.
    io::WriteJsonAtomic(out / "truth" / fmt::format("seed-{}.json", seed), truth);
    fs::remove(dir / "truth.json");
    fs::remove_all(dir / ".truth");
    calib::Diagnosis d;
    std::string error;  // a heap session whose heaps could not be tested is no result
    if (a.heaps) {
      // As `burdencal diagnose SESSION --out SESSION/out --budget B` does, every heap candidate.
      DiagnoseArgs da;
      da.session = dir.string();
      da.out = (dir / "out").string();
      da.threads = a.threads;
      da.quiet = true;
      da.budget = a.budget;
      da.seeds = a.verify_seeds;
      da.heap_candidates = a.heap_candidates;
      // A DEM run depends on the card, the experiment and the seed, not on the photos: sessions
      // of one design ask for many of the same runs (the base card's validation, the designs).
      da.db = a.db;
      const HeapStage heaps = HeapFit(da);
      if (!heaps.stage) error = heaps.fit.value("error", std::string("the session has no heaps"));
      // A session of heaps alone whose heaps could not be tested is too thin to diagnose: its
      // row says why, and the benchmark goes on.
      if (error.empty())
        d = DiagnoseAndWrite(da.session, da.out, da.threads, false, heaps.fit, heaps.candidates,
                             {heaps.stage.get(), da.budget, da.seeds});
    } else {
      calib::DiagnoseOptions o;
      o.threads = a.threads;
      d = calib::Diagnose(dir.string(), o);
    }
    const std::string hidden = truth["hidden"];
    const std::string named = !error.empty() ? "error" : d.cause.empty() ? d.verdict : d.cause;
    ++confusion[hidden][named];
    const bool ok =
        error.empty() && (hidden == "none" ? d.verdict == "adequate" : d.cause == hidden);
    correct += ok;
    if (!error.empty()) {
      ++errors;
    } else if (hidden == "none") {
      ++controls;
      false_discoveries += d.verdict == "discrepancy";
    } else if (!d.cause.empty() && d.cause != hidden) {
      ++wrong_names;
    } else if (d.cause.empty()) {
      ++missed;
    }
    rows.push_back({{"seed", seed},
                    {"hidden", hidden},
                    {"verdict", error.empty() ? json(d.verdict) : json(nullptr)},
                    {"cause", d.cause.empty() ? json(nullptr) : json(d.cause)},
                    {"confounded_with", d.confounded_with},
                    {"correct", ok}});
    if (!error.empty()) rows.back()["error"] = error;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double eta = elapsed / (k + 1) * (a.seeds - k - 1);
    std::cerr << fmt::format(
        "[{}/{}] seed {}: hidden {} -> {} ({}); correct so far {}/{}, ETA "
        "{:.0f} s\n",
        k + 1, a.seeds, seed, hidden, named, d.verdict, correct, k + 1, eta);
  }
  const json result = {{"format", "burdencal.diagnose-benchmark/1"},
                       {"sessions_kind", a.heaps ? "heaps" : "clips"},
                       {"engine", a.heaps ? a.engine : "none"},
                       {"first_seed", a.first_seed},
                       {"seeds", a.seeds},
                       {"strength", a.strength},
                       {"hidden", a.hidden},
                       {"db", a.db.empty() ? json(nullptr) : json(a.db)},
                       {"verify_seeds", a.heaps ? json(a.verify_seeds) : json(nullptr)},
                       {"sessions", rows},
                       {"confusion", confusion},
                       {"correct", correct},
                       {"accuracy", static_cast<double>(correct) / a.seeds},
                       {"controls", controls},
                       {"false_discoveries", false_discoveries},
                       {"wrong_names", wrong_names},
                       {"missed", missed},
                       {"errors", errors}};
  io::WriteJsonAtomic(out / "benchmark.json", result);
  std::cout << fmt::format("{:<32}", "hidden \\ named");
  const std::vector<std::string> effects =
      a.heaps ? calib::HeapSessionEffects() : datasets::SessionEffects();
  // A heap session can be named any heap candidate, the shape among them.
  std::vector<std::string> cols =
      a.heaps ? std::vector<std::string>{"cohesion", "wall_friction", "shape", "size_distribution"}
              : effects;
  cols.insert(cols.end(), {"adequate", "not_identifiable", "unexplained"});
  // Column labels short enough for a terminal; the legend names them.
  const std::map<std::string, std::string> label = {{"velocity_dependent_restitution", "VDR"},
                                                    {"air_drag", "drag"},
                                                    {"kinetic_friction", "mu_k"},
                                                    {"rolling_damping", "roll"},
                                                    {"cohesion", "coh"},
                                                    {"wall_friction", "wall"},
                                                    {"shape", "shape"},
                                                    {"size_distribution", "size"},
                                                    {"adequate", "adeq"},
                                                    {"not_identifiable", "n_id"},
                                                    {"unexplained", "unexp"}};
  for (const auto& c : cols) std::cout << fmt::format(" {:>6}", label.at(c));
  std::cout << "\n";
  std::vector<std::string> rows_order =
      a.heaps ? calib::HeapSessionNamedEffects() : datasets::SessionEffects();
  rows_order.push_back("none");
  for (const auto& h : rows_order) {
    std::cout << fmt::format("{:<32}", h);
    for (const auto& c : cols) {
      const auto it = confusion.find(h);
      const int n = it == confusion.end() || !it->second.count(c) ? 0 : it->second.at(c);
      std::cout << fmt::format(" {:>6}", n);
    }
    std::cout << "\n";
  }
  std::cout << (a.heaps ? "(coh cohesion, wall wall_friction, size size_distribution, "
                        : "(VDR velocity_dependent_restitution, drag air_drag, mu_k "
                          "kinetic_friction, roll rolling_damping, ")
            << "adeq adequate, n_id not_identifiable, unexp unexplained)\n";
  std::cout << fmt::format(
      "correct {}/{} ({:.0f} %); controls {}, false discoveries {}; wrong names {}, missed {}{}\n",
      correct, a.seeds, 100.0 * correct / a.seeds, controls, false_discoveries, wrong_names, missed,
      errors ? fmt::format("; {} sessions not tested (see benchmark.json)", errors) : "");
}

}  // namespace burdencal::cli
