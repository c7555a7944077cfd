// Multi-sphere clump templates: see clump.h.
#include "burdencal/sim/clump.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <nlopt.hpp>
#include <stdexcept>

#include "burdencal/io/error.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;
using Vec3 = Eigen::Vector3d;

// Half-width of the true solid on the x-line through (y, z) (centred on x = 0), or < 0 if the
// line misses it.
using HalfWidth = std::function<double(double y, double z)>;

struct Integrated {
  UnionProperties props;
  double xor_volume = 0;
};

// Integrates the union over lines parallel to x through a (y, z) grid of `lines` per axis.
Integrated Integrate(const std::vector<ClumpSphere>& spheres, int lines, const HalfWidth& truth) {
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (const auto& s : spheres) {
    lo = lo.cwiseMin(s.center - Vec3::Constant(s.radius));
    hi = hi.cwiseMax(s.center + Vec3::Constant(s.radius));
  }
  const double hy = (hi.y() - lo.y()) / lines, hz = (hi.z() - lo.z()) / lines;
  const double area = hy * hz;
  double vol = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
  double xor_len = 0;
  std::vector<std::pair<double, double>> iv;
  for (int a = 0; a < lines; ++a) {
    const double y = lo.y() + (a + 0.5) * hy;
    for (int b = 0; b < lines; ++b) {
      const double z = lo.z() + (b + 0.5) * hz;
      iv.clear();
      for (const auto& s : spheres) {
        const double dy = y - s.center.y(), dz = z - s.center.z();
        const double c2 = s.radius * s.radius - dy * dy - dz * dz;
        if (c2 <= 0) continue;
        const double c = std::sqrt(c2);
        iv.emplace_back(s.center.x() - c, s.center.x() + c);
      }
      const double tw = truth ? truth(y, z) : -1;
      double covered = 0, common = 0;
      if (!iv.empty()) {
        std::sort(iv.begin(), iv.end());
        double a0 = iv[0].first, b0 = iv[0].second;
        auto flush = [&](double u, double v) {
          const double len = v - u;
          covered += len;
          vol += len;
          sx += (v * v - u * u) / 2;
          sy += y * len, sz += z * len;
          sxx += (v * v * v - u * u * u) / 3;
          // The line stands for a cell of hy × hz: its own second moment is added.
          syy += (y * y + hy * hy / 12) * len, szz += (z * z + hz * hz / 12) * len;
          sxy += y * (v * v - u * u) / 2, sxz += z * (v * v - u * u) / 2, syz += y * z * len;
          if (tw > 0) common += std::max(0.0, std::min(v, tw) - std::max(u, -tw));
        };
        for (size_t k = 1; k < iv.size(); ++k) {
          if (iv[k].first <= b0) {
            b0 = std::max(b0, iv[k].second);
          } else {
            flush(a0, b0);
            a0 = iv[k].first, b0 = iv[k].second;
          }
        }
        flush(a0, b0);
      }
      if (truth) xor_len += covered + std::max(0.0, 2 * tw) - 2 * common;
    }
  }
  Integrated out;
  UnionProperties& p = out.props;
  p.volume = vol * area;
  p.center = Vec3(sx, sy, sz) / vol;
  Eigen::Matrix3d second;  // ∫ r rᵀ dV
  second << sxx, sxy, sxz, sxy, syy, syz, sxz, syz, szz;
  second *= area;
  // About the centre: I = ∫(|r|² 1 − r rᵀ) with r measured from the centre.
  const Eigen::Matrix3d c2 = second - p.volume * p.center * p.center.transpose();
  p.inertia_per_density = c2.trace() * Eigen::Matrix3d::Identity() - c2;
  out.xor_volume = xor_len * area;
  return out;
}

