// Fixed-funnel heap scenario and porosity boxes: see scenarios.h.
#include <algorithm>
#include <cmath>
#include <random>

#include "burdencal/io/error.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;

// Unit-ball sample points on a regular grid (fixed: porosity is repeatable).
const std::vector<Vec3>& BallPoints() {
  static const std::vector<Vec3> pts = [] {
    std::vector<Vec3> p;
    const int n = 10;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        for (int k = 0; k < n; ++k) {
          const Vec3 q((i + 0.5) / n * 2 - 1, (j + 0.5) / n * 2 - 1, (k + 0.5) / n * 2 - 1);
          if (q.squaredNorm() <= 1) p.push_back(q);
        }
    return p;
  }();
  return pts;
}
}  // namespace

double BoxPorosity(const std::vector<Vec3>& x, const std::vector<double>& r, const Vec3& lo,
                   const Vec3& hi) {
  const auto& pts = BallPoints();
  double solid = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const Vec3 a = x[i].array() - r[i], b = x[i].array() + r[i];
    if ((b.array() < lo.array()).any() || (a.array() > hi.array()).any()) continue;
    int in = 0;
    for (const auto& q : pts) {
      const Vec3 p = x[i] + r[i] * q;
      in += (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
    }
    solid += 4.0 / 3.0 * kPi * std::pow(r[i], 3) * in / pts.size();
  }
  const Vec3 size = hi - lo;
  return 1 - solid / (size.x() * size.y() * size.z());
}

std::vector<double> BottomPorosity(const std::vector<Vec3>& x, const std::vector<double>& r,
                                   double d) {
  const double k = d / 0.014;
  const double w = 0.05 * k, h = 0.07 * k;
  std::vector<double> out;
  for (int b = 0; b < 5; ++b)
    out.push_back(BoxPorosity(x, r, Vec3(b * w, -0.5 * w, 0), Vec3((b + 1) * w, 0.5 * w, h)));
  return out;
}

HeapGeometry HeapGeometryFor(int n, double d) {
  const double vp = kPi / 6 * d * d * d;
  // Expected heap: cone of 40°, porosity 0.4; the orifice sits 15 % above its apex.
  const double v_heap = n * vp / 0.6;
  const double r_heap = std::cbrt(3 * v_heap / (kPi * std::tan(40 * kPi / 180)));
  HeapGeometry g;
  g.r_orifice = 3.5 * d;
  g.r_hopper = 9 * d;
  g.z_orifice = std::max(1.15 * r_heap * std::tan(40 * kPi / 180), 4 * d);
  g.funnel_height = (g.r_hopper - g.r_orifice) / std::tan(30 * kPi / 180);
  // Tube tall enough for the lattice of pitch 1.05 d (packing ≈ 0.45).
  const double pitch = 1.05 * d;
  const double v_needed = n * pitch * pitch * pitch * 1.15;
  const double v_funnel =
      kPi * g.funnel_height / 3 *
      (g.r_orifice * g.r_orifice + g.r_orifice * g.r_hopper + g.r_hopper * g.r_hopper);
  const double rr = g.r_hopper - 0.5 * d;
  g.tube_height = std::max(4 * d, (v_needed - 0.5 * v_funnel) / (kPi * rr * rr) + 4 * d);
  return g;
}

std::vector<Vec3> FillHopper(const HeapGeometry& g, int n, double d, uint64_t seed,
                             const std::string& file) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jit(-0.02 * d, 0.02 * d);
  const double pitch = 1.05 * d;
  std::vector<Vec3> out;
  const double z_top = g.z_orifice + g.funnel_height + g.tube_height - 0.6 * d;
  for (double z = g.z_orifice + 0.6 * d; static_cast<int>(out.size()) < n && z < z_top;
       z += pitch) {
    const double rad =
        z < g.z_orifice + g.funnel_height
            ? g.r_orifice + (z - g.z_orifice) / g.funnel_height * (g.r_hopper - g.r_orifice)
            : g.r_hopper;
    const double lim = rad - 0.6 * d - pitch * 0.3;
    for (double y = -lim; y <= lim && static_cast<int>(out.size()) < n; y += pitch)
      for (double x = -lim; x <= lim && static_cast<int>(out.size()) < n; x += pitch) {
        if (x * x + y * y > lim * lim) continue;
        out.emplace_back(x + jit(rng), y + jit(rng), z + jit(rng));
      }
  }
  if (static_cast<int>(out.size()) < n)
    throw InputError(file, "hopper too small for --n (internal sizing error)");
  return out;
}

HeapResult SimulateHeap(const MaterialCard& card, const ScenarioOptions& o, const HeapOptions& h) {
  if (h.n_particles < 10 || h.n_particles > 200000)
    throw InputError(card.file(), "--n must be in [10, 200000]");
  const double d = DiameterOf(card, o), r = 0.5 * d;
  HeapResult out;
  out.geometry = HeapGeometryFor(h.n_particles, d);
  const HeapGeometry& g = out.geometry;
  out.initial_x = FillHopper(g, h.n_particles, d, h.seed, card.file());
  World world(card, o.sim);
  world.SetThreads(h.threads);
  world.AddFunnel(
      {0, 0, g.z_orifice, g.r_orifice, g.z_orifice + g.funnel_height, g.r_hopper, o.surface});
  world.AddFunnel({0, 0, g.z_orifice + g.funnel_height, g.r_hopper,
                   g.z_orifice + g.funnel_height + g.tube_height, g.r_hopper, o.surface});
  PlaneWall table;
  table.material = o.surface;
  world.AddPlane(table);
  PlaneWall gate;
  gate.point = Vec3(0, 0, g.z_orifice);
  gate.material = o.surface;
  gate.half_u = gate.half_v = g.r_orifice + d;
  const int gate_index = world.AddPlane(gate);
  for (const auto& p : out.initial_x)
    world.AddSphere({p, Vec3::Zero(), Vec3::Zero(), r, o.material});
  out.dt_s = world.dt();
  out.orifice_height_m = g.z_orifice;
  // Settle on the gate.
  while (world.time() < 3.0) {
    for (int k = 0; k < 200; ++k) world.Step(), ++out.steps;
    if (world.time() > 0.3 && world.MaxSpeed() < 0.05) break;
  }
  // Open the gate.
  out.gate_open_s = world.time();
  world.RemovePlaneAt(gate_index, world.time());
  while (world.time() < out.gate_open_s + h.max_time_s) {
    for (int k = 0; k < 400; ++k) world.Step(), ++out.steps;
    if (world.time() > out.gate_open_s + 0.5 && world.MaxSpeed() < h.rest_speed_mps) {
      out.at_rest = true;
      break;
    }
  }
  out.end_s = world.time();
  out.coordination = world.Coordination();
  for (int i = 0; i < world.size(); ++i)
    out.x.push_back(world.x(i)), out.radius.push_back(world.radius(i));
  return out;
}

}  // namespace burdencal::sim
