// Discrepancy diagnosis (issue #12): the virtual lab hides one effect in a whole session (drops
// at two heights, rolls on two slopes, tilts), and `diagnose` must name it from the media alone
// (truth.json and .truth/ are deleted first) — and find nothing in control sessions.
#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <tuple>

#include "burdencal/calib/calibration.h"
#include "burdencal/calib/diagnosis.h"
#include "burdencal/calib/heap_candidates.h"
#include "burdencal/calib/heap_session.h"
#include "burdencal/calib/problem.h"
#include "burdencal/calib/run_database.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/card.h"
#include "burdencal/sim/liggghts.h"
#include "helpers.h"

using namespace burdencal;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One render cache per test process: the sessions of one effect re-render only its clips.
std::string SessionCache() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() /
                       ("burdencal-test-" + std::to_string(::getpid())) / "session-cache";
    fs::create_directories(d);
    return d;
  }();
  return dir.string();
}

struct Hidden {
  json truth;
  calib::Diagnosis diagnosis;
};

// Builds the session, removes what was hidden, diagnoses what is left.
Hidden BuildAndDiagnose(const std::string& hidden, int seed, double strength = 1.0) {
  const fs::path dir = test::ScratchDir(fmt::format("session-{}-{}", hidden, seed));
  const json spec = {{"seed", seed}, {"hidden", hidden}, {"strength", strength}};
  Hidden h;
  h.truth = datasets::SynthSession(spec, dir.string(), "spec", SessionCache());
  fs::remove(dir / "truth.json");
  fs::remove_all(dir / ".truth");
  calib::DiagnoseOptions o;
  o.threads = 2;
  h.diagnosis = calib::Diagnose(dir.string(), o);
  return h;
}

const calib::Candidate& CandidateOf(const calib::Diagnosis& d, const std::string& name) {
  for (const auto& c : d.candidates)
    if (c.name == name) return c;
  FAIL("no candidate " << name);
  throw;
}

// The same in diagnosis.json (null when absent).
json CandidateEntry(const json& diagnosis, const std::string& name) {
  for (const auto& c : diagnosis["candidates"])
    if (c["name"] == name) return c;
  return nullptr;
}

// The cause's own parameter: value, u.
std::pair<double, double> Param(const calib::Candidate& c, const std::string& key) {
  return {c.params.at(key).at("value").get<double>(), c.params.at(key).at("u").get<double>()};
}

void CheckNamed(const std::string& cause, int seed) {
  const Hidden h = BuildAndDiagnose(cause, seed);
  const calib::Diagnosis& d = h.diagnosis;
  INFO(cause << " seed " << seed << ":\n" << d.BriefReport());
  REQUIRE(d.verdict == "discrepancy");
  REQUIRE(d.cause == cause);
  CHECK(d.confounded_with.empty());
  CHECK(d.extended_heldout_error < 0.5 * d.base_heldout_error);
  const calib::Candidate& c = CandidateOf(d, cause);
  CHECK(c.significant);
  CHECK(c.excludes_off);
  // Every other candidate stays insignificant: one effect, one name.
  for (const auto& other : d.candidates)
    if (other.name != cause) CHECK_FALSE(other.significant);
  // Step 4, our DEM rerun with the base and the extended card, read by the clips' operators:
  // the DEM has every clip cause's piece, and the extended run must explain the measured
  // observables the base run misses.
  const json& v = d.verification;
  REQUIRE(v.is_object());
  CHECK(v["cause"] == cause);
  REQUIRE(v.contains("chi2_extended"));
  const double n = v["n"].get<double>();
  CHECK(n >= (cause == "kinetic_friction" ? 2 : 4));  // the session films two tilts
  CHECK(v["chi2_base"].get<double>() > n + 3 * std::sqrt(2 * n));
  CHECK(v["chi2_extended"].get<double>() < 0.3 * v["chi2_base"].get<double>());
  // The extension's parameter against the generator's truth, |Δ| + 1.645 u <= T.
  const json& p = h.truth["parameters"];
  if (cause == "velocity_dependent_restitution") {
    const auto [v, u] = Param(c, "velocity_exponent");
    CHECK(std::abs(v - p["cor_velocity_exponent"].get<double>()) + 1.645 * u <= 0.003);
    CHECK(d.card["pairs"]["pellet-pellet"].contains("restitution_velocity_exponent"));
  } else if (cause == "air_drag") {
    const auto [v, u] = Param(c, "drag_per_m");
    CHECK(std::abs(v - p["drag_per_m"].get<double>()) + 1.645 * u <= 0.01);
    CHECK(d.card["materials"]["pellet"].contains("air_drag_per_m"));
  } else if (cause == "kinetic_friction") {
    const auto [v, u] = Param(c, "static_minus_kinetic");
    CHECK(std::abs(v - p["static_minus_kinetic_friction"].get<double>()) + 1.645 * u <= 0.015);
    CHECK(d.card["pairs"]["pellet-pellet"]["kinetic_friction"].get<double>() <
          d.card["pairs"]["pellet-pellet"]["static_friction"].get<double>());
  } else if (cause == "rolling_damping") {
    // The rate λ = c / (1 + I/mr²) the rolls show (measured 0.40 ± 0.025 against 0.43).
    const auto [v, u] = Param(c, "rolling_damping");
    CHECK(std::abs(v - p["rolling_damping_per_s"].get<double>() / 1.4) + 1.645 * u <= 0.1);
    CHECK(d.card["pairs"]["pellet-pellet"].contains("rolling_damping_per_s"));
  }
}

void CheckControl(int seed) {
  const Hidden h = BuildAndDiagnose("none", seed);
  const calib::Diagnosis& d = h.diagnosis;
  INFO("control seed " << seed << ":\n" << d.BriefReport());
  CHECK(d.verdict == "adequate");
  CHECK(d.cause.empty());
  for (const auto& c : d.candidates) CHECK_FALSE(c.significant);
  // The measured card is the base physics the generator used.
  CHECK(d.card["pairs"]["pellet-pellet"]["restitution"].get<double>() == Approx(0.6).margin(0.002));
  CHECK(d.card["pairs"]["pellet-pellet"]["rolling_friction"].get<double>() ==
        Approx(0.1).margin(0.005));
  CHECK(d.card["pairs"]["pellet-pellet"]["static_friction"].get<double>() ==
        Approx(0.5).margin(0.01));
}

}  // namespace

TEST_CASE("diagnose: each hidden effect named (seed 1); controls adequate (seeds 1, 2)",
          "[physics]") {
  for (const auto& cause : datasets::SessionEffects()) CheckNamed(cause, 1);
  CheckControl(1);
  CheckControl(2);
}

TEST_CASE("diagnose: every effect on seeds 2 and 3, controls on seeds 3 and 4", "[physics][slow]") {
  for (const int seed : {2, 3})
    for (const auto& cause : datasets::SessionEffects()) CheckNamed(cause, seed);
  CheckControl(3);
  CheckControl(4);
}

TEST_CASE("diagnose: drag at a dense pellet's strength is below the noise, never a wrong name",
          "[physics]") {
  // k = 0.005 /m (a 14 mm pellet in air is ~0.009 /m) on drops of 0.15 and 0.35 m.
  const Hidden h = BuildAndDiagnose("air_drag", 1, 0.1);
  const calib::Diagnosis& d = h.diagnosis;
  INFO(d.BriefReport());
  CHECK((d.verdict == "adequate" || d.verdict == "not_identifiable" || d.cause == "air_drag"));
  CHECK((d.cause.empty() || d.cause == "air_drag"));
}

TEST_CASE("diagnose CLI: verdict files, thin and bad sessions", "[cli]") {
  const fs::path dir = test::ScratchDir("diagnose-cli");
  // A thin session: one drop (one bounce speed), no heap.
  const fs::path thin = dir / "thin";
  fs::create_directories(thin);
  const json drop = datasets::SynthDrop(
      {{"height_m", 0.3}, {"frames", 300}, {"camera", {{"supersample", 2}, {"time_samples", 2}}}},
      (thin / "d").string());
  const json one = {{"id", "drop/a"},  {"type", "drop"},   {"media", "d/drop.avi"},
                    {"fps", 800},      {"mm_per_px", 0.5}, {"pair", "pellet-pellet"},
                    {"height_m", 0.3}, {"diameter_mm", 14}};
  io::WriteJsonAtomic(thin / "manifest.json",
                      {{"format", "burdencal.session/1"}, {"experiments", {one}}});
  auto r = test::RunCli(fmt::format("diagnose {} --out {}", thin.string(), (dir / "o1").string()));
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("manifest.json") != std::string::npos);
  CHECK(r.err.find("too thin to diagnose") != std::string::npos);
  CHECK(r.err.find(">= 2 heights") != std::string::npos);
  // One error line (after the progress lines of the clip it measured).
  CHECK(r.err.find("burdencal: ") == r.err.rfind("burdencal: "));
  CHECK(r.err.substr(r.err.find("burdencal: ")).find('\n') ==
        r.err.size() - r.err.find("burdencal: ") - 1);
  CHECK_FALSE(fs::exists(dir / "o1" / "diagnosis.json"));

  // Bad heap-candidate options: one line naming the option and the value, before any clip is
  // measured or DEM heap run; exit 1 for a value the option does not take (command-line
  // syntax), 2 for a bad combination (bad input). `run` takes the same three options for its
  // diagnosis stage and refuses them the same way, before it measures anything.
  for (const auto& [args, what, code] : std::vector<std::tuple<std::string, std::string, int>>{
           {"--heap-candidates bogus",
            "--heap-candidates: bogus not in {cohesion,shape,size_distribution,wall_friction,none}",
            1},
           {"--shape-kinds sphere", "--shape-kinds: sphere not in {cone,cylinder}", 1},
           {"--heap-candidates none,shape", "'none' cannot be combined with a candidate", 2},
           {"--heap-candidates cohesion --budget 0", "--budget must be >= 1", 2},
           {"--size-width-max 0.6",
            "--size-width-max: 0.6 is not in (0, 0.5]: the smallest of the three classes", 2},
           {"--size-width-max 0", "--size-width-max: 0 is not in (0, 0.5]", 2}}) {
    r = test::RunCli(
        fmt::format("diagnose {} --out {} {}", thin.string(), (dir / "o1b").string(), args));
    INFO(args << ": " << r.err);
    CHECK(r.exit_code == code);
    CHECK(r.err.find(what) != std::string::npos);
    CHECK(r.err.rfind("burdencal: ", 0) == 0);
    CHECK(r.err.find('\n') == r.err.size() - 1);
    CHECK_FALSE(fs::exists(dir / "o1b" / "diagnosis.json"));
    if (args.find("--budget") != std::string::npos) continue;  // the fit's option, not these
    r = test::RunCli(
        fmt::format("run {} --out {} {}", thin.string(), (dir / "o1r").string(), args));
    INFO("run " << args << ": " << r.err);
    CHECK(r.exit_code == code);
    CHECK(r.err.find(what) != std::string::npos);
    CHECK(r.err.rfind("burdencal: ", 0) == 0);
    CHECK(r.err.find('\n') == r.err.size() - 1);
    CHECK_FALSE(fs::exists(dir / "o1r" / "results.json"));
  }

  // A bad manifest names the field.
  json bad = one;
  bad.erase("height_m");
  io::WriteJsonAtomic(thin / "manifest.json",
                      {{"format", "burdencal.session/1"}, {"experiments", {bad}}});
  r = test::RunCli(fmt::format("diagnose {} --out {}", thin.string(), (dir / "o2").string()));
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("'height_m'") != std::string::npos);

  // Two repeats of one height: the drag can be held out repeat by repeat; exit 0 and files.
  json two = one;
  two["id"] = "drop/b";
  io::WriteJsonAtomic(thin / "manifest.json",
                      {{"format", "burdencal.session/1"}, {"experiments", {one, two}}});
  r = test::RunCli(
      fmt::format("diagnose {} --out {} --quiet", thin.string(), (dir / "o3").string()));
  REQUIRE(r.exit_code == 0);
  const json dj = io::ReadJsonFile(dir / "o3" / "diagnosis.json");
  for (const char* key : {"verdict", "cause", "confounded_with", "candidates", "base_heldout_error",
                          "extended_heldout_error", "evidence", "separating_experiment"})
    CHECK(dj.contains(key));
  CHECK(dj["verdict"] == "adequate");
  CHECK(dj["candidates"].size() == 8);
  // No extension chosen: the report has no held-out errors to compare (they would read 0 → 0).
  CHECK(r.out.rfind("diagnosis: adequate\n", 0) == 0);
  CHECK(r.out.find("held-out χ²") == std::string::npos);
  const json card = io::ReadJsonFile(dir / "o3" / "card.json");
  CHECK(card["format"] == "burdencal.card/1");
  CHECK(card["pairs"]["pellet-pellet"]["restitution"].get<double>() ==
        Approx(drop["cor_first"].get<double>()).margin(0.002));

  // With materials and a heap whose photo is missing, the heap fit cannot run: the clips are
  // still diagnosed, and the evidence says why the heaps were not tested.
  json m = test::PelletSteelCard(0.42, 0.4, 0.2);
  const json heap = {{"id", "heap/a"},    {"type", "heap"},       {"media", "no-such/heap.png"},
                     {"mm_per_px", 1.0},  {"material", "pellet"}, {"surface", "steel"},
                     {"n_particles", 300}};
  io::WriteJsonAtomic(thin / "manifest.json",
                      {{"format", "burdencal.session/1"},
                       {"materials", m["materials"]},
                       {"known", {{"pellet-steel", m["pairs"]["steel-pellet"]}}},
                       {"experiments", {one, two, heap}}});
  r = test::RunCli(
      fmt::format("diagnose {} --out {} --quiet", thin.string(), (dir / "o4").string()));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.err.empty());  // --quiet: no progress, of the clips or of the fit
  const json dh = io::ReadJsonFile(dir / "o4" / "diagnosis.json");
  CHECK(dh["verdict"] == "adequate");
  REQUIRE(dh["evidence"].contains("heaps_skipped"));
  CHECK(dh["evidence"]["heaps_skipped"][0].get<std::string>().find("heap fit failed") !=
        std::string::npos);
}