// Rings of equal spheres in `layers` layers, each sphere inscribed in the solid of revolution
// with radius profile R(z) = r_base + (r_top − r_base) z / H.
std::vector<ClumpSphere> LayeredRings(double r_base, double r_top, double height, int layers) {
  std::vector<ClumpSphere> out;
  const double t = height / layers;
  const double slope = (r_top - r_base) / height;
  const double cos_a = 1 / std::sqrt(1 + slope * slope);  // mantle normal vs horizontal
  for (int l = 0; l < layers; ++l) {
    const double z = (l + 0.5) * t;
    const double rz = r_base + slope * z;
    // Largest sphere in the layer that stays inside the mantle when centred on the axis.
    const double r = std::min(t / 2, rz * cos_a);
    double rho = rz - r / cos_a;
    double last = rho;
    int ring = 0;
    while (rho > 0.45 * r) {
      const int m = std::max(3, static_cast<int>(std::ceil(2 * kPi * rho / (1.5 * r))));
      const double phase = (l + ring) % 2 ? kPi / m : 0.0;  // stagger neighbouring rings
      for (int k = 0; k < m; ++k) {
        const double a = phase + 2 * kPi * k / m;
        out.push_back({Vec3(rho * std::cos(a), rho * std::sin(a), z), r});
      }
      last = rho;
      rho -= 1.5 * r;
      ++ring;
    }
    if (ring == 0 || last - r > 0) out.push_back({Vec3(0, 0, z), r});
  }
  return out;
}

// The layout's shape freedoms: every radius × p[0]; ring radii × p[1]; layer heights spread
// about mid-height × p[2].
std::vector<ClumpSphere> Adjusted(const std::vector<ClumpSphere>& base, const double* p,
                                  double mid_z) {
  auto v = base;
  for (auto& s : v) {
    s.radius *= p[0];
    s.center.x() *= p[1], s.center.y() *= p[1];
    s.center.z() = mid_z + (s.center.z() - mid_z) * p[2];
  }
  return v;
}

ClumpTemplate Build(const std::string& shape, double d, double h, int n_spheres,
                    double r_top_fraction, const UnionProperties& truth, double area) {
  if (!(d > 0 && h > 0)) throw std::invalid_argument(shape + ": diameter and height must be > 0");
  if (n_spheres < 1) throw std::invalid_argument(shape + ": need at least one sphere");
  const double rb = d / 2, rt = rb * r_top_fraction;
  std::vector<ClumpSphere> best;
  for (int layers = 1; layers <= 12; ++layers) {
    auto s = LayeredRings(rb, rt, h, layers);
    if (best.empty() || std::abs(static_cast<int>(s.size()) - n_spheres) <
                            std::abs(static_cast<int>(best.size()) - n_spheres))
      best = s;
    if (static_cast<int>(s.size()) > n_spheres) break;
  }
  const HalfWidth truth_width = [=](double y, double z) {
    if (z < 0 || z > h) return -1.0;
    const double rz = rb + (rt - rb) * z / h;
    const double w2 = rz * rz - y * y;
    return w2 > 0 ? std::sqrt(w2) : -1.0;
  };
  const double mid = h / 2;
  const double ixx = truth.inertia_per_density(0, 0), izz = truth.inertia_per_density(2, 2);
  // The inscribed layout is too small and bumpy; radii, ring radii and layer spread are fitted
  // so that the union has the solid's volume, centre and principal moments (what the dynamics
  // sees), the symmetric difference with the solid kept small as a tie-breaker.
  struct Fit {
    const std::vector<ClumpSphere>* base;
    const HalfWidth* truth;
    double mid, h, v, zc, ixx, izz;
  } fit{&best, &truth_width, mid, h, truth.volume, truth.center.z(), ixx, izz};
  auto objective = [](unsigned, const double* p, double*, void* data) -> double {
    const Fit& f = *static_cast<const Fit*>(data);
    const Integrated u = Integrate(Adjusted(*f.base, p, f.mid), 90, *f.truth);
    const UnionProperties& q = u.props;
    const double ev = q.volume / f.v - 1, ez = (q.center.z() - f.zc) / f.h;
    const double ex = q.inertia_per_density(0, 0) / f.ixx - 1;
    const double ei = q.inertia_per_density(2, 2) / f.izz - 1;
    return ev * ev + ez * ez + ex * ex + ei * ei + 0.01 * u.xor_volume / f.v;
  };
  nlopt::opt opt(nlopt::LN_NELDERMEAD, 3);
  opt.set_lower_bounds({0.8, 0.6, 0.6});
  opt.set_upper_bounds({2.0, 1.4, 1.4});
  opt.set_min_objective(objective, &fit);
  opt.set_xtol_rel(1e-4);
  opt.set_maxeval(400);
  std::vector<double> p = {1.2, 1.0, 1.0};
  double value = 0;
  try {
    opt.optimize(p, value);
  } catch (const nlopt::roundoff_limited&) {
    // The best point so far is kept in p.
  }
  ClumpTemplate t;
  t.shape = shape;
  t.diameter_m = d;
  t.height_m = h;
  t.spheres = Adjusted(best, p.data(), mid);
  const Integrated fine = Integrate(t.spheres, 240, truth_width);
  t.union_props = fine.props;
  t.true_props = truth;
  t.volume_error = (fine.props.volume - truth.volume) / truth.volume;
  t.shape_error = fine.xor_volume / truth.volume;
  // Both solids have their symmetry axis along z: compare the moments about z and about x.
  for (int k : {0, 2}) {
    const double want = truth.inertia_per_density(k, k);
    t.inertia_error =
        std::max(t.inertia_error, std::abs(fine.props.inertia_per_density(k, k) - want) / want);
  }
  t.sphericity = Sphericity(truth.volume, area);
  return t;
}
}  // namespace

