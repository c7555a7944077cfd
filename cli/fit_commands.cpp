// `burdencal fit` and `burdencal runs`: see fit_commands.h.
#include "fit_commands.h"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "burdencal/calib/calibration.h"
#include "burdencal/calib/shape_kind.h"
#include "burdencal/imaging/session.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::cli {

CLI::App* AddFitCommand(CLI::App& app, FitArgs& a) {
  auto* cmd = app.add_subcommand(
      "fit", "calibrate the free parameters (rolling friction, shape) on the session's heaps");
  cmd->add_option("SESSION", a.session, "session folder with manifest.json")->required();
  cmd->add_option("--out", a.out, "output folder (card.json, fit.json, runs.h5)")->required();
  cmd->add_option("--budget", a.budget, "DEM heap runs this fit may use")->capture_default_str();
  cmd->add_option("--threads", a.threads, "OpenMP threads per DEM run")->capture_default_str();
  cmd->add_option("--db", a.db, "run database (default OUT/runs.h5)");
  cmd->add_option("--seeds", a.seeds, "seeds of the DEM verification at the fitted point")
      ->capture_default_str();
  cmd->add_flag("--json", a.json, "print fit.json instead of the brief report");
  return cmd;
}

namespace {
// Where the card was measured and fitted: particle sizes, heaps (count, funnel), drop impact
// speeds, roll slopes; a furnace run far outside it extrapolates (issue #13's export scope).
json CardScope(const calib::CalibrationProblem& problem, const json& measured) {
  json scope = {{"particle_diameter_m", json::object()}, {"heaps", json::array()}};
  for (const auto& [name, m] : problem.card["materials"].items())
    if (m.contains("shape") && m["shape"].value("diameter_m", 0.0) > 0)
      scope["particle_diameter_m"][name] = m["shape"]["diameter_m"];
  for (const auto& h : problem.heaps) scope["heaps"].push_back(h.ExperimentJson());
  std::vector<double> v_in, slopes;
  for (const auto& e : measured["experiments"]) {
    if (!e.value("ok", false)) continue;
    if (e.contains("v_in_mps")) v_in.push_back(e["v_in_mps"]);
    if (e.value("type", "") == "roll" && e.contains("slope_deg")) slopes.push_back(e["slope_deg"]);
  }
  if (!v_in.empty())
    scope["drop_impact_speed_mps"] = {*std::min_element(v_in.begin(), v_in.end()),
                                      *std::max_element(v_in.begin(), v_in.end())};
  if (!slopes.empty()) scope["roll_slope_deg"] = slopes;
  return scope;
}
}  // namespace

FitStageResult FitStage(const std::string& session, const json& measured, const std::string& out,
                        const std::string& db_arg, int budget, int threads, int seeds,
                        bool progress) {
  calib::FitOptions o;
  o.budget = budget, o.threads = threads, o.verify_seeds = seeds;
  o.scratch = (fs::path(out) / ".runs").string();
  std::string err;
  if (!o.IsValid(&err)) throw InputError(session, err);
  const calib::CalibrationProblem problem = calib::LoadProblem(session, measured["card"]);
  // The database: --db, else OUT/runs.h5, which starts as a copy of the session's shipped
  // SESSION/runs.h5 when there is one (the shipped session's runs are reused, not redone).
  std::string db_path = db_arg;
  if (db_path.empty()) {
    db_path = (fs::path(out) / "runs.h5").string();
    const fs::path shipped = fs::path(session) / "runs.h5";
    if (!fs::exists(db_path) && fs::exists(shipped)) {
      calib::RunDatabase check(shipped.string(), problem.Fingerprint());  // refuses a stale one
      fs::create_directories(out);
      const auto tmp = io::TempPathFor(db_path);
      fs::copy_file(shipped, tmp, fs::copy_options::overwrite_existing);
      io::CommitTemp(tmp, db_path);
    }
  }
  calib::RunDatabase db(db_path, problem.Fingerprint());
  if (progress)
    o.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  fs::create_directories(out);
  FitStageResult r;
  r.db = db_path;
  json kind_choice;
  if (problem.kind_choice) {
    calib::ShapeKindFit k = calib::CalibrateShapeKinds(problem, db, o);
    r.summary = std::move(k.summary), r.problem = std::move(k.problem);
    kind_choice = std::move(k.choice);
  } else {
    r.summary = calib::Calibrate(problem, db, o), r.problem = problem;
  }
  r.fit = r.summary.ToJson();
  if (!kind_choice.is_null()) r.fit["shape_kind"] = kind_choice;
  r.fit["session"] = session;
  r.fit["db"] = db_path;
  r.fit["problem"] = problem.Fingerprint();
  r.fit["reproduce"] = fmt::format("burdencal fit {} --out {} --budget {} --threads {} --seeds {}",
                                   session, out, budget, threads, seeds);
  json card = r.summary.card;
  card["scope"] = CardScope(problem, measured);
  card["reproduce"] = r.fit["reproduce"];
  io::WriteJsonAtomic(fs::path(out) / "card.json", card);
  io::WriteJsonAtomic(fs::path(out) / "fit.json", r.fit);
  fs::remove_all(o.scratch);
  return r;
}

