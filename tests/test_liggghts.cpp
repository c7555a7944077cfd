// Cross-engine: the same drop run by LIGGGHTS 3.8 (Debian package), from a deck we generate,
// in the test itself (issue #3: drop COR within 0.01 of LIGGGHTS; heap angle within 1.5°).
#include <catch2/catch.hpp>

#include "burdencal/imaging/fit.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/liggghts.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::sim;

TEST_CASE("drop COR agrees with LIGGGHTS within 0.01 (same deck, same time step)",
          "[physics][liggghts]") {
  const nlohmann::json j = {
      {"format", "burdencal.card/1"},
      {"materials",
       {{"pellet", {{"density_kgm3", 3990}, {"youngs_modulus_pa", 5e7}, {"poisson_ratio", 0.24}}},
        {"steel", {{"density_kgm3", 7850}, {"youngs_modulus_pa", 2e11}, {"poisson_ratio", 0.3}}}}},
      {"pairs",
       {{"pellet-pellet",
         {{"restitution", 0.42}, {"static_friction", 0.65}, {"rolling_friction", 0.24}}},
        {"pellet-steel",
         {{"restitution", 0.62}, {"static_friction", 0.36}, {"rolling_friction", 0.1}}}}}};
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  for (const int surface : {0, 1}) {
    ScenarioOptions o;
    o.surface = surface;
    const DropResult ours = SimulateDrop(card, o, 0.3, 1);
    REQUIRE(ours.impacts.size() == 1);
    const auto dir = test::ScratchDir(fmt::format("liggghts-drop-{}", surface));
    WriteLiggghtsDropDeck(card, o, 0.3, ours.dt_s, ours.impacts[0].t_s + 0.02, dir.string());
    const std::string cmd = "cd " + dir.string() + " && liggghts -in in.drop > log.txt 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    const DropResult lig = ReadLiggghtsDrop(dir.string(), 0.007);
    REQUIRE(lig.impacts.size() >= 1);
    INFO("surface " << surface << ": ours " << ours.impacts[0].cor << ", LIGGGHTS "
                    << lig.impacts[0].cor);
    CHECK(std::abs(ours.impacts[0].cor - lig.impacts[0].cor) <= 0.01);
    CHECK(ours.impacts[0].v_in_mps == Approx(lig.impacts[0].v_in_mps).epsilon(1e-3));
    const double e = surface == 0 ? 0.42 : 0.62;
    CHECK(std::abs(lig.impacts[0].cor - e) <= 0.01);
  }
}

