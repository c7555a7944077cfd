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

double BoxPorosity(const std::vector<Vec3>& x, const std::vector<double>& r, const Vec3& lo, const Vec3& hi) {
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

std::vector<double> BottomPorosity(const std::vector<Vec3>& x, const std::vector<double>& r, double d) {
  const double k = d / 0.014;
  const double w = 0.05 * k, h = 0.07 * k;
  std::vector<double> out;
  for (int b = 0; b < 5; ++b)
    out.push_back(BoxPorosity(x, r, Vec3(b * w, -0.5 * w, 0), Vec3((b + 1) * w, 0.5 * w, h)));
  return out;
}

HeapResult SimulateHeap(const MaterialCard& card, const ScenarioOptions& o, const HeapOptions& h) {
  if (h.n_particles < 10 || h.n_particles > 200000) throw InputError(card.file(), "--n must be in [10, 200000]");
  const double d = DiameterOf(card, o), r = 0.5 * d;
  const double vp = kPi / 6 * d * d * d;
  // Expected heap: cone of 40°, porosity 0.4.
  const double v_heap = h.n_particles * vp / 0.6;
  const double r_heap = std::cbrt(3 * v_heap / (kPi * std::tan(40 * kPi / 180)));
  const double h_heap = r_heap * std::tan(40 * kPi / 180);
  const double r_o = 3.5 * d, r_h = 9 * d;
  const double z_o = std::max(1.15 * h_heap, 4 * d);
  const double h_f = (r_h - r_o) / std::tan(30 * kPi / 180);
  // Cylinder tall enough for the spheres on a lattice of pitch 1.05 d (packing ≈ 0.45).
  const double pitch = 1.05 * d;
  const double v_needed = h.n_particles * pitch * pitch * pitch * 1.15;
  const double v_funnel = kPi * h_f / 3 * (r_o * r_o + r_o * r_h + r_h * r_h);
  const double h_c = std::max(4 * d, (v_needed - 0.5 * v_funnel) / (kPi * (r_h - r) * (r_h - r)) + 4 * d);

  World world(card, o.sim);
  world.SetThreads(h.threads);
  FunnelWall funnel{0, 0, z_o, r_o, z_o + h_f, r_h, o.surface};
  FunnelWall tube{0, 0, z_o + h_f, r_h, z_o + h_f + h_c, r_h, o.surface};
  world.AddFunnel(funnel);
  world.AddFunnel(tube);
  PlaneWall table;
  table.material = o.surface;
  world.AddPlane(table);
  PlaneWall gate;
  gate.point = Vec3(0, 0, z_o);
  gate.material = o.surface;
  gate.half_u = gate.half_v = r_o + d;
  const int gate_index = world.AddPlane(gate);
  // Fill: lattice points inside the funnel and tube, with a seeded jitter.
  std::mt19937_64 rng(h.seed);
  std::uniform_real_distribution<double> jit(-0.02 * d, 0.02 * d);
  int placed = 0;
  for (double z = z_o + 0.6 * d; placed < h.n_particles && z < z_o + h_f + h_c - 0.6 * d; z += pitch) {
    const double rad = z < z_o + h_f ? r_o + (z - z_o) / h_f * (r_h - r_o) : r_h;
    const double lim = rad - 0.6 * d - pitch * 0.3;
    for (double y = -lim; y <= lim && placed < h.n_particles; y += pitch)
      for (double x = -lim; x <= lim && placed < h.n_particles; x += pitch) {
        if (x * x + y * y > lim * lim) continue;
        world.AddSphere({Vec3(x + jit(rng), y + jit(rng), z + jit(rng)), Vec3::Zero(), Vec3::Zero(), r, o.material});
        ++placed;
      }
  }
  if (placed < h.n_particles) throw InputError(card.file(), "hopper too small for --n (internal sizing error)");
  HeapResult out;
  out.dt_s = world.dt();
  out.orifice_height_m = z_o;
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
  for (int i = 0; i < world.size(); ++i) out.x.push_back(world.x(i)), out.radius.push_back(world.radius(i));
  return out;
}

}  // namespace burdencal::sim