std::string KindReport(const json& fit) {
  if (!fit.contains("shape_kind")) return "";
  const json& c = fit["shape_kind"];
  std::string s =
      fmt::format("  {:<34} {}{}\n", c["name"].get<std::string>(), c["value"].get<std::string>(),
                  c["ambiguous"].get<bool>() ? " (ambiguous)" : "");
  for (const auto& [kind, k] : c["kinds"].items())
    s += fmt::format(
        "    {:<10} {:<14} heap test chi2 {:7.2f} on {} photos and beakers, {} free, "
        "{}{}\n",
        kind, k["status"].get<std::string>(), k["chi2"].get<double>(), k["n"].get<int>(),
        k["k"].get<int>(),
        k["delta_bic"].is_number() ? fmt::format("delta BIC {:+.2f}", k["delta_bic"].get<double>())
                                   : std::string("undecided"),
        k["rejected"].get<bool>() ? ", rejected" : "");
  return s;
}

int RunFit(const FitArgs& a) {
  if (a.budget < 1) throw InputError(a.session, "--budget must be >= 1");
  const json measured = imaging::RunSession(a.session);
  const FitStageResult r = FitStage(a.session, measured, a.out, a.db, a.budget, a.threads, a.seeds);
  if (a.json)
    std::cout << r.fit.dump(2) << "\n";
  else
    std::cout << r.summary.BriefReport() << KindReport(r.fit) << "wrote "
              << (fs::path(a.out) / "card.json").string() << " and fit.json\n";
  return r.summary.ExitCode();
}

CLI::App* AddRunsCommand(CLI::App& app, RunsArgs& a) {
  auto* cmd = app.add_subcommand("runs", "list the DEM runs of a run database (runs.h5)");
  cmd->add_option("DB", a.db, "run database")->required();
  cmd->add_flag("--json", a.json, "JSON instead of a table");
  cmd->add_flag("--forget-failed", a.forget_failed,
                "drop the failed runs from DB (rewritten atomically) so that the next fit runs "
                "them again, then list what is left");
  return cmd;
}

void RunRuns(const RunsArgs& a) {
  calib::RunDatabase db = calib::RunDatabase::Open(a.db);
  if (a.forget_failed)
    std::cerr << fmt::format("burdencal: runs: forgot {} failed run(s) of {}\n", db.ForgetFailed(),
                             a.db);
  json list = json::array();
  for (const auto& r : db.runs()) {
    json obs = r.observables.is_object() ? r.observables : json::object();
    obs.erase("views");  // the listing keeps the scalars and the profiles
    list.push_back({{"key", r.key},
                    {"status", r.status},
                    {"reason", r.reason},
                    {"experiment", r.inputs["experiment"].value("id", "")},
                    {"params", r.inputs["params"]},
                    {"seed", r.seed},
                    {"observables", obs},
                    {"code_version", r.code_version},
                    {"wall_s", r.wall_s}});
  }
  if (a.json) {
    std::cout << json{{"db", a.db}, {"problem", db.problem()}, {"runs", list}}.dump(2) << "\n";
    return;
  }
  std::cout << fmt::format("{} runs in {} (problem {})\n", list.size(), a.db, db.problem());
  for (const auto& r : list) {
    const json& o = r["observables"];
    std::cout << fmt::format(
        "{}  {:<6} {:<16} seed {:<5} {:<44} {:>8} {:>7.1f} s{}\n", r["key"].get<std::string>(),
        r["status"].get<std::string>(), r["experiment"].get<std::string>(),
        r["seed"].get<int64_t>(), r["params"].dump(),
        o.contains("angle_deg") ? fmt::format("{:.2f}°", o["angle_deg"].get<double>())
                                : std::string("-"),
        r["wall_s"].get<double>(),
        r["status"] == "ok" ? "" : "  " + r["reason"].get<std::string>());
  }
}

}  // namespace burdencal::cli
