// sim/: contact physics validated against analytic truth (issue #3, "Validation").
#include <catch2/catch.hpp>
#include <cmath>

#include "burdencal/constants.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/scenarios.h"
#include "burdencal/sim/step_restitution.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::sim;

namespace {
MaterialCard Card(double e, double mu_s, double mu_r) {
  return MaterialCard::FromJson(test::PelletSteelCard(e, mu_s, mu_r), "test-card");
}
constexpr double kG = 9.80665;
}  // namespace

TEST_CASE("card: pair keys in either order, bad values name the field", "[unit]") {
  const MaterialCard c = Card(0.5, 0.4, 0.1);
  CHECK(c.Pair(0, 1).restitution == 0.5);
  CHECK(c.Pair(1, 0).static_friction == 0.4);
  nlohmann::json bad = {
      {"format", "burdencal.card/1"},
      {"materials",
       {{"a", {{"density_kgm3", 1000}, {"youngs_modulus_pa", 1e7}, {"poisson_ratio", 0.3}}}}},
      {"pairs", {{"a-a", {{"restitution", 1.2}, {"static_friction", 0.5}}}}}};
  CHECK_THROWS_WITH(MaterialCard::FromJson(bad, "c.json"),
                    Catch::Contains("c.json: pairs.a-a.restitution = 1.2"));
  bad["pairs"] = {{"a-b", {{"restitution", 0.5}, {"static_friction", 0.5}}}};
  CHECK_THROWS_WITH(MaterialCard::FromJson(bad, "c.json"), Catch::Contains("unknown material 'b'"));
}

TEST_CASE("card: a sphere size distribution, its number fractions and its errors", "[unit]") {
  nlohmann::json j = test::PelletSteelCard(0.5, 0.4, 0.1);
  auto& shape = j["materials"]["pellet"]["shape"];
  shape = {{"kind", "sphere"},
           {"size_distribution",
            {{{"diameter_m", 0.01}, {"mass_fraction", 0.5}},
             {{"diameter_m", 0.02}, {"mass_fraction", 0.5}}}}};
  const MaterialCard c = MaterialCard::FromJson(j, "c.json");
  const Material& m = c.material(c.MaterialIndex("pellet", "t"));
  REQUIRE(m.size_classes.size() == 2);
  CHECK(m.diameter_m == Approx(0.015));  // the mass-mean diameter when none is given
  // Equal masses: eight small spheres per large one.
  const std::vector<double> nf = m.SizeClassNumberFractions();
  CHECK(nf[0] == Approx(8.0 / 9));
  CHECK(nf[1] == Approx(1.0 / 9));
  auto refused = [&](const nlohmann::json& sh, const std::string& what) {
    nlohmann::json k = j;
    k["materials"]["pellet"]["shape"] = sh;
    CHECK_THROWS_WITH(MaterialCard::FromJson(k, "c.json"),
                      Catch::Contains("c.json") && Catch::Contains(what));
  };
  nlohmann::json sh = shape;
  sh["size_distribution"][1]["mass_fraction"] = 0.4;
  refused(sh, "materials.pellet.shape.size_distribution: the mass fractions sum to 0.9, not 1");
  sh = shape;
  sh["size_distribution"][1]["diameter_m"] = 0.01;
  refused(sh, "size_distribution[1]: diameter 0.01 appears twice");
  sh = shape;
  sh["size_distribution"][0].erase("diameter_m");
  refused(sh, "materials.pellet.shape.size_distribution[0].diameter_m is missing");
  sh = shape;
  sh["size_distribution"] = nlohmann::json::array();
  refused(sh, "must be a list of 1 to 64 classes");
  sh = shape;
  sh["kind"] = "cylinder", sh["diameter_m"] = 0.014;
  refused(sh, "size_distribution is for spheres only");
}

