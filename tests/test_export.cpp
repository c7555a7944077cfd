// Export of a card (issue #13): completion of the pair matrix, the LIGGGHTS include run by the
// real LIGGGHTS (each pair's restitution and each template's mass as the card says), the HDF5
// file read back by h5dump, and the one-line errors of bad cards.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <regex>

#include "burdencal/calib/export.h"
#include "burdencal/calib/furnace.h"
#include "burdencal/calib/validate.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/clump.h"
#include "helpers.h"

using namespace burdencal;
using json = nlohmann::json;

namespace {
constexpr double kPi = 3.14159265358979323846;

// Pellets and sinter spheres, cone-shaped coke, a steel wall; pellet–sinter and every coke
// unlike pair left out (the export derives them), steel–steel left out (unused).
json FurnaceCard() {
  auto mat = [](double rho, double nu, json shape) {
    json m = {{"density_kgm3", rho}, {"youngs_modulus_pa", 5e7}, {"poisson_ratio", nu}};
    if (!shape.is_null()) m["shape"] = shape;
    return m;
  };
  auto pair = [](double e, double mu, double mur) {
    return json{{"restitution", e}, {"static_friction", mu}, {"rolling_friction", mur}};
  };
  return {{"format", "burdencal.card/1"},
          {"materials",
           {{"pellet", mat(3990, 0.24, {{"kind", "sphere"}, {"diameter_m", 0.014}})},
            {"sinter", mat(3400, 0.25, {{"kind", "sphere"}, {"diameter_m", 0.014}})},
            {"coke", mat(1050, 0.3, {{"kind", "cone"}, {"diameter_m", 0.014}})},
            {"steel", mat(7850, 0.3, nullptr)}}},
          {"pairs",
           {{"pellet-pellet", pair(0.42, 0.65, 0.24)},
            {"sinter-sinter", pair(0.30, 0.76, 0.40)},
            {"coke-coke", pair(0.25, 0.60, 0.20)},
            {"pellet-steel", pair(0.62, 0.36, 0.10)},
            {"steel-sinter", pair(0.48, 0.52, 0.10)},
            {"coke-steel", pair(0.40, 0.50, 0.10)}}},
          {"provenance",
           {{"pairs.pellet-steel.restitution",
             {{"source", "measured"}, {"from", "drop/p-steel-01"}, {"u", 0.013}}}}}};
}

// The number after "key" in an h5dump of one attribute or dataset ("(0): 0.62").
std::vector<double> H5DumpNumbers(const std::string& args) {
  const auto dir = test::ScratchDir("h5dump");
  const std::string cmd = "h5dump " + args + " > " + (dir / "out.txt").string() + " 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const std::string text = test::Slurp(dir / "out.txt");
  const auto data = text.find("DATA {");
  REQUIRE(data != std::string::npos);
  std::vector<double> v;
  const std::regex number(R"(\(\d+(,\d+)*\):\s*([-+0-9.eE, ]+))");
  const std::string body = text.substr(data);
  for (auto it = std::sregex_iterator(body.begin(), body.end(), number);
       it != std::sregex_iterator(); ++it) {
    std::stringstream items((*it)[2].str());
    std::string item;
    while (std::getline(items, item, ','))
      if (item.find_first_not_of(' ') != std::string::npos) v.push_back(std::stod(item));
  }
  return v;
}

}  // namespace

TEST_CASE("validate: the 1 deg target is claimed only with its 95 % bound", "[unit]") {
  calib::HeapValidation v;
  v.id = "heap/a";
  v.angle_measured_deg = 30.5, v.angle_measured_u_deg = 0.2;
  // Mean 31, sd 1, se 1/sqrt(3), t(2) = 2.920: 0.5 + 2.920 * sqrt(1/3 + 0.04) = 2.28 deg.
  v.angle_liggghts_deg = {30, 31, 32};
  json j = v.ToJson();
  CHECK(j["residual_liggghts_deg"].get<double>() == Approx(0.5));
  CHECK(j["residual_liggghts_bound_deg"].get<double>() == Approx(2.284).margin(0.002));
  CHECK(j["within_1deg"] == false);  // the mean is within 1 deg, the claim is not shown
  CHECK(j["bound_dof"] == 2);        // Welch: (1/3 + 0.04)^2 / ((1/3)^2 / 2) = 2.5
  // Mean 30.5, se 0.0577, photo u 0.05 (a stated u, exact): Welch nu = 6.1 -> 6, t = 1.943:
  // 1.943 * 0.0764 = 0.148 deg.
  v.angle_liggghts_deg = {30.4, 30.5, 30.6};
  v.angle_measured_u_deg = 0.05;
  j = v.ToJson();
  CHECK(j["bound_dof"] == 6);
  CHECK(j["residual_liggghts_bound_deg"].get<double>() == Approx(0.148).margin(0.002));
  CHECK(j["within_1deg"] == true);
  // One seed has no spread: no bound, no claim.
  v.angle_liggghts_deg = {30.5};
  j = v.ToJson();
  CHECK(j["residual_liggghts_bound_deg"].is_null());
  CHECK(j["within_1deg"] == false);
}

