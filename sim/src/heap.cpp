// Fixed-funnel heap scenario and porosity boxes: see scenarios.h.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string_view>

#include "burdencal/io/atomic_file.h"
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

namespace {
// The filling's lattice (pitch 1.05 d with a jitter of ±0.02 d): one layer at height z holds
// the sites of a square grid inside the radius at z, kept 0.6 d + 0.3 pitch off the wall.
double FillPitch(double d) { return 1.05 * d; }
double FillTop(const HeapGeometry& g, double d) {
  return g.z_orifice + g.funnel_height + g.tube_height - 0.6 * d;
}
double FillLayerLimit(const HeapGeometry& g, double z, double d) {
  const double rad =
      z < g.z_orifice + g.funnel_height
          ? g.r_orifice + (z - g.z_orifice) / g.funnel_height * (g.r_hopper - g.r_orifice)
          : g.r_hopper;
  return rad - 0.6 * d - FillPitch(d) * 0.3;
}
template <class Site>
void ForEachFillSite(double lim, double d, Site&& site) {
  const double pitch = FillPitch(d);
  for (double y = -lim; y <= lim; y += pitch)
    for (double x = -lim; x <= lim; x += pitch)
      if (x * x + y * y <= lim * lim && !site(x, y)) return;
}
int FillSitesUpTo(const HeapGeometry& g, double d, int n) {
  int count = 0;
  for (double z = g.z_orifice + 0.6 * d; count < n && z < FillTop(g, d); z += FillPitch(d))
    ForEachFillSite(FillLayerLimit(g, z, d), d, [&](double, double) { return ++count < n; });
  return count;
}

void SizeTube(HeapGeometry& g, int n, double fill_d) {
  // Tube tall enough for the lattice of pitch 1.05 d_fill (packing ≈ 0.45 for spheres).
  const double pitch = FillPitch(fill_d);
  const double v_needed = n * pitch * pitch * pitch * 1.15;
  const double v_funnel =
      kPi * g.funnel_height / 3 *
      (g.r_orifice * g.r_orifice + g.r_orifice * g.r_hopper + g.r_hopper * g.r_hopper);
  const double rr = g.r_hopper - 0.5 * fill_d;
  g.tube_height = std::max(4 * fill_d, (v_needed - 0.5 * v_funnel) / (kPi * rr * rr) + 4 * fill_d);
  // The volume estimate falls short where the wall's margin is a large part of the tube's
  // section (wide particles in a narrow hopper, e.g. the coarse class of a size distribution):
  // add whole layers until the lattice holds every particle. Geometries the estimate already
  // fits stay exactly as they were.
  // (A tube too narrow for one site never fills: FillHopper refuses it.)
  if (FillLayerLimit(g, g.z_orifice + g.funnel_height, fill_d) < 0) return;
  while (FillSitesUpTo(g, fill_d, n) < n) g.tube_height += pitch;
}
}  // namespace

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
  SizeTube(g, n, fill_d);
  return g;
}

double HeapRayleighFraction(const MaterialCard& card, int material) {
  return card.material(material).shape == "sphere" ? kHeapRayleighFraction
                                                   : kClumpHeapRayleighFraction;
}

bool FunnelSpec::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    *error = what;
    return false;
  };
  if (!(outlet_radius_m > 0 && outlet_radius_m < 10))
    return fail("funnel.outlet_diameter_mm must be > 0");
  if (!(outlet_height_m > 0 && outlet_height_m < 100))
    return fail("funnel.outlet_height_mm must be > 0");
  if (!(half_angle_deg > 0 && half_angle_deg < 80))
    return fail("funnel.half_angle_deg must be in (0, 80)");
  if (!(top_radius_m > outlet_radius_m && top_radius_m < 10))
    return fail("funnel.top_diameter_mm must be larger than funnel.outlet_diameter_mm");
  return true;
}

HeapGeometry HeapGeometryFor(const FunnelSpec& f, int n, double fill_d) {
  HeapGeometry g;
  g.r_orifice = f.outlet_radius_m;
  g.r_hopper = f.top_radius_m;
  g.z_orifice = f.outlet_height_m;
  g.funnel_height = (g.r_hopper - g.r_orifice) / std::tan(f.half_angle_deg * kPi / 180);
  SizeTube(g, n, fill_d);
  return g;
}

std::vector<Vec3> FillHopper(const HeapGeometry& g, int n, double d, uint64_t seed,
                             const std::string& file) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jit(-0.02 * d, 0.02 * d);
  std::vector<Vec3> out;
  for (double z = g.z_orifice + 0.6 * d; static_cast<int>(out.size()) < n && z < FillTop(g, d);
       z += FillPitch(d))
    ForEachFillSite(FillLayerLimit(g, z, d), d, [&](double x, double y) {
      out.emplace_back(x + jit(rng), y + jit(rng), z + jit(rng));
      return static_cast<int>(out.size()) < n;
    });
  if (static_cast<int>(out.size()) < n)
    throw InputError(file, "hopper too small for --n (internal sizing error)");
  return out;
}