TEST_CASE("one normal impact: rebound COR equals the input e within 0.01", "[physics]") {
  for (const double e : {0.2, 0.42, 0.62, 0.9}) {
    for (const int surface : {0, 1}) {  // particle plate (pellet), steel plate
      ScenarioOptions o;
      o.surface = surface;
      const DropResult r = SimulateDrop(Card(e, 0.5, 0.1), o, 0.2, 1);
      REQUIRE(r.impacts.size() == 1);
      INFO("e = " << e << " surface " << surface << ": " << r.impacts[0].cor);
      CHECK(std::abs(r.impacts[0].cor - e) <= 0.01);
      CHECK(r.impacts[0].v_in_mps == Approx(std::sqrt(2 * kG * 0.2)).epsilon(0.002));
    }
  }
}

namespace {
// Head-on impacts at step fraction `f` of the Rayleigh time, no gravity, at closing speed v:
// pellet on pellet (wall = false) or a pellet on the steel plate. The rebound over the
// approach speed, for `phases` first-touch phases spread over one step's travel. Returns
// {mean, standard error}.
std::pair<double, double> SteppedCor(double e, double f, double v, bool wall, double v_ref,
                                     int phases = 32) {
  SimOptions so;
  so.gravity = Vec3::Zero();
  so.rayleigh_fraction = f;
  so.restitution_reference_speed_mps = v_ref;
  const MaterialCard card = Card(e, 0.5, 0.1);
  const double r = 0.007;
  std::vector<double> cor;
  // The world's step: the fraction of the pellet's Rayleigh time (the plate is a wall).
  const Material& pellet = card.material(0);
  const double dt =
      f * RayleighTime(r, pellet.density_kgm3, pellet.youngs_modulus_pa, pellet.poisson_ratio);
  for (int k = 0; k < phases; ++k) {
    World w(card, so);
    // The gap closes in about 200 steps; the phases shift first touch across one step.
    const double gap = v * dt * (200 + (k + 0.5) / phases);
    if (wall) {
      PlaneWall plate;
      plate.material = 1;
      w.AddPlane(plate);
      w.AddSphere({Vec3(0, 0, r + gap), Vec3(0, 0, -v), Vec3::Zero(), r, 0});
    } else {
      w.AddSphere({Vec3(-r - gap / 2, 0, 0), Vec3(v / 2, 0, 0), Vec3::Zero(), r, 0});
      w.AddSphere({Vec3(r + gap / 2, 0, 0), Vec3(-v / 2, 0, 0), Vec3::Zero(), r, 0});
    }
    bool touched = false;
    for (int step = 0; step < 100000; ++step) {
      w.Step();
      if (w.contact_count() > 0)
        touched = true;
      else if (touched)
        break;
    }
    REQUIRE(touched);
    cor.push_back(wall ? w.v(0).z() / v : (w.v(1).x() - w.v(0).x()) / v);
  }
  const test::MeanAndError m = test::MeanOf(cor);
  return {m.mean, m.se};
}
}  // namespace

TEST_CASE(
    "at the heap step a damped Hertz impact rebounds with the card's e (step-corrected "
    "damping)",
    "[physics]") {
  // Truth: the card's e, the rebound of the continuous Hertz dashpot. Stepped at 0.15 t_R
  // without the correction the rebound falls short (7 % at e = 0.2, measured below); with it the
  // claim is |COR − e| + 1.645 se <= 1 % of e at the reference speed (0.5 m/s) and, since the
  // stepped loss grows with speed (the contact takes fewer steps), <= 3 % of e for e = 0.2 and
  // 1.5 % for e >= 0.35 from 0.1 to 2 m/s.
  for (const bool wall : {false, true})
    for (const double e : {0.2, 0.35, 0.5, 0.8})
      for (const double v : {0.1, 0.5, 2.0}) {
        const auto [cor, se] = SteppedCor(e, 0.15, v, wall, 0.5);
        const double tol = v == 0.5 ? 0.01 : (e < 0.3 ? 0.03 : 0.015);
        INFO((wall ? "on the plate" : "pellet-pellet")
             << ", e " << e << ", v " << v << " m/s: COR " << cor << " ± " << se);
        CHECK(std::abs(cor - e) + 1.645 * se <= tol * e);
      }
  // The defect the correction removes: the continuous β at this step.
  const auto [raw, raw_se] = SteppedCor(0.2, 0.15, 0.5, false, 0.0);
  INFO("uncorrected e 0.2 at 0.5 m/s: COR " << raw << " ± " << raw_se);
  CHECK(0.2 - raw - 1.645 * raw_se > 0.01 * 0.2 * 4);
}

