// sim/ heaps: porosity boxes, repeatability, and the thesis's μs trend (Fig. 27).
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/datasets/side_view.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/liggghts.h"
#include "burdencal/sim/scenarios.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::sim;

namespace {
MaterialCard PelletCard(double mu_s, double mu_r) {
  return MaterialCard::FromJson(test::PelletSteelCard(0.42, mu_s, mu_r), "card");
}

double HeapAngle(const HeapResult& h, const std::string& name) {
  return test::HeapAngleOf(h.x, h.radius, name);
}
}  // namespace

TEST_CASE("box porosity counts whole and partial spheres (Eq. 15)", "[unit]") {
  const std::vector<Vec3> x = {Vec3(0.5, 0.5, 0.5)};
  const std::vector<double> r = {0.2};
  const double vs = 4.0 / 3.0 * M_PI * 0.008;
  CHECK(BoxPorosity(x, r, Vec3(0, 0, 0), Vec3(1, 1, 1)) == Approx(1 - vs).epsilon(0.005));
  // Cut through the centre: half the sphere is inside.
  CHECK(BoxPorosity(x, r, Vec3(0, 0, 0), Vec3(0.5, 1, 1)) ==
        Approx(1 - 0.5 * vs / 0.5).epsilon(0.01));
  CHECK(BoxPorosity(x, r, Vec3(2, 2, 2), Vec3(3, 3, 3)) == 1.0);
}

TEST_CASE("the hopper holds every particle however wide the filling's pitch", "[unit]") {
  // The coarse class of a size distribution of width w fills at d (1 + sqrt(3) w) in a hopper
  // sized by the mean diameter d (a seed-1 fit at w 0.27 with 4 900 spheres failed here).
  const double d = 0.014;
  for (int n : {500, 3000, 4900, 8000})
    for (double w : {0.0, 0.1, 0.2, 0.27, 0.3, 0.4, 0.5}) {
      const double fill_d = d * (1 + std::sqrt(3.0) * w);
      const HeapGeometry g = HeapGeometryFor(n, d, M_PI / 6 * d * d * d, fill_d);
      INFO("n " << n << ", w " << w);
      CHECK(FillHopper(g, n, fill_d, 1, "card").size() == static_cast<size_t>(n));
      // No taller than one layer beyond the volume estimate's 15 % margin and 4 layers.
      const double pitch = 1.05 * fill_d, rr = g.r_hopper - 0.5 * fill_d;
      CHECK(g.tube_height < 1.3 * n * std::pow(pitch, 3) / (M_PI * rr * rr) + 5 * fill_d);
    }
  FunnelSpec lab;
  lab.outlet_radius_m = 0.03, lab.outlet_height_m = 0.2, lab.half_angle_deg = 30;
  lab.top_radius_m = 0.08;
  const HeapGeometry g = HeapGeometryFor(lab, 3000, 1.5 * d);
  CHECK(FillHopper(g, 3000, 1.5 * d, 1, "card").size() == 3000u);
}

TEST_CASE("a heap repeats bit for bit for a fixed seed and thread count", "[physics]") {
  ScenarioOptions o = test::HeapScenario();
  HeapOptions h = test::HeapRun(300);
  h.max_time_s = 1.0;
  const HeapResult a = SimulateHeap(PelletCard(0.4, 0.2), o, h);
  const HeapResult b = SimulateHeap(PelletCard(0.4, 0.2), o, h);
  REQUIRE(a.x.size() == b.x.size());
  bool same = true;
  for (size_t i = 0; i < a.x.size(); ++i) same &= a.x[i] == b.x[i];
  CHECK(same);
  h.seed = 2;
  const HeapResult c = SimulateHeap(PelletCard(0.4, 0.2), o, h);
  CHECK_FALSE(c.x[0] == a.x[0]);  // the seed matters, so the check above can fail
}