namespace {
// FNV-1a over every value of the card the heap uses, and the particle and surface materials:
// a checkpoint continues only the run it came from.
uint64_t CardFingerprint(const MaterialCard& card, const ScenarioOptions& o) {
  std::string text = fmt::format("{} {}", o.material, o.surface);
  for (int a = 0; a < card.material_count(); ++a) {
    const Material& m = card.material(a);
    text += fmt::format(" {} {:a} {:a} {:a} {} {:a} {:a} {}", m.name, m.density_kgm3,
                        m.youngs_modulus_pa, m.poisson_ratio, m.shape, m.diameter_m, m.height_m,
                        m.n_spheres);
    for (const auto& q : m.clump_spheres)
      text += fmt::format(" {:a} {:a} {:a} {:a}", q[0], q[1], q[2], q[3]);
    for (int b = a; b < card.material_count(); ++b) {
      try {
        const PairParameters& p = card.Pair(a, b);
        text += fmt::format(" {:a} {:a} {:a} {:a}", p.restitution, p.static_friction,
                            p.rolling_friction, p.cohesion_energy_density_jm3);
        // The later pieces only where they act, so the fingerprints of cards without them
        // stay what they were.
        if (p.kinetic_friction != p.static_friction)
          text += fmt::format(" mu_k {:a}", p.kinetic_friction);
        if (p.rolling_damping_per_s > 0)
          text += fmt::format(" rolling_damping {:a}", p.rolling_damping_per_s);
        if (p.restitution_velocity_exponent != 0)
          text += fmt::format(" e_exponent {:a}", p.restitution_velocity_exponent);
      } catch (const InputError&) {
      }
    }
  }
  uint64_t hash = 1469598103934665603ull;
  for (unsigned char c : text) hash = (hash ^ c) * 1099511628211ull;
  return hash;
}
}  // namespace

namespace {
// Each filled sphere's radius: `r` for a monodisperse material (or when the scenario fixes the
// diameter), else the size classes in exact counts (largest remainder of n × number fraction),
// placed over the filling by a seeded shuffle.
std::vector<double> FillingRadii(const Material& m, double r, bool use_classes, size_t n,
                                 uint64_t seed) {
  if (m.size_classes.empty() || !use_classes) return std::vector<double>(n, r);
  const std::vector<double> nf = m.SizeClassNumberFractions();
  std::vector<size_t> count(nf.size());
  std::vector<std::pair<double, size_t>> remainder;
  size_t total = 0;
  for (size_t k = 0; k < nf.size(); ++k) {
    const double want = nf[k] * n;
    count[k] = static_cast<size_t>(std::floor(want));
    total += count[k];
    remainder.emplace_back(want - count[k], k);
  }
  std::sort(remainder.begin(), remainder.end(), std::greater<>());
  for (size_t i = 0; total < n; ++i, ++total) ++count[remainder[i % remainder.size()].second];
  std::vector<double> radii;
  for (size_t k = 0; k < nf.size(); ++k)
    radii.insert(radii.end(), count[k], 0.5 * m.size_classes[k].first);
  std::mt19937_64 rng(seed * 2654435761ULL + 17);
  std::shuffle(radii.begin(), radii.end(), rng);
  return radii;
}
}  // namespace