TEST_CASE("the stepped Hertz impact model: the continuous limit and the corrected beta", "[unit]") {
  // A finely stepped impact rebounds with the continuous dashpot's e (contact.h's β law).
  for (const double e : {0.2, 0.5, 0.9})
    CHECK(SteppedHertzRestitution(HertzBeta(e), 1e-3, 4) == Approx(e).margin(2e-3));
  CHECK(RestitutionOfBeta(HertzBeta(0.37)) == Approx(0.37).epsilon(1e-12));
  // The corrected β damps less, and its stepped rebound is e.
  const double beta = StepCorrectedBeta(0.2, 0.18);
  CHECK(beta > HertzBeta(0.2));
  CHECK(SteppedHertzRestitution(beta, 0.18) == Approx(0.2).margin(1e-6));
  CHECK(StepCorrectedBeta(0.2, 1e-4) == HertzBeta(0.2));
}

TEST_CASE("sliding onset on a tilting plane at tan(theta) = mu_s within 0.5 degree", "[physics]") {
  for (const double mu : {0.3, 0.65, 0.9}) {
    ScenarioOptions o;
    o.surface = 1;
    const double onset = std::atan(mu) * 180 / M_PI;
    const TiltResult r = SimulateTilt(Card(0.5, mu, 0.0), o, onset - 2.0, 2.0);
    INFO("mu_s " << mu << ": onset " << r.onset_angle_deg << " deg, truth " << onset);
    CHECK(std::abs(r.onset_angle_deg - onset) <= 0.5);
  }
}

TEST_CASE("rolling: below the threshold the sphere stops, above it a = (5/7) g (sin - mu_r cos)",
          "[physics]") {
  const double th = 30 * M_PI / 180;
  for (const double mu_r : {0.05, 0.24, 0.4}) {
    ScenarioOptions o;
    const RollResult r = SimulateRoll(Card(0.5, 0.8, mu_r), o, 30.0, 0.4);
    const double expected = 5.0 / 7.0 * kG * (std::sin(th) - mu_r * std::cos(th));
    INFO("mu_r " << mu_r << ": a = " << r.accel_mps2 << ", expected " << expected);
    CHECK(r.rolls);
    CHECK(r.accel_mps2 == Approx(expected).epsilon(0.03));
  }
  ScenarioOptions o;
  const RollResult stuck = SimulateRoll(Card(0.5, 0.8, 0.7), o, 30.0, 0.4);  // mu_r > tan 30°
  CHECK_FALSE(stuck.rolls);
  CHECK(std::abs(stuck.s_m.back()) < 1e-3);
}