namespace {
// A fit.json section for one heap condition: the DEM's seeds and views, the photos' readings.
json DemHeap(double mean, double se, double view_sd, double view_u, int seeds) {
  return {{"n_seeds", seeds},
          {"angle_deg_mean", mean},
          {"angle_deg_se", se},
          {"angle_deg_sd", se * std::sqrt(seeds)},
          {"view_angle_sd_deg", view_sd},
          {"view_angle_u_deg", view_u}};
}
json Photos(const std::string& material, const std::vector<std::string>& ids,
            const std::vector<double>& a, const std::vector<double>& u) {
  return {{"experiment", {{"id", ids[0]}, {"material", material}}},
          {"photos", ids},
          {"photos_angle_deg", a},
          {"photos_angle_u_deg", u}};
}
}  // namespace

TEST_CASE("diagnose: heap photos against the DEM at the card, chi2 per group", "[unit]") {
  // Fitted sinter (one free parameter, three photos) and a validating pellet heap.
  json fit = {{"params", {{"sinter-sinter.rolling_friction", {{"value", 0.4}}}}},
              {"targets",
               {{"heap/s-1", Photos("sinter", {"heap/s-1", "heap/s-2", "heap/s-3"},
                                    {31.0, 32.0, 29.0}, {1.0, 2.0, 1.0})}}},
              {"verified", {{"heap/s-1", DemHeap(30.5, 0.3, 1.2, 1.5, 3)}}},
              {"validation", json::object()}};
  json pellet = DemHeap(24.0, 0.4, 1.0, 0.5, 3);
  pellet.update(Photos("pellet", {"heap/p-1"}, {33.0}, {1.2}));
  fit["validation"]["heap/p-1"] = pellet;
  std::vector<std::string> skipped;
  const auto groups = calib::CheckHeaps(fit, 1e-3, "fit.json", &skipped);
  REQUIRE(groups.size() == 2);
  CHECK(skipped.empty());
  const auto& s = groups[0].group == "fitted" ? groups[0] : groups[1];
  const auto& p = groups[0].group == "fitted" ? groups[1] : groups[0];
  REQUIRE(s.photos.size() == 3);
  CHECK(s.dof == 2);  // three photos, one free parameter
  // sigma^2 = heap_sd^2 + max(0, u^2 - view_u^2) + se^2. The single heap's spread pools the
  // DEM's views (1.44 on 3 - 1 dof: no n_views, so the seeds') with the photos about their mean
  // 30.667 (ss 4.667 on 2 dof = 2.333, less their mean extra u^2 (0 + 1.75 + 0) / 3 = 0.583):
  // heap_sd^2 = (2 * 1.44 + 2 * 1.75) / 4 = 1.595. The DEM's se 0.3 is below its floor
  // sqrt(1.595 / 3 fillings), so se^2 = 1.595 / 3; sigma^2 = 1.595 + {0, 1.75, 0} + 1.595 / 3.
  const double se2 = 1.595 / 3;
  const double z1 = 0.5 / std::sqrt(1.595 + se2), z2 = 1.5 / std::sqrt(3.345 + se2),
               z3 = -1.5 / std::sqrt(1.595 + se2);
  CHECK(s.photos[0].dem_se_deg == Approx(std::sqrt(se2)).epsilon(1e-12));
  CHECK(s.photos[0].heap_sd_deg == Approx(std::sqrt(1.595)).epsilon(1e-12));
  CHECK(s.photos[0].photos_sd_deg == Approx(std::sqrt(7.0 / 3)).epsilon(1e-12));
  CHECK(s.photos[0].view_sd_deg == 1.2);
  CHECK(s.photos[0].z == Approx(z1).epsilon(1e-12));
  CHECK(s.photos[1].z == Approx(z2).epsilon(1e-12));
  CHECK(s.photos[2].z == Approx(z3).epsilon(1e-12));
  CHECK(s.chi2 == Approx(z1 * z1 + z2 * z2 + z3 * z3).epsilon(1e-12));
  CHECK_FALSE(s.fails);
  {
    // Twelve DEM views of three fillings weigh as the three fillings (2 dof), not as twelve
    // views (11): the views of a filling share its heap. Heap sd^2 stays (2 * 1.44 + 2 * 1.75) /
    // 4; weighed by views it would read (11 * 1.44 + 2 * 1.75) / 13 = 1.487.
    json more = fit;
    more["verified"]["heap/s-1"]["n_views"] = 12;
    const auto g = calib::CheckHeaps(more, 1e-3, "fit.json");
    const auto& f = g[0].group == "fitted" ? g[0] : g[1];
    CHECK(f.photos[0].heap_sd_deg == Approx(std::sqrt(1.595)).epsilon(1e-12));
    // Eight fillings (7 dof) weigh more than the photos' 2: (7 * 1.44 + 2 * 1.75) / 9.
    more["verified"]["heap/s-1"]["n_seeds"] = 8;
    more["verified"]["heap/s-1"]["n_views"] = 32;
    const auto g8 = calib::CheckHeaps(more, 1e-3, "fit.json");
    const auto& f8 = g8[0].group == "fitted" ? g8[0] : g8[1];
    CHECK(f8.photos[0].heap_sd_deg == Approx(std::sqrt((7 * 1.44 + 2 * 1.75) / 9)).epsilon(1e-12));
    // Photos that spread less than their own u: their part is floored at 0, not negative.
    more["targets"]["heap/s-1"]["photos_angle_deg"] = {30.5, 30.6, 30.4};
    const auto g3 = calib::CheckHeaps(more, 1e-3, "fit.json");
    const auto& f3 = g3[0].group == "fitted" ? g3[0] : g3[1];
    CHECK(f3.photos[0].heap_sd_deg == Approx(std::sqrt(7 * 1.44 / 9)).epsilon(1e-12));
  }
  // The pellet heap: 9 deg above its DEM with sigma^2 = 1 + (1.44 - 0.25) + 1 / 3 (its se 0.4
  // floored at sqrt(1 / 3 fillings); one photo has no spread of its own).
  const double pellet_var = 1 + 1.19 + 1.0 / 3;
  REQUIRE(p.photos.size() == 1);
  CHECK(p.group == "validation:pellet");
  CHECK(p.dof == 1);
  CHECK(p.photos[0].z == Approx(9.0 / std::sqrt(pellet_var)).epsilon(1e-12));
  CHECK(p.p < 1e-6);
  CHECK(p.fails);
  // 1.5 sigma is no discrepancy; a DEM of one seed has no spread and is left out, named.
  fit["validation"]["heap/p-1"]["photos_angle_deg"] = {24.0 + 1.5 * std::sqrt(pellet_var)};
  fit["verified"]["heap/s-1"]["n_seeds"] = 1;
  skipped.clear();
  const auto g2 = calib::CheckHeaps(fit, 1e-3, "fit.json", &skipped);
  REQUIRE(g2.size() == 1);
  CHECK(g2[0].chi2 == Approx(2.25).epsilon(1e-12));
  CHECK(g2[0].p == Approx(0.1336).margin(2e-3));  // chi2(1) upper tail at 2.25
  CHECK_FALSE(g2[0].fails);
  REQUIRE(skipped.size() == 1);
  CHECK(skipped[0].find("heap/s-1") != std::string::npos);
  // Readings that do not match the photo list name the file and the field.
  fit["validation"]["heap/p-1"]["photos_angle_u_deg"] = json::array();
  CHECK_THROWS_WITH(calib::CheckHeaps(fit, 1e-3, "fit.json"),
                    Catch::Contains("fit.json") && Catch::Contains("photos_angle_u_deg"));
}