TEST_CASE("validate: a condition's photos pooled carry the 1 deg claim one photo cannot",
          "[unit]") {
  calib::ValidateSummary s;
  auto photo = [&](const std::string& id, const std::string& condition, double angle, double u,
                   std::vector<double> liggghts) {
    calib::HeapValidation v;
    v.id = id, v.condition = condition;
    v.angle_measured_deg = angle, v.angle_measured_u_deg = u;
    v.angle_liggghts_deg = std::move(liggghts);
    s.heaps.push_back(v);
  };
  // Condition a: three photos 30, 31, 32 (se 0.577 > their own u pooled, sqrt(3 * 0.25) / 3 =
  // 0.289, so the scatter is the u); LIGGGHTS 31 ± 0.115. Welch: nu = 2.16 -> 2, t = 2.920:
  // 0 + 2.920 * sqrt(0.01333 + 0.3333) = 1.719 deg.
  photo("heap/a-1", "heap/a-1", 30.0, 0.5, {30.8, 31.0, 31.2});
  photo("heap/b-1", "heap/b-1", 25.0, 0.4, {25.5, 25.7});
  photo("heap/a-2", "heap/a-1", 31.0, 0.5, {30.8, 31.0, 31.2});
  photo("heap/a-3", "heap/a-1", 32.0, 0.5, {30.8, 31.0, 31.2});
  const auto groups = s.Conditions();
  REQUIRE(groups.size() == 2);
  CHECK(groups[0].size() == 3);
  CHECK(groups[1].size() == 1);
  json j = s.ToJson();
  REQUIRE(j["conditions"].size() == 2);
  const json a = j["conditions"][0];
  CHECK(a["condition"] == "heap/a-1");
  CHECK(a["n_photos"] == 3);
  CHECK(a["angle_measured_deg"].get<double>() == Approx(31.0));
  CHECK(a["angle_measured_u_deg"].get<double>() == Approx(1 / std::sqrt(3.0)));
  CHECK(a["angle_measured_u_from"] == "photo scatter");
  CHECK(a["angle_measured_stated_u_deg"].get<double>() == Approx(0.2887).margin(1e-4));
  CHECK(a["bound_dof"] == 2);
  CHECK(a["residual_liggghts_bound_deg"].get<double>() == Approx(1.719).margin(0.002));
  CHECK(a["within_1deg"] == false);
  // Condition b, one photo: its stated u 0.4 (exact) beside LIGGGHTS's 2 seeds (se 0.1):
  // nu = 0.17^2 / 0.01^2 = 289, t = 1.645 + 1.6 / 289: 0.6 + 1.6505 * sqrt(0.17) = 1.281 deg,
  // the same as that photo's own entry.
  const json b = j["conditions"][1];
  CHECK(b["angle_measured_u_from"] == "photos' u");
  CHECK(b["bound_dof"] == 289);
  CHECK(b["residual_liggghts_bound_deg"].get<double>() == Approx(1.281).margin(0.002));
  CHECK(j["heaps"][1]["residual_liggghts_bound_deg"].get<double>() ==
        Approx(b["residual_liggghts_bound_deg"].get<double>()));

  // Ten photos of 30.9 / 31.1 with u 0.3 each: their own u pooled (0.0949) exceeds the
  // scatter's se (0.0333), so it is the u, exact; LIGGGHTS 31.4 ± 0.0707 on 5 seeds. Welch:
  // nu = 0.014^2 / (0.005^2 / 4) = 31.4 -> 31, t = 1.645 + 1.6 / 31 = 1.697:
  // 0.4 + 1.697 * sqrt(0.014) = 0.601 deg: within 1 deg, where each photo alone
  // (Welch nu = 0.095^2 / (0.005^2 / 4) = 1444: 0.5 + 1.646 * sqrt(0.095) = 1.007) is not.
  s.heaps.clear();
  for (int k = 0; k < 10; ++k)
    photo(fmt::format("heap/c-{}", k), "heap/c-0", k % 2 ? 31.1 : 30.9, 0.3,
          {31.2, 31.4, 31.6, 31.3, 31.5});
  j = s.ToJson();
  const json c = j["conditions"][0];
  CHECK(c["angle_measured_u_from"] == "photos' u");
  CHECK(c["angle_measured_u_deg"].get<double>() == Approx(0.3 / std::sqrt(10.0)));
  CHECK(c["bound_dof"] == 31);
  CHECK(c["residual_liggghts_bound_deg"].get<double>() == Approx(0.601).margin(0.002));
  CHECK(c["within_1deg"] == true);
  CHECK(j["heaps"][0]["residual_liggghts_bound_deg"].get<double>() == Approx(1.007).margin(0.002));
  CHECK(j["heaps"][0]["within_1deg"] == false);
  CHECK(s.BriefReport().find("condition heap/c-0 (10 photos)") != std::string::npos);
  // One seed: no spread, no bound, no claim.
  for (auto& v : s.heaps) v.angle_liggghts_deg = {31.4};
  j = s.ToJson();
  CHECK(j["conditions"][0]["residual_liggghts_bound_deg"].is_null());
  CHECK(j["conditions"][0]["within_1deg"] == false);
}

TEST_CASE("export: --pair arguments", "[unit]") {
  const auto v = calib::ParsePairArgument("pellet-coke:restitution=0.4,static_friction=0.5");
  REQUIRE(v.size() == 2);
  CHECK(v[0].pair == "pellet-coke");
  CHECK(v[0].key == "restitution");
  CHECK(v[0].value == 0.4);
  CHECK(v[1].key == "static_friction");
  for (const char* bad : {"pellet-coke", "pellet:restitution=0.4", "pellet-coke:e=0.4",
                          "pellet-coke:restitution=1.4", "pellet-coke:restitution=abc",
                          "pellet-coke:static_friction=-1", "pellet-coke:restitution"}) {
    INFO(bad);
    CHECK_THROWS_AS(calib::ParsePairArgument(bad), InputError);
  }
}