TEST_CASE(
    "heap angle of repose: our DEM and LIGGGHTS are equivalent within 1.5 deg, and a "
    "perturbed engine is not (Table 2: mu_s 0.4, mu_r 0.2)",
    "[physics][liggghts]") {
  // A 1 500-sphere heap is chaotic: the same filling run for a slightly different settling
  // time gave LIGGGHTS 25.0° once and 22.0° another time (ours spreads by ~1°). So each seed's
  // filling runs in both engines (LIGGGHTS from our filling, same steps), and equivalence is
  // claimed on the paired differences d = LIGGGHTS − ours: |d̄| + t₀.₉₅ se ≤ 1.5°. The same
  // fillings run by our engine with the rolling friction perturbed must fail that claim: the
  // test can fail.
  const bool mpi = std::system("command -v mpirun > /dev/null 2>&1") == 0;
  const std::vector<uint64_t> seeds = {1, 2, 3, 4, 5};
  auto heap = [&](double mu_r, uint64_t seed) {
    const nlohmann::json card_json = test::PelletSteelCard(0.42, 0.4, mu_r);
    const MaterialCard card = MaterialCard::FromJson(card_json, "card");
    ScenarioOptions o = test::HeapScenario();
    o.surface = 1;  // steel funnel and table
    HeapOptions h = test::HeapRun(1500);
    h.seed = seed;
    // Our heaps at the card are those of the Y vs Y / 10 test (test_heap_sim.cpp): one run.
    const HeapResult& r = test::SimulateHeapOnce(card_json, card, o, h);
    REQUIRE(r.at_rest);
    return std::make_pair(card, r);
  };
  std::vector<double> diff, diff_perturbed;
  double a_ours = 0;
  for (const uint64_t seed : seeds) {
    const auto [card, ours] = heap(0.2, seed);
    ScenarioOptions o = test::HeapScenario();
    o.surface = 1;
    const auto dir = test::ScratchDir(fmt::format("liggghts-heap-{}", seed));
    WriteLiggghtsHeapDeck(card, o, ours, dir.string());
    const std::string cmd = "cd " + dir.string() + " && " +
                            (mpi ? "mpirun --allow-run-as-root --oversubscribe -np 2 " : "") +
                            "liggghts -in in.heap > log.txt 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    const HeapResult lig = ReadLiggghtsHeap(dir.string());
    REQUIRE(lig.x.size() == 1500);
    const double ao = test::HeapAngleOf(ours.x, ours.radius, fmt::format("heap-ours-{}", seed));
    const double al = test::HeapAngleOf(lig.x, lig.radius, fmt::format("heap-lig-{}", seed));
    UNSCOPED_INFO("seed " << seed << ": ours " << ao << " deg, LIGGGHTS " << al << " deg");
    diff.push_back(al - ao);
    a_ours += ao / seeds.size();
    // The perturbation moves our heaps by ~3°, so three fillings show the failure.
    if (seed > 3) continue;
    const HeapResult perturbed = heap(0.2 * 1.3, seed).second;
    const double ap =
        test::HeapAngleOf(perturbed.x, perturbed.radius, fmt::format("heap-ours13-{}", seed));
    UNSCOPED_INFO("seed " << seed << ": ours at 1.3 mu_r " << ap << " deg");
    diff_perturbed.push_back(al - ap);
  }
  const double t = imaging::StudentT95(diff.size() - 1);
  const double tp = imaging::StudentT95(diff_perturbed.size() - 1);
  const test::MeanAndError d = test::MeanOf(diff), dp = test::MeanOf(diff_perturbed);
  INFO("LIGGGHTS − ours: " << d.mean << " ± " << d.se << " deg, bound "
                           << std::abs(d.mean) + t * d.se
                           << "; against ours at 1.3 mu_r: " << dp.mean << " ± " << dp.se
                           << ", bound " << std::abs(dp.mean) + tp * dp.se);
  CHECK(std::abs(d.mean) + t * d.se <= 1.5);
  CHECK(std::abs(dp.mean) + tp * dp.se > 1.5);
  CHECK(a_ours > 15);
}

TEST_CASE("SJKR cohesion in our LIGGGHTS decks: a resting pellet sinks to the same balance",
          "[physics][liggghts]") {
  // The drop deck of a cohesive card (k = 2e5 J/m^3 on pellet-steel) run by LIGGGHTS from
  // 0.1 mm: the pellet comes to rest at (4/3) E* sqrt(R) d^(3/2) = m g + k A (LIGGGHTS's
  // sjkr, A = pi 2 R d for a sphere on a plane to first order in d), as ours does
  // (test_sim.cpp). A deck that left the cohesion out would stop at the Hertz overlap, 40 %
  // shallower.
  const double r = 0.007, k = 2e5;
  nlohmann::json j = test::PelletSteelCard(0.3, 0.5, 0.1);
  j["pairs"]["steel-pellet"]["cohesion_energy_density_jm3"] = k;
  const MaterialCard card = MaterialCard::FromJson(j, "cohesion-card");
  ScenarioOptions o;
  o.surface = 1;
  const DropResult ours = SimulateDrop(card, o, 1e-4, 1);
  const auto dir = test::ScratchDir("liggghts-sjkr-rest");
  const std::string deck = WriteLiggghtsDropDeck(card, o, 1e-4, ours.dt_s, 0.1, dir.string());
  CHECK(test::Slurp(deck).find("cohesion sjkr") != std::string::npos);
  const std::string cmd = "cd " + dir.string() + " && liggghts -in in.drop > log.txt 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const DropResult lig = ReadLiggghtsDrop(dir.string(), r);
  REQUIRE(!lig.trajectory.empty());
  const double y_star = 1 / ((1 - 0.24 * 0.24) / 5e7 + (1 - 0.3 * 0.3) / 2e11);
  const double mg = 3990 * 4.0 / 3 * M_PI * r * r * r * 9.80665;
  auto balance = [&](double d) {
    return 4.0 / 3 * y_star * std::sqrt(r) * std::pow(d, 1.5) - k * M_PI * 2 * r * d - mg;
  };
  double lo = 1e-9, hi = 1e-3;
  for (int i = 0; i < 200; ++i) (balance(0.5 * (lo + hi)) > 0 ? hi : lo) = 0.5 * (lo + hi);
  const double expected = 0.5 * (lo + hi), overlap = r - lig.trajectory.back().x.z();
  INFO("LIGGGHTS overlap " << overlap << " m, balance " << expected << " m");
  CHECK(overlap == Approx(expected).epsilon(0.005));
  CHECK(std::abs(lig.trajectory.back().v.z()) < 1e-4);
}