UnionProperties UnionMassProperties(const std::vector<ClumpSphere>& spheres, int lines) {
  if (spheres.empty()) throw std::invalid_argument("clump: no spheres");
  for (const auto& s : spheres)
    if (!(s.radius > 0)) throw std::invalid_argument("clump: sphere radius must be > 0");
  return Integrate(spheres, lines, nullptr).props;
}

double Sphericity(double volume, double area) {
  return std::cbrt(kPi) * std::pow(6 * volume, 2.0 / 3.0) / area;
}

ClumpTemplate CylinderTemplate(double d, double h, int n_spheres) {
  const double r = d / 2;
  UnionProperties truth;
  truth.volume = kPi * r * r * h;
  truth.center = Vec3(0, 0, h / 2);
  const double ixx = truth.volume * (3 * r * r + h * h) / 12;
  truth.inertia_per_density = Vec3(ixx, ixx, truth.volume * r * r / 2).asDiagonal();
  return Build("cylinder", d, h, n_spheres, 1.0, truth, 2 * kPi * r * r + 2 * kPi * r * h);
}

ClumpTemplate ConeTemplate(double d, double h, int n_spheres) {
  const double r = d / 2;
  UnionProperties truth;
  truth.volume = kPi * r * r * h / 3;
  truth.center = Vec3(0, 0, h / 4);
  const double ixx = truth.volume * (3 * r * r / 20 + 3 * h * h / 80);
  truth.inertia_per_density = Vec3(ixx, ixx, 0.3 * truth.volume * r * r).asDiagonal();
  const double slant = std::sqrt(r * r + h * h);
  return Build("cone", d, h, n_spheres, 0.0, truth, kPi * r * r + kPi * r * slant);
}

ClumpTemplate SpheresTemplate(const std::vector<ClumpSphere>& spheres) {
  ClumpTemplate t;
  t.shape = "clump";
  t.spheres = spheres;
  t.union_props = UnionMassProperties(spheres);
  t.true_props = t.union_props;
  t.sphericity = -1;  // no true shape to measure
  return t;
}

ClumpTemplate TemplateFor(const MaterialCard& card, int material) {
  const Material& m = card.material(material);
  try {
    if (m.shape == "cylinder") return CylinderTemplate(m.diameter_m, m.height_m, m.n_spheres);
    if (m.shape == "cone") return ConeTemplate(m.diameter_m, m.height_m, m.n_spheres);
    if (m.shape == "clump") {
      std::vector<ClumpSphere> spheres;
      for (const auto& v : m.clump_spheres) spheres.push_back({Vec3(v[0], v[1], v[2]), v[3]});
      return SpheresTemplate(spheres);
    }
  } catch (const std::invalid_argument& e) {
    throw InputError(card.file(), "materials." + m.name + ".shape: " + e.what());
  }
  throw InputError(card.file(),
                   "materials." + m.name + ".shape.kind is '" + m.shape + "', not a clump shape");
}

double BoundingRadius(const ClumpTemplate& t) {
  double r = 0;
  for (const auto& s : t.spheres)
    r = std::max(r, (s.center - t.union_props.center).norm() + s.radius);
  return r;
}

}  // namespace burdencal::sim
