// `burdencal furnace analyze` (issue #13): dumps of a known composition, every number checked
// against its hand computation — the radial ore-to-coke ratio and S (Eq. 18), porosity (Eq. 15)
// by radius and height, layers, coordination, the Ergun pressure drop (Eq. 2) — multisphere
// member and body dumps, and the one-line errors of bad dumps.
#include <catch2/catch.hpp>
#include <cmath>
#include <regex>

#include "burdencal/calib/furnace.h"
#include "burdencal/io/atomic_file.h"
#include "helpers.h"

using namespace burdencal;
using json = nlohmann::json;

namespace {
constexpr double kPi = 3.14159265358979323846;

struct P {
  int type;
  double x, y, z, r;
};

// A LIGGGHTS `dump custom` snapshot (id type x y z radius, or without the radius).
std::string Dump(const std::vector<P>& ps, bool radius = true, long step = 1000) {
  std::string s = fmt::format(
      "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff ff ff\n-1 1\n-1 1\n0 "
      "1\nITEM: ATOMS id type x y z{}\n",
      step, ps.size(), radius ? " radius" : "");
  for (size_t i = 0; i < ps.size(); ++i)
    s += fmt::format("{} {} {} {} {}{}\n", i + 1, ps[i].type, ps[i].x, ps[i].y, ps[i].z,
                     radius ? fmt::format(" {}", ps[i].r) : "");
  return s;
}

json Types() {
  return {{"types",
           {{"1", {{"material", "pellet"}, {"role", "ore"}, {"density_kgm3", 4000}}},
            {"2", {{"material", "coke"}, {"role", "coke"}, {"density_kgm3", 1000}}},
            {"3",
             {{"material", "cone"},
              {"role", "coke"},
              {"density_kgm3", 1000},
              {"shape", "cone"},
              {"volume_m3", 2e-6},
              {"n_spheres", 3},
              {"sphericity", 0.8}}}}}};
}

// Ten 20 mm spheres, pellets 4000 kg/m³ and coke 1000 kg/m³, in a cylinder of radius 1 m cut
// into two radial boxes (r < 0.5, r >= 0.5) and three 20 mm height slices:
//   slice 0 (z 0.01): pellets A (r 0.1), B (0.3), C (0.7)            -> ore
//   slice 1 (z 0.03): coke D (0.3, on top of B: touching), E (0.6), F (0.8) -> coke
//   slice 2 (z 0.05): pellets G (0.25), I (0.412); coke H (0.9), J (0.55)   -> mixed
// Box 0: pellets A B G I, coke D; box 1: pellet C, coke E F H J.
std::vector<P> Bed() {
  const double r = 0.01;
  return {{1, 0.1, 0, 0.01, r},  {1, 0.3, 0, 0.01, r},  {1, 0.7, 0, 0.01, r},
          {2, 0.3, 0, 0.03, r},  {2, 0.6, 0, 0.03, r},  {2, 0.8, 0, 0.03, r},
          {1, 0, 0.25, 0.05, r}, {2, 0, -0.9, 0.05, r}, {1, 0.4, 0.1, 0.05, r},
          {2, 0.55, 0, 0.05, r}};
}

calib::FurnaceOptions TwoBoxes() {
  calib::FurnaceOptions o;
  o.radial_boxes = 2;
  o.radius_m = 1.0;
  o.slice_height_m = 0.02;
  return o;
}
}  // namespace

