// `burdencal export` and `burdencal validate`: see export_commands.h.
#include "export_commands.h"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>

#include "burdencal/calib/export.h"
#include "burdencal/calib/validate.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::cli {

namespace fs = std::filesystem;

CLI::App* AddExportCommand(CLI::App& app, ExportArgs& a) {
  auto* cmd = app.add_subcommand(
      "export", "write a card for furnace runs: LIGGGHTS include + templates, JSON, HDF5");
  cmd->add_option("CARD", a.card, "burdencal.card/1 (e.g. the card.json of fit or run)")
      ->required();
  cmd->add_option("--out", a.out, "output folder")->required();
  cmd->add_option("--format", a.formats, "liggghts | json | hdf5 (repeat or comma-separate)")
      ->delimiter(',')
      ->check(CLI::IsMember({"liggghts", "json", "hdf5"}));
  cmd->add_option("--pair", a.pairs,
                  "A-B:key=value[,key=value]: a pair value the card lacks or that wins over it");
  cmd->add_option("--role", a.roles, "NAME=ore|coke|wall|other (types.json; default by name)");
  cmd->add_flag("--no-derive", a.no_derive,
                "refuse unlike particle pairs the card lacks instead of deriving them");
  cmd->add_option("--rayleigh-fraction", a.rayleigh_fraction,
                  "recommended step as a fraction of the Rayleigh time (default: the heap "
                  "calibration's 0.15)");
  cmd->add_option("--diagnosis", a.diagnosis,
                  "diagnose's output folder (diagnosis.json, card.json): its findings beyond the "
                  "card are listed in README.txt and the json/hdf5 export");
  cmd->add_option("--template", a.template_kind,
                  "slot-throat | sector-throat: a burden-charging deck (Table 6) instead")
      ->check(CLI::IsMember({"slot-throat", "sector-throat"}));
  cmd->add_option("--radius-m", a.deck.radius_m, "template: throat radius (2 m)");
  cmd->add_option("--scale", a.deck.scale, "template: lengths x scale for small runs (1)");
  cmd->add_option("--slot-width-m", a.deck.slot_width_m, "slot-throat: width (0.1 m)");
  cmd->add_option("--matrix", a.deck.matrix,
                  "template: charging matrix, layers of C or O with chute angles (deg from the "
                  "vertical), e.g. \"C:34,32,30;O:33,31\"");
  cmd->add_option("--layers", a.deck.layers, "template: layers to charge (4)");
  cmd->add_option("--layer-thickness-m", a.deck.layer_thickness_m,
                  "template: layer thickness before scaling (0.2 m)");
  cmd->add_option("--descent", a.deck.descent, "template: uniform | center-fast | wall-fast");
  cmd->add_option("--descent-ratio", a.deck.descent_ratio, "template: Vc/Vw or Vw/Vc (2)");
  cmd->add_option("--ore", a.deck.ore, "template: the ore material (default: the first ore)");
  cmd->add_option("--coke", a.deck.coke, "template: the coke material (default: the first coke)");
  cmd->add_option("--wall", a.deck.wall, "template: the wall material (default: the first wall)");
  return cmd;
}

namespace {
// The export options of the command line (--pair, --role, --no-derive).
calib::ExportOptions ExportOptionsOf(const std::vector<std::string>& pairs,
                                     const std::vector<std::string>& roles, bool no_derive) {
  calib::ExportOptions o;
  for (const auto& p : pairs)
    for (const auto& v : calib::ParsePairArgument(p)) o.pairs.push_back(v);
  for (const auto& r : roles) {
    const auto eq = r.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError("--role", fmt::format("'{}' must read NAME=ore|coke|wall|other", r));
    o.roles[r.substr(0, eq)] = r.substr(eq + 1);
  }
  o.derive_unlike_pairs = !no_derive;
  return o;
}

// A diagnosis folder (diagnosis.json and its card.json) into the export options.
void ReadDiagnosis(const std::string& dir, calib::ExportOptions* o) {
  if (dir.empty()) return;
  const fs::path d(dir);
  o->diagnosis_file = (d / "diagnosis.json").string();
  o->diagnosis = io::ReadJsonFile(o->diagnosis_file);
  o->diagnosis_card = io::ReadJsonFile((d / "card.json").string());
}
}  // namespace

void RunExport(const ExportArgs& a) {
  calib::ExportOptions o = ExportOptionsOf(a.pairs, a.roles, a.no_derive);
  o.rayleigh_fraction = a.rayleigh_fraction;
  ReadDiagnosis(a.diagnosis, &o);
  const calib::ExportCard e = calib::PrepareExport(io::ReadJsonFile(a.card), a.card, o);
  if (!a.template_kind.empty()) {
    calib::FurnaceDeckOptions d = a.deck;
    d.kind = a.template_kind;
    const std::string deck = calib::WriteFurnaceDeck(e, d, a.out);
    std::cout << "wrote " << deck << " (with materials.in, templates.in, types.json, README.txt"
              << "); run: cd " << a.out << " && mpirun -np N liggghts -in in.furnace\n";
    return;
  }
  // Every output is composed and checked before the first is written.
  std::vector<std::string> written;
  for (const auto& f : a.formats) {
    if (f == "liggghts") {
      for (const auto& p : calib::WriteLiggghtsExport(e, a.out)) written.push_back(p);
    } else if (f == "json") {
      const auto p = fs::path(a.out) / "card.json";
      fs::create_directories(a.out);
      io::WriteJsonAtomic(p, calib::ExportJson(e));
      written.push_back(p.string());
    } else {
      const auto p = fs::path(a.out) / "card.h5";
      calib::WriteHdf5Export(e, p.string());
      written.push_back(p.string());
    }
  }
  for (size_t k = 0; k < e.types.size(); ++k)
    std::cout << fmt::format("type {}  {:<12} {}\n", k + 1, e.types[k], e.roles[k]);
  for (const auto& p : e.completed)
    std::cout << "completed " << p << " ("
              << e.card["provenance"][p + ".restitution"].value("source", "") << ")\n";
  for (const auto& u : e.unsupported) std::cout << "not in LIGGGHTS: " << u << "\n";
  if (e.diagnosis.is_object())
    for (const auto& b : e.diagnosis["beyond_card"])
      std::cout << fmt::format("diagnosed beyond the card: {} = {:.4g} ({})\n",
                               b["key"].get<std::string>(), b["value"].get<double>(),
                               b["liggghts"].get<std::string>());
  std::cout << fmt::format("time step {:.4g} s ({:.3g} x Rayleigh time)\n", e.dt_s,
                           e.dt_s / e.rayleigh_time_s);
  for (const auto& p : written) std::cout << "wrote " << p << "\n";
}