TEST_CASE(
    "with e = 1 and no friction, energy is conserved to O(dt^2) at the heap step, inside "
    "contacts too",
    "[physics]") {
  // Three spheres bouncing on a floor and off each other, elastic (e = 1), frictionless. Total
  // energy = kinetic + potential + the Hertz elastic energy of every contact, read after every
  // step, in contact or not. Velocity Verlet's energy error is at least O(dt²): halving the
  // step must divide the worst error by at least 3 (order >= 1.6; it measures about 3 here,
  // the error of a contact's first overlap, ∝ (v dt)^(5/2), adding to Verlet's), and at the
  // production step 0.15 t_R (18 steps per contact at 1 m/s) the worst error over 1e5 steps
  // stays below 1 %.
  auto worst_error = [](double fraction, long steps, int* contact_steps) {
    SimOptions so;
    so.rayleigh_fraction = fraction;
    so.contact.tangential = "off";
    so.contact.rolling = "off";
    const MaterialCard card = Card(1.0, 0.0, 0.0);
    World w(card, so);
    w.AddSphere({Vec3(0, 0, 0.03), Vec3(0.1, 0, 0), Vec3::Zero(), 0.007, 0});
    w.AddSphere({Vec3(0.004, 0.002, 0.07), Vec3(0, 0, -0.5), Vec3::Zero(), 0.007, 0});
    w.AddSphere({Vec3(-0.02, 0.0, 0.05), Vec3(0.3, 0, 0.2), Vec3::Zero(), 0.007, 0});
    PlaneWall floor;
    floor.material = 1;
    w.AddPlane(floor);
    auto total = [&] { return w.KineticEnergy() + w.PotentialEnergy() + w.ElasticEnergy(); };
    const double e0 = total();
    double worst = 0;
    *contact_steps = 0;
    for (long s = 0; s < steps; ++s) {
      w.Step();
      *contact_steps += w.contact_count() > 0;
      worst = std::max(worst, std::abs(total() - e0) / e0);
    }
    return worst;
  };
  int coarse_contacts = 0, fine_contacts = 0;
  const double coarse = worst_error(0.15, 100000, &coarse_contacts);
  const double fine = worst_error(0.075, 200000, &fine_contacts);  // the same simulated time
  const double order = std::log2(coarse / fine);
  INFO("worst relative error " << coarse << " at 0.15 t_R (" << coarse_contacts
                               << " steps in contact), " << fine << " at 0.075 t_R ("
                               << fine_contacts << "): order " << order);
  CHECK(coarse_contacts > 1000);  // the spheres really collided, with the floor and each other
  CHECK(coarse < 0.01);
  CHECK(order >= 1.6);
}

TEST_CASE("a bottom lowered at a set speed carries a resting sphere down and stops", "[physics]") {
  const MaterialCard card = Card(0.5, 0.5, 0.1);
  World w(card, FineSimOptions());
  PlaneWall bottom;
  bottom.material = 1;
  w.AddPlane(bottom);
  w.AddSphere({Vec3(0, 0, 0.007), Vec3::Zero(), Vec3::Zero(), 0.007, 0});
  w.Advance(0.05);  // settle on the plate
  const double z0 = w.x(0).z();
  // The same sphere at its resting height on a plate lowered at 0.05 m/s for 0.4 s (2 cm).
  World m(card, FineSimOptions());
  bottom.velocity = Vec3(0, 0, -0.05);
  bottom.move_until = 0.4;
  m.AddPlane(bottom);
  m.AddSphere({Vec3(0, 0, z0), Vec3::Zero(), Vec3::Zero(), 0.007, 0});
  m.Advance(0.2);
  // Lowered slower than free fall: the sphere rides the plate, at the plate's speed.
  CHECK(m.v(0).z() == Approx(-0.05).margin(0.002));
  CHECK(m.contact_count() == 1);
  m.Advance(0.4);
  CHECK(m.WallAt(0, m.time()).point.z() == Approx(-0.02).margin(1e-9));
  CHECK(m.x(0).z() == Approx(z0 - 0.02).margin(1e-5));
  CHECK(std::abs(m.v(0).z()) < 1e-3);
}