HeapResult SimulateHeap(const MaterialCard& card, const ScenarioOptions& o, const HeapOptions& h) {
  if (h.n_particles < 10 || h.n_particles > 200000)
    throw InputError(card.file(), "--n must be in [10, 200000]");
  if (h.stop_at_s > 0 && h.checkpoint.empty())
    throw InputError(card.file(), "--stop-at-s needs --checkpoint FILE to continue from");
  if (!(h.checkpoint_every_s > 0))
    throw InputError(card.file(), "--checkpoint-every-s must be > 0");
  const double d = DiameterOf(card, o), r = 0.5 * d;
  HeapResult out;
  out.shape = card.material(o.material).shape;
  const bool clumps = out.shape != "sphere";
  ClumpTemplate tmpl;
  double fill_d = d, vp = 0;
  const Material& mat = card.material(o.material);
  if (clumps) {
    tmpl = TemplateFor(card, o.material);
    fill_d = 2 * BoundingRadius(tmpl);
    vp = tmpl.union_props.volume;
  } else if (!mat.size_classes.empty() && o.diameter_m == 0) {
    // A size distribution fills at the largest class's pitch; the heap's volume is the
    // number-weighted mean particle volume.
    const std::vector<double> nf = mat.SizeClassNumberFractions();
    for (size_t k = 0; k < nf.size(); ++k) {
      const double dk = mat.size_classes[k].first;
      fill_d = std::max(fill_d, dk);
      vp += nf[k] * kPi / 6 * dk * dk * dk;
    }
  }
  if (h.funnel) {
    std::string err;
    if (!h.funnel->IsValid(&err)) throw InputError(card.file(), err);
    // Thinner than ~3 particle diameters, a funnel outlet arches and the heap never forms.
    if (h.funnel->outlet_radius_m < 1.5 * fill_d)
      throw InputError(card.file(),
                       fmt::format("funnel.outlet_diameter_mm = {:.1f} is below 3 particle "
                                   "diameters ({:.1f} mm): the outlet would jam",
                                   2000 * h.funnel->outlet_radius_m, 3000 * fill_d));
    out.geometry = HeapGeometryFor(*h.funnel, h.n_particles, fill_d);
  } else {
    out.geometry = HeapGeometryFor(h.n_particles, d, vp, fill_d);
  }
  const HeapGeometry& g = out.geometry;
  out.initial_x = FillHopper(g, h.n_particles, fill_d, h.seed, card.file());
  out.initial_radius =
      FillingRadii(mat, clumps ? 0.5 * fill_d : r, o.diameter_m == 0, out.initial_x.size(), h.seed);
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
  for (size_t i = 0; i < out.initial_x.size(); ++i) {
    const Vec3& p = out.initial_x[i];
    if (!clumps) {
      world.AddSphere({p, Vec3::Zero(), Vec3::Zero(), out.initial_radius[i], o.material});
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
  // The run's own state beside the world's, for a checkpoint: which phase, when the gate
  // opened, the steps so far and the wall time spent flowing before this process.
  bool flowing = false;
  double flow_wall_before = 0;
  const std::string tag = fmt::format(
      "burdencal-heap-checkpoint/1 n {} seed {} dt {:a} card {:016x} funnel {:a} {:a} "
      "{:a} {:a}",
      h.n_particles, h.seed, out.dt_s, CardFingerprint(card, o), g.r_orifice, g.z_orifice,
      g.r_hopper, g.funnel_height);
  if (!h.checkpoint.empty() && std::filesystem::exists(h.checkpoint)) {
    std::ifstream in(h.checkpoint, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t eol = bytes.find('\n');
    if (eol == std::string::npos || bytes.compare(0, eol, tag) != 0)
      throw InputError(h.checkpoint, "checkpoint is not of this heap (expected \"" + tag + "\")");
    // The run's state: phase, then hexadecimal floats (exact), which strtod reads.
    std::istringstream head(bytes.substr(eol + 1, bytes.find('\n', eol + 1) - eol - 1));
    std::string phase, gate, steps, wall, report_at;
    if (!(head >> phase >> gate >> steps >> wall >> report_at) || (phase != "0" && phase != "1"))
      throw InputError(h.checkpoint, "checkpoint header is damaged");
    flowing = phase == "1";
    out.gate_open_s = std::strtod(gate.c_str(), nullptr);
    out.steps = std::strtol(steps.c_str(), nullptr, 10);
    flow_wall_before = std::strtod(wall.c_str(), nullptr);
    next_report = std::strtod(report_at.c_str(), nullptr);
    world.LoadState(std::string_view(bytes).substr(bytes.find('\n', eol + 1) + 1), h.checkpoint);
  }
  auto wall0 = std::chrono::steady_clock::now();
  auto flow_wall = [&] {
    return flow_wall_before +
           (flowing
                ? std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count()
                : 0.0);
  };
  auto save = [&] {
    io::WriteFileAtomic(
        h.checkpoint,
        world.SaveState(tag + "\n" +
                        fmt::format("{} {:a} {} {:a} {:a}\n", flowing ? 1 : 0, out.gate_open_s,
                                    out.steps, flow_wall(), next_report)));
  };
  double next_checkpoint = world.time() + h.checkpoint_every_s;
  while (true) {
    if (!flowing) {
      // Settle on the gate, then open it.
      for (int k = 0; k < 200; ++k) world.Step(), ++out.steps;
      if (world.time() >= 3.0 || (world.time() > 0.3 && world.MaxSpeed() < 0.05)) {
        out.gate_open_s = world.time();
        world.RemovePlaneAt(gate_index, world.time());
        flowing = true;
        wall0 = std::chrono::steady_clock::now();
      } else {
        report("settle");
      }
    } else {
      if (world.time() >= out.gate_open_s + h.max_time_s) break;
      for (int k = 0; k < 400; ++k) world.Step(), ++out.steps;
      if (world.time() > out.gate_open_s + 0.5 && world.MaxSpeed() < h.rest_speed_mps) {
        out.at_rest = true;
        break;
      }
      report("flow");
    }
    if (h.checkpoint.empty()) continue;
    if (h.stop_at_s > 0 && world.time() >= h.stop_at_s) {
      save();
      out.stopped = true;
      out.end_s = world.time();
      return out;
    }
    if (world.time() >= next_checkpoint) {
      save();
      next_checkpoint = world.time() + h.checkpoint_every_s;
    }
  }
  out.end_s = world.time();
  out.gate_to_rest_wall_s = flow_wall();
  out.coordination = world.ParticleCoordination();
  out.particle = world.ParticleIndex();
  out.n_particles = world.particle_count();
  for (int i = 0; i < world.size(); ++i)
    out.x.push_back(world.x(i)), out.radius.push_back(world.radius(i));
  return out;
}

}  // namespace burdencal::sim