// Thesis §4.1.3, Fig. 27: "when μs changes from 0.01 to 0.4, the angle of repose of heaps of
// spherical [...] particles increased by about 20°". The claim kept here: the rise at μr 0.2 is
// 20° ± 6° in the height/base reading (the one reading that a heap as flat as μs 0.01 leaves:
// two sphere layers), from the particles and from the side views, and the flat heap's photo is
// measured, not refused. The table holds μs 0.5 in both (the particle–particle μs is the
// variable): on a table as slippery as μs 0.01 the bottom layer slides away (a monolayer
// 0.6 m wide), which no lab table does.
TEST_CASE(
    "sphere heaps rise by about 20 deg from mu_s 0.01 to 0.4 at mu_r 0.2 (thesis Fig. 27); "
    "the flat heap is measured",
    "[physics]") {
  ScenarioOptions o = test::HeapScenario();
  o.surface = 1;  // the steel table and funnel
  auto run = [&](double mu_s) {
    nlohmann::json j = test::PelletSteelCard(0.42, mu_s, 0.2);
    j["pairs"]["steel-pellet"]["static_friction"] = 0.5;
    return SimulateHeap(MaterialCard::FromJson(j, "card"), o, test::HeapRun(1500));
  };
  const HeapResult flat = run(0.01), steep = run(0.4);
  CHECK(steep.at_rest);
  auto particles = [](const HeapResult& h) {
    return calib::HeapBulkJson(h, 0.014)["angle_height_base_deg"].get<double>();
  };
  // The side views' readings, over the four azimuths of HeapAngleOf.
  auto views = [](const HeapResult& h, const std::string& name, double* flanks) {
    double hb = 0, fl = 0;
    for (const auto& v : test::SimulatedHeapOf(h.x, h.radius, name).views)
      hb += std::atan2(2 * v.height_mm, v.base_mm) * 180 / M_PI / 4, fl += v.angle_deg / 4;
    *flanks = fl;
    return hb;
  };
  double flanks_flat = 0, flanks_steep = 0;
  const double photo_flat = views(flat, "fig27-flat", &flanks_flat);
  const double photo_steep = views(steep, "fig27-steep", &flanks_steep);
  const double part_flat = particles(flat), part_steep = particles(steep);
  INFO("height/base from the particles: "
       << part_flat << " -> " << part_steep << " deg; from the side views: " << photo_flat << " -> "
       << photo_steep << " deg; flanks " << flanks_flat << " -> " << flanks_steep << " deg");
  CHECK(std::abs(part_steep - part_flat - 20) <= 6);
  CHECK(std::abs(photo_steep - photo_flat - 20) <= 6);
  CHECK(photo_flat > 0);
  CHECK(photo_flat < 10);
  CHECK(flanks_steep > 15);
  CHECK(flanks_steep < 40);
}

TEST_CASE("a heap of cylinder clumps comes to rest with rigid, union-counted particles",
          "[physics]") {
  nlohmann::json j = test::PelletSteelCard(0.42, 0.4, 0.2);
  j["materials"]["pellet"]["shape"] = {
      {"kind", "cylinder"}, {"diameter_m", 0.014}, {"height_m", 0.010}};
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  ScenarioOptions o = test::HeapScenario();
  HeapOptions h = test::HeapRun(250);
  const HeapResult r = SimulateHeap(card, o, h);
  CHECK(r.at_rest);
  REQUIRE(r.n_particles == 250);
  REQUIRE(r.x.size() == 250 * 18);
  // Members of one clump stay within the cylinder's bounding sphere (8.6 mm) of each other's
  // centre: the body is rigid.
  const ClumpTemplate t = TemplateFor(card, 0);
  double worst = 0;
  for (int p = 0; p < r.n_particles; ++p) {
    Vec3 c = Vec3::Zero();
    for (int k = 0; k < 18; ++k) c += r.x[p * 18 + k];
    c /= 18;
    for (int k = 0; k < 18; ++k) worst = std::max(worst, (r.x[p * 18 + k] - c).norm());
  }
  CHECK(worst < BoundingRadius(t));
  double cn = 0;
  for (int c : r.coordination) cn += c;
  cn /= r.n_particles;
  // A small box at the heap's foot centre: union porosity of a random cylinder packing.
  const double p = BoxPorosity(r.x, r.radius, Vec3(-0.02, -0.02, 0), Vec3(0.02, 0.02, 0.012));
  INFO("coordination " << cn << ", porosity " << p);
  CHECK(cn > 1.5);  // a small heap: many particles lie in one layer on the table
  CHECK(cn < 8.0);
  CHECK(p > 0.25);
  CHECK(p < 0.6);
}