TEST_CASE(
    "diagnose: the heap variance is pooled over a material's conditions, the DEM's se "
    "floored by it",
    "[unit]") {
  // Two validating pellet conditions: one whose three fillings and three photos agree closely
  // (views 0.3, photos 10.0, 10.1, 9.9 with u at the views'), one that spreads (views 1.5,
  // photos 14, 16, 15). Per condition the first would read sigma^2 = (2 * 0.09 + 2 * 0.01) / 4
  // = 0.05; pooled, both read (2 * 0.09 + 2 * 0.01 + 2 * 2.25 + 2 * 1) / 8 = 0.835.
  json fit = {{"params", json::object()},
              {"targets", json::object()},
              {"verified", json::object()},
              {"validation", json::object()}};
  json small = DemHeap(9.0, 0.01, 0.3, 0.5, 3);
  small.update(
      Photos("pellet", {"heap/p-0", "heap/p-1", "heap/p-2"}, {10.0, 10.1, 9.9}, {0.5, 0.5, 0.5}));
  json large = DemHeap(15.0, 2.0, 1.5, 0.5, 3);
  large.update(
      Photos("pellet", {"heap/p-3", "heap/p-4", "heap/p-5"}, {14.0, 16.0, 15.0}, {0.5, 0.5, 0.5}));
  fit["validation"]["heap/p-0"] = small;
  fit["validation"]["heap/p-3"] = large;
  // A sinter heap in the same file is another material: pooled apart (its views alone, 2 dof).
  json sinter = DemHeap(30.0, 0.1, 2.0, 0.5, 3);
  sinter.update(Photos("sinter", {"heap/s-0"}, {31.0}, {0.5}));
  fit["validation"]["heap/s-0"] = sinter;
  const auto groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups.size() == 2);
  const auto& p = groups[0].group == "validation:pellet" ? groups[0] : groups[1];
  const auto& s = groups[0].group == "validation:pellet" ? groups[1] : groups[0];
  REQUIRE(p.photos.size() == 6);
  const double pooled = (2 * 0.09 + 2 * 0.01 + 2 * 2.25 + 2 * 1.0) / 8;
  for (const auto& c : p.photos) CHECK(c.heap_sd_deg == Approx(std::sqrt(pooled)).epsilon(1e-12));
  // The first condition's se 0.01 is floored at sqrt(pooled / 3); the second's 2.0 stands.
  CHECK(p.photos[0].dem_se_deg == Approx(std::sqrt(pooled / 3)).epsilon(1e-12));
  CHECK(p.photos[3].dem_se_deg == 2.0);
  // The first photo, 1 deg above its DEM: z = 1 / sqrt(pooled + pooled / 3) = 0.948, where per
  // condition with the claimed se it would read 1 / sqrt(0.05 + 1e-4) = 4.47.
  CHECK(p.photos[0].z == Approx(1.0 / std::sqrt(pooled * 4 / 3)).epsilon(1e-12));
  CHECK(p.photos[3].z == Approx(-1.0 / std::sqrt(pooled + 4.0)).epsilon(1e-12));
  REQUIRE(s.photos.size() == 1);
  CHECK(s.photos[0].heap_sd_deg == Approx(2.0).epsilon(1e-12));
  CHECK(s.photos[0].z == Approx(1.0 / std::sqrt(4.0 + 4.0 / 3)).epsilon(1e-12));
}

TEST_CASE(
    "diagnose: a beaker's DEM spread is pooled over the material's conditions and the fit's "
    "repeated fillings",
    "[unit]") {
  // Two fitted cone conditions whose three verification fillings spread by 0.002 and 0.004,
  // and the fit's seed repeats of the porosity target: sd 0.006 on 5 dof. Pooled, one filling
  // reads (2 * 0.002^2 + 2 * 0.004^2 + 5 * 0.006^2) / 9 = 2.4444e-5 (sd 0.00494), where the
  // first condition alone would claim 0.002.
  auto heap = [](double sd, double dem) {
    json d = DemHeap(20.0, 0.3, 1.0, 0.5, 3);
    d.update({{"porosity_mean", dem},
              {"porosity_sd", sd},
              {"porosity_se", sd / std::sqrt(3.0)},
              {"porosities", {dem - sd, dem, dem + sd}}});
    return d;
  };
  json t1 = Photos("cone", {"heap/c-1"}, {20.0}, {1.0});
  t1["porosity"] = {{"value", 0.42}, {"u", 0.005}, {"box", 0}, {"n_heaps", 2}};
  json t2 = Photos("cone", {"heap/c-2"}, {20.0}, {1.0});
  t2["porosity"] = {{"value", 0.44}, {"u", 0.005}, {"box", 0}, {"n_heaps", 2}};
  json fit = {{"params", {{"cone.shape.aspect", {{"value", 0.8}}}}},
              {"targets", {{"heap/c-1", t1}, {"heap/c-2", t2}}},
              {"verified", {{"heap/c-1", heap(0.002, 0.43)}, {"heap/c-2", heap(0.004, 0.43)}}},
              {"validation", json::object()},
              {"seed_noise_porosity", 0.006},
              {"seed_noise_porosity_dof", 5}};
  auto groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups.size() == 1);
  REQUIRE(groups[0].porosities.size() == 2);
  const double pooled = (2 * 4e-6 + 2 * 16e-6 + 5 * 36e-6) / 9;
  for (const auto& c : groups[0].porosities) {
    CHECK(c.filling_sd == Approx(std::sqrt(pooled)).epsilon(1e-12));
    // Both claimed se (0.00115, 0.00231) are below sqrt(pooled / 3) = 0.00285: floored.
    CHECK(c.dem_se == Approx(std::sqrt(pooled / 3)).epsilon(1e-12));
  }
  // The raw spread is kept beside the pooled one.
  CHECK(groups[0].porosities[0].dem_sd == 0.002);
  // 0.01 below the DEM: z = -0.01 / sqrt((0.005^2 + pooled) / 2 + pooled / 3) = -1.97, where the
  // first condition's own spread would give -0.01 / sqrt((25e-6 + 4e-6) / 2 + 4e-6 / 3) = -2.50.
  const double sigma = std::sqrt((25e-6 + pooled) / 2 + pooled / 3);
  CHECK(groups[0].porosities[0].z == Approx(-0.01 / sigma).epsilon(1e-12));
  CHECK(groups[0].porosities[1].z == Approx(0.01 / sigma).epsilon(1e-12));
  // The fit's repeats are of the fitted heaps: a validating heap of the same material pools
  // only its own group's fillings.
  json val = heap(0.003, 0.43);
  val.update(Photos("cone", {"heap/v-1"}, {20.0}, {1.0}));
  val["porosity_measured"] = {{"value", 0.43}, {"u", 0.005}, {"box", 0}};
  fit["validation"]["heap/v-1"] = val;
  groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups.size() == 2);
  const auto& v = groups[0].group == "fitted" ? groups[1] : groups[0];
  REQUIRE(v.porosities.size() == 1);
  CHECK(v.porosities[0].filling_sd == Approx(0.003).epsilon(1e-12));
  // Repeats of fitted heaps of two materials are not one material's: they are left out.
  fit["validation"].erase("heap/v-1");
  fit["targets"]["heap/c-2"]["experiment"]["material"] = "sinter";
  groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups.size() == 1);
  for (const auto& c : groups[0].porosities) CHECK(c.filling_sd == Approx(c.dem_sd).epsilon(1e-12));
}

TEST_CASE("diagnose: a heap's beaker porosity joins its group's chi2", "[unit]") {
  // A fitted cone heap whose angle the DEM meets (z = 0.5) but whose beakers read 0.40 against
  // a DEM porosity of 0.43: sigma^2 = (u^2 + sd^2) / n_heaps + se^2 with u 0.005, sd 0.006 over
  // 3 seeds and 2 heaps, so z = -0.03 / 0.00652 = -4.6.
  json target = Photos("cone", {"heap/c-1", "heap/c-2"}, {20.5, 20.5}, {1.0, 1.0});
  target["porosity"] = {{"value", 0.40}, {"u", 0.005}, {"box", 0}, {"n_heaps", 2}};
  json dem = DemHeap(20.0, 0.3, 1.0, 0.5, 3);
  dem.update({{"porosity_mean", 0.43},
              {"porosity_sd", 0.006},
              {"porosity_se", 0.006 / std::sqrt(3.0)},
              {"porosities", {0.424, 0.43, 0.436}}});
  json fit = {{"params", {{"cone.shape.aspect", {{"value", 0.8}}}}},
              {"targets", {{"heap/c-1", target}}},
              {"verified", {{"heap/c-1", dem}}},
              {"validation", json::object()}};
  auto groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups.size() == 1);
  REQUIRE(groups[0].photos.size() == 2);
  REQUIRE(groups[0].porosities.size() == 1);
  const auto& c = groups[0].porosities[0];
  const double sigma = std::sqrt((0.005 * 0.005 + 0.006 * 0.006) / 2 + 0.006 * 0.006 / 3);
  CHECK(c.sigma == Approx(sigma).epsilon(1e-12));
  CHECK(c.z == Approx(-0.03 / sigma).epsilon(1e-12));
  CHECK(c.box == "0");
  CHECK(groups[0].dof == 2);  // two photos and one porosity, one free parameter
  CHECK(groups[0].fails);     // the angles alone (chi2 0.27 on 1 dof) pass
  // The same beakers within the DEM's noise (z = 1): no discrepancy.
  fit["targets"]["heap/c-1"]["porosity"]["value"] = 0.43 + sigma;
  groups = calib::CheckHeaps(fit, 1e-3, "fit.json");
  REQUIRE(groups[0].porosities.size() == 1);
  CHECK(groups[0].porosities[0].z == Approx(1.0).epsilon(1e-9));
  CHECK_FALSE(groups[0].fails);
  // A validating heap's beakers are read from porosity_measured; a DEM without porosities is
  // named in `skipped`, its angles still tested.
  json val = DemHeap(20.0, 0.3, 1.0, 0.5, 3);
  val.update(Photos("cone", {"heap/v-1"}, {20.0}, {1.0}));
  val["porosity_measured"] = {{"value", 0.40}, {"u", 0.005}, {"box", "mean"}};
  fit["validation"]["heap/v-1"] = val;
  std::vector<std::string> skipped;
  groups = calib::CheckHeaps(fit, 1e-3, "fit.json", &skipped);
  REQUIRE(groups.size() == 2);
  REQUIRE(skipped.size() == 1);
  CHECK(skipped[0] == "heap/v-1: fewer than 2 DEM porosities");
  // A porosity without its u names the field.
  fit["targets"]["heap/c-1"]["porosity"].erase("u");
  CHECK_THROWS_WITH(calib::CheckHeaps(fit, 1e-3, "fit.json"),
                    Catch::Contains("fit.json") && Catch::Contains("targets.heap/c-1.porosity") &&
                        Catch::Contains("'u'"));
}

namespace {
// A packing candidate's fold as FitHeapCandidates writes it: one held-out repeat `id`, its
// photo's angle and its beakers (box 0) at the given z (σ 1° and 0.01, the DEM means exact).
json PackingFold(const std::string& id, double z_angle, double z_beakers) {
  return json{
      {"held_out", {id}},
      {"photos",
       {{{"photo", id}, {"condition", id}, {"z", z_angle}, {"sigma_deg", 1}, {"dem_se_deg", 0}}}},
      {"porosities",
       {{{"condition", id}, {"box", "0"}, {"z", z_beakers}, {"sigma", 0.01}, {"dem_se", 0}}}}};
}
// Its fit on every fold: both photos and the beakers of p-0, and the fit's status.
json PackingAll(double za, double zb, double zp, const std::string& status) {
  return json{{"status", status},
              {"photos", {{{"photo", "p-0"}, {"z", za}}, {{"photo", "p-1"}, {"z", zb}}}},
              {"porosities", {{{"condition", "p-0"}, {"z", zp}}}}};
}
}  // namespace