TEST_CASE("sphere-sphere impacts through the pair kernel: COR = e, momenta conserved",
          "[physics]") {
  // Two equal pellets, no gravity. Head on: the relative rebound speed over the approach speed
  // is e. Oblique, with friction and rolling resistance: the tangential force and the rolling
  // torque act in equal and opposite pairs, so linear momentum and the angular momentum about
  // the origin (orbital + spin) are conserved, while spin is produced.
  SimOptions so;
  so.gravity = Vec3::Zero();
  so.rayleigh_fraction = 0.02;
  const double r = 0.007;
  for (const double e : {0.2, 0.5, 0.9}) {
    const MaterialCard card = Card(e, 0.5, 0.2);
    World w(card, so);
    w.AddSphere({Vec3(-0.0071, 0, 0), Vec3(0.5, 0, 0), Vec3::Zero(), r, 0});
    w.AddSphere({Vec3(0.0071, 0, 0), Vec3(-0.5, 0, 0), Vec3::Zero(), r, 0});
    w.Advance(0.01);
    const double cor = (w.v(1).x() - w.v(0).x()) / 1.0;
    INFO("e " << e << ": COR " << cor);
    CHECK(std::abs(cor - e) < 0.01);
    CHECK(std::abs(w.v(0).x() + w.v(1).x()) < 1e-12);
  }
  const MaterialCard card = Card(0.5, 0.5, 0.2);
  World w(card, so);
  w.AddSphere({Vec3(-0.0071, 0.004, 0), Vec3(0.5, 0, 0.1), Vec3(0, 0, 20), r, 0});
  w.AddSphere({Vec3(0.0071, -0.004, 0.001), Vec3(-0.5, 0, 0), Vec3(5, 0, 0), r, 0});
  auto momentum = [&] { return Vec3(w.mass(0) * w.v(0) + w.mass(1) * w.v(1)); };
  auto angular = [&] {
    Vec3 l = Vec3::Zero();
    for (int i = 0; i < 2; ++i)
      l += w.mass(i) * w.x(i).cross(w.v(i)) + 0.4 * w.mass(i) * r * r * w.w(i);
    return l;
  };
  const Vec3 p0 = momentum(), l0 = angular(), w0 = w.w(0);
  w.Advance(0.01);
  INFO("L before " << l0.transpose() << ", after " << angular().transpose());
  CHECK((momentum() - p0).norm() < 1e-12 * p0.norm() + 1e-15);
  CHECK((angular() - l0).norm() < 1e-9 * l0.norm());
  CHECK((w.w(0) - w0).norm() > 1);  // the contact did turn the spheres
}

TEST_CASE("air drag: the impact speed of a drop is the quadratic-drag fall's, not free fall's",
          "[physics]") {
  // From rest under g and −k|v|v over a height h: v² = (g / k)(1 − e^(−2 k h)).
  const double h = 0.35;
  for (const double k : {0.0, 0.05, 0.5}) {
    nlohmann::json j = test::PelletSteelCard(0.5, 0.5, 0.1);
    j["materials"]["pellet"]["air_drag_per_m"] = k;
    const MaterialCard card = MaterialCard::FromJson(j, "drag-card");
    ScenarioOptions o;
    o.surface = 1;
    const DropResult r = SimulateDrop(card, o, h, 1);
    REQUIRE(r.impacts.size() == 1);
    const double expected =
        k > 0 ? std::sqrt(kG / k * -std::expm1(-2 * k * h)) : std::sqrt(2 * kG * h);
    INFO("k " << k << ": v_in " << r.impacts[0].v_in_mps << ", expected " << expected);
    // The DEM's v_in is the speed one step before the first touch, a ~1e-5 s early read.
    CHECK(r.impacts[0].v_in_mps == Approx(expected).margin(1e-3));
  }
}

TEST_CASE("viscous rolling torque: a roll follows v = (A / lambda)(1 - exp(-lambda t))",
          "[physics]") {
  // M = −c m r² ω on a rolling sphere: v̇ = A − λ v, A = g (sinθ − μr cosθ) / (7/5), λ = c / (7/5).
  const double th = 30 * M_PI / 180, mu_r = 0.1;
  for (const double c : {0.0, 2.0}) {
    nlohmann::json j = test::PelletSteelCard(0.5, 0.8, mu_r);
    j["pairs"]["steel-pellet"]["rolling_damping_per_s"] = c;
    const MaterialCard card = MaterialCard::FromJson(j, "damping-card");
    ScenarioOptions o;
    o.surface = 1;
    const RollResult r = SimulateRoll(card, o, 30.0, 0.4);
    const double a = kG * (std::sin(th) - mu_r * std::cos(th)) / 1.4, lambda = c / 1.4;
    const double t = r.trajectory.back().t_s;
    const double expected = lambda > 0 ? a / lambda * -std::expm1(-lambda * t) : a * t;
    const Vec3 down(std::cos(th), 0, -std::sin(th));
    const double v = r.trajectory.back().v.dot(down);
    INFO("c " << c << ": v(" << t << ") = " << v << ", expected " << expected);
    // Measured agreement 3e-4 (EPSD2's start-up transient); c = 2 slows it by 24 %.
    CHECK(v == Approx(expected).epsilon(0.005));
  }
}