TEST_CASE("export: the pair matrix is completed by the rule, --pair, and marked so", "[unit]") {
  calib::ExportOptions o;
  o.pairs = calib::ParsePairArgument(
      "pellet-coke:restitution=0.33,static_friction=0.55,"
      "rolling_friction=0.15");
  const calib::ExportCard e = calib::PrepareExport(FurnaceCard(), "card.json", o);
  // Types: particles first (card order: coke, pellet, sinter), then the wall.
  REQUIRE(e.types == std::vector<std::string>{"coke", "pellet", "sinter", "steel"});
  CHECK(e.roles == std::vector<std::string>{"coke", "ore", "ore", "wall"});
  const json& pairs = e.card["pairs"];
  const json& prov = e.card["provenance"];
  // Derived: the mean of the like pairs.
  CHECK(pairs["pellet-sinter"]["restitution"].get<double>() == Approx(0.36));
  CHECK(pairs["pellet-sinter"]["static_friction"].get<double>() == Approx(0.705));
  CHECK(pairs["pellet-sinter"]["rolling_friction"].get<double>() == Approx(0.32));
  CHECK(prov["pairs.pellet-sinter.rolling_friction"]["source"] == "derived");
  CHECK(pairs["coke-sinter"]["restitution"].get<double>() == Approx(0.275));
  // Given on the command line.
  CHECK(pairs["coke-pellet"]["restitution"].get<double>() == 0.33);
  CHECK(prov["pairs.coke-pellet.restitution"]["source"] == "given");
  CHECK(prov["pairs.steel-steel.restitution"]["source"] == "unused");
  // The card's own values and provenance stay.
  CHECK(pairs["steel-sinter"]["restitution"].get<double>() == 0.48);
  CHECK(prov["pairs.pellet-steel.restitution"]["u"].get<double>() == 0.013);
  CHECK(e.completed.size() == 4);  // coke-pellet, coke-sinter, pellet-sinter, steel-steel
  // The step: 0.15 of the smallest Rayleigh time, a coke cone's smallest member sphere.
  CHECK(e.dt_s == Approx(0.15 * e.rayleigh_time_s));
  CHECK(e.dt_from.rfind("coke", 0) == 0);
  const json j = calib::ExportJson(e);
  CHECK(j["values"]["pairs.pellet-steel.restitution"]["u"].get<double>() == 0.013);
  CHECK(j["values"]["pairs.pellet-sinter.restitution"]["source"] == "derived");
  CHECK(j["scope"]["particle_diameter_m"]["coke"].get<double>() == 0.014);
  // The export is itself a card that the DEM accepts.
  CHECK_NOTHROW(sim::MaterialCard::FromJson(j, "export"));
}

TEST_CASE("export CLI: bad cards are one-line errors, exit 2, nothing written", "[unit][cli]") {
  const auto dir = test::ScratchDir("export-bad");
  struct Case {
    std::string what, expect, extra;
    std::function<void(json&)> edit;
  };
  const std::vector<Case> cases = {
      {"a particle-wall pair is missing", "pairs.coke-steel is missing", "",
       [](json& c) { c["pairs"].erase("coke-steel"); }},
      {"a like pair is missing", "pairs.coke-coke is missing", "",
       [](json& c) { c["pairs"].erase("coke-coke"); }},
      {"unlike pairs not derived", "pairs.coke-pellet is missing", "--no-derive", [](json&) {}},
      {"a negative modulus", "materials.pellet.youngs_modulus_pa", "",
       [](json& c) { c["materials"]["pellet"]["youngs_modulus_pa"] = -5e7; }},
      {"an unknown shape", "materials.coke.shape.kind", "",
       [](json& c) { c["materials"]["coke"]["shape"]["kind"] = "ellipsoid"; }},
      {"a pair of an unknown material", "unknown material 'ore'", "",
       [](json& c) { c["pairs"]["ore-steel"] = c["pairs"]["pellet-steel"]; }},
      {"--pair of an unknown material", "--pair: pellet-ore: unknown material 'ore'",
       "--pair pellet-ore:restitution=0.3", [](json&) {}},
      {"--role unknown", "--role", "--role pellet=slag", [](json&) {}},
      {"a diagnosis without a verdict", "field 'verdict' missing",
       "--diagnosis " + (dir / "diag-bad").string(), [](json&) {}},
      {"a diagnosis folder without diagnosis.json", "diagnosis.json",
       "--diagnosis " + (dir / "diag-none").string(), [](json&) {}},
  };
  std::filesystem::create_directories(dir / "diag-bad");
  std::ofstream(dir / "diag-bad" / "diagnosis.json") << R"({"cause": null})";
  std::ofstream(dir / "diag-bad" / "card.json") << R"({"format": "burdencal.card/1"})";
  for (size_t k = 0; k < cases.size(); ++k) {
    INFO(cases[k].what);
    json card = FurnaceCard();
    cases[k].edit(card);
    const auto path = dir / fmt::format("card{}.json", k);
    std::ofstream(path) << card.dump();
    const auto out = dir / fmt::format("out{}", k);
    const auto r = test::RunCli(fmt::format("export {} --format liggghts,json,hdf5 --out {} {}",
                                            path.string(), out.string(), cases[k].extra));
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(cases[k].expect) != std::string::npos);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(!std::filesystem::exists(out));
  }
}

