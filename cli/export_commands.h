// `burdencal export` (a card as a LIGGGHTS include, JSON or HDF5) and `burdencal validate` (the
// exported card in the real LIGGGHTS on every heap of a session): issue #13, docs/cli.md.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "burdencal/calib/furnace_deck.h"

namespace burdencal::cli {

struct ExportArgs {
  std::string card, out;
  std::vector<std::string> formats{"liggghts"}, pairs, roles;
  bool no_derive = false;
  double rayleigh_fraction = 0.15;
  std::string template_kind;  // --template slot-throat | sector-throat
  std::string diagnosis;      // --diagnosis DIR: diagnose's output folder
  calib::FurnaceDeckOptions deck;
};
CLI::App* AddExportCommand(CLI::App& app, ExportArgs& a);
void RunExport(const ExportArgs& a);

struct ValidateArgs {
  std::string card, session, out;
  std::vector<std::string> pairs;
  bool no_derive = false;
  int np = 1, seeds = 3, threads = 1;
  bool json = false;
};
CLI::App* AddValidateCommand(CLI::App& app, ValidateArgs& a);
// Returns the exit code: 0, or 4 when LIGGGHTS failed (its error line on stderr).
int RunValidate(const ValidateArgs& a);

// The export and validation stages of `burdencal run` on its fitted card: OUT/export (the
// LIGGGHTS include and templates, card.json, card.h5), then, when `seeds` > 0, the card in
// LIGGGHTS on `np` ranks on every heap of the session (OUT/validate.json). `diagnosis_dir`
// (the run's diagnosis/, or empty) lists what the diagnosis found beyond the card in the
// export. Returns what results.json records; calib::EngineError when LIGGGHTS fails.
nlohmann::json RunExportStages(const std::string& card_path, const std::string& session,
                               const std::string& out, int np, int seeds, int threads,
                               const std::string& diagnosis_dir);

}  // namespace burdencal::cli