TEST_CASE("diagnose: the shape candidate is judged fold by fold on angles and beakers", "[unit]") {
  // A shape entry as FitHeapCandidates writes it: two repeats, each held out in turn. The
  // spheres fitted on one repeat meet the other's angle (z 0.5) but miss its beakers (z 12,
  // 13); the cone fitted on one meets both (z 0.7 and 0.8, -0.4 and -0.5). Held-out chi2 per
  // fold: 144.25 and 169.25 against 1.13 and 0.41, a gain of 99 % and 12 standard errors of
  // its per-fold spread; BIC on both repeats 1.2 + ln 3 - 289: significant, as the DEM
  // verified the cone fitted on both (ambiguous: its mu_r undecided) and not the spheres.
  auto fold = [](const std::string& id, double z_angle, double z_beakers) {
    return PackingFold(id, z_angle, z_beakers);
  };
  const auto all = PackingAll;
  json e = {{"name", "shape"},
            {"material", "pellet"},
            {"kind", "cone"},
            {"pair", "pellet-pellet"},
            {"informed", true},
            {"lo", 0.45},
            {"hi", 1.0},
            {"base_folds", {fold("p-0", 0.5, 12), fold("p-1", 0.5, 13)}},
            {"folds", {fold("p-0", 0.7, 0.8), fold("p-1", -0.4, -0.5)}},
            {"base_all", all(0.3, -0.3, 17, "mismatch")},
            {"all", all(0.6, -0.6, 0.7, "ambiguous")}};
  e["all"].update({{"value", 0.58}, {"u", 0.04}, {"params", json::object()}});
  calib::DiagnoseOptions o;
  calib::Candidate c = calib::JudgeHeapCandidate(e, o);
  CHECK(c.informed);
  CHECK(c.n_data == 4);
  CHECK(c.base_heldout_error == Approx(144.25 + 169.25).epsilon(1e-12));
  CHECK(c.heldout_error == Approx(0.49 + 0.64 + 0.16 + 0.25).epsilon(1e-12));
  // The terms behind them, one per fold, written to diagnosis.json so the gain's spread can be
  // judged again from the file.
  REQUIRE(c.heldout_terms.size() == 2);
  CHECK(c.base_heldout_terms[1] == Approx(169.25).epsilon(1e-12));
  CHECK(c.heldout_terms[0] == Approx(0.49 + 0.64).epsilon(1e-12));
  const json cj = c.ToJson();
  CHECK(cj["base_heldout_terms"].size() == 2);
  CHECK(cj["heldout_terms"][1].get<double>() == Approx(0.16 + 0.25).epsilon(1e-12));
  CHECK(c.base_fails);
  CHECK(c.excludes_off);
  CHECK(c.criterion == Approx(0.36 * 2 + 0.49 + std::log(3.0) - (0.18 + 289)).epsilon(1e-12));
  CHECK(c.significant);
  CHECK(c.params["aspect"]["off"] == "sphere");
  // The cone no better than the spheres on the held-out beakers: nothing gained.
  json worse = e;
  worse["folds"] = {fold("p-0", 0.7, 12), fold("p-1", -0.4, 13)};
  c = calib::JudgeHeapCandidate(worse, o);
  CHECK(c.informed);
  CHECK_FALSE(c.significant);
  // The sphere is excluded only when the DEM verified the clump fitted on every fold and not
  // the spheres: a clump fit that ran out of budget, or spheres the DEM verified (fitted, or a
  // card the heap test passed), keep it; a card the heap test failed does not.
  for (const auto& [clump, spheres] :
       {std::pair{"budget_spent", "mismatch"}, std::pair{"converged", "converged"},
        std::pair{"converged", "validated"}}) {
    json unsure = e;
    unsure["all"]["status"] = clump;
    unsure["base_all"]["status"] = spheres;
    c = calib::JudgeHeapCandidate(unsure, o);
    INFO("clump " << clump << ", spheres " << spheres);
    CHECK_FALSE(c.excludes_off);
    CHECK_FALSE(c.significant);
  }
  json failed_card = e;
  failed_card["base_all"]["status"] = "validation_failed";
  CHECK(calib::JudgeHeapCandidate(failed_card, o).significant);
  // Two kinds tried: a cylinder about as good on the held-out folds (1.54 + 0.5 against 1.54,
  // within 3 sqrt(1.54)) is named beside the cone; one no better than the spheres is listed,
  // not named; a kind of another material is ignored.
  const calib::Candidate cone = calib::JudgeHeapCandidate(e, o);
  json cyl = e;
  cyl["kind"] = "cylinder";
  cyl["folds"] = {fold("p-0", 0.9, 0.8), fold("p-1", -0.4, -0.5)};
  json cyl_worse = worse;
  cyl_worse["kind"] = "cylinder";
  json other = cyl;
  other["material"] = "sinter";
  for (const bool close : {true, false}) {
    calib::Candidate chosen = cone;
    const calib::Candidate k = calib::JudgeHeapCandidate(close ? cyl : cyl_worse, o);
    calib::CompareShapeKinds({cone, k, calib::JudgeHeapCandidate(other, o)}, o, &chosen);
    INFO(chosen.params.dump());
    REQUIRE(chosen.params["other_kinds"].size() == 1);
    CHECK(chosen.params["other_kinds"][0]["kind"] == "cylinder");
    CHECK(chosen.params["other_kinds"][0]["significant"] == close);
    CHECK(chosen.params["other_kinds"][0]["heldout_error"] == k.heldout_error);
    CHECK(chosen.params["kind_confounded_with"].size() == (close ? 1u : 0u));
  }
  // A fold whose clump heaps gave no beakers leaves the candidate uninformed, and says so.
  json thin = e;
  thin["folds"][1]["porosities"] = json::array();
  c = calib::JudgeHeapCandidate(thin, o);
  CHECK_FALSE(c.informed);
  CHECK_THAT(c.reason, Catch::Contains("p-1") && Catch::Contains("no held-out DEM heaps"));
}

TEST_CASE("diagnose: the size_distribution candidate is judged on the shape's folds, one-sided",
          "[unit]") {
  // A size_distribution entry as FitHeapCandidates writes it (the shape's folds and sphere
  // fits, no kind): the spheres fitted on one repeat meet the other's angle but read its
  // beakers looser than they are (z -12, -13); spheres spread in size meet both. The off value,
  // one size, is the width's bound 0: the width excludes it when w - 1.645 u > 0 and the DEM
  // verified the spread sizes fitted on every fold.
  auto fold = [](const std::string& id, double z_angle, double z_beakers) {
    return PackingFold(id, z_angle, z_beakers);
  };
  const auto all = PackingAll;
  json e = {{"name", "size_distribution"},
            {"material", "pellet"},
            {"pair", "pellet-pellet"},
            {"diameter_m", 0.014},
            {"informed", true},
            {"lo", 0.0},
            {"hi", 0.3},
            {"off", 0.0},
            {"one_sided", true},
            {"base_folds", {fold("p-0", 0.5, -12), fold("p-1", 0.5, -13)}},
            {"folds", {fold("p-0", 0.7, 0.8), fold("p-1", -0.4, -0.5)}},
            {"base_all", all(0.3, -0.3, -17, "mismatch")},
            {"all", all(0.6, -0.6, 0.7, "converged")}};
  e["all"].update(
      {{"value", 0.22},
       {"u", 0.05},
       {"params", {{"pellet-pellet.rolling_friction", {{"value", 0.31}, {"u", 0.02}}}}}});
  calib::DiagnoseOptions o;
  calib::Candidate c = calib::JudgeHeapCandidate(e, o);
  CHECK(c.name == "size_distribution");
  CHECK(c.informed);
  CHECK(c.n_data == 4);
  CHECK(c.base_heldout_error == Approx(144.25 + 169.25).epsilon(1e-12));
  CHECK(c.heldout_error == Approx(0.49 + 0.64 + 0.16 + 0.25).epsilon(1e-12));
  CHECK(c.excludes_off);
  CHECK(c.explains_data == true);
  CHECK(c.significant);
  CHECK(c.params["size_width"]["value"] == 0.22);
  CHECK(c.params["size_width"]["off"] == 0.0);
  CHECK_FALSE(c.params.contains("kind"));
  CHECK(c.params["fitted"]["pellet-pellet.rolling_friction"]["value"] == 0.31);
  // A width within 1.645 u of 0 (0.22 at u 0.14: 0.22 < 0.230), or spread sizes the DEM did
  // not verify, leave one size standing.
  json wide = e;
  wide["all"]["u"] = 0.14;
  c = calib::JudgeHeapCandidate(wide, o);
  CHECK_FALSE(c.excludes_off);
  CHECK_FALSE(c.significant);
  // With the misfit's Δχ² = 1 interval, the side toward 0 decides, whatever u: [0.17, 0.30]
  // puts 0 at 0.22 / 0.05 = 4.4 of its σ (u 0.43, a misfit flat up to the upper bound), and
  // [0.08, 0.30] at 1.57 (below 1.645).
  json interval = wide;
  interval["all"]["u"] = 0.43;
  interval["all"]["interval"] = {0.17, 0.30};
  c = calib::JudgeHeapCandidate(interval, o);
  CHECK(c.excludes_off);
  CHECK(c.params["size_width"]["interval"] == json{0.17, 0.30});
  interval["all"]["interval"] = {0.08, 0.30};
  CHECK_FALSE(calib::JudgeHeapCandidate(interval, o).excludes_off);
  json unverified = e;
  unverified["all"]["status"] = "budget_spent";
  CHECK_FALSE(calib::JudgeHeapCandidate(unverified, o).significant);
  // The spheres' failure does not matter here (unlike the shape's): one size is a point of the
  // width's range, which the interval test decides.
  json spheres_ok = e;
  spheres_ok["base_all"]["status"] = "converged";
  CHECK(calib::JudgeHeapCandidate(spheres_ok, o).excludes_off);
}