TEST_CASE(
    "export --diagnosis: what the diagnosis measured beyond the card is listed, the values stay "
    "the card's",
    "[unit][cli]") {
  // A diagnosis folder as `diagnose --out` writes it: μk below μs on pellet-pellet (LIGGGHTS
  // 3.8 cannot express it) and a cohesion on pellet-steel (it can, but this card has none).
  const auto dir = test::ScratchDir("export-diag");
  std::ofstream(dir / "card.json") << FurnaceCard().dump();
  std::filesystem::create_directories(dir / "diagnosis");
  std::ofstream(dir / "diagnosis" / "diagnosis.json")
      << R"({"format": "burdencal.diagnosis/1", "verdict": "discrepancy", "cause": "kinetic_friction"})";
  const json diag_card = {
      {"format", "burdencal.card/1"},
      {"pairs",
       {{"pellet-pellet", {{"static_friction", 0.65}, {"kinetic_friction", 0.55}}},
        {"pellet-steel", {{"cohesion_energy_density_jm3", 2e5}}}}},
      {"provenance",
       {{"pairs.pellet-pellet.static_friction", {{"source", "measured"}, {"u", 0.01}}},
        {"pairs.pellet-pellet.kinetic_friction",
         {{"source", "diagnosed"}, {"u", 0.005}, {"cause", "kinetic_friction"}, {"law", "mu_k"}}},
        {"pairs.pellet-steel.cohesion_energy_density_jm3",
         {{"source", "diagnosed"}, {"u", 3e4}, {"cause", "cohesion"}, {"law", "SJKR"}}}}}};
  std::ofstream(dir / "diagnosis" / "card.json") << diag_card.dump();
  const auto r = test::RunCli(fmt::format(
      "export {} --format liggghts,json,hdf5 --out {} --diagnosis {}", (dir / "card.json").string(),
      (dir / "x").string(), (dir / "diagnosis").string()));
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("diagnosed beyond the card: pairs.pellet-pellet.kinetic_friction = 0.55") !=
        std::string::npos);
  const std::string readme = test::Slurp(dir / "x" / "README.txt");
  CHECK(readme.find("diagnosis.json): discrepancy, cause kinetic_friction") != std::string::npos);
  CHECK(readme.find("pairs.pellet-pellet.kinetic_friction = 0.55 ± 0.005 (kinetic_friction: "
                    "mu_k); not in this export: LIGGGHTS 3.8 has one coefficientFriction") !=
        std::string::npos);
  CHECK(readme.find("pairs.pellet-steel.cohesion_energy_density_jm3 = 200000 ± 3e+04") !=
        std::string::npos);
  const json j = io::ReadJsonFile(dir / "x" / "card.json");
  REQUIRE(j["diagnosis"]["beyond_card"].size() == 2);
  CHECK(j["diagnosis"]["verdict"] == "discrepancy");
  // The exported values are the card's: the diagnosis's μs and cohesion are not merged in.
  CHECK(j["pairs"]["pellet-pellet"] == FurnaceCard()["pairs"]["pellet-pellet"]);
  CHECK(!j["pairs"]["pellet-steel"].contains("cohesion_energy_density_jm3"));
  CHECK(test::Slurp(dir / "x" / "materials.in").find("cohesion") == std::string::npos);
  const std::string h5 = (dir / "x" / "card.h5").string();
  const std::string cmd =
      "h5dump -a /diagnosis_json " + h5 + " > " + (dir / "h5dump.txt").string() + " 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  CHECK(test::Slurp(dir / "h5dump.txt").find("kinetic_friction") != std::string::npos);
  // Without --diagnosis the export says nothing of one.
  const auto plain = test::RunCli(fmt::format("export {} --format liggghts,json --out {}",
                                              (dir / "card.json").string(), (dir / "y").string()));
  REQUIRE(plain.exit_code == 0);
  CHECK(test::Slurp(dir / "y" / "README.txt").find("diagnosis") == std::string::npos);
  CHECK(io::ReadJsonFile(dir / "y" / "card.json")["diagnosis"].is_null());
}

TEST_CASE("export hdf5: the card's values, provenance and matrices read back by h5dump",
          "[unit][cli]") {
  const auto dir = test::ScratchDir("export-h5");
  std::ofstream(dir / "card.json") << FurnaceCard().dump();
  const auto r = test::RunCli(fmt::format("export {} --format hdf5,json --out {}",
                                          (dir / "card.json").string(), (dir / "x").string()));
  REQUIRE(r.exit_code == 0);
  const std::string h5 = (dir / "x" / "card.h5").string();
  CHECK(H5DumpNumbers("-a /pairs/pellet-steel/restitution " + h5) == std::vector<double>{0.62});
  CHECK(H5DumpNumbers("-a /pairs/pellet-steel/restitution_u " + h5) == std::vector<double>{0.013});
  CHECK(H5DumpNumbers("-a /materials/coke/atom_type " + h5) == std::vector<double>{1});
  // The restitution matrix, type-major: coke, pellet, sinter, steel.
  const auto m = H5DumpNumbers("-d /matrices/restitution " + h5);
  REQUIRE(m.size() == 16);
  CHECK(m[0] == 0.25);                  // coke-coke
  CHECK(m[1 * 4 + 3] == 0.62);          // pellet-steel
  CHECK(m[3 * 4 + 2] == 0.48);          // steel-sinter
  CHECK(m[1 * 4 + 2] == Approx(0.36));  // pellet-sinter, derived
  CHECK(m[1 * 4 + 2] == m[2 * 4 + 1]);  // symmetric
  const auto spheres = H5DumpNumbers("-d /clumps/coke " + h5);
  const json card = FurnaceCard();
  const auto mc = sim::MaterialCard::FromJson(card, "card");
  CHECK(spheres.size() == 4 * sim::TemplateFor(mc, mc.MaterialIndex("coke", "t")).spheres.size());
  // The json export carries the same values.
  const json j = io::ReadJsonFile(dir / "x" / "card.json");
  CHECK(j["pairs"]["pellet-sinter"]["restitution"].get<double>() == Approx(m[1 * 4 + 2]));
}

