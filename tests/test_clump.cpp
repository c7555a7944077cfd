// sim/: multi-sphere clumps — union mass properties, the thesis's cylinder and cone templates,
// rigid-body rotation (issue #3, "Physics" and "Validation").
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "burdencal/sim/clump.h"
#include "burdencal/sim/world.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::sim;

namespace {
constexpr double kPi = 3.14159265358979323846;

// A steel table (material 1) and one clump of `t` above it, its centre 30 mm up, tilted by
// `tilt` about x, at rest.
void AddClumpOverTable(World& w, const ClumpTemplate& t, double tilt) {
  PlaneWall floor;
  floor.material = 1;
  w.AddPlane(floor);
  ClumpSpec s;
  s.x = Vec3(0, 0, 0.03);
  s.q = Eigen::Quaterniond(Eigen::AngleAxisd(tilt, Vec3::UnitX()));
  w.AddClump(t, s);
}
}  // namespace

TEST_CASE("union of overlapping spheres: volume and inertia of the union, not the sum", "[unit]") {
  const double r = 0.005, d = 0.006;
  const std::vector<ClumpSphere> two = {{Vec3(-d / 2, 0, 0), r}, {Vec3(d / 2, 0, 0), r}};
  const UnionProperties u = UnionMassProperties(two);
  // Two spheres minus the lens they share: V_lens = π(4r + d)(2r − d)²/12.
  const double lens = kPi * (4 * r + d) * (2 * r - d) * (2 * r - d) / 12;
  const double want = 2 * 4.0 / 3.0 * kPi * r * r * r - lens;
  CHECK(u.volume == Approx(want).epsilon(0.002));
  CHECK(u.center.norm() < 1e-7);
  // A single sphere: I = (2/5) V r² about every axis.
  const UnionProperties one = UnionMassProperties({{Vec3(0.01, 0.02, 0.03), r}});
  const double v1 = 4.0 / 3.0 * kPi * r * r * r;
  CHECK(one.volume == Approx(v1).epsilon(0.002));
  CHECK((one.center - Vec3(0.01, 0.02, 0.03)).norm() < 1e-7);
  for (int k = 0; k < 3; ++k)
    CHECK(one.inertia_per_density(k, k) == Approx(0.4 * v1 * r * r).epsilon(0.003));
  CHECK(std::abs(one.inertia_per_density(0, 1)) < 1e-3 * one.inertia_per_density(0, 0));
}

TEST_CASE("cylinder template (14 x 10 mm): mass and inertia within 2% of the solid cylinder",
          "[unit]") {
  const ClumpTemplate t = CylinderTemplate(0.014, 0.010, 18);
  INFO("spheres " << t.spheres.size() << ", volume error " << t.volume_error << ", inertia error "
                  << t.inertia_error << ", shape error " << t.shape_error);
  const double r = 0.007, h = 0.010, v = kPi * r * r * h;
  CHECK(t.spheres.size() >= 10);
  CHECK(std::abs(t.union_props.volume - v) / v < 0.02);
  // Analytic solid cylinder about its centre: I_zz = V r²/2, I_xx = V (3r² + h²)/12.
  CHECK(std::abs(t.union_props.inertia_per_density(2, 2) - v * r * r / 2) / (v * r * r / 2) < 0.02);
  const double ixx = v * (3 * r * r + h * h) / 12;
  CHECK(std::abs(t.union_props.inertia_per_density(0, 0) - ixx) / ixx < 0.02);
  CHECK(std::abs(t.union_props.inertia_per_density(1, 1) - ixx) / ixx < 0.02);
  CHECK(std::abs(t.union_props.center.z() - h / 2) < 1e-4);
  CHECK(t.inertia_error < 0.02);
  CHECK(std::abs(t.volume_error) < 0.02);
  CHECK(t.sphericity == Approx(0.862).margin(0.002));  // Eq. 1; the thesis prints 0.86
}

TEST_CASE("cone template (14 x 10 mm): sphericity of Eq. 1 and the errors it reports", "[unit]") {
  const ClumpTemplate t = ConeTemplate(0.014, 0.010, 20);
  INFO("spheres " << t.spheres.size() << ", volume error " << t.volume_error << ", inertia error "
                  << t.inertia_error << ", shape error " << t.shape_error);
  CHECK(t.sphericity == Approx(0.734).margin(0.002));
  // The centre of a cone sits at a quarter of its height.
  CHECK(std::abs(t.union_props.center.z() - 0.0025) < 5e-4);
  CHECK(std::abs(t.volume_error) < 0.02);
  CHECK(t.inertia_error < 0.02);
  // More spheres shape the tip better.
  const ClumpTemplate fine = ConeTemplate(0.014, 0.010, 80);
  CHECK(fine.spheres.size() > t.spheres.size());
  CHECK(fine.shape_error < t.shape_error);
}

