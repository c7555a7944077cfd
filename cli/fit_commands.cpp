// `burdencal fit` and `burdencal runs`: see fit_commands.h.
#include "fit_commands.h"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "burdencal/calib/calibration.h"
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

int RunFit(const FitArgs& a) {
  calib::FitOptions o;
  o.budget = a.budget, o.threads = a.threads, o.verify_seeds = a.seeds;
  o.scratch = (fs::path(a.out) / ".runs").string();
  std::string err;
  if (!o.IsValid(&err)) throw InputError(a.session, err);
  const json measured = imaging::RunSession(a.session);
  const calib::CalibrationProblem problem = calib::LoadProblem(a.session, measured["card"]);
  const std::string db_path = a.db.empty() ? (fs::path(a.out) / "runs.h5").string() : a.db;
  calib::RunDatabase db(db_path, problem.Fingerprint());
  o.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  fs::create_directories(a.out);
  const calib::FitSummary s = calib::Calibrate(problem, db, o);
  json fit = s.ToJson();
  fit["session"] = a.session;
  fit["db"] = db_path;
  fit["problem"] = problem.Fingerprint();
  fit["reproduce"] = fmt::format("burdencal fit {} --out {} --budget {} --threads {} --seeds {}",
                                 a.session, a.out, a.budget, a.threads, a.seeds);
  io::WriteJsonAtomic(fs::path(a.out) / "card.json", s.card);
  io::WriteJsonAtomic(fs::path(a.out) / "fit.json", fit);
  fs::remove_all(o.scratch);
  if (a.json)
    std::cout << fit.dump(2) << "\n";
  else
    std::cout << s.BriefReport() << "wrote " << (fs::path(a.out) / "card.json").string()
              << " and fit.json\n";
  return s.ExitCode();
}

CLI::App* AddRunsCommand(CLI::App& app, RunsArgs& a) {
  auto* cmd = app.add_subcommand("runs", "list the DEM runs of a run database (runs.h5)");
  cmd->add_option("DB", a.db, "run database")->required();
  cmd->add_flag("--json", a.json, "JSON instead of a table");
  return cmd;
}

void RunRuns(const RunsArgs& a) {
  const calib::RunDatabase db = calib::RunDatabase::Open(a.db);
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