// The include and templates drive Debian's LIGGGHTS: drops onto the steel table and head-on
// collisions between particles, at the recommended step (0.15 of the Rayleigh time, where an
// uncorrected damped Hertz impact would rebound up to 7 % low: the include holds the
// step-corrected restitution), give each pair's restitution as the exported card says, the
// derived pellet–sinter pair included; the multisphere coke template's mass is
// our clump's volume times the density. A type numbering that were off by one, a transposed
// matrix or a missing pair would give another pair's e (they differ by ≥ 0.04).
TEST_CASE("export liggghts: the include runs in LIGGGHTS and acts as the card says",
          "[physics][liggghts]") {
  const auto dir = test::ScratchDir("export-liggghts");
  std::ofstream(dir / "card.json") << FurnaceCard().dump();
  const auto r = test::RunCli(fmt::format("export {} --format liggghts --out {}",
                                          (dir / "card.json").string(), (dir / "x").string()));
  REQUIRE(r.exit_code == 0);
  const json types = io::ReadJsonFile(dir / "x" / "types.json");
  CHECK(types["materials"]["steel"] == 4);
  CHECK(types["types"]["1"]["role"] == "coke");
  const double g = 9.80665, h = 0.3, rad = 0.007;
  std::ofstream(dir / "in.check")
      << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
         "communicate single vel yes\nunits si\n"
         "region reg block -0.5 0.5 -0.5 0.5 -0.01 2 units box\ncreate_box 4 reg\n"
         "neighbor 0.002 bin\nneigh_modify delay 0\nhard_particles yes\n"
         "include x/materials.in\ninclude x/templates.in\n"
         "timestep ${bc_dt}\nvariable n_steps equal floor(0.3/${bc_dt})\n"
         "fix gravi all gravity 9.80665 vector 0.0 0.0 -1.0\n"
         "fix table all wall/gran ${bc_wall_model} primitive type ${bc_type_steel} zplane 0.0\n"
      << fmt::format("create_atoms ${{bc_type_pellet}} single -0.3 0 {} units box\n", h + rad)
      << fmt::format("create_atoms ${{bc_type_sinter}} single -0.1 0 {} units box\n", h + rad)
      << "create_atoms ${bc_type_pellet} single 0.1 0 1.5 units box\n"
         "create_atoms ${bc_type_sinter} single 0.13 0 1.5 units box\n"
         "create_atoms ${bc_type_pellet} single 0.1 0.3 1.5 units box\n"
         "create_atoms ${bc_type_pellet} single 0.13 0.3 1.5 units box\n"
         "create_atoms ${bc_type_sinter} single 0.1 -0.3 1.5 units box\n"
         "create_atoms ${bc_type_sinter} single 0.13 -0.3 1.5 units box\n"
         "set atom * diameter 0.014\nset type ${bc_type_pellet} density 3990\n"
         "set type ${bc_type_sinter} density 3400\nvelocity all set 0 0 0\n"
         "set atom 3 vx 1.0\nset atom 5 vx 1.0\nset atom 7 vx 1.0\n"
         "fix integr all nve/sphere\nthermo 100000\nrun ${n_steps}\n"
         "print \"RESULT $(vz[1]) $(z[1]) $(vz[2]) $(z[2]) $(vx[3]) $(vx[4]) $(vx[5]) $(vx[6]) "
         "$(vx[7]) $(vx[8]) ${bc_dt}\"\n"
         "clear\n";
  REQUIRE(std::system(
              ("cd " + dir.string() + " && liggghts -in in.check > log.txt 2>&1").c_str()) == 0);
  const std::string log = test::Slurp(dir / "log.txt");
  const auto at = log.find("RESULT ");
  REQUIRE(at != std::string::npos);
  std::stringstream ss(log.substr(at + 7));
  std::vector<double> v(11);
  for (double& x : v) ss >> x;
  // Drops: v_out from the flight after the bounce, v_in from the fall height.
  const double v_in = std::sqrt(2 * g * h);
  auto drop_e = [&](double vz, double z) { return std::sqrt(vz * vz + 2 * g * (z - rad)) / v_in; };
  CHECK(std::abs(drop_e(v[0], v[1]) - 0.62) <= 0.01);  // pellet-steel
  CHECK(std::abs(drop_e(v[2], v[3]) - 0.48) <= 0.01);  // sinter-steel
  // Head-on at 1 m/s: the separation speed is e.
  CHECK(std::abs((v[5] - v[4]) - 0.36) <= 0.01);  // pellet-sinter (derived)
  CHECK(std::abs((v[7] - v[6]) - 0.42) <= 0.01);  // pellet-pellet
  CHECK(std::abs((v[9] - v[8]) - 0.30) <= 0.01);  // sinter-sinter
  // The recommended step LIGGGHTS read is the export's.
  const calib::ExportCard e = calib::PrepareExport(FurnaceCard(), "card.json", {});
  CHECK(v[10] == Approx(e.dt_s).epsilon(1e-5));

  // The multisphere template: LIGGGHTS's own Monte Carlo mass of 20 inserted cones.
  std::ofstream(dir / "in.ms")
      << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
         "communicate single vel yes\nunits si\n"
         "region reg block -0.2 0.2 -0.2 0.2 -0.01 0.4 units box\ncreate_box 4 reg\n"
         "neighbor 0.002 bin\nneigh_modify delay 0\nhard_particles yes\n"
         "include x/materials.in\ninclude x/templates.in\ntimestep ${bc_dt}\n"
         "fix gravi all gravity 9.80665 vector 0.0 0.0 -1.0\n"
         "fix table all wall/gran ${bc_wall_model} primitive type ${bc_type_steel} zplane 0.0\n"
         "fix ms all multisphere\n"
         "region fill block -0.1 0.1 -0.1 0.1 0.05 0.3 units box\n"
         "fix ins all insert/pack seed 49979687 distributiontemplate bc_pdd_coke vel constant 0 "
         "0 0 insert_every once overlapcheck yes all_in yes particles_in_region 20 region fill\n"
         "fix integr all nve/sphere\nthermo 1000\nrun 200\n";
  REQUIRE(std::system(("cd " + dir.string() + " && liggghts -in in.ms > ms.txt 2>&1").c_str()) ==
          0);
  const std::string ms = test::Slurp(dir / "ms.txt");
  std::smatch m;
  REQUIRE(std::regex_search(
      ms, m, std::regex(R"(inserted 20 particle templates \(mass ([0-9.eE+-]+)\))")));
  const auto mc = sim::MaterialCard::FromJson(FurnaceCard(), "card");
  const double volume = sim::TemplateFor(mc, mc.MaterialIndex("coke", "t")).union_props.volume;
  INFO("LIGGGHTS mass of 20 cones " << m[1] << " kg, ours " << 20 * 1050 * volume);
  CHECK(std::stod(m[1]) == Approx(20 * 1050 * volume).epsilon(0.01));
}