TEST_CASE("diagnose: a heap candidate's held-out distances fall by their noise-weighted mean",
          "[unit]") {
  // A cohesion entry as FitHeapCandidates writes it: four photos, two per size (p-0, p-1 and
  // p-2, p-3), each size held out in turn. At the card z_b = 4, 5, 3, 6 (sigma 1); at the
  // cohesion fitted on the other size z_x = +-0.5 (sigma 2; no DEM se). Each photo's held-out
  // distance falls by d = |z_b| - |z_x| = 3.5, 4.5, 2.5, 5.5, with the noise-model variance
  // (sign z_b/1 - sign z_x/2)^2 * max(1, 4) = 1, 9, 1, 9 (where z_x has the other sign, the
  // photo's own noise moves the two distances apart). Weighted by 1/var their mean is 3.2 with
  // standard error sqrt(sum w (d - mean)^2 / (3 sum w)) = 0.45092: 7.097 sigma. On the chi2
  // reductions z_b^2 - z_x^2 (15.75, 24.75, 8.75, 35.75, noise sd ~ 2|z_b|) the same weighting
  // read 3.105 sigma: the farther a photo is off, the noisier its chi2 reduction.
  auto photo = [](const std::string& id, const std::string& size, double z, double sigma) {
    return json{
        {"photo", id}, {"condition", size}, {"z", z}, {"sigma_deg", sigma}, {"dem_se_deg", 0}};
  };
  auto entry = [&](std::vector<double> zx, double z_all = 0.5) {
    json base = json::array(), near = json::array(), far = json::array(), all = json::array();
    const std::vector<double> zb = {4, 5, 3, 6};
    for (int k = 0; k < 4; ++k) {
      const std::string id = "heap/p-" + std::to_string(k), size = k < 2 ? "heap/p-0" : "heap/p-2";
      base.push_back(photo(id, size, zb[k], 1));
      (k < 2 ? near : far).push_back(photo(id, size, zx[k], 2));
      all.push_back(photo(id, size, z_all, 2));
    }
    return json{{"name", "cohesion"},
                {"material", "pellet"},
                {"pair", "pellet-pellet"},
                {"informed", true},
                {"param", "pellet-pellet.cohesion_energy_density_jm3"},
                {"off", 0.0},
                {"one_sided", true},
                {"base", base},
                {"folds", {{{"photos", near}}, {{"photos", far}}}},
                {"all", {{"value", 7e5}, {"u", 3e4}, {"photos", all}}}};
  };
  calib::DiagnoseOptions o;
  calib::Candidate c = calib::JudgeHeapCandidate(entry({0.5, -0.5, 0.5, -0.5}), o);
  REQUIRE(c.informed);
  CHECK(c.base_heldout_error == Approx(86).epsilon(1e-12));
  CHECK(c.heldout_error == Approx(1).epsilon(1e-12));
  CHECK(c.gain_sigma == Approx(3.2 / 0.4509249752822894).epsilon(1e-9));
  CHECK(c.criterion == Approx(1 + std::log(4.0) - 86).epsilon(1e-12));
  CHECK(c.excludes_off);
  CHECK(c.explains_data == true);  // at the fit on both sizes chi2 1 on 4, p 0.91
  CHECK(c.explains_chi2 == Approx(1).epsilon(1e-12));
  CHECK(c.explains_dof == 4);
  CHECK(c.explains_p == Approx(std::exp(-0.5) * 1.5).epsilon(1e-9));
  CHECK(c.ToJson()["explains"]["dof"] == 4);
  CHECK(c.significant);
  // The variance's other terms: photo p-0 noisier at the card (sigma 3, so its own noise 9 is
  // the larger of the two models') and the 600-pellet DEM mean uncertain under the extension
  // (se 0.5, own noise 4 - 0.25 = 3.75 against the card's 1): var = 0.25, 9, 1, 8.5
  // (0.25 = (1/3 - 1/2)^2 * 9; 1 = (1 - 1/2)^2 * 3.75 + (0.5/2)^2), weighted mean 3.375,
  // se 0.30923.
  json noisy = entry({0.5, -0.5, 0.5, -0.5});
  noisy["base"][0]["sigma_deg"] = 3;
  for (auto& ph : noisy["folds"][1]["photos"]) ph["dem_se_deg"] = 0.5;
  CHECK(calib::JudgeHeapCandidate(noisy, o).gain_sigma ==
        Approx(3.375 / 0.3092329219213246).epsilon(1e-9));
  // The value fitted on the 300-pellet heaps meets them but misses the 600-pellet heaps (z_x
  // 3.5 and -6.5, distances down by -0.5 and -0.5): the held-out chi2 still falls 36 %, but the
  // weighted mean of the falls is 1.55, 1.30 of its se 1.18989: not significant, not suggestive.
  c = calib::JudgeHeapCandidate(entry({0.5, -0.5, 3.5, -6.5}), o);
  CHECK(c.gain == Approx((86 - 55.0) / 86).epsilon(1e-12));
  CHECK(c.gain_sigma == Approx(1.55 / 1.1898879499067687).epsilon(1e-9));
  CHECK_FALSE(c.significant);
  CHECK_FALSE(c.suggestive);
  // A value that brings every photo to z_x = 2.5 passes the gain rules (chi2 86 -> 25, 71 %;
  // falls 1.5, 2.5, 0.5, 3.5 at var 1: mean 2 over se sqrt(5 / 12), 3.098 sigma), but fitted on
  // both sizes it leaves them failing the heap test (z 2.5 each: chi2 25 on 4, p 5e-5 < 1e-3):
  // it does not explain them, so it is neither significant nor suggestive.
  c = calib::JudgeHeapCandidate(entry({2.5, 2.5, 2.5, 2.5}, 2.5), o);
  CHECK(c.gain == Approx((86 - 25.0) / 86).epsilon(1e-12));
  CHECK(c.gain_sigma == Approx(2 / std::sqrt(5.0 / 12)).epsilon(1e-9));
  CHECK(c.base_fails);
  CHECK(c.explains_data == false);
  CHECK_FALSE(c.significant);
  CHECK_FALSE(c.suggestive);
  // The explains check at its default is the discrepancy's own test: held-out folds as in the
  // first entry, but the fit on both sizes leaves every photo at z 2 (chi2 16 on 4, p = e^-8
  // (1 + 8) = 0.0030, not a discrepancy at 1e-3). It explains the heaps and is named; at a
  // stricter explains_p 1e-2 it would not be.
  const json near_miss = entry({0.5, -0.5, 0.5, -0.5}, 2.0);
  c = calib::JudgeHeapCandidate(near_miss, o);
  CHECK(o.explains_p == o.adequacy_p);
  CHECK(c.explains_p == Approx(9 * std::exp(-8.0)).epsilon(1e-9));
  CHECK(c.explains_data == true);
  CHECK(c.significant);
  calib::DiagnoseOptions strict = o;
  strict.explains_p = 1e-2;
  c = calib::JudgeHeapCandidate(near_miss, strict);
  CHECK(c.explains_data == false);
  CHECK_FALSE(c.significant);
  // The report says why it is not named, with the test's figures.
  calib::Diagnosis d;
  d.verdict = "discrepancy", d.cause = "unexplained";
  d.candidates = {c};
  INFO(d.BriefReport());
  CHECK(d.BriefReport().find("does not explain them (χ² 16.0 on 4, p 0.003)") != std::string::npos);
  calib::DiagnoseOptions lax = o;
  // explains_p below adequacy_p would call explained what the heap test calls a discrepancy.
  std::string why;
  lax.explains_p = 0.5 * lax.adequacy_p;
  CHECK_FALSE(lax.IsValid(&why));
  CHECK(why == "explains_p must be in [adequacy_p, 0.5)");
  CHECK(o.IsValid(&why));
}

TEST_CASE("diagnose: the extended card is the fitted card with the diagnosed values in place",
          "[unit]") {
  json fitted = test::PelletSteelCard(0.42, 0.4, 0.2);  // its table pair is "steel-pellet"
  fitted["provenance"] = {{"pairs.steel-pellet.static_friction", {{"source", "known"}}},
                          {"pairs.pellet-pellet.restitution", {{"source", "measured"}}}};
  const json diagnosed = {{"source", "diagnosed"}, {"cause", "wall_friction"}, {"u", 0.02}};
  json d = {
      {"format", "burdencal.card/1"},
      {"pairs",
       {{"pellet-steel", {{"static_friction", 0.25}}},
        {"pellet-pellet", {{"restitution", 0.5}, {"cohesion_energy_density_jm3", 3e5}}}}},
      {"materials",
       {{"pellet", {{"shape", {{"kind", "cone"}, {"diameter_m", 0.014}, {"height_m", 0.01}}}}}}},
      {"provenance",
       {{"pairs.pellet-steel.static_friction", diagnosed},
        {"pairs.pellet-pellet.restitution", {{"source", "measured"}}},
        {"pairs.pellet-pellet.cohesion_energy_density_jm3",
         {{"source", "diagnosed"}, {"cause", "cohesion"}}},
        {"materials.pellet.shape.height_m", {{"source", "diagnosed"}, {"cause", "shape"}}}}}};
  const json c = calib::ExtendedCard(fitted, d, "out/card.json");
  // The diagnosed table friction under the fitted card's key, with its provenance.
  CHECK(c["pairs"]["steel-pellet"]["static_friction"] == 0.25);
  CHECK(!c["pairs"].contains("pellet-steel"));
  CHECK(c["provenance"]["pairs.steel-pellet.static_friction"] == diagnosed);
  CHECK(c["pairs"]["pellet-pellet"]["cohesion_energy_density_jm3"] == 3e5);
  // The diagnosis's own re-estimate of a clip value is not the fit's card: left out.
  CHECK(c["pairs"]["pellet-pellet"]["restitution"] == 0.42);
  CHECK(c["provenance"]["pairs.pellet-pellet.restitution"]["source"] == "measured");
  // A clump's shape whole; the rest of the material as fitted.
  CHECK(c["materials"]["pellet"]["shape"]["kind"] == "cone");
  CHECK(c["materials"]["pellet"]["shape"]["height_m"] == 0.01);
  CHECK(c["materials"]["pellet"]["density_kgm3"] == 3990);
  CHECK(c["materials"]["steel"] == fitted["materials"]["steel"]);
  CHECK_NOTHROW(sim::MaterialCard::FromJson(c, "extended"));
  // A diagnosed value the card cannot hold is refused, naming the file.
  json bad = d;
  bad["pairs"]["pellet-steel"]["static_friction"] = -0.1;
  try {
    calib::ExtendedCard(fitted, bad, "out/card.json");
    FAIL("a negative friction was accepted");
  } catch (const InputError& e) {
    CHECK(std::string(e.what()).find("out/card.json") != std::string::npos);
  }
  bad = d;
  bad["pairs"]["pellet-steel"].erase("static_friction");
  CHECK_THROWS_WITH(calib::ExtendedCard(fitted, bad, "out/card.json"),
                    Catch::Contains("'pairs.pellet-steel.static_friction' has a provenance but no "
                                    "value"));
}

TEST_CASE("diagnose: the chi2 tail against tabulated quantiles", "[unit]") {
  // Upper 5 % and 0.1 % points of chi2(k) (Abramowitz and Stegun 1964, Table 26.8).
  const std::vector<std::tuple<int, double, double>> table = {
      {1, 3.841, 0.05},   {2, 5.991, 0.05},  {3, 7.815, 0.05},  {4, 9.488, 0.05},
      {10, 18.307, 0.05}, {1, 10.828, 1e-3}, {5, 20.515, 1e-3}, {30, 59.703, 1e-3}};
  for (const auto& [k, x, p] : table) {
    INFO("k = " << k << ", chi2 = " << x);
    CHECK(calib::Chi2UpperTail(x, k) == Approx(p).epsilon(2e-3));
  }
  CHECK(calib::Chi2UpperTail(0.0, 3) == 1.0);
  CHECK(calib::Chi2UpperTail(5.0, 0) == 1.0);
}

TEST_CASE(
    "diagnose: heaps of a hidden cohesion are a discrepancy, heaps of the card's own physics "
    "adequate",
    "[physics][calib]") {
  // Two photos (side views of our DEM's heaps, 500 pellets) of a session whose card is complete
  // (mu_r known: nothing to fit, the heaps validate it). Hidden: an SJKR cohesion energy density
  // of 5e5 J/m^3 between pellets (LIGGGHTS's cohesion sjkr, 1.8 k_W), which lifts a 500-pellet
  // heap of ~12 deg to 32-36 deg (1 MJ/m^3, used before the caps took the Hertz force alone,
  // now jams the funnel). The card knows nothing of it.
  const json known = {{"pellet-pellet", {{"rolling_friction", 0.2}}}};
  for (const bool cohesive : {true, false}) {
    const json hidden =
        cohesive ? json{{"pellet-pellet", {{"cohesion_energy_density_jm3", 5e5}}}} : json();
    const auto dir = test::MakeHeapSession(cohesive ? "diag-heap-coh" : "diag-heap-ctl", 0.2, 2,
                                           500, nullptr, false, hidden, known);
    const auto r = test::RunCli("diagnose " + dir.string() + " --out " + (dir / "out").string() +
                                " --quiet --threads 2");
    INFO(r.out << r.err);
    REQUIRE(r.exit_code == 0);
    const json d = json::parse(test::Slurp(dir / "out" / "diagnosis.json"));
    REQUIRE(d["evidence"]["heaps"].size() == 2);
    json group;
    for (const auto& q : d["evidence"]["base_chi2"])
      if (q["quantity"] == "heap_angle") group = q;
    REQUIRE(group["group"] == "validation:pellet");
    CHECK(group["dof"] == 2);
    INFO(d["evidence"].dump());
    if (cohesive) {
      // Every photo stands above the cohesionless DEM beyond its noise; no heap candidate can
      // be tested on one heap size, so the cause is not forced onto a name.
      for (const auto& h : d["evidence"]["heaps"]) CHECK(h["z"].get<double>() > 3);
      CHECK(group["fails"] == true);
      CHECK(d["verdict"] == "discrepancy");
      CHECK(d["cause"] == "unexplained");
      CHECK(d["separating_experiment"].get<std::string>().find("heaps of another size") !=
            std::string::npos);
      CHECK(r.out.find("the DEM does not reproduce them") != std::string::npos);
    } else {
      for (const auto& h : d["evidence"]["heaps"]) CHECK(std::abs(h["z"].get<double>()) < 3);
      CHECK(group["fails"] == false);
      CHECK(d["verdict"] == "adequate");
      CHECK(d["cause"].is_null());
    }
    CHECK(fs::exists(dir / "out" / "fit" / "fit.json"));
  }
}

