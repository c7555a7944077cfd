// `burdencal export` (a card as a LIGGGHTS include, JSON or HDF5) and `burdencal validate` (the
// exported card in the real LIGGGHTS on every heap of a session): issue #13, docs/cli.md.
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace burdencal::cli {

struct ExportArgs {
  std::string card, out;
  std::vector<std::string> formats{"liggghts"}, pairs, roles;
  bool no_derive = false;
  double rayleigh_fraction = 0.15;
};
CLI::App* AddExportCommand(CLI::App& app, ExportArgs& a);
void RunExport(const ExportArgs& a);

}  // namespace burdencal::cli