// The reduced Young's modulus is a choice (it sets the time step); the heap must not depend on
// it. The claim is that the cards' 5e7 Pa already sits on the stiff plateau: ten times softer
// (5e6 Pa, overlaps 4.6 times deeper) leaves the angle equivalent within 1.5° (the cross-engine
// claim's tolerance): paired by filling, |d̄| + t₀.₉₅ se ≤ 1.5°. Heaps are chaotic — 1 500-sphere
// heaps of one filling spread by ~1.2° in their four-view means — so ten pairs are needed for
// that bound (four bounded it to 2.2°). The test's power: Y / 10 at 2 μr (three fillings; at
// 1.3 μr the rise, +0.9 ± 0.9°, is within the tolerance at μs 0.4) differs from Y by more than
// 1.5° in its mean alone, so its bound cannot pass. (The softer side
// costs a third of the steps of the stiffer one.) The heaps stand on the steel table of the
// cross-engine test (test_liggghts.cpp), whose fillings 1-5 at Y are these: run once per process.
// Measured (2026-12-22): Y/10 − Y −0.31 ± 0.34°, bound 0.94°; Y/10 at 2 μr +4.3 ± 0.8°.
TEST_CASE(
    "heap angle is equivalent within 1.5 deg between the cards' Y and Y / 10, and a "
    "perturbed card is not",
    "[physics]") {
  std::vector<double> diff, diff_perturbed;
  double mean_card = 0, dt[2] = {0, 0};
  auto angle_of = [&](uint64_t seed, double youngs_scale, double mu_r, const std::string& name,
                      double* dt_s) {
    ScenarioOptions o = test::HeapScenario();
    o.sim.youngs_scale = youngs_scale;
    o.surface = 1;  // steel funnel and table: the cross-engine test's heaps, shared with it
    HeapOptions h = test::HeapRun(1500);
    h.seed = seed;
    const nlohmann::json card = test::PelletSteelCard(0.42, 0.4, mu_r);
    const HeapResult& r = test::SimulateHeapOnce(card, MaterialCard::FromJson(card, "card"), o, h);
    CHECK(r.at_rest);
    if (dt_s) *dt_s = r.dt_s;
    return HeapAngle(r, name);
  };
  const int n = 10;
  for (uint64_t seed = 1; seed <= n; ++seed) {
    const double stiff = angle_of(seed, 1, 0.2, fmt::format("heap-y-{}", seed), &dt[0]);
    const double soft = angle_of(seed, 0.1, 0.2, fmt::format("heap-y10-{}", seed), &dt[1]);
    UNSCOPED_INFO("seed " << seed << ": Y " << stiff << " deg, Y/10 " << soft << " deg");
    diff.push_back(soft - stiff);
    mean_card += stiff / n;
    if (seed <= 3)
      diff_perturbed.push_back(
          angle_of(seed, 0.1, 0.4, fmt::format("heap-y10-p-{}", seed), nullptr) - stiff);
  }
  auto bound_of = [](const std::vector<double>& v, test::MeanAndError* d) {
    *d = test::MeanOf(v);
    return std::abs(d->mean) + imaging::StudentT95(static_cast<int>(v.size()) - 1) * d->se;
  };
  test::MeanAndError d, p;
  const double bound = bound_of(diff, &d), bound_perturbed = bound_of(diff_perturbed, &p);
  INFO("Y/10 - Y: " << d.mean << " ± " << d.se << " deg; bound " << bound << " deg; Y/10 at 2 "
                    << "mu_r - Y: " << p.mean << " ± " << p.se << ", bound " << bound_perturbed);
  CHECK(bound <= 1.5);
  CHECK(std::abs(p.mean) > 1.5);
  CHECK(bound_perturbed > 1.5);
  CHECK(mean_card > 15);
  CHECK(dt[1] == Approx(dt[0] * std::sqrt(10.0)).epsilon(1e-6));  // t_R ∝ Y^-½
}

TEST_CASE("heap checkpoint: stopped while settling and while flowing, continued to the same bits",
          "[physics]") {
  // Clumps, so the bodies' orientations and momenta go through the checkpoint too.
  const nlohmann::json j = test::PelletCylinderSteelCard(0.42, 0.4, 0.2);
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  ScenarioOptions o = test::HeapScenario();
  o.surface = 1;
  const HeapOptions h = test::HeapRun(40);
  const HeapResult full = SimulateHeap(card, o, h);
  REQUIRE(full.at_rest);
  const auto path = test::ScratchDir("heap-checkpoint") / "heap.ckpt";
  std::filesystem::remove(path);
  HeapOptions part = h;
  part.checkpoint = path.string();
  part.checkpoint_every_s = 0.1;
  part.stop_at_s = 0.5 * full.gate_open_s;
  const HeapResult settling = SimulateHeap(card, o, part);
  CHECK(settling.stopped);
  part.stop_at_s = full.gate_open_s + 0.2;
  const HeapResult flowing = SimulateHeap(card, o, part);
  CHECK(flowing.stopped);
  CHECK(flowing.gate_open_s == full.gate_open_s);
  part.stop_at_s = 0;
  const HeapResult rest = SimulateHeap(card, o, part);
  REQUIRE(!rest.stopped);
  CHECK(rest.at_rest);
  CHECK(rest.steps == full.steps);
  REQUIRE(rest.x.size() == full.x.size());
  double worst = 0;
  for (size_t i = 0; i < full.x.size(); ++i)
    worst = std::max(worst, (rest.x[i] - full.x[i]).norm());
  CHECK(worst == 0.0);
  // The checkpoint belongs to this heap only.
  HeapOptions other = part;
  other.n_particles = 41;
  CHECK_THROWS_WITH(SimulateHeap(card, o, other),
                    Catch::Contains("checkpoint is not of this heap"));
  nlohmann::json j2 = j;
  j2["pairs"]["pellet-pellet"]["static_friction"] = 0.41;
  const MaterialCard card2 = MaterialCard::FromJson(j2, "card");
  CHECK_THROWS_WITH(SimulateHeap(card2, o, part),
                    Catch::Contains("checkpoint is not of this heap"));
}