CLI::App* AddValidateCommand(CLI::App& app, ValidateArgs& a) {
  auto* cmd = app.add_subcommand(
      "validate", "run an exported card in LIGGGHTS (serial or MPI) on every heap of a session");
  cmd->add_option("CARD", a.card, "burdencal.card/1 (e.g. the card.json of fit or run)")
      ->required();
  cmd->add_option("--session", a.session, "the lab session whose heaps are rerun")->required();
  cmd->add_option("--out", a.out, "output folder (validate.json, export/, runs/)")->required();
  cmd->add_option("--np", a.np, "LIGGGHTS ranks (mpirun -np N when > 1)");
  cmd->add_option("--seeds", a.seeds, "fillings per heap condition (default 3)");
  cmd->add_option("--threads", a.threads, "threads of our DEM");
  cmd->add_option("--pair", a.pairs, "as for export");
  cmd->add_flag("--no-derive", a.no_derive, "as for export");
  cmd->add_flag("--json", a.json, "print validate.json instead of the brief report");
  return cmd;
}

int RunValidate(const ValidateArgs& a) {
  const calib::ExportCard e = calib::PrepareExport(io::ReadJsonFile(a.card), a.card,
                                                   ExportOptionsOf(a.pairs, {}, a.no_derive));
  calib::ValidateOptions o;
  o.np = a.np, o.seeds = a.seeds, o.threads = a.threads;
  const fs::path out = fs::absolute(a.out);
  o.work_dir = (out / "runs").string();
  o.export_dir = (out / "export").string();
  std::string err;
  if (!o.IsValid(&err)) throw InputError("burdencal validate", err);
  o.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  try {
    const calib::ValidateSummary s = calib::ValidateCard(e, a.session, o);
    nlohmann::json j = s.ToJson();
    j["card"] = a.card;
    j["session"] = a.session;
    j["np"] = a.np;
    j["export"] = (out / "export").string();
    j["reproduce"] = fmt::format("burdencal validate {} --session {} --np {} --seeds {} --out {}",
                                 a.card, a.session, a.np, a.seeds, a.out);
    io::WriteJsonAtomic(out / "validate.json", j);
    if (a.json)
      std::cout << j.dump(2) << "\n";
    else
      std::cout << s.BriefReport() << "wrote " << (out / "validate.json").string() << "\n";
  } catch (const calib::EngineError& x) {
    std::cerr << "burdencal: " << x.what() << "\n";
    return 4;
  }
  return 0;
}

nlohmann::json RunExportStages(const std::string& card_path, const std::string& session,
                               const std::string& out, int np, int seeds, int threads,
                               const std::string& diagnosis_dir) {
  calib::ExportOptions eo;
  ReadDiagnosis(diagnosis_dir, &eo);
  const calib::ExportCard e = calib::PrepareExport(io::ReadJsonFile(card_path), card_path, eo);
  const fs::path dir = fs::absolute(out) / "export";
  calib::WriteLiggghtsExport(e, dir.string());
  io::WriteJsonAtomic(dir / "card.json", calib::ExportJson(e));
  calib::WriteHdf5Export(e, (dir / "card.h5").string());
  nlohmann::json j = {{"export",
                       {{"dir", dir.string()},
                        {"completed_pairs", e.completed},
                        {"unsupported", e.unsupported},
                        {"diagnosis", e.diagnosis},
                        {"dt_s", e.dt_s}}}};
  std::cout << "export: " << dir.string() << " (materials.in, templates.in, types.json, "
            << "card.json, card.h5; " << e.completed.size() << " pair(s) completed)\n";
  if (seeds <= 0) return j;
  calib::ValidateOptions o;
  o.np = np, o.seeds = seeds, o.threads = threads;
  o.skip_uncounted = true;  // a heap the fit could not simulate is not validated either
  o.work_dir = (fs::absolute(out) / "validate-runs").string();
  o.export_dir = dir.string();
  o.progress = [](const std::string& line) { std::cerr << "burdencal: " << line << "\n"; };
  const calib::ValidateSummary s = calib::ValidateCard(e, session, o);
  nlohmann::json v = s.ToJson();
  v["card"] = card_path, v["session"] = session, v["np"] = np, v["export"] = dir.string();
  io::WriteJsonAtomic(fs::path(out) / "validate.json", v);
  std::cout << s.BriefReport();
  j["validate"] = v;
  return j;
}

}  // namespace burdencal::cli