TEST_CASE("free rigid clump: angular momentum and energy conserved, torque-free precession",
          "[physics]") {
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.5, 0.5, 0.1), "card");
  SimOptions so;
  so.gravity = Vec3::Zero();
  World w(card, so);
  ClumpSpec s;
  s.x = Vec3(0, 0, 1);
  s.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  s.w = Vec3(30, -12, 50);  // rad/s, not about a principal axis: the body tumbles
  w.AddClump(CylinderTemplate(0.014, 0.010, 18), s);
  const Vec3 l0 = w.clump_angular_momentum(0);
  const double e0 = w.KineticEnergy();
  // L = I ω in world axes at the start.
  CHECK((w.clump_inertia_world(0) * w.clump_omega(0) - l0).norm() < 1e-9 * l0.norm());
  const Vec3 w0 = w.clump_omega(0);
  for (int k = 0; k < 20000; ++k) w.Step();
  INFO("dt " << w.dt() << ", omega change " << (w.clump_omega(0) - w0).norm());
  CHECK((w.clump_angular_momentum(0) - l0).norm() < 1e-9 * l0.norm());
  CHECK(std::abs(w.KineticEnergy() - e0) < 1e-5 * e0);
  // ω itself changes (the body tumbles), the members stay rigid around the centre.
  CHECK((w.clump_omega(0) - w0).norm() > 0.05 * w0.norm());
  const Vec3 c = w.clump_x(0);
  double dmax = 0;
  for (int i = 0; i < w.size(); ++i) dmax = std::max(dmax, (w.x(i) - c).norm());
  CHECK(dmax < 0.0095);
  CHECK((c - Vec3(0, 0, 1)).norm() < 1e-12);
}

TEST_CASE("a dropped cylinder clump comes to rest on its flat face or its side", "[physics]") {
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.3, 0.5, 0.05), "card");
  for (const double tilt : {0.2, 1.3}) {  // nearly upright, nearly on its side
    World w(card, SimOptions{});
    AddClumpOverTable(w, CylinderTemplate(0.014, 0.010, 18), tilt);
    w.Advance(1.5);
    const Vec3 axis = w.clump_q(0) * Vec3::UnitZ();  // principal axis of the cylinder
    const double z = w.clump_x(0).z();
    INFO("tilt " << tilt << ": centre height " << z << ", axis " << axis.transpose());
    CHECK(w.MaxSpeed() < 1e-3);
    // Lying flat: centre at h/2 = 5 mm; on its side: at r = 7 mm (overlap and sphere bumps aside).
    const bool flat = std::abs(z - 0.005) < 0.0006;
    const bool side = std::abs(z - 0.007) < 0.0006;
    CHECK((flat || side));
  }
}

namespace {
// A 14 × 10 mm cone (20-sphere template, as in a heap) dropped from rest, its centre 30 mm above
// a steel table (impact at ~0.65 m/s), tilted by `tilt` about x: its first rebound (the largest
// upward speed of the centre after the impact over the impact speed) and, after 1 s, its rest
// height (when `rest`). `dt_s` 0 steps at `fraction` of the Rayleigh time of the smallest member.
struct ConeDrop {
  double rebound = 0, rest_z = 0, dt = 0;
};
ConeDrop DropCone(double tilt, double fraction, double dt_s = 0, bool rest = false) {
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.42, 0.4, 0.2), "card");
  SimOptions so;
  so.rayleigh_fraction = fraction;
  so.dt_s = dt_s;
  World w(card, so);
  AddClumpOverTable(w, ConeTemplate(0.014, 0.010, 20), tilt);
  ConeDrop d;
  d.dt = w.dt();
  double v_in = 0, v_up = 0;
  bool rising = false;
  while (w.time() < 0.3) {
    w.Step();
    const double vz = w.clump_v(0).z();
    if (!rising) {
      v_in = std::min(v_in, vz);
      rising = vz > 0;
    }
    if (rising) {
      v_up = std::max(v_up, vz);
      if (vz < v_up - 0.02) break;  // in free flight: gravity alone slows it
    }
  }
  d.rebound = v_up / -v_in;
  if (!rest) return d;
  w.Advance(1.0 - w.time());
  d.rest_z = w.clump_x(0).z();
  return d;
}
}  // namespace