// A sphere size distribution (card `shape.size_distribution`, mass fractions): the heap holds
// the classes in exact counts (number fraction ∝ mass fraction / d³), and each sphere's own
// size acts in the contacts. Claims: every class's mass fraction in the heap equals the card's
// within one particle's share; at rest no two spheres overlap by more than 1 % of their radii
// sum (a contact law using one radius for all would let an 18 mm sphere sink 2 mm into its
// neighbours, 12 % of the sum); and the LIGGGHTS deck of the same heap places the same
// diameters. (Measured on the way, not claimed: this 800-sphere heap, released at once from
// the funnel, does not segregate by size — mean diameter 12.76 mm in the core, 12.51 mm in the
// outer ring.)
TEST_CASE(
    "a heap of a size distribution: exact class counts, contacts by each sphere's own "
    "radius, the same spheres in the LIGGGHTS deck",
    "[physics]") {
  nlohmann::json j = test::PelletSteelCard(0.42, 0.4, 0.2);
  j["materials"]["pellet"]["shape"] = {{"kind", "sphere"},
                                       {"size_distribution",
                                        {{{"diameter_m", 0.010}, {"mass_fraction", 0.25}},
                                         {{"diameter_m", 0.014}, {"mass_fraction", 0.40}},
                                         {{"diameter_m", 0.018}, {"mass_fraction", 0.35}}}}};
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  CHECK(card.material(0).diameter_m == Approx(0.25 * 0.010 + 0.40 * 0.014 + 0.35 * 0.018));
  const HeapResult r = SimulateHeap(card, test::HeapScenario(), test::HeapRun(800));
  REQUIRE(r.at_rest);
  REQUIRE(r.radius.size() == 800);
  // Mass fractions at rest, per class.
  const double d[3] = {0.010, 0.014, 0.018}, f[3] = {0.25, 0.40, 0.35};
  double mass[3] = {0, 0, 0}, total = 0;
  for (double rad : r.radius) {
    int k = -1;
    for (int c = 0; c < 3; ++c)
      if (std::abs(2 * rad - d[c]) < 1e-9) k = c;
    REQUIRE(k >= 0);
    mass[k] += rad * rad * rad, total += rad * rad * rad;
  }
  for (int c = 0; c < 3; ++c) {
    INFO("class " << d[c] << " m: mass fraction " << mass[c] / total << " (card " << f[c] << ")");
    CHECK(std::abs(mass[c] / total - f[c]) <= 0.125 * d[c] * d[c] * d[c] / total);
  }
  // Overlaps at rest, each pair by its own radii.
  double worst = 0;
  for (size_t a = 0; a < r.x.size(); ++a)
    for (size_t b = a + 1; b < r.x.size(); ++b) {
      const double sum = r.radius[a] + r.radius[b];
      worst = std::max(worst, (sum - (r.x[a] - r.x[b]).norm()) / sum);
    }
  INFO("largest overlap at rest: " << 100 * worst << " % of the radii sum");
  CHECK(worst < 0.01);
  // The LIGGGHTS deck: heap.data lists each filled sphere with its own diameter.
  const auto dir = test::ScratchDir("heap-psd-deck");
  WriteLiggghtsHeapDeck(card, test::HeapScenario(), r, dir.string());
  std::ifstream data(dir / "heap.data");
  std::string line;
  while (std::getline(data, line) && line != "Atoms") {
  }
  std::getline(data, line);
  std::vector<double> deck;
  for (int id, type; data >> id >> type;) {
    double dia, rho, x, y, z;
    data >> dia >> rho >> x >> y >> z;
    deck.push_back(dia);
  }
  REQUIRE(deck.size() == r.initial_radius.size());
  for (size_t i = 0; i < deck.size(); ++i) CHECK(deck[i] == Approx(2 * r.initial_radius[i]));
}
