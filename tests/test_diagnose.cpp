// Discrepancy diagnosis (issue #12): the virtual lab hides one effect in a whole session (drops
// at two heights, rolls on two slopes, tilts), and `diagnose` must name it from the media alone
// (truth.json and .truth/ are deleted first) — and find nothing in control sessions.
#include <catch2/catch.hpp>
#include <filesystem>

#include "burdencal/calib/diagnosis.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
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
  // where the DEM has the piece, the extended run must explain the measured observables.
  const json& v = d.verification;
  REQUIRE(v.is_object());
  CHECK(v["cause"] == cause);
  if (cause == "air_drag" || cause == "rolling_damping") {
    REQUIRE(v.contains("chi2_extended"));
    const double n = v["n"].get<double>();
    CHECK(n >= 4);
    CHECK(v["chi2_base"].get<double>() > n + 3 * std::sqrt(2 * n));
    CHECK(v["chi2_extended"].get<double>() < 0.3 * v["chi2_base"].get<double>());
  } else {
    CHECK(v.contains("skipped"));
  }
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
  const json card = io::ReadJsonFile(dir / "o3" / "card.json");
  CHECK(card["format"] == "burdencal.card/1");
  CHECK(card["pairs"]["pellet-pellet"]["restitution"].get<double>() ==
        Approx(drop["cor_first"].get<double>()).margin(0.002));
}