namespace {
// The one-sided 95 % Student t quantile for n − 1 degrees of freedom (n = 2 … 6).
double T95(size_t n) {
  static const double t[] = {0, 0, 6.314, 2.920, 2.353, 2.132, 2.015};
  return n < 7 ? t[n] : 1.645;
}
}  // namespace

// `burdencal validate` on 2 MPI ranks: a session of one heap photo (our DEM at μr 0.3, 1000
// spheres, a seed the validation does not use) and its own card. Every LIGGGHTS heap keeps all
// its spheres, and LIGGGHTS with the exported include agrees with our DEM on the same five
// fillings: the mean paired difference plus its one-sided 95 % bound is within 2°. (An export
// that wrote half the rolling friction moves the difference to −11.5°; LIGGGHTS's heaps of this
// size stand about 1° steeper than ours, the open cross-engine item of issue #10.)
TEST_CASE("validate: the exported card in LIGGGHTS on 2 ranks reproduces our DEM's heaps",
          "[calib][mpi][liggghts]") {
  const auto session = test::MakeHeapSession("validate-session", 0.3, 1, 1000, nullptr);
  json card = test::PelletSteelCard(0.42, 0.4, 0.2);
  card["pairs"]["pellet-pellet"]["rolling_friction"] = 0.3;
  const auto dir = test::ScratchDir("validate");
  std::ofstream(dir / "card.json") << card.dump();
  const auto r = test::RunCli(
      fmt::format("validate {} --session {} --np 2 --seeds 5 --threads 2 "
                  "--out {}",
                  (dir / "card.json").string(), session.string(), (dir / "out").string()));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const json v = io::ReadJsonFile(dir / "out" / "validate.json");
  REQUIRE(v["heaps"].size() == 1);
  const json& h = v["heaps"][0];
  CHECK(h["id"] == "heap/p-0");
  CHECK(h["np"] == 2);
  CHECK(h["seeds"] == 5);
  CHECK(h["n_lost_liggghts"] == 0);
  CHECK(h["angle_measured_deg"].get<double>() > 15);
  for (const char* k : {"angle_liggghts_deg", "angle_ours_deg", "profile_rms_mm", "wall_s"})
    CHECK(h[k].is_number());
  const double d = h["liggghts_minus_ours_deg"], se = h["liggghts_minus_ours_se_deg"];
  INFO("LIGGGHTS − ours: " << d << " ± " << se << " deg (5 paired fillings)");
  CHECK(std::abs(d) + T95(5) * se <= 2.0);
  CHECK(std::filesystem::exists(dir / "out" / "export" / "materials.in"));
  CHECK(r.err.find("validate run 5/5") != std::string::npos);
}

TEST_CASE("validate: a LIGGGHTS failure is its own error line and exit 4; bad sessions exit 2",
          "[calib][liggghts]") {
  const auto session = test::MakeHeapSession("validate-fail", 0.3, 1, 300, nullptr);
  const auto dir = test::ScratchDir("validate-fail-out");
  // A negative Poisson ratio is physical for us and refused by LIGGGHTS.
  json card = test::PelletSteelCard(0.42, 0.4, 0.2);
  card["materials"]["steel"]["poisson_ratio"] = -0.1;
  std::ofstream(dir / "card.json") << card.dump();
  auto r = test::RunCli(fmt::format("validate {} --session {} --seeds 1 --out {}",
                                    (dir / "card.json").string(), session.string(),
                                    (dir / "out").string()));
  CHECK(r.exit_code == 4);
  CHECK(r.err.find("LIGGGHTS failed on heap 'heap/p-0' seed 1: ERROR: 0 <= poissonsRatio <= "
                   "0.5 required") != std::string::npos);
  CHECK(!std::filesystem::exists(dir / "out" / "validate.json"));
  // A heap without its count cannot be rerun.
  json manifest = io::ReadJsonFile(session / "manifest.json");
  manifest["experiments"][0].erase("n_particles");
  std::ofstream(session / "manifest.json") << manifest.dump();
  std::ofstream(dir / "good.json") << test::PelletSteelCard(0.42, 0.4, 0.2).dump();
  r = test::RunCli(fmt::format("validate {} --session {} --seeds 1 --out {}",
                               (dir / "good.json").string(), session.string(),
                               (dir / "out2").string()));
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("manifest.json: experiment 'heap/p-0': field 'n_particles'") !=
        std::string::npos);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK(!std::filesystem::exists(dir / "out2"));
  // `run`'s validate stage skips such a heap instead (the fit did not simulate it either).
  calib::ValidateOptions vo;
  vo.skip_uncounted = true;
  vo.work_dir = (dir / "skip-runs").string();
  vo.export_dir = (dir / "skip-export").string();
  const calib::ValidateSummary s = calib::ValidateCard(
      calib::PrepareExport(test::PelletSteelCard(0.42, 0.4, 0.2), "card.json", {}),
      session.string(), vo);
  CHECK(s.heaps.empty());
  CHECK(s.skipped == std::vector<std::string>{"heap/p-0"});
}