TEST_CASE(
    "neighbour list of a mixed cloud: exactly the pairs within r_i + r_j + skin, not of one body",
    "[unit]") {
  // Cones, cylinders and free spheres of three sizes, interleaved and packed so that bodies
  // overlap, in random orientations. The list is searched body by body (world.cpp); it must be
  // the brute-force list over member spheres, for one thread and for two.
  const MaterialCard card = MaterialCard::FromJson(test::PelletSteelCard(0.42, 0.4, 0.2), "card");
  const ClumpTemplate cone = ConeTemplate(0.014, 0.010, 12);
  const ClumpTemplate cyl = CylinderTemplate(0.014, 0.010, 18);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.03, 0.03), a(0, 2 * kPi);
  for (const int threads : {1, 2}) {
    SimOptions opt;
    opt.gravity = Vec3::Zero();
    World w(card, opt);
    w.SetThreads(threads);
    rng.seed(7);
    for (int k = 0; k < 120; ++k) {
      const Vec3 x(u(rng), u(rng), u(rng));
      if (k % 3 == 2) {
        SphereSpec s;
        s.x = x;
        s.radius = 0.002 + 0.002 * (k % 4);
        w.AddSphere(s);
      } else {
        ClumpSpec c;
        c.x = x;
        c.q =
            Eigen::Quaterniond(Eigen::AngleAxisd(a(rng), Vec3(u(rng), u(rng), 0.01).normalized()));
        w.AddClump(k % 3 == 0 ? cone : cyl, c);
      }
    }
    std::vector<Vec3> x0(w.size());
    double rmax = 0;
    for (int i = 0; i < w.size(); ++i) x0[i] = w.x(i), rmax = std::max(rmax, w.radius(i));
    const double skin = opt.skin_fraction * 2 * rmax;
    int want = 0, same_body = 0;
    for (int i = 0; i < w.size(); ++i)
      for (int j = i + 1; j < w.size(); ++j) {
        const double cut = w.radius(i) + w.radius(j) + skin;
        if ((x0[i] - x0[j]).norm() >= cut) continue;
        if (w.body_of(i) >= 0 && w.body_of(i) == w.body_of(j))
          ++same_body;
        else
          ++want;
      }
    w.Step();  // builds the list from the positions before the step
    INFO(threads << " thread(s): " << w.size() << " spheres, " << same_body
                 << " pairs inside one body left out");
    CHECK(want > 2000);  // the cloud is dense enough to test the search
    CHECK(w.neighbour_pair_count() == want);
  }
}

// A clump heap steps at kClumpHeapRayleighFraction (0.5) of its smallest member's Rayleigh time,
// 3.3 times the sphere heaps' 0.15 (scenarios.h says why: a member's contacts carry the body's
// mass). Here the contacts that step must resolve: a cone's impacts on the table — tip, base,
// flank and edges first, seven tilts — against a step 50 times shorter (0.01 t_R, the
// single-particle scenarios' step). The first rebound within 0.02 (measured: up to 0.016 at
// 0.5 t_R, edge impacts where several members touch in turn; 0.008 at 0.15 t_R), below the
// restitution's own uncertainty from a lab's drops (Table 4's SDs 0.013–0.069; the shipped
// session's pellet–steel e ± 0.031); the rest height after 1 s within 1 µm of that at 0.15 t_R:
// the same rest pose (base, flank and tip differ by ≥ 1.8 mm) and the same static overlap. The
// test's power: four times the clump heap's step misses the rebound by more than 0.02 (a
// base-first impact, several members at once, then gains energy).
TEST_CASE("a cone clump's impacts at the clump heap's step rebound as at a step 50 times shorter",
          "[physics]") {
  REQUIRE(kClumpHeapRayleighFraction == 0.5);
  double worst = 0, worst_long = 0;
  for (const double tilt : {0.0, kPi, 0.6, 1.2, 1.8, 2.3, 2.8}) {
    const ConeDrop fine = DropCone(tilt, 0.01);
    const ConeDrop heap = DropCone(tilt, kClumpHeapRayleighFraction, 0, true);
    const ConeDrop spheres_step = DropCone(tilt, kHeapRayleighFraction, 0, true);
    const ConeDrop longer = DropCone(tilt, 0.5, 4 * heap.dt);
    INFO("tilt " << tilt << ": rebound " << fine.rebound << " (dt " << fine.dt << " s), "
                 << heap.rebound << " (dt " << heap.dt << " s), " << longer.rebound << " (dt "
                 << longer.dt << " s); rest z " << spheres_step.rest_z << ", " << heap.rest_z);
    CHECK(heap.dt == Approx(50 * fine.dt).epsilon(1e-9));
    CHECK(fine.rebound > 0.05);
    CHECK(std::abs(heap.rebound - fine.rebound) <= 0.02);
    CHECK(std::abs(heap.rest_z - spheres_step.rest_z) <= 1e-6);
    worst = std::max(worst, std::abs(heap.rebound - fine.rebound));
    worst_long = std::max(worst_long, std::abs(longer.rebound - fine.rebound));
  }
  INFO("largest rebound error: " << worst << " at the clump heap's step, " << worst_long
                                 << " at four times it");
  CHECK(worst_long > 0.02);
}
