// `burdencal diagnose`: see diagnose_command.h.
#include "diagnose_command.h"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>

#include "burdencal/calib/diagnosis.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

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
  return cmd;
}

namespace {
calib::Diagnosis DiagnoseAndWrite(const std::string& session, const std::string& out, int threads,
                                  bool progress) {
  calib::DiagnoseOptions o;
  o.threads = threads;
  if (progress) o.progress = [](const std::string& line) { std::cerr << line << "\n"; };
  std::string err;
  if (!o.IsValid(&err)) throw InputError("diagnose", err);
  const calib::Diagnosis d = calib::Diagnose(session, o);
  fs::create_directories(out);
  io::WriteJsonAtomic(fs::path(out) / "diagnosis.json", d.ToJson());
  io::WriteJsonAtomic(fs::path(out) / "card.json", d.card);
  return d;
}
}  // namespace

void RunDiagnose(const DiagnoseArgs& a) {
  const calib::Diagnosis d = DiagnoseAndWrite(a.session, a.out, a.threads, !a.quiet);
  if (a.json)
    std::cout << d.ToJson().dump(2) << "\n";
  else
    std::cout << d.BriefReport() << "wrote " << (fs::path(a.out) / "diagnosis.json").string()
              << " and card.json\n";
}

json RunDiagnoseStage(const std::string& session, const std::string& out, int threads) {
  const fs::path dir = fs::path(out) / "diagnosis";
  const calib::Diagnosis d = DiagnoseAndWrite(session, dir.string(), threads, false);
  std::cout << d.BriefReport();
  return {{"verdict", d.verdict},
          {"cause", d.cause.empty() ? json(nullptr) : json(d.cause)},
          {"confounded_with", d.confounded_with},
          {"file", (dir / "diagnosis.json").string()}};
}

}  // namespace burdencal::cli