namespace {
// Pellets (ore, 11 mm), coke (25 mm spheres) and steel walls: Table 6's materials, spheres.
json ThroatCard() {
  json c = FurnaceCard();
  c["materials"].erase("sinter");
  c["materials"]["pellet"]["shape"]["diameter_m"] = 0.011;
  c["materials"]["coke"]["shape"] = {{"kind", "sphere"}, {"diameter_m", 0.025}};
  c["pairs"].erase("sinter-sinter");
  c["pairs"].erase("steel-sinter");
  return c;
}

// Runs DIR/in.furnace on 2 ranks (serially when `np` is 1); returns the log.
std::string RunFurnaceDeck(const std::filesystem::path& dir, int np = 2) {
  const std::string cmd =
      "cd " + dir.string() + " && " +
      (np > 1 ? fmt::format("mpirun --allow-run-as-root --oversubscribe -np {} ", np) : "") +
      "liggghts -in in.furnace > log.txt 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  REQUIRE(std::filesystem::exists(dir / "final.dump"));
  return test::Slurp(dir / "log.liggghts");
}

// The particles each layer's comment in the deck asks for, in order.
std::vector<long> RequestedPerLayer(const std::filesystem::path& deck) {
  std::vector<long> n;
  std::stringstream in(test::Slurp(deck));
  std::smatch m;
  for (std::string line; std::getline(in, line);)
    if (std::regex_search(line, m, std::regex(R"(^# layer \d+: \w+ \(\w+\), (\d+) particles)")))
      n.push_back(std::stol(m[1]));
  return n;
}
}  // namespace

// The charging templates run to completion in LIGGGHTS on 2 ranks, scaled to 0.15 of a 2 m
// throat: a slot with uniform descent (the bottom lowered one layer per layer) and a 60° sector
// with the centre descending twice as fast (particles deleted at the bottom's centre). Every
// particle a layer asks for is charged (the slot loses none), the bed's layers read coke under
// ore, and `furnace analyze` weighs the final dump as the charged counts say.
TEST_CASE("export --template: slot and sector charging decks run on 2 ranks",
          "[physics][liggghts][mpi]") {
  const auto dir = test::ScratchDir("throat");
  std::ofstream(dir / "card.json") << ThroatCard().dump();
  const std::string card = (dir / "card.json").string();
  auto r =
      test::RunCli(fmt::format("export {} --template slot-throat --scale 0.15 --layers 2 "
                               "--out {}",
                               card, (dir / "slot").string()));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  std::string log = RunFurnaceDeck(dir / "slot");
  CHECK(log.find("2 by 1 by 1 MPI processor grid") != std::string::npos);  // y is thin
  const auto want = RequestedPerLayer(dir / "slot" / "in.furnace");
  REQUIRE(want.size() == 2);
  const calib::DumpSnapshot slot = calib::ReadLiggghtsDump((dir / "slot" / "final.dump").string());
  const json types = io::ReadJsonFile(dir / "slot" / "types.json");
  const int t_coke = types["materials"]["coke"], t_ore = types["materials"]["pellet"];
  const long n_coke = std::count(slot.type.begin(), slot.type.end(), t_coke);
  const long n_ore = std::count(slot.type.begin(), slot.type.end(), t_ore);
  INFO("coke " << n_coke << " of " << want[0] << ", ore " << n_ore << " of " << want[1]);
  CHECK(n_coke >= want[0] - 1);  // a ring's share is rounded down
  CHECK(n_ore >= want[1] - 3);
  double zmin = 1e9;
  for (double z : slot.z) zmin = std::min(zmin, z);
  CHECK(zmin < -0.06 + 0.0125 + 1e-3);  // the bottom went down two layers of 0.03 m
  r =
      test::RunCli(fmt::format("furnace analyze {} --types {} --geometry slot:0.1 --radial-boxes "
                               "5 --out {}",
                               (dir / "slot" / "final.dump").string(),
                               (dir / "slot" / "types.json").string(), (dir / "an").string()));
  REQUIRE(r.exit_code == 0);
  const json f = io::ReadJsonFile(dir / "an" / "furnace.json");
  const double v_ore = kPi / 6 * std::pow(0.011, 3), v_coke = kPi / 6 * std::pow(0.025, 3);
  CHECK(f["ore_to_coke_total"].get<double>() ==
        Approx(n_ore * 3990 * v_ore / (n_coke * 1050 * v_coke)));
  CHECK(f["layers"].front()["role"] == "coke");
  CHECK(f["layers"].back()["role"] != "coke");

  // The same deck runs serially (one layer here).
  r = test::RunCli(fmt::format("export {} --template slot-throat --scale 0.15 --layers 1 --out {}",
                               card, (dir / "serial").string()));
  REQUIRE(r.exit_code == 0);
  log = RunFurnaceDeck(dir / "serial", 1);
  CHECK(log.find("1 by 1 by 1 MPI processor grid") != std::string::npos);
  const calib::DumpSnapshot one = calib::ReadLiggghtsDump((dir / "serial" / "final.dump").string());
  CHECK(static_cast<long>(one.type.size()) >=
        RequestedPerLayer(dir / "serial" / "in.furnace")[0] - 1);

  r =
      test::RunCli(fmt::format("export {} --template sector-throat --scale 0.15 --layers 2 "
                               "--descent center-fast --out {}",
                               card, (dir / "sector").string()));
  REQUIRE(r.exit_code == 0);
  log = RunFurnaceDeck(dir / "sector");
  CHECK(log.find("2 by 1 by 1 MPI processor grid") != std::string::npos);
  long deleted = 0;
  const std::regex deleted_line(R"(Deleted (\d+) atoms)");
  for (auto it = std::sregex_iterator(log.begin(), log.end(), deleted_line);
       it != std::sregex_iterator(); ++it)
    deleted += std::stol((*it)[1]);
  CHECK(deleted > 0);  // the centre's extra descent
  const calib::DumpSnapshot sec = calib::ReadLiggghtsDump((dir / "sector" / "final.dump").string());
  for (size_t i = 0; i < sec.x.size(); ++i) {  // inside the 60° sector of radius 0.3 m
    CHECK(std::hypot(sec.x[i], sec.y[i]) <= 0.3 + 1e-3);
    CHECK(sec.y[i] >= -1e-3);
    CHECK(sec.y[i] <= std::tan(kPi / 3) * sec.x[i] + 0.02);
  }
}