TEST_CASE(
    "diagnose: weighed heaps whose beakers read denser than one size name a size distribution; "
    "one size is adequate",
    "[physics][slow]") {
  // Virtual heap sessions (`synth heap-session`, seeds 1 and 2): three weighed samples of
  // 17.2 kg (3000 pellets of 14 mm) each, photographed, with beakers at boxes 0 and 1 of the
  // bottom line (each read with a drainage error of sd 0.005, given as their mean), the card
  // complete (mu_r 0.2 known). Hidden: the pellets
  // spread in size, width 0.25 (7.9, 14 and 20.1 mm, 4913 pellets), which packs the bottom
  // closer than one size does. Its size_distribution candidate (the only one fitted: the
  // shape's clump heaps of this mass take hours) must be significant, explain the heaps and
  // exclude one size; the card must spread the sizes and the DEM at it must cut the heaps'
  // chi2 by 3. The beakers do not measure the width itself (the box mean falls by about 0.035
  // from one size to w 0.3, against a filling's scatter of 0.0065): a sieve analysis does.
  // The control is one size (nothing hidden): adequate, the candidate not tried.
  // Measured 2026-12-24 with one beaker (box 0): seed 2 passed, seed 1 was not_identifiable
  // (Delta BIC -9.1 of the -10 the rule asks). With two (boxes 0, 1): seed 1 is named, Delta
  // BIC -32.6, gain 91 % at 6.0 sigma, w 0.271 +- 0.073, chi2 44.6 -> 10.6; seed 2 is
  // not_identifiable (gain 60 % at 2.5 sigma, w 0.127 +- 0.106); the control adequate. So this
  // test fails at seed 2 until the design resolves the width (docs/cli.md). With six
  // validating fillings (91ce380) both seeds are adequate (beakers z -4.0 and -2.1, heap test p
  // 0.0012 and 0.013), and so is seed 3 (z -3.5, p 0.0079), named with three: the design sits
  // at the heap test's edge.
  for (const int seed : {1, 2})
    for (const bool spread : {true, false}) {
      if (!spread && seed != 1) continue;
      const fs::path dir =
          test::ScratchDir(fmt::format("{}-{}", spread ? "diag-size-dist" : "diag-size-ctl", seed));
      std::ofstream(dir / "spec.json")
          << (spread ? fmt::format(R"({{"seed": {}, "hidden": "size_distribution"}})", seed)
                     : std::string(R"({"seed": 1, "hidden": "none", "sizes": [3000],
                                       "beakers": true, "beaker_boxes": [0, 1],
                                       "weighed": true})"));
      const auto s = test::RunCli("synth heap-session --truth " + (dir / "spec.json").string() +
                                  " --out " + (dir / "s").string());
      INFO("seed " << seed << ": " << s.out << s.err);
      REQUIRE(s.exit_code == 0);
      const json truth = io::ReadJsonFile(dir / "s" / "truth.json");
      REQUIRE(truth["heaps"].size() == 3);
      CHECK(truth["heaps"][0]["n_particles"] == (spread ? 4913 : 3000));
      const fs::path session = dir / "s";
      const auto r =
          test::RunCli("diagnose " + session.string() + " --out " + (session / "out").string() +
                       " --threads 2 --budget 24 --heap-candidates size_distribution");
      INFO(r.out << r.err);
      REQUIRE(r.exit_code == 0);
      const json d = json::parse(test::Slurp(session / "out" / "diagnosis.json"));
      INFO(d.dump(1));
      const json size = CandidateEntry(d, "size_distribution");
      REQUIRE(size.is_object());
      if (!spread) {
        CHECK(d["verdict"] == "adequate");
        CHECK(size["informed"] == false);
        CHECK_FALSE(fs::exists(session / "out" / "fit" / "runs-size_distribution-pellet.h5"));
        continue;
      }
      for (const auto& q : d["evidence"]["heap_porosities"]) CHECK(q["z"].get<double>() < -3);
      REQUIRE(size["informed"] == true);
      CHECK(size["excludes_off"] == true);
      CHECK(size["explains_data"] == true);
      CHECK(size["significant"] == true);
      CHECK(d["verdict"] == "discrepancy");
      CHECK(d["cause"] == "size_distribution");
      if (d["cause"] != "size_distribution") continue;
      const double w = size["params"]["size_width"]["value"];
      const json card = json::parse(test::Slurp(session / "out" / "card.json"));
      CHECK(card["materials"]["pellet"]["shape"]["size_distribution"] ==
            calib::SizeDistributionOfWidth(0.014, w));
      CHECK(card["provenance"]["materials.pellet.shape.size_distribution"]["source"] ==
            "diagnosed");
      CHECK_NOTHROW(sim::MaterialCard::FromJson(card, "diagnosis card"));
      // Step 4: the DEM at the width fitted on every repeat against every photo and beaker.
      const json& v = d["verification"];
      REQUIRE(v["cause"] == "size_distribution");
      CHECK(v["chi2_base"].get<double>() > 3 * v["chi2_extended"].get<double>());
    }
}

TEST_CASE("diagnose: heaps of two sizes name a hidden cohesion and measure it",
          "[physics][calib]") {
  // Six photos of our DEM's heaps (three of 300 pellets, three of 600), the card complete (mu_r
  // 0.2 known). Hidden: an SJKR cohesion of 3.5e5 J/m^3 between pellets (1.25 k_W, the Bond
  // scale of a 14 mm pellet), which lifts both sizes above the cohesionless heaps. Leave one size
  // out: the cohesion fitted on the other size must predict it (held-out gain), the value's
  // interval must exclude 0, and the DEM on both sizes at the value fitted on both must come
  // within the photos' noise. The control of the same design (nothing hidden, the extension
  // never tried) is the heap benchmark's session below.
  const json known = {{"pellet-pellet", {{"rolling_friction", 0.2}}}};
  const std::vector<int> sizes = {300, 300, 300, 600, 600, 600};
  const json hidden = {{"pellet-pellet", {{"cohesion_energy_density_jm3", 3.5e5}}}};
  const auto dir =
      test::MakeHeapSession("diag-coh2", 0.2, 6, 0, nullptr, false, hidden, known, sizes);
  const auto r = test::RunCli("diagnose " + dir.string() + " --out " + (dir / "out").string() +
                              " --threads 2 --budget 24 --heap-candidates cohesion");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json d = json::parse(test::Slurp(dir / "out" / "diagnosis.json"));
  INFO(d.dump(1));
  const json coh = CandidateEntry(d, "cohesion");
  REQUIRE(coh.is_object());
  CHECK(d["verdict"] == "discrepancy");
  CHECK(d["cause"] == "cohesion");
  REQUIRE(coh["informed"] == true);
  CHECK(coh["n_data"] == 6);
  CHECK(coh["gain"].get<double>() >= 0.3);
  CHECK(coh["excludes_off"] == true);
  const double k = coh["params"]["cohesion_energy_density_jm3"]["value"];
  const double u = coh["params"]["cohesion_energy_density_jm3"]["u"];
  // The response is steep (a 300-pellet heap reads ~13 deg at 2.1e5 J/m^3, ~28 at 4.2e5, and
  // the funnel jams at 7e5): the value must lie within 30 % of the truth, its 95 % bound
  // included.
  CHECK(std::abs(k - 3.5e5) + 1.96 * u <= 1.05e5);
  // Step 4: the DEM at the fitted value against every photo.
  const json& v = d["verification"];
  REQUIRE(v["cause"] == "cohesion");
  CHECK(v["n"] == 6);
  CHECK(v["chi2_base"].get<double>() > 100);
  CHECK(v["chi2_extended"].get<double>() < 6 + 3 * std::sqrt(12.0));
  const json card = json::parse(test::Slurp(dir / "out" / "card.json"));
  CHECK(card["pairs"]["pellet-pellet"]["cohesion_energy_density_jm3"] == k);
  CHECK(card["provenance"]["pairs.pellet-pellet.cohesion_energy_density_jm3"]["source"] ==
        "diagnosed");
  CHECK(fs::exists(dir / "out" / "fit" / "runs-cohesion-pellet.h5"));
  // The folds behind the held-out error are kept: each size's photos against the DEM at the
  // cohesion fitted on the other, the terms the candidate's held-out error sums.
  const json kept = io::ReadJsonFile(dir / "out" / "fit" / "heap_candidates.json");
  json entry;
  for (const auto& e : kept)
    if (e["name"] == "cohesion") entry = e;
  REQUIRE(entry["folds"].size() == 2);
  double held = 0;
  for (const auto& f : entry["folds"])
    for (const auto& ph : f["photos"]) held += std::pow(ph["z"].get<double>(), 2);
  CHECK(held == Approx(coh["heldout_error"].get<double>()).epsilon(1e-9));
}

