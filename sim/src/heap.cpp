// Fixed-funnel heap scenario and porosity boxes: see scenarios.h.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "burdencal/io/error.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

double BoxPorosity(const std::vector<Vec3>& x, const std::vector<double>& r, const Vec3& lo,
                   const Vec3& hi) {
  const Vec3 size = hi - lo;
  if (!(size.minCoeff() > 0)) throw std::invalid_argument("porosity box must have a volume");
  // Points of a regular grid (spacing r_min/8, at most 400 per axis) inside the union of the
  // spheres: overlapping spheres (a clump's members) count once.
  double rmin = 1e300;
  for (double ri : r) rmin = std::min(rmin, ri);
  if (x.empty()) return 1.0;
  const double h = std::max(rmin / 8, size.maxCoeff() / 400);
  const int nx = std::max(1, static_cast<int>(std::round(size.x() / h)));
  const int ny = std::max(1, static_cast<int>(std::round(size.y() / h)));
  const int nz = std::max(1, static_cast<int>(std::round(size.z() / h)));
  const Vec3 step(size.x() / nx, size.y() / ny, size.z() / nz);
  std::vector<uint8_t> solid(static_cast<size_t>(nx) * ny * nz, 0);
  auto first = [](double a, double l, double s) {
    return static_cast<int>(std::ceil((a - l) / s - 0.5));
  };
  for (size_t i = 0; i < x.size(); ++i) {
    const Vec3 a = x[i].array() - r[i], b = x[i].array() + r[i];
    if ((b.array() < lo.array()).any() || (a.array() > hi.array()).any()) continue;
    const int i0 = std::max(0, first(a.x(), lo.x(), step.x())),
              i1 = std::min(nx - 1, first(b.x(), lo.x(), step.x()));
    const int j0 = std::max(0, first(a.y(), lo.y(), step.y())),
              j1 = std::min(ny - 1, first(b.y(), lo.y(), step.y()));
    const int k0 = std::max(0, first(a.z(), lo.z(), step.z())),
              k1 = std::min(nz - 1, first(b.z(), lo.z(), step.z()));
    const double r2 = r[i] * r[i];
    for (int k = k0; k <= k1; ++k) {
      const double dz = lo.z() + (k + 0.5) * step.z() - x[i].z();
      for (int j = j0; j <= j1; ++j) {
        const double dy = lo.y() + (j + 0.5) * step.y() - x[i].y();
        const double rest = r2 - dy * dy - dz * dz;
        if (rest < 0) continue;
        for (int q = i0; q <= i1; ++q) {
          const double dx = lo.x() + (q + 0.5) * step.x() - x[i].x();
          if (dx * dx <= rest) solid[(static_cast<size_t>(k) * ny + j) * nx + q] = 1;
        }
      }
    }
  }
  size_t in = 0;
  for (uint8_t v : solid) in += v;
  return 1 - static_cast<double>(in) / solid.size();
}

std::vector<double> BottomPorosity(const std::vector<Vec3>& x, const std::vector<double>& r,
                                   double d, double depth_scale) {
  const double k = d / 0.014;
  const double w = 0.05 * k, h = 0.07 * k;
  std::vector<double> out;
  for (int b = 0; b < 5; ++b)
    out.push_back(BoxPorosity(x, r, Vec3(b * w, -0.5 * w * depth_scale, 0),
                              Vec3((b + 1) * w, 0.5 * w * depth_scale, h)));
  return out;
}

HeapGeometry HeapGeometryFor(int n, double d, double particle_volume, double fill_d) {
  const double vp = particle_volume > 0 ? particle_volume : kPi / 6 * d * d * d;
  if (!(fill_d > 0)) fill_d = d;
  // Expected heap: cone of 40°, porosity 0.4; the orifice sits 15 % above its apex.
  const double v_heap = n * vp / 0.6;
  const double r_heap = std::cbrt(3 * v_heap / (kPi * std::tan(40 * kPi / 180)));
  HeapGeometry g;
  g.r_orifice = 3.5 * d;
  g.r_hopper = 9 * d;
  g.z_orifice = std::max(1.15 * r_heap * std::tan(40 * kPi / 180), 4 * d);
  g.funnel_height = (g.r_hopper - g.r_orifice) / std::tan(30 * kPi / 180);
  // Tube tall enough for the lattice of pitch 1.05 d_fill (packing ≈ 0.45 for spheres).
  const double pitch = 1.05 * fill_d;
  const double v_needed = n * pitch * pitch * pitch * 1.15;
  const double v_funnel =
      kPi * g.funnel_height / 3 *
      (g.r_orifice * g.r_orifice + g.r_orifice * g.r_hopper + g.r_hopper * g.r_hopper);
  const double rr = g.r_hopper - 0.5 * fill_d;
  g.tube_height = std::max(4 * fill_d, (v_needed - 0.5 * v_funnel) / (kPi * rr * rr) + 4 * fill_d);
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
  out.shape = card.material(o.material).shape;
  const bool clumps = out.shape != "sphere";
  ClumpTemplate tmpl;
  double fill_d = d, vp = 0;
  if (clumps) {
    tmpl = TemplateFor(card, o.material);
    fill_d = 2 * BoundingRadius(tmpl);
    vp = tmpl.union_props.volume;
  }
  out.geometry = HeapGeometryFor(h.n_particles, d, vp, fill_d);
  const HeapGeometry& g = out.geometry;
  out.initial_x = FillHopper(g, h.n_particles, fill_d, h.seed, card.file());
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
  std::mt19937_64 rng(h.seed + 1);
  std::normal_distribution<double> gauss;
  for (const auto& p : out.initial_x) {
    if (!clumps) {
      world.AddSphere({p, Vec3::Zero(), Vec3::Zero(), r, o.material});
      continue;
    }
    // Uniformly random orientation: a normalised 4-D Gaussian.
    ClumpSpec c;
    c.x = p;
    c.material = o.material;
    const double qw = gauss(rng), qx = gauss(rng), qy = gauss(rng), qz = gauss(rng);
    c.q = Eigen::Quaterniond(qw, qx, qy, qz).normalized();
    world.AddClump(tmpl, c);
  }
  out.dt_s = world.dt();
  out.orifice_height_m = g.z_orifice;
  // Settle on the gate.
  double next_report = 0.1;
  auto report = [&](const char* phase) {
    if (!h.progress || world.time() < next_report) return;
    h.progress(phase, world.time(), world.MaxSpeed());
    next_report = world.time() + 0.1;
  };
  while (world.time() < 3.0) {
    for (int k = 0; k < 200; ++k) world.Step(), ++out.steps;
    if (world.time() > 0.3 && world.MaxSpeed() < 0.05) break;
    report("settle");
  }
  // Open the gate.
  out.gate_open_s = world.time();
  world.RemovePlaneAt(gate_index, world.time());
  const auto wall0 = std::chrono::steady_clock::now();
  while (world.time() < out.gate_open_s + h.max_time_s) {
    for (int k = 0; k < 400; ++k) world.Step(), ++out.steps;
    if (world.time() > out.gate_open_s + 0.5 && world.MaxSpeed() < h.rest_speed_mps) {
      out.at_rest = true;
      break;
    }
    report("flow");
  }
  out.end_s = world.time();
  out.gate_to_rest_wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  out.coordination = world.ParticleCoordination();
  out.particle = world.ParticleIndex();
  out.n_particles = world.particle_count();
  for (int i = 0; i < world.size(); ++i)
    out.x.push_back(world.x(i)), out.radius.push_back(world.radius(i));
  return out;
}

}  // namespace burdencal::sim