TEST_CASE("export --template: bad matrices and cards are one-line errors", "[unit][cli]") {
  const auto dir = test::ScratchDir("throat-bad");
  std::ofstream(dir / "card.json") << ThroatCard().dump();
  json no_coke = FurnaceCard();
  no_coke["materials"]["coke"]["shape"] = {{"kind", "sphere"}, {"diameter_m", 0.025}};
  const struct {
    std::string args, expect;
  } bad[] = {
      {"--matrix \"C:34;X:30\"", "--matrix: 'X:30'"},
      {"--matrix \"C:34,95\"", "a chute angle is a number in [0, 80)"},
      {"--descent sideways", "--descent must be uniform"},
      {"--scale 2", "--scale in (0, 1]"},
      {"--ore steel", "materials.steel is a wall"},
  };
  for (const auto& c : bad) {
    INFO(c.args);
    const auto r =
        test::RunCli(fmt::format("export {} --template sector-throat {} --out {}",
                                 (dir / "card.json").string(), c.args, (dir / "out").string()));
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(c.expect) != std::string::npos);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(!std::filesystem::exists(dir / "out"));
  }
  // The cone coke of FurnaceCard: the templates take spheres.
  std::ofstream(dir / "cone.json") << FurnaceCard().dump();
  const auto r = test::RunCli(fmt::format("export {} --template slot-throat --out {}",
                                          (dir / "cone.json").string(), (dir / "out").string()));
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("materials.coke.shape.kind: the furnace templates take spheres") !=
        std::string::npos);
}

// A sinter with a size distribution: one LIGGGHTS template per class, mass fractions as the
// distribution's weights, the classes in types.json and card.h5; LIGGGHTS inserting 400
// sinter particles from the exported distribution produces each class in its number fraction
// (∝ mass fraction / d³) within 3 binomial standard deviations plus one particle.
TEST_CASE("export liggghts: a size distribution's templates insert its classes in LIGGGHTS",
          "[physics][liggghts]") {
  const auto dir = test::ScratchDir("export-psd");
  json card = FurnaceCard();
  card["materials"]["sinter"]["shape"] = {{"kind", "sphere"},
                                          {"size_distribution",
                                           {{{"diameter_m", 0.010}, {"mass_fraction", 0.25}},
                                            {{"diameter_m", 0.014}, {"mass_fraction", 0.40}},
                                            {{"diameter_m", 0.018}, {"mass_fraction", 0.35}}}}};
  std::ofstream(dir / "card.json") << card.dump();
  const auto r = test::RunCli(fmt::format("export {} --format liggghts,hdf5 --out {}",
                                          (dir / "card.json").string(), (dir / "x").string()));
  REQUIRE(r.exit_code == 0);
  const std::string templates = test::Slurp(dir / "x" / "templates.in");
  CHECK_THAT(templates, Catch::Contains("particledistribution/discrete") &&
                            Catch::Contains("3 bc_pts_sinter_1 0.25 bc_pts_sinter_2 0.4 "
                                            "bc_pts_sinter_3 0.35"));
  const json types = io::ReadJsonFile(dir / "x" / "types.json");
  const json& sinter = types["types"][std::to_string(types["materials"]["sinter"].get<int>())];
  REQUIRE(sinter["size_distribution"].size() == 3);
  CHECK(sinter["size_distribution"][2]["diameter_m"] == 0.018);
  const std::vector<double> h5 =
      H5DumpNumbers("-d /materials/sinter/size_distribution " + (dir / "x" / "card.h5").string());
  REQUIRE(h5.size() == 6);
  CHECK(h5[4] == Approx(0.018));
  CHECK(h5[5] == Approx(0.35));
  std::ofstream(dir / "in.psd")
      << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
         "communicate single vel yes\nunits si\n"
         "region reg block -0.2 0.2 -0.2 0.2 -0.01 0.4 units box\ncreate_box 4 reg\n"
         "neighbor 0.004 bin\nneigh_modify delay 0\nhard_particles yes\n"
         "include x/materials.in\ninclude x/templates.in\ntimestep ${bc_dt}\n"
         "region fill block -0.15 0.15 -0.15 0.15 0.02 0.35 units box\n"
         "fix ins all insert/pack seed 49979687 distributiontemplate bc_pdd_sinter vel constant 0 "
         "0 0 insert_every once overlapcheck yes all_in yes particles_in_region 400 region fill\n"
         "fix integr all nve/sphere\ndump d all custom 1 radii.txt id radius\nthermo 1\nrun 2\n";
  REQUIRE(std::system(("cd " + dir.string() + " && liggghts -in in.psd > psd.txt 2>&1").c_str()) ==
          0);
  // The last snapshot of the dump: the rows after its last "ITEM: ATOMS" header.
  std::ifstream dump(dir / "radii.txt");
  std::vector<double> radii;
  bool atoms = false;
  for (std::string line; std::getline(dump, line);) {
    if (line.rfind("ITEM:", 0) == 0) {
      atoms = line.rfind("ITEM: ATOMS", 0) == 0;
      if (atoms) radii.clear();
      continue;
    }
    std::istringstream ss(line);
    int id;
    double rad;
    if (atoms && ss >> id >> rad) radii.push_back(rad);
  }
  REQUIRE(radii.size() == 400);
  const auto mc = sim::MaterialCard::FromJson(card, "card");
  const sim::Material& m = mc.material(mc.MaterialIndex("sinter", "t"));
  const std::vector<double> nf = m.SizeClassNumberFractions();
  for (size_t c = 0; c < 3; ++c) {
    const double dc = m.size_classes[c].first;
    const double n = std::count_if(radii.begin(), radii.end(),
                                   [&](double x) { return std::abs(2 * x - dc) < 1e-6; });
    const double sd = std::sqrt(nf[c] * (1 - nf[c]) / 400);
    INFO("class " << dc << " m: number fraction " << n / 400 << ", expected " << nf[c]);
    CHECK(std::abs(n / 400 - nf[c]) <= 3 * sd + 1.0 / 400);
  }
}