TEST_CASE(
    "bench diagnose --heaps: a virtual heap session with nothing hidden is adequate and fits "
    "no heap candidate; a session whose heap fit cannot run is an error row",
    "[physics][calib]") {
  // The heap benchmark's session of seed 4, which its seed leaves without an effect: four photos
  // (two per size, a third fewer than the benchmark's default, for time) of our DEM's heaps of
  // 300 and 600 pellets made with the card the manifest states in full.
  // Diagnosed blind, with every heap candidate, it must be adequate: no photo beyond its noise,
  // so no candidate is fitted (no DEM run beyond the validation) and the matrix counts it right.
  // Its runs go to the one database asked for (--db), where sessions of one design share them.
  const fs::path dir = test::ScratchDir("bench-heaps");
  const fs::path db = dir / "shared" / "runs.h5";
  const auto r = test::RunCli(
      "bench diagnose --heaps --out " + dir.string() +
      " --first-seed 4 --seeds 1 --threads 2 --repeats 2 --verify-seeds 4 --db " + db.string());
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json b = io::ReadJsonFile(dir / "benchmark.json");
  CHECK(b["sessions_kind"] == "heaps");
  CHECK(b["engine"] == "ours");
  REQUIRE(b["sessions"].size() == 1);
  CHECK(b["sessions"][0]["hidden"] == "none");
  CHECK(b["sessions"][0]["verdict"] == "adequate");
  CHECK(b["sessions"][0]["correct"] == true);
  CHECK(b["controls"] == 1);
  CHECK(b["false_discoveries"] == 0);
  CHECK(b["confusion"]["none"]["adequate"] == 1);
  // The truth is kept apart; the session holds what a lab would hand over.
  const json truth = io::ReadJsonFile(dir / "truth" / "seed-4.json");
  CHECK(truth["hidden_pairs"].empty());
  REQUIRE(truth["heaps"].size() == 4);
  CHECK(truth["heaps"][3]["seed"] == 403);
  CHECK(truth["heaps"][3]["n_particles"] == 600);
  const fs::path session = dir / "sessions" / "seed-4";
  CHECK_FALSE(fs::exists(session / "truth.json"));
  const json manifest = io::ReadJsonFile(session / "manifest.json");
  CHECK(manifest["known"]["pellet-steel"]["static_friction"] == 0.4);
  const json d = io::ReadJsonFile(session / "out" / "diagnosis.json");
  INFO(d.dump(1));
  REQUIRE(d["evidence"]["heaps"].size() == 4);  // every photo tested
  for (const auto& h : d["evidence"]["heaps"]) CHECK(std::abs(h["z"].get<double>()) < 3);
  CHECK(b["errors"] == 0);
  int tried = 0;
  for (const auto& c : d["candidates"]) {
    if (c["name"] != "cohesion" && c["name"] != "wall_friction" && c["name"] != "shape") continue;
    ++tried;
    CHECK(c["informed"] == false);
  }
  CHECK(tried == 3);
  CHECK(b["db"] == db.string());
  // Four fillings per condition validate the card (the heap test's sigma comes from them).
  CHECK(b["verify_seeds"] == 4);
  for (const auto& [id, v] :
       io::ReadJsonFile(session / "out" / "fit" / "fit.json")["validation"].items())
    CHECK(v["n_seeds"] == 4);
  CHECK(calib::RunDatabase::Open(db.string()).runs().size() >= 4);
  CHECK_FALSE(fs::exists(session / "out" / "fit" / "runs.h5"));
  CHECK_FALSE(fs::exists(dir / "shared" / "runs-cohesion-pellet.h5"));
  CHECK(r.out.find("correct 1/1") != std::string::npos);

  // A session of another design (one photo per size) finds in the shared database the runs of
  // another problem: its heap fit cannot run, so the session is counted under errors with the
  // reason, never as a verdict, and the database is left as it was.
  const auto db_size = fs::file_size(db);
  const auto e =
      test::RunCli("bench diagnose --heaps --out " + (dir / "other").string() +
                   " --first-seed 4 --seeds 1 --threads 2 --repeats 1 --db " + db.string());
  INFO(e.out << e.err);
  REQUIRE(e.exit_code == 0);
  const json be = io::ReadJsonFile(dir / "other" / "benchmark.json");
  CHECK(be["errors"] == 1);
  CHECK(be["correct"] == 0);
  CHECK(be["controls"] == 0);
  CHECK(be["false_discoveries"] == 0);
  CHECK(be["confusion"]["none"]["error"] == 1);
  REQUIRE(be["sessions"].size() == 1);
  CHECK(be["sessions"][0]["correct"] == false);
  CHECK(be["sessions"][0]["verdict"].is_null());
  CHECK(be["sessions"][0]["error"].get<std::string>().find("another calibration problem") !=
        std::string::npos);
  CHECK(e.out.find("correct 0/1") != std::string::npos);
  CHECK(e.out.find("1 sessions not tested") != std::string::npos);
  CHECK(fs::file_size(db) == db_size);
  CHECK_FALSE(fs::exists(dir / "other" / "sessions" / "seed-4" / "out" / "diagnosis.json"));
}

TEST_CASE(
    "bench diagnose --heaps and synth heap-session: bad fields are refused before any DEM run",
    "[cli]") {
  const fs::path dir = test::ScratchDir("bench-heaps-bad");
  const auto r =
      test::RunCli("bench diagnose --heaps --out " + dir.string() + " --seeds 1 --strength 5");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("'strength' = 5 is outside [0, 2]") != std::string::npos);
  CHECK(r.err.find('\n') == r.err.size() - 1);
  CHECK_FALSE(fs::exists(dir / "benchmark.json"));
  CHECK(calib::HeapSessionEffects() == std::vector<std::string>{"cohesion", "wall_friction"});
  const fs::path spec = dir / "spec.json";
  io::WriteJsonAtomic(spec, {{"seed", 3}, {"hidden", "drag"}});
  const auto s = test::RunCli("synth heap-session --truth " + spec.string() + " --out " +
                              (dir / "s").string());
  CHECK(s.exit_code == 2);
  CHECK(s.err.find(spec.string() + ": field 'hidden' = 'drag' is not none, random, cohesion, "
                                   "wall_friction") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "s" / "manifest.json"));
  CHECK_THROWS_WITH(calib::SynthHeapSession({{"hidden", "drag"}}, (dir / "s").string(), "spec"),
                    Catch::Contains("'hidden' = 'drag' is not none, random, cohesion, "
                                    "wall_friction"));
  // The engine that builds the heaps: ours or LIGGGHTS, on 1 to 64 ranks.
  CHECK_THROWS_WITH(
      calib::SynthHeapSession({{"engine", "lammps"}}, (dir / "s").string(), "spec"),
      Catch::Contains("spec") && Catch::Contains("field 'engine' must be one of ours, liggghts"));
  CHECK_THROWS_WITH(
      calib::SynthHeapSession({{"engine", "liggghts"}, {"np", 0}}, (dir / "s").string(), "spec"),
      Catch::Contains("spec") && Catch::Contains("'np'"));
  CHECK_FALSE(fs::exists(dir / "s" / "manifest.json"));
  // The lab's own fields: a size distribution is named (not picked), and needs beakers.
  CHECK_THROWS_WITH(calib::SynthHeapSession({{"hidden", "drag"}}, (dir / "s").string(), "spec"),
                    Catch::Contains("size_distribution"));
  CHECK_THROWS_WITH(calib::SynthHeapSession({{"beakers", "yes"}}, (dir / "s").string(), "spec"),
                    Catch::Contains("field 'beakers' must be true or false"));
  CHECK_THROWS_WITH(calib::SynthHeapSession({{"hidden", "size_distribution"}, {"beakers", false}},
                                            (dir / "s").string(), "spec"),
                    Catch::Contains("it needs beakers"));
  CHECK_THROWS_WITH(calib::SynthHeapSession({{"sizes", {10}}}, (dir / "s").string(), "spec"),
                    Catch::Contains("field 'sizes'"));
  for (const json& boxes : {json::array(), json({0, 0}), json({5}), json(1)})
    CHECK_THROWS_WITH(calib::SynthHeapSession({{"beakers", true}, {"beaker_boxes", boxes}},
                                              (dir / "s").string(), "spec"),
                      Catch::Contains("spec") && Catch::Contains("field 'beaker_boxes'"));
  CHECK_FALSE(fs::exists(dir / "s" / "manifest.json"));
  const auto e = test::RunCli("bench diagnose --heaps --engine lammps --out " + dir.string());
  CHECK(e.exit_code != 0);
  CHECK(e.err.find("--engine") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "benchmark.json"));
  // What every session hides, and which candidates they fit: refused before the first session.
  for (const auto& [args, what] : std::vector<std::pair<std::string, std::string>>{
           {"--heaps --hidden drag",
            "--hidden: 'drag' is not one of random, none, cohesion, wall_friction, "
            "size_distribution"},
           {"--hidden cohesion", "(heap effects need --heaps)"},
           {"--heaps --heap-candidates none,shape",
            "--heap-candidates: 'none' cannot be combined with a candidate"},
           {"--heaps --verify-seeds 1", "--verify-seeds: 1 is not in [2, 20]"}}) {
    const fs::path b = dir / "b";
    const auto h = test::RunCli("bench diagnose " + args + " --out " + b.string());
    INFO(args << ": " << h.err);
    CHECK(h.exit_code == 2);
    CHECK(h.err.find(what) != std::string::npos);
    CHECK(h.err.find('\n') == h.err.size() - 1);
    CHECK_FALSE(fs::exists(b));
  }
}

TEST_CASE(
    "synth heap-session: beakers along the bottom line read the photographed heap's boxes, as "
    "their mean",
    "[physics]") {
  // The beakers' truth is the photographed heap's own bottom boxes (Eq. 15, the generator's
  // DEM particles); the manifest gives their mean read with a drainage error of sd 0.005 per
  // beaker, so the read lies within 4 sd / sqrt(n) of the boxes' mean (a chance of 6e-5 of a
  // false failure), with u = 0.005 / sqrt(n). A size distribution's session reads boxes 0 and 1
  // unless told otherwise; other sessions box 0.
  const fs::path dir = test::ScratchDir("synth-beakers");
  for (const auto& [spec, boxes] : std::vector<std::pair<json, std::vector<int>>>{
           {{{"seed", 3}, {"hidden", "none"}, {"sizes", {300}}, {"repeats", 1}, {"beakers", true}},
            {0}},
           {{{"seed", 3}, {"hidden", "size_distribution"}, {"sizes", {300}}, {"repeats", 1}},
            {0, 1}},
           {{{"seed", 4},
             {"hidden", "none"},
             {"sizes", {300}},
             {"repeats", 1},
             {"beakers", true},
             {"beaker_boxes", {0, 1, 2}}},
            {0, 1, 2}}}) {
    INFO(spec.dump());
    const fs::path out = dir / fmt::format("s{}", boxes.size());
    const json truth = calib::SynthHeapSession(spec, out.string(), "spec");
    const json manifest = io::ReadJsonFile(out / "manifest.json");
    REQUIRE(manifest["experiments"].size() == 1);
    const json& q = manifest["experiments"][0]["porosity"];
    const json& t = truth["heaps"][0];
    REQUIRE(t["porosity_boxes"].size() == boxes.size());
    CHECK(truth["beaker_boxes"] == boxes);
    CHECK(q["box"] == (boxes.size() == 1 ? json(boxes[0]) : json(boxes)));
    const double n = static_cast<double>(boxes.size());
    CHECK(q["u"].get<double>() == Approx(0.005 / std::sqrt(n)).epsilon(1e-12));
    double mean = 0;
    for (const auto& b : t["porosity_boxes"]) mean += b.get<double>() / n;
    CHECK(t["porosity_box0"] == t["porosity_boxes"][0]);
    CHECK(std::abs(q["value"].get<double>() - mean) <= 4 * 0.005 / std::sqrt(n));
    // The boxes are the heap's: a 300-pellet heap is about 5 cm high at the axis, lower than the
    // 7 cm box, so its boxes hold air and read looser than packed spheres' ~0.4.
    for (const auto& b : t["porosity_boxes"]) CHECK(b.get<double>() > 0.45);
    // The manifest reads as a session: the condition compares those boxes.
    const calib::CalibrationProblem p = calib::LoadProblem(out.string(), json::object());
    CHECK(p.heaps[0].porosity_boxes == boxes);
  }
}

TEST_CASE("synth heap-session: LIGGGHTS failing exits 4 with its log, after our first heap",
          "[liggghts]") {
  // No liggghts on the PATH: the shell's "not found" is the log's last line.
  const fs::path dir = test::ScratchDir("heap-session-no-liggghts");
  const fs::path spec = dir / "spec.json";
  io::WriteJsonAtomic(spec, {{"engine", "liggghts"}, {"np", 1}, {"repeats", 1}});
  const std::string cmd = "PATH=/nonexistent " + std::string(BURDENCAL_CLI) +
                          " synth heap-session --truth " + spec.string() + " --out " +
                          (dir / "s").string() + " > " + (dir / "out.txt").string() + " 2> " +
                          (dir / "err.txt").string();
  const int status = std::system(cmd.c_str());
  const std::string err = test::Slurp(dir / "err.txt");
  INFO(err);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 4);
  CHECK(err.find("LIGGGHTS failed on the hidden heap 0 (300 pellets, seed 100)") !=
        std::string::npos);
  CHECK(err.find("not found") != std::string::npos);
  CHECK(err.find((dir / "s" / ".truth" / "liggghts-heap-0" / "log.liggghts").string()) !=
        std::string::npos);
  CHECK(std::count(err.begin(), err.end(), '\n') == 1);
  CHECK_FALSE(fs::exists(dir / "s" / "manifest.json"));
}

