// `burdencal furnace analyze`: the radial ore-to-coke ratio, layers, porosity and Ergun pressure
// drop of a furnace-throat LIGGGHTS dump (issue #13; docs/cli.md).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "burdencal/calib/furnace.h"

namespace burdencal::cli {

struct FurnaceArgs {
  std::string dump, types, out, geometry = "cylinder";
  calib::FurnaceOptions options;
};
CLI::App* AddFurnaceCommand(CLI::App& app, FurnaceArgs& a);
void RunFurnace(const FurnaceArgs& a);

}  // namespace burdencal::cli