TEST_CASE("SJKR cohesion from the card: a resting sphere sinks to the Hertz-plus-cohesion balance",
          "[physics]") {
  // A pellet at rest on the steel plate: (4/3) E* sqrt(R) d^(3/2) = m g + k pi (2 R d) (Hertz,
  // and LIGGGHTS's sjkr F = k A with the contact area A = pi 2 R* d of a sphere on a plane,
  // R* = R). The card's cohesion energy density k alone turns the piece on.
  const double r = 0.007;
  for (const double k : {0.0, 2e5}) {
    nlohmann::json j = test::PelletSteelCard(0.3, 0.5, 0.1);
    j["pairs"]["steel-pellet"]["cohesion_energy_density_jm3"] = k;
    const MaterialCard card = MaterialCard::FromJson(j, "cohesion-card");
    World w(card, FineSimOptions());
    PlaneWall bottom;
    bottom.material = 1;
    w.AddPlane(bottom);
    w.AddSphere({Vec3(0, 0, r), Vec3::Zero(), Vec3::Zero(), r, 0});
    w.Advance(0.05);
    const double y_star = 1 / ((1 - 0.24 * 0.24) / 5e7 + (1 - 0.3 * 0.3) / 2e11);
    const double mg = 3990 * 4.0 / 3 * kPi * r * r * r * kG;
    auto balance = [&](double d) {
      return 4.0 / 3 * y_star * std::sqrt(r) * std::pow(d, 1.5) - k * kPi * 2 * r * d - mg;
    };
    double lo = 1e-9, hi = 1e-3;  // bisection on the monotone part (balance(lo) < 0 < balance(hi))
    for (int i = 0; i < 200; ++i) (balance(0.5 * (lo + hi)) > 0 ? hi : lo) = 0.5 * (lo + hi);
    const double expected = 0.5 * (lo + hi), overlap = r - w.x(0).z();
    INFO("k " << k << ": overlap " << overlap << " m, balance " << expected << " m");
    CHECK(overlap == Approx(expected).epsilon(0.005));
    CHECK(std::abs(w.v(0).z()) < 1e-4);
    if (k > 0) {
      // Without the cohesion term the Hertz balance alone is 40 % shallower.
      const double hertz = std::pow(mg / (4.0 / 3 * y_star * std::sqrt(r)), 2.0 / 3);
      CHECK(overlap > 1.4 * hertz);
    }
  }
}

TEST_CASE("kinetic friction: a slipping pellet is held at mu_k, a sticking one at mu_s",
          "[physics]") {
  // A pellet glued to its plate (no rolling) on a steel incline at 30 deg, tan 30 = 0.577
  // between mu_k = 0.5 and mu_s = 0.65. At rest it sticks; launched down the slope it keeps
  // slipping and accelerates at g (sin - mu_k cos) = +0.657 m/s^2, where Coulomb's single
  // limit (mu_k = mu_s) decelerates it at g (sin - mu_s cos) = -0.615 m/s^2.
  const double r = 0.007, th = 30 * kPi / 180;
  const Vec3 n(std::sin(th), 0, std::cos(th)), down(std::cos(th), 0, -std::sin(th));
  auto slide = [&](double mu_k, double v0, double* v_end) {
    nlohmann::json j = test::PelletSteelCard(0.3, 0.65, 0.1);
    j["pairs"]["steel-pellet"]["kinetic_friction"] = mu_k;
    const MaterialCard card = MaterialCard::FromJson(j, "mu-k-card");
    World w(card, FineSimOptions());
    PlaneWall plane;
    plane.normal = n;
    plane.material = 1;
    w.AddPlane(plane);
    SphereSpec s;
    s.x = r * n, s.v = v0 * down, s.radius = r, s.lock_rotation = true;
    w.AddSphere(s);
    w.Advance(0.05);  // seated on the plane
    const double v1 = w.v(0).dot(down);
    w.Advance(0.15);
    *v_end = w.v(0).dot(down);
    return (*v_end - v1) / 0.15;
  };
  double v_end = 0;
  for (const double mu_k : {0.5, 0.65}) {
    const double a = slide(mu_k, 0.3, &v_end);
    const double expected = kG * (std::sin(th) - mu_k * std::cos(th));
    INFO("mu_k " << mu_k << ": a " << a << " m/s^2, expected " << expected);
    CHECK(a == Approx(expected).epsilon(0.01));
    CHECK(v_end > 0.15);  // still slipping after 0.2 s
  }
  // From rest it sticks: the slip needs mu_s.
  slide(0.5, 0.0, &v_end);
  CHECK(std::abs(v_end) < 1e-4);
  // mu_k above mu_s is refused, naming the field.
  nlohmann::json bad = test::PelletSteelCard(0.3, 0.65, 0.1);
  bad["pairs"]["steel-pellet"]["kinetic_friction"] = 0.7;
  CHECK_THROWS_WITH(MaterialCard::FromJson(bad, "bad-card"),
                    Catch::Contains("bad-card") && Catch::Contains("kinetic_friction"));
}