TEST_CASE(
    "diagnose: LIGGGHTS heaps of two sizes on a slippery table name wall_friction and measure it",
    "[physics][calib][liggghts]") {
  // The virtual heap session of seed 1 built by LIGGGHTS (`synth heap-session` with engine
  // liggghts: each of the six fillings, three of 300 pellets and three of 600, run by LIGGGHTS
  // on 2 MPI ranks from our deck), the card complete (mu_r 0.2 and the pellets' mu_s 0.4 on
  // steel known). Hidden: the table is more slippery than the card says, mu_s 0.25 between
  // pellet and steel, which LIGGGHTS's heaps show as 4.9-7.1 deg at 300 pellets and 7.5-9.1 at
  // 600 against our DEM's 8.2 and 13.5 at the card. The diagnosis runs only our DEM. The table
  // friction fitted on one size must predict the other, its interval exclude the card's 0.4
  // and the truth lie within 0.08 of it, the 95 % bound included. Measured: mu_s 0.247 +-
  // 0.011, gain 91 % at 4.6 sigma. (Cohesion, which can only lift a heap, is left out to keep
  // CI short; tried beside it on the same photos it lost, -9.2 sigma. Our DEM's own photos of
  // the same effect are the heap benchmark's wall-friction sessions, docs/cli.md.)
  const fs::path dir = test::ScratchDir("diag-wall-liggghts");
  const fs::path spec = dir / "spec.json";
  std::ofstream(spec) << R"({"seed": 1, "hidden": "wall_friction", "engine": "liggghts"})";
  const auto s = test::RunCli("synth heap-session --truth " + spec.string() + " --out " +
                              (dir / "s").string());
  INFO(s.out << s.err);
  REQUIRE(s.exit_code == 0);
  const json truth = io::ReadJsonFile(dir / "s" / "truth.json");
  CHECK(truth["engine"] == "liggghts");
  CHECK(truth["np"] == 2);
  CHECK(truth["hidden_pairs"]["steel-pellet"]["static_friction"] == 0.25);
  REQUIRE(truth["heaps"].size() == 6);
  for (const auto& h : truth["heaps"]) CHECK(h["n_photographed"] == h["n_particles"]);
  // LIGGGHTS ran (its log's loop time), its decks kept apart from what a lab hands over.
  const fs::path lig = dir / "s" / ".truth" / "liggghts-heap-5";
  CHECK(sim::LiggghtsLoopTime((lig / "log.liggghts").string()) > 0);
  // The hidden table friction is in LIGGGHTS's pair matrix (pellet-pellet 0.4, pellet-steel 0.25).
  CHECK(test::Slurp(lig / "in.heap").find("coefficientFriction peratomtypepair 2 0.4 0.25 0.25") !=
        std::string::npos);
  const fs::path session = dir / "s";
  const auto r =
      test::RunCli("diagnose " + session.string() + " --out " + (session / "out").string() +
                   " --threads 2 --budget 24 --heap-candidates wall_friction");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json d = json::parse(test::Slurp(session / "out" / "diagnosis.json"));
  INFO(d.dump(1));
  const json wall = CandidateEntry(d, "wall_friction");
  REQUIRE(wall.is_object());
  CHECK(d["verdict"] == "discrepancy");
  CHECK(d["cause"] == "wall_friction");
  REQUIRE(wall["informed"] == true);
  CHECK(wall["n_data"] == 6);
  CHECK(wall["gain"].get<double>() >= 0.3);
  CHECK(wall["excludes_off"] == true);
  CHECK(wall["params"]["static_friction"]["off"] == 0.4);
  const double mu = wall["params"]["static_friction"]["value"];
  const double u = wall["params"]["static_friction"]["u"];
  CHECK(std::abs(mu - 0.25) + 1.96 * u <= 0.08);
  // Step 4: the DEM at the fitted value against every photo.
  const json& v = d["verification"];
  REQUIRE(v["cause"] == "wall_friction");
  CHECK(v["n"] == 6);
  CHECK(v["chi2_extended"].get<double>() < 6 + 3 * std::sqrt(12.0));
  CHECK(v["chi2_base"].get<double>() > 3 * v["chi2_extended"].get<double>());
  const json card = json::parse(test::Slurp(session / "out" / "card.json"));
  const std::string pair = wall["params"]["pair"];
  CHECK(card["pairs"][pair]["static_friction"] == mu);
  // The fitted card extended: complete, so sim and export take it as it is.
  CHECK(card["pairs"]["pellet-pellet"]["rolling_friction"] == 0.2);
  CHECK_NOTHROW(sim::MaterialCard::FromJson(card, "diagnosis card"));
  CHECK(card["provenance"]["pairs." + pair + ".static_friction"]["source"] == "diagnosed");
  CHECK(fs::exists(session / "out" / "fit" / ("runs-wall_friction-" + pair + ".h5")));
}

TEST_CASE(
    "diagnose: a wrong known mu_r on heaps of two sizes is not named cohesion or wall friction",
    "[physics][calib]") {
  // The card's mu_r 0.2 is wrong: the photos are heaps at mu_r 0.45 (no cohesion), which stand
  // 4-5 deg above the card's DEM at 300 pellets and 0.4-1.9 deg at 600. A cohesion fitted on one
  // size does not predict the other, so the diagnosis must not name it. Measured with --budget
  // 16, the heap variance pooled over both sizes and the DEM's se floored by it (2026-12-25):
  // base chi2 32.0 on 4; the cohesion fitted on one size raises the held-out chi2 (32.0 -> 37.1,
  // gain -16 %), so the gain rule refuses it, though the DEM at the cohesion fitted on both sizes
  // (1.2e5 +- 0.5e5 J/m3) leaves the heaps at chi2 9.7 on 4, p 0.047. With the variance per
  // size it gained 68 % at 4.1 sigma (held-out chi2 140 -> 45) and was refused by the explains
  // check alone (chi2 14.4 on 4, p 0.006); weighed by views it read 18.9, p 8e-4.
  const json known = {{"pellet-pellet", {{"rolling_friction", 0.2}}}};
  const std::vector<int> sizes = {300, 300, 600, 600};
  const auto dir =
      test::MakeHeapSession("diag-mur", 0.45, 4, 0, nullptr, false, nullptr, known, sizes);
  const auto r = test::RunCli("diagnose " + dir.string() + " --out " + (dir / "out").string() +
                              " --quiet --threads 2 --budget 16");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json d = json::parse(test::Slurp(dir / "out" / "diagnosis.json"));
  INFO(d.dump(1));
  CHECK(d["verdict"] != "adequate");
  CHECK(d["cause"] != "cohesion");
  CHECK(d["cause"] != "wall_friction");
  const json coh = CandidateEntry(d, "cohesion"), wall = CandidateEntry(d, "wall_friction");
  REQUIRE(coh["informed"] == true);
  // Refused by a rule of its own: the gain (>= 30 %) or the explains check (p >= 1e-2).
  CHECK((coh["gain"].get<double>() < 0.3 || coh["explains_data"] == false));
  CHECK(coh["significant"] == false);
  CHECK(coh["suggestive"] == false);
  // A rougher table lifts the heaps too (measured: gain 69 % at 4.2 sigma, held-out chi2 10.1
  // on 4; but its fit on both sizes, mu_s 0.71 +- 0.35, gave no DEM heaps to test, so it does not
  // explain them): the verdict is discrepancy, cause unexplained.
  REQUIRE(wall["informed"] == true);
  CHECK(wall["significant"] == false);
}

TEST_CASE(
    "diagnose: a clip cause's extension is rerun on the heaps it acts in: the tilts' mu_k "
    "contradicts heaps photographed without it and meets heaps photographed with it",
    "[physics]") {
  // Two sessions of six 500-pellet photos (mu_s 0.4, mu_r 0.5 known, so the heaps validate the
  // card): one made with mu_k = mu_s (the base physics), one with a hidden mu_k of 0.25. The
  // diagnosis's extended card says the pellets slide at mu_k 0.25 (a tilt would find it); the
  // heaps rerun with it must contradict the first session's photos (heap test p < 1e-3) and
  // meet the second's, where the base card is the one they contradict.
  const json known = {{"pellet-pellet", {{"rolling_friction", 0.5}}}};
  const json extended = {
      {"pairs", {{"pellet-pellet", {{"static_friction", 0.4}, {"kinetic_friction", 0.25}}}}},
      {"provenance",
       {{"pairs.pellet-pellet.kinetic_friction",
         {{"source", "diagnosed"}, {"cause", "kinetic_friction"}}},
        {"pairs.pellet-pellet.static_friction", {{"source", "measured"}}}}}};
  for (const bool hidden : {false, true}) {
    INFO((hidden ? "photos with mu_k 0.25" : "photos with mu_k = mu_s"));
    const json hidden_pairs =
        hidden ? json{{"pellet-pellet", {{"kinetic_friction", 0.25}}}} : json(nullptr);
    const auto dir = test::MakeHeapSession(hidden ? "extension-heaps-muk" : "extension-heaps-plain",
                                           0.5, 6, 500, nullptr, false, hidden_pairs, known);
    const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
    REQUIRE(p.free.empty());
    calib::RunDatabase db((dir / "runs.h5").string(), p.Fingerprint());
    calib::HeapCandidateOptions o;
    o.fit.threads = 2;
    o.fit.scratch = (dir / "scratch").string();
    const json fit = calib::Calibrate(p, db, o.fit).ToJson();
    const json r =
        calib::ExtensionOnHeaps(p, fit, extended, "kinetic_friction", (dir / "runs").string(), o);
    INFO(r.dump(1));
    REQUIRE(r.is_object());
    CHECK(r["changed"] == json{{"pellet-pellet.kinetic_friction", 0.25}});
    CHECK(r["conditions"] == json::array({"heap/p-0"}));  // the six photos are one condition
    CHECK(r["free"].empty());
    CHECK(r["n"] == 6);
    CHECK(r["dof"] == 6);
    CHECK(r["n_dem_runs"] == 3);
    CHECK(std::filesystem::exists(dir / "runs-extension-kinetic_friction.h5"));
    REQUIRE(r["photos"].size() == 6);
    for (const auto& ph : r["photos"])
      CHECK(ph["dem_extended_deg"].get<double>() < ph["dem_base_deg"].get<double>());
    CHECK(r["consistent"] == hidden);
    CHECK((r["p_base"].get<double>() >= 1e-3) == !hidden);
    // A heap cause's values were fitted in DEM heaps already: nothing is rerun.
    CHECK(calib::ExtensionOnHeaps(p, fit, extended, "cohesion", (dir / "runs").string(), o)
              .is_null());
    // A card with nothing diagnosed changes no heap: nothing is rerun.
    CHECK(calib::ExtensionOnHeaps(p, fit, {{"provenance", json::object()}}, "kinetic_friction",
                                  (dir / "runs").string(), o)
              .is_null());
  }
}