TEST_CASE("furnace analyze: radial ore-to-coke ratio, S, porosity, layers, Ergun of a known bed",
          "[unit]") {
  const auto dir = test::ScratchDir("furnace");
  io::WriteFileAtomic(dir / "dump", Dump(Bed()));
  io::WriteJsonAtomic(dir / "types.json", Types());
  const json j =
      calib::AnalyzeFurnace(calib::ReadLiggghtsDump((dir / "dump").string()),
                            calib::ReadTypes((dir / "types.json").string()), TwoBoxes(), "dump");
  const double V = 4.0 / 3.0 * kPi * 1e-6;  // one sphere (m³)
  const json& b = j["radial_boxes"];
  REQUIRE(b.size() == 2);
  CHECK(b[0]["ore_kg"].get<double>() == Approx(4 * 4000 * V));
  CHECK(b[0]["coke_kg"].get<double>() == Approx(1000 * V));
  CHECK(b[1]["ore_kg"].get<double>() == Approx(4000 * V));
  CHECK(b[1]["coke_kg"].get<double>() == Approx(4 * 1000 * V));
  CHECK(b[0]["ore_to_coke"].get<double>() == Approx(16));
  CHECK(b[1]["ore_to_coke"].get<double>() == Approx(1));
  CHECK(j["ore_to_coke_total"].get<double>() == Approx(4));
  CHECK(b[0]["S"].get<double>() == Approx(3));  // Eq. 18: 16 / 4 − 1
  CHECK(b[1]["S"].get<double>() == Approx(-0.75));
  CHECK(b[0]["ratio_to_total"].get<double>() == Approx(4));
  CHECK(b[0]["r_max_m"].get<double>() == 0.5);
  // Eq. 15 over the bed (z 0 … 0.06): 5 spheres in π 0.5² × 0.06 and in π (1 − 0.5²) × 0.06.
  CHECK(1 - b[0]["porosity"].get<double>() == Approx(5 * V / (kPi * 0.25 * 0.06)));
  CHECK(1 - b[1]["porosity"].get<double>() == Approx(5 * V / (kPi * 0.75 * 0.06)));
  // Coordination: B and D touch (centres 20 mm apart), nothing else does.
  CHECK(b[0]["coordination"].get<double>() == Approx(2.0 / 5));
  CHECK(b[1]["coordination"].get<double>() == 0);

  const json& h = j["porosity_by_height"];
  REQUIRE(h.size() == 3);
  CHECK(h[0]["role"] == "ore");
  CHECK(h[1]["role"] == "coke");
  CHECK(h[2]["role"] == "mixed");
  CHECK(1 - h[0]["porosity"].get<double>() == Approx(3 * V / (kPi * 1.0 * 0.02)));
  CHECK(1 - h[2]["porosity"].get<double>() == Approx(4 * V / (kPi * 1.0 * 0.02)));
  CHECK(h[0]["coordination"].get<double>() == Approx(1.0 / 3));
  CHECK(h[2]["below_surface"] == true);
  const json& l = j["layers"];
  REQUIRE(l.size() == 3);
  CHECK(l[2]["role"] == "mixed");
  CHECK(l[2]["porosity_minimum"] == true);  // the mixed layer is the densest
  CHECK(l[0]["porosity_minimum"] == false);
  CHECK(j["bed_bottom_m"].get<double>() == Approx(0).margin(1e-12));
  CHECK(j["bed_surface_min_m"].get<double>() == Approx(0.06));

  // Ergun (Eq. 2) per slice, d_e = 20 mm, φ = 1, air at 0 °C, 1 m/s.
  const json& e = j["ergun"];
  REQUIRE(e["slices"].size() == 3);
  double total = 0;
  for (const auto& s : e["slices"]) {
    const double eps = s["porosity"], d = 0.02, U = 1.0, eta = 1.72e-5, rho = 1.29;
    const double expect = 150 * eta * U * std::pow(1 - eps, 2) / (d * d * std::pow(eps, 3)) +
                          1.75 * (1 - eps) * rho * U * U / (d * std::pow(eps, 3));
    CHECK(s["dp_per_m_pa"].get<double>() == Approx(expect));
    CHECK(s["d_e_m"].get<double>() == Approx(0.02));
    total += expect * 0.02;
  }
  CHECK(e["dp_total_pa"].get<double>() == Approx(total));
  CHECK(e["bed_height_m"].get<double>() == Approx(0.06));

  // A 60° sector: the same bed, each box's volume one sixth.
  calib::FurnaceOptions sector = TwoBoxes();
  sector.geometry = calib::ParseFurnaceGeometry("sector:60");
  const json js =
      calib::AnalyzeFurnace(calib::ReadLiggghtsDump((dir / "dump").string()),
                            calib::ReadTypes((dir / "types.json").string()), sector, "dump");
  CHECK(1 - js["radial_boxes"][0]["porosity"].get<double>() ==
        Approx(5 * V / (kPi / 6 * 0.25 * 0.06)));
  CHECK(js["radial_boxes"][0]["ore_to_coke"].get<double>() == Approx(16));
}