TEST_CASE("rolling acceleration (EPSD2) agrees with LIGGGHTS within 1%", "[physics][liggghts]") {
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.42, 0.65, 0.24), "card");
  ScenarioOptions o;
  const RollResult ours = SimulateRoll(card, o, 30, 0.4);
  const auto dir = test::ScratchDir("liggghts-roll");
  WriteLiggghtsRollDeck(card, o, 30, ours.dt_s, 0.4, dir.string());
  const std::string cmd = "cd " + dir.string() + " && liggghts -in in.roll > log.txt 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const RollResult lig = ReadLiggghtsRoll(dir.string(), 0.007);
  INFO("accel ours " << ours.accel_mps2 << ", LIGGGHTS " << lig.accel_mps2);
  CHECK(std::abs(ours.accel_mps2 - lig.accel_mps2) < 0.01 * lig.accel_mps2);
  // Both against (5/7) g (sin θ − μr cos θ).
  const double want = 5.0 / 7.0 * 9.80665 * (0.5 - 0.24 * std::sqrt(3.0) / 2);
  CHECK(std::abs(lig.accel_mps2 - want) < 0.03 * want);
}

namespace {
// A tilt run by ours, then by LIGGGHTS from our deck (in.tilt in the scratch folder `name`) for
// as long as ours ran plus 0.3 s.
struct TiltInBoth {
  TiltResult ours, lig;
  std::filesystem::path dir;
};
TiltInBoth TiltInBothEngines(const MaterialCard& card, const ScenarioOptions& o, double start,
                             double rate, const std::string& name) {
  TiltResult ours = SimulateTilt(card, o, start, rate);
  const auto dir = test::ScratchDir(name);
  WriteLiggghtsTiltDeck(card, o, start, rate, ours.dt_s, ours.steps * ours.dt_s + 0.3,
                        dir.string());
  const std::string cmd = "cd " + dir.string() + " && liggghts -in in.tilt > log.txt 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  return {ours, ReadLiggghtsTilt(dir.string(), start, rate), dir};
}
}  // namespace

TEST_CASE("tilt: sliding onset agrees with LIGGGHTS within 0.1 deg, both at atan(mu_s)",
          "[physics][liggghts]") {
  // A glued pellet on steel, μs 0.5: onset at atan 0.5 = 26.57°. Our plane turns; in the
  // LIGGGHTS deck gravity turns (same quasi-static physics) and `fix nve` keeps it from rolling.
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.5, 0.5, 0.0), "card");
  ScenarioOptions o;
  o.surface = 1;
  const double truth = std::atan(0.5) * 180 / M_PI, start = truth - 2, rate = 4;
  const auto [ours, lig, dir] = TiltInBothEngines(card, o, start, rate, "liggghts-tilt");
  INFO("onset ours " << ours.onset_angle_deg << ", LIGGGHTS " << lig.onset_angle_deg << ", truth "
                     << truth);
  REQUIRE(lig.onset_angle_deg > 0);
  CHECK(std::abs(ours.onset_angle_deg - lig.onset_angle_deg) < 0.1);
  CHECK(std::abs(lig.onset_angle_deg - truth) < 0.5);
}

