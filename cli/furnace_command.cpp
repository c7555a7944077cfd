// `burdencal furnace analyze`: see furnace_command.h.
#include "furnace_command.h"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::cli {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
// A table of JSON rows as CSV with the given columns (empty cell for null).
std::string Csv(const json& rows, const std::vector<std::string>& cols) {
  std::ostringstream s;
  for (size_t c = 0; c < cols.size(); ++c) s << (c ? "," : "") << cols[c];
  s << "\n";
  for (const auto& r : rows) {
    for (size_t c = 0; c < cols.size(); ++c) {
      const json& v = r[cols[c]];
      s << (c ? "," : "");
      if (v.is_number())
        s << fmt::format("{:.9g}", v.get<double>());
      else if (v.is_string())
        s << v.get<std::string>();
      else if (v.is_boolean())
        s << (v.get<bool>() ? "true" : "false");
    }
    s << "\n";
  }
  return s.str();
}

// Runs a gnuplot script that writes the PNG `png` (to a temporary name, then renamed).
void Plot(const fs::path& png, const std::string& script) {
  const fs::path tmp = io::TempPathFor(png);
  const fs::path gp = io::TempPathFor(png.string() + ".gp");
  io::WriteFileAtomic(
      gp, "set terminal pngcairo size 900,600\nset output '" + tmp.string() + "'\n" + script);
  const std::string cmd = "gnuplot '" + gp.string() + "' > /dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  fs::remove(gp);
  if (rc != 0 || !fs::exists(tmp))
    throw InputError(png.string(), "gnuplot could not draw the plot (is gnuplot installed?)");
  io::CommitTemp(tmp, png);
}
}  // namespace

CLI::App* AddFurnaceCommand(CLI::App& app, FurnaceArgs& a) {
  auto* furnace = app.add_subcommand("furnace", "furnace-throat runs: analysis of LIGGGHTS dumps");
  furnace->require_subcommand(1);
  auto* cmd = furnace->add_subcommand(
      "analyze", "radial ore-to-coke ratio (Eq. 18), layers, porosity, Ergun pressure drop");
  cmd->add_option("DUMP", a.dump, "LIGGGHTS dump custom (id type x y z radius); last snapshot")
      ->required();
  cmd->add_option("--types", a.types,
                  "types.json (burdencal export): type -> material, role, "
                  "density")
      ->required();
  cmd->add_option("--out", a.out, "output folder (furnace.json, CSV tables, PNG plots)")
      ->required();
  cmd->add_option("--radial-boxes", a.options.radial_boxes, "equal-width radial boxes (10)");
  cmd->add_option("--radius-m", a.options.radius_m, "outer radius of the boxes (0: the bed's)");
  cmd->add_option("--slice-height-m", a.options.slice_height_m,
                  "height slices (0: two mean ore diameters)");
  cmd->add_option("--geometry", a.geometry, "cylinder | sector:DEG | slot:WIDTH_M (cylinder)");
  cmd->add_option("--gas-velocity-mps", a.options.gas_velocity_mps,
                  "superficial gas velocity for Ergun (1.0)");
  cmd->add_option("--gas-viscosity-pas", a.options.gas_viscosity_pas, "gas viscosity (1.72e-5)");
  cmd->add_option("--gas-density-kgm3", a.options.gas_density_kgm3, "gas density (1.29)");
  return cmd;
}

void RunFurnace(const FurnaceArgs& a) {
  calib::FurnaceOptions o = a.options;
  o.geometry = calib::ParseFurnaceGeometry(a.geometry);
  std::string err;
  if (!o.IsValid(&err)) throw InputError("burdencal furnace analyze", err);
  const auto types = calib::ReadTypes(a.types);
  const calib::DumpSnapshot dump = calib::ReadLiggghtsDump(a.dump);
  json j = calib::AnalyzeFurnace(dump, types, o, a.dump);
  j["types"] = a.types;
  const fs::path out(a.out);
  fs::create_directories(out);
  io::WriteFileAtomic(
      out / "radial_boxes.csv",
      Csv(j["radial_boxes"], {"r_min_m", "r_max_m", "n_particles", "ore_kg", "coke_kg",
                              "ore_to_coke", "S", "ratio_to_total", "porosity", "coordination"}));
  io::WriteFileAtomic(
      out / "porosity_by_height.csv",
      Csv(j["porosity_by_height"], {"z_min_m", "z_max_m", "n_particles", "ore_kg", "coke_kg",
                                    "role", "porosity", "below_surface", "coordination"}));
  io::WriteFileAtomic(out / "layers.csv",
                      Csv(j["layers"], {"z_min_m", "z_max_m", "role", "n_slices", "ore_kg",
                                        "coke_kg", "porosity", "porosity_minimum"}));
  io::WriteFileAtomic(out / "ergun.csv",
                      Csv(j["ergun"]["slices"], {"z_min_m", "z_max_m", "porosity", "d_e_m",
                                                 "sphericity", "dp_per_m_pa"}));
  const std::string radial = (out / "radial_boxes.csv").string();
  const double total =
      j["ore_to_coke_total"].is_number() ? j["ore_to_coke_total"].get<double>() : 0.0;
  const std::string height = (out / "porosity_by_height.csv").string();
  Plot(out / "radial_ore_to_coke.png",
       fmt::format("set datafile separator ','\nset key autotitle columnhead\n"
                   "set xlabel 'r (m)'\nset ylabel 'ore-to-coke mass ratio'\n"
                   "set y2label 'S (Eq. 18)'\nset y2tics\nset ytics nomirror\n"
                   "set title 'Radial ore-to-coke ratio, {} boxes (total {:.3g})'\n"
                   "plot '{}' using (($1+$2)/2):6 with linespoints lw 2 title 'o/c', "
                   "'' using (($1+$2)/2):7 axes x1y2 with linespoints dt 2 title 'S', "
                   "{} with lines dt 3 title 'overall o/c'\n",
                   o.radial_boxes, total, radial, total));
  Plot(out / "porosity_by_height.png",
       fmt::format("set datafile separator ','\nset xlabel 'porosity (Eq. 15)'\n"
                   "set ylabel 'z (m)'\nset title 'Porosity by height'\n"
                   "plot '{}' using 7:(($1+$2)/2) with linespoints lw 2 notitle\n",
                   height));
  io::WriteJsonAtomic(out / "furnace.json", j);
  std::cout << fmt::format(
                   "ore-to-coke total {}, {} radial boxes, {} layers, Ergun dp {:.1f} "
                   "Pa over {:.3f} m\n",
                   j["ore_to_coke_total"].dump(), o.radial_boxes, j["layers"].size(),
                   j["ergun"]["dp_total_pa"].get<double>(),
                   j["ergun"]["bed_height_m"].get<double>())
            << "wrote " << (out / "furnace.json").string() << ", CSV tables and PNG plots\n";
}

}  // namespace burdencal::cli