TEST_CASE("furnace analyze: multisphere bodies weigh their template's volume", "[unit]") {
  const auto dir = test::ScratchDir("furnace-ms");
  io::WriteJsonAtomic(dir / "types.json", Types());
  const auto types = calib::ReadTypes((dir / "types.json").string());
  calib::FurnaceOptions o = TwoBoxes();
  // Members: two cone bodies of three member atoms each (radius column present), one pellet.
  std::vector<P> members = {{3, 0.1, 0, 0.01, 0.004},  {3, 0.1, 0, 0.015, 0.004},
                            {3, 0.1, 0, 0.02, 0.003},  {3, 0.6, 0, 0.01, 0.004},
                            {3, 0.6, 0, 0.015, 0.004}, {3, 0.6, 0, 0.02, 0.003},
                            {1, 0.3, 0, 0.01, 0.01}};
  io::WriteFileAtomic(dir / "members", Dump(members));
  json j = calib::AnalyzeFurnace(calib::ReadLiggghtsDump((dir / "members").string()), types, o,
                                 "members");
  CHECK(j["coke_kg_total"].get<double>() == Approx(2 * 1000 * 2e-6));
  CHECK(j["radial_boxes"][0]["coke_kg"].get<double>() == Approx(1000 * 2e-6));
  CHECK(j["radial_boxes"][0]["coordination"].is_null());  // members of a body touch
  // Bodies: one row per body, no radius column; a sphere type then cannot be weighed.
  const std::vector<P> bodies = {{3, 0.1, 0, 0.01, 0}, {3, 0.6, 0, 0.01, 0}};
  o.slice_height_m = 0.005;  // the bodies' slice lies below the bed's surface
  io::WriteFileAtomic(dir / "bodies", Dump(bodies, false));
  j = calib::AnalyzeFurnace(calib::ReadLiggghtsDump((dir / "bodies").string()), types, o, "bodies");
  CHECK(j["coke_kg_total"].get<double>() == Approx(2 * 1000 * 2e-6));
  // Ergun's d_e φ: the equal-volume sphere of a body times its sphericity.
  CHECK(j["ergun"]["slices"][0]["d_e_m"].get<double>() == Approx(std::cbrt(6 * 2e-6 / kPi)));
  CHECK(j["ergun"]["slices"][0]["sphericity"].get<double>() == Approx(0.8));
}

TEST_CASE("furnace analyze CLI: tables, plots, and one-line errors for bad dumps", "[unit][cli]") {
  const auto dir = test::ScratchDir("furnace-cli");
  io::WriteFileAtomic(dir / "dump", Dump(Bed(), true, 10) + Dump(Bed(), true, 20));
  io::WriteJsonAtomic(dir / "types.json", Types());
  auto r = test::RunCli(
      fmt::format("furnace analyze {} --types {} --radial-boxes 2 --radius-m 1 "
                  "--slice-height-m 0.02 --out {}",
                  (dir / "dump").string(), (dir / "types.json").string(), (dir / "out").string()));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const json j = io::ReadJsonFile(dir / "out" / "furnace.json");
  CHECK(j["timestep"] == 20);  // the last snapshot
  CHECK(j["radial_boxes"][0]["ore_to_coke"].get<double>() == Approx(16));
  for (const char* f : {"radial_boxes.csv", "porosity_by_height.csv", "layers.csv", "ergun.csv",
                        "radial_ore_to_coke.png", "porosity_by_height.png"})
    CHECK(std::filesystem::file_size(dir / "out" / f) > 100);
  const std::string csv = test::Slurp(dir / "out" / "radial_boxes.csv");
  CHECK(csv.rfind("r_min_m,r_max_m,n_particles,ore_kg,coke_kg,ore_to_coke,S", 0) == 0);
  CHECK(csv.find(",16,3,4,") != std::string::npos);

  const std::string full = Dump(Bed());
  const std::string cut = full.substr(0, full.rfind('\n', full.size() - 2) + 1);  // last atom gone
  const struct {
    std::string what, text, expect;
  } bad[] = {
      {"truncated", cut, "truncated: timestep 1000 lists 10 atoms, the file holds 9"},
      {"no type column",
       std::regex_replace(full, std::regex("id type x y z radius"), "id x y z radius"),
       "no 'type' column"},
      {"a type not in types.json", std::regex_replace(full, std::regex("\n3 1 "), "\n3 7 "),
       "atom type 7 is not in the types file"},
  };
  for (const auto& c : bad) {
    INFO(c.what);
    io::WriteFileAtomic(dir / "bad", c.text);
    r = test::RunCli(fmt::format("furnace analyze {} --types {} --out {}", (dir / "bad").string(),
                                 (dir / "types.json").string(), (dir / "bad-out").string()));
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(c.expect) != std::string::npos);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(!std::filesystem::exists(dir / "bad-out" / "furnace.json"));
  }
}