TEST_CASE("SJKR cohesion holds a tilted pellet past atan(mu_s) in both engines alike",
          "[physics][liggghts]") {
  // The glued pellet of the tilt test above on steel with an SJKR cohesion k = 2e5 J/m^3. The
  // cohesion pulls the pellet in, so the Hertz force that holds it is F_h = m g cos(theta) +
  // k A with A = 2 pi R delta and (4/3) Y* sqrt(R) delta^(3/2) = F_h; the Coulomb cap is
  // mu_s F_h (LIGGGHTS's sjkr: tangential_reduce off by default, the tangential model sees
  // F_h). It slips where m g sin(theta) = mu_s F_h: 51.6 deg here, not atan 0.5 = 26.6 deg. An
  // engine whose cap took F_h - k A = m g cos(theta) would slip at 26.6 deg.
  const double r = 0.007, k = 2e5, mu = 0.5;
  nlohmann::json j = test::PelletSteelCard(0.5, mu, 0.0);
  j["pairs"]["steel-pellet"]["cohesion_energy_density_jm3"] = k;
  const MaterialCard card = MaterialCard::FromJson(j, "cohesion-card");
  ScenarioOptions o;
  o.surface = 1;
  const double y_star = 1 / ((1 - 0.24 * 0.24) / 5e7 + (1 - 0.3 * 0.3) / 2e11);
  const double mg = 3990 * 4.0 / 3 * M_PI * r * r * r * 9.80665;
  // The Hertz force at the overlap where it balances m g cos(theta) + k A.
  auto hertz = [&](double theta) {
    double lo = 1e-9, hi = 1e-3;
    for (int i = 0; i < 200; ++i) {
      const double d = 0.5 * (lo + hi);
      const double f = 4.0 / 3 * y_star * std::sqrt(r) * std::pow(d, 1.5);
      (f - k * M_PI * 2 * r * d - mg * std::cos(theta) > 0 ? hi : lo) = d;
    }
    return 4.0 / 3 * y_star * std::sqrt(r) * std::pow(0.5 * (lo + hi), 1.5);
  };
  double lo = 0, hi = 1.2;
  for (int i = 0; i < 100; ++i) {
    const double t = 0.5 * (lo + hi);
    (mg * std::sin(t) - mu * hertz(t) > 0 ? hi : lo) = t;
  }
  const double truth = 0.5 * (lo + hi) * 180 / M_PI, start = truth - 2, rate = 4;
  const auto [ours, lig, dir] = TiltInBothEngines(card, o, start, rate, "liggghts-tilt-sjkr");
  CHECK(test::Slurp(dir / "in.tilt").find("cohesion sjkr") != std::string::npos);
  INFO("onset ours " << ours.onset_angle_deg << ", LIGGGHTS " << lig.onset_angle_deg << ", balance "
                     << truth);
  REQUIRE(lig.onset_angle_deg > 0);
  CHECK(truth > std::atan(mu) * 180 / M_PI + 5);
  CHECK(std::abs(ours.onset_angle_deg - lig.onset_angle_deg) < 0.1);
  CHECK(std::abs(lig.onset_angle_deg - truth) < 0.5);
  CHECK(std::abs(ours.onset_angle_deg - truth) < 0.5);
}

TEST_CASE("clump heap deck runs in LIGGGHTS: the same bodies and mass, a heap on the table",
          "[physics][liggghts]") {
  // LIGGGHTS fills the hopper itself (fix insert/pack of the multisphere template): the same
  // count, template and material; its Monte Carlo mass of the union must match ours.
  const nlohmann::json j = test::PelletCylinderSteelCard(0.42, 0.4, 0.2);
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  ScenarioOptions o = test::HeapScenario();
  o.surface = 1;
  const int n = 30;
  const HeapResult ours = SimulateHeap(card, o, test::HeapRun(n));
  REQUIRE(ours.at_rest);
  const auto dir = test::ScratchDir("liggghts-clump-heap");
  WriteLiggghtsHeapDeck(card, o, ours, dir.string());
  const std::string cmd = "cd " + dir.string() + " && liggghts -in in.heap > log.txt 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const std::string log = test::Slurp(dir / "log.txt");
  const auto at = log.find(fmt::format("inserted {} particle templates (mass ", n));
  REQUIRE(at != std::string::npos);
  const double mass = std::stod(log.substr(log.find("(mass ", at) + 6));
  const ClumpTemplate t = TemplateFor(card, 0);
  const double ours_mass = n * 3990 * t.union_props.volume;
  INFO("LIGGGHTS mass " << mass << " kg, ours " << ours_mass << " kg");
  CHECK(mass == Approx(ours_mass).epsilon(0.01));
  const HeapResult lig = ReadLiggghtsHeap(dir.string());
  REQUIRE(lig.x.size() == n * t.spheres.size());
  // Every body has left the hopper and lies on the table.
  double z_max = 0;
  for (const Vec3& x : lig.x) z_max = std::max(z_max, x.z());
  CHECK(z_max < ours.orifice_height_m);
}