TEST_CASE("velocity-dependent restitution: each impact rebounds with e (v / 1 m/s)^-p",
          "[physics]") {
  // e = 0.6, p = 0.1 (the diagnosis's power law, issue #12): 0.677 at 0.3 m/s, 0.6 at 1 m/s,
  // 0.538 at 3 m/s — apart by more than the tolerance 0.01 from the constant e, so a piece that
  // did nothing would fail. Head on at the fine step, on the steel plate and pellet on pellet.
  const double e0 = 0.6, p = 0.1, r = 0.007;
  nlohmann::json j = test::PelletSteelCard(e0, 0.5, 0.1);
  for (const char* pair : {"pellet-pellet", "steel-pellet"})
    j["pairs"][pair]["restitution_velocity_exponent"] = p;
  const MaterialCard card = MaterialCard::FromJson(j, "e-v-card");
  SimOptions so = FineSimOptions();
  so.gravity = Vec3::Zero();
  for (const double v : {0.3, 1.0, 3.0}) {
    const double expected = e0 * std::pow(v, -p);
    for (const bool wall : {true, false}) {
      World w(card, so);
      if (wall) {
        PlaneWall plate;
        plate.material = 1;
        w.AddPlane(plate);
        w.AddSphere({Vec3(0, 0, r + 1e-4), Vec3(0, 0, -v), Vec3::Zero(), r, 0});
      } else {
        w.AddSphere({Vec3(-r - 5e-5, 0, 0), Vec3(v / 2, 0, 0), Vec3::Zero(), r, 0});
        w.AddSphere({Vec3(r + 5e-5, 0, 0), Vec3(-v / 2, 0, 0), Vec3::Zero(), r, 0});
      }
      w.Advance(0.01);
      REQUIRE(w.contact_count() == 0);
      const double cor = wall ? w.v(0).z() / v : (w.v(1).x() - w.v(0).x()) / v;
      INFO("v " << v << (wall ? " on the plate" : " pellet on pellet") << ": COR " << cor
                << ", law " << expected);
      CHECK(std::abs(cor - expected) < 0.01);
    }
  }
  // A drop's successive bounces come in slower and rebound livelier, each by the law at its
  // own impact speed (the contact keeps the damping of its first touch).
  ScenarioOptions o;
  o.surface = 1;
  const DropResult drop = SimulateDrop(card, o, 0.5, 3);
  REQUIRE(drop.impacts.size() == 3);
  for (const auto& im : drop.impacts) {
    INFO("impact at " << im.v_in_mps << " m/s: COR " << im.cor);
    CHECK(std::abs(im.cor - e0 * std::pow(im.v_in_mps, -p)) < 0.01);
  }
  CHECK(drop.impacts[2].cor > drop.impacts[0].cor + 0.03);
  // The law scales the dashpot: a card without one (e = 1) is refused, naming the field.
  nlohmann::json bad = test::PelletSteelCard(1.0, 0.5, 0.1);
  bad["pairs"]["steel-pellet"]["restitution_velocity_exponent"] = p;
  CHECK_THROWS_WITH(
      MaterialCard::FromJson(bad, "bad-card"),
      Catch::Contains("bad-card") && Catch::Contains("restitution_velocity_exponent"));
}
