// The DEM world: see world.h.
#include "burdencal/sim/world.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>

#include "burdencal/io/error.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;
uint64_t Key(int a, int b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b); }

// Rodrigues rotation of v about unit axis k by angle a.
Vec3 Rotate(const Vec3& v, const Vec3& k, double a) {
  return v * std::cos(a) + k.cross(v) * std::sin(a) + k * k.dot(v) * (1 - std::cos(a));
}
}  // namespace

bool SimOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(dt_s >= 0)) return fail("dt must be >= 0");
  if (!(rayleigh_fraction > 0 && rayleigh_fraction <= 0.5)) return fail("rayleigh_fraction must be in (0, 0.5]");
  if (!(skin_fraction > 0 && skin_fraction <= 1)) return fail("skin_fraction must be in (0, 1]");
  if (!(youngs_scale > 0)) return fail("youngs_scale must be > 0");
  return contact.IsValid(error);
}

double RayleighTime(double radius, double density, double youngs, double poisson) {
  const double g = youngs / (2 * (1 + poisson));
  return kPi * radius * std::sqrt(density / g) / (0.1631 * poisson + 0.8766);
}

World::World(const MaterialCard& card, const SimOptions& options)
    : card_(card), opt_(options), table_(card, options.youngs_scale) {
  std::string err;
  if (!opt_.IsValid(&err)) throw InputError(card.file(), err);
}

int World::AddSphere(const SphereSpec& s) {
  if (s.material < 0 || s.material >= card_.material_count()) throw InputError(card_.file(), "sphere material out of range");
  const Material& m = card_.material(s.material);
  x_.push_back(s.x), v_.push_back(s.v), w_.push_back(s.w);
  f_.push_back(Vec3::Zero()), t_.push_back(Vec3::Zero());
  r_.push_back(s.radius);
  const double mass = 4.0 / 3.0 * kPi * std::pow(s.radius, 3) * m.density_kgm3;
  m_.push_back(mass);
  inertia_.push_back(0.4 * mass * s.radius * s.radius);
  mat_.push_back(s.material);
  lock_.push_back(s.lock_rotation);
  const double tr = RayleighTime(s.radius, m.density_kgm3, m.youngs_modulus_pa * opt_.youngs_scale, m.poisson_ratio);
  const double dt = opt_.dt_s > 0 ? opt_.dt_s : opt_.rayleigh_fraction * tr;
  dt_ = dt_ == 0 ? dt : std::min(dt_, dt);
  skin_ = std::max(skin_, opt_.skin_fraction * 2 * s.radius);
  dirty_ = true;
  forces_ready_ = false;
  return size() - 1;
}

int World::AddPlane(const PlaneWall& w) {
  PlaneWall p = w;
  p.normal.normalize();
  p.axis_u = (p.axis_u - p.axis_u.dot(p.normal) * p.normal).normalized();
  p.rot_axis.normalize();
  walls_.push_back(p);
  return static_cast<int>(walls_.size()) - 1;
}

PlaneWall World::WallAt(int k, double t) const {
  PlaneWall p = walls_[k];
  if (p.omega != 0) {
    const double a = p.omega * t;
    p.normal = Rotate(p.normal, p.rot_axis, a);
    p.axis_u = Rotate(p.axis_u, p.rot_axis, a);
    p.point = p.pivot + Rotate(p.point - p.pivot, p.rot_axis, a);
  }
  return p;
}

void World::RebuildNeighbours() {
  neighbours_.clear();
  const int n = size();
  if (n < 2) {
    x_at_build_ = x_;
    dirty_ = false;
    return;
  }
  double rmax = *std::max_element(r_.begin(), r_.end());
  const double cell = 2 * rmax + skin_;
  Vec3 lo = x_[0], hi = x_[0];
  for (const auto& p : x_) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const Eigen::Vector3i dims = (((hi - lo) / cell).array().floor().cast<int>() + 1).matrix();
  std::map<std::array<int, 3>, std::vector<int>> cells;  // ordered: deterministic pair order
  std::vector<std::array<int, 3>> idx(n);
  for (int i = 0; i < n; ++i) {
    const Vec3 q = (x_[i] - lo) / cell;
    idx[i] = {std::min(dims[0] - 1, static_cast<int>(q[0])), std::min(dims[1] - 1, static_cast<int>(q[1])),
              std::min(dims[2] - 1, static_cast<int>(q[2]))};
    cells[idx[i]].push_back(i);
  }
  for (int i = 0; i < n; ++i) {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = cells.find({idx[i][0] + dx, idx[i][1] + dy, idx[i][2] + dz});
          if (it == cells.end()) continue;
          for (int j : it->second) {
            if (j <= i) continue;
            const double cut = r_[i] + r_[j] + skin_;
            if ((x_[i] - x_[j]).squaredNorm() < cut * cut) neighbours_.emplace_back(i, j);
          }
        }
  }
  std::sort(neighbours_.begin(), neighbours_.end());
  x_at_build_ = x_;
  dirty_ = false;
}

void World::PairContact(int i, int j) {
  const Vec3 d = x_[i] - x_[j];
  const double dist = d.norm();
  const double delta = r_[i] + r_[j] - dist;
  const uint64_t key = Key(i, j);
  if (delta <= 0) {
    pair_hist_.erase(key);
    return;
  }
  if (!table_.has(mat_[i], mat_[j]))
    throw InputError(card_.file(), fmt::format("pairs.{}-{} is missing", card_.material(mat_[i]).name,
                                               card_.material(mat_[j]).name));
  const PairCoefficients& c = table_(mat_[i], mat_[j]);
  ContactState s;
  s.delta = delta;
  s.n = d / dist;
  s.r_star = r_[i] * r_[j] / (r_[i] + r_[j]);
  s.m_star = m_[i] * m_[j] / (m_[i] + m_[j]);
  const double cri = r_[i] - 0.5 * delta, crj = r_[j] - 0.5 * delta;
  const Vec3 vrel = v_[i] - v_[j] - (cri * w_[i] + crj * w_[j]).cross(s.n);
  s.vn = vrel.dot(s.n);
  s.vt = vrel - s.vn * s.n;
  s.w_rel = w_[i] - w_[j];
  ContactHistory& h = pair_hist_[key];
  double kt = 0, gt = 0;
  double fn = NormalHertz::Calculate(c, s, &kt, &gt);
  if (opt_.contact.cohesion == "sjkr") fn += CohesionSjkr::Calculate(c, s);
  Vec3 ft = Vec3::Zero();
  if (opt_.contact.tangential == "history") ft = TangentialHistory::Calculate(c, s, fn, kt, gt, dt_, h);
  const Vec3 f = fn * s.n + ft;
  f_[i] += f;
  f_[j] -= f;
  const Vec3 tq = -s.n.cross(ft);
  t_[i] += cri * tq;
  t_[j] += crj * tq;
  if (opt_.contact.rolling == "epsd2") {
    const Vec3 mr = RollingEpsd2::Calculate(c, s, fn, kt, dt_, h);
    t_[i] += mr;
    t_[j] -= mr;
  }
}

void World::WallContact(int k, int i, const PlaneWall& w) {
  const Vec3 rel = x_[i] - w.point;
  const double dist = rel.dot(w.normal);
  const double delta = r_[i] - dist;
  const uint64_t key = Key(k, i);
  bool inside = delta > 0 && dist > -r_[i];
  if (inside && (w.half_u > 0 || w.half_v > 0)) {
    const Vec3 av = w.normal.cross(w.axis_u);
    inside = std::abs(rel.dot(w.axis_u)) <= w.half_u && std::abs(rel.dot(av)) <= w.half_v;
  }
  if (!inside) {
    wall_hist_.erase(key);
    return;
  }
  if (!table_.has(mat_[i], w.material))
    throw InputError(card_.file(), fmt::format("pairs.{}-{} is missing", card_.material(mat_[i]).name,
                                               card_.material(w.material).name));
  const PairCoefficients& c = table_(mat_[i], w.material);
  ContactState s;
  s.delta = delta;
  s.n = w.normal;
  s.r_star = r_[i];
  s.m_star = m_[i];
  const double cri = r_[i] - 0.5 * delta;
  const Vec3 contact = x_[i] - cri * s.n;
  const Vec3 vwall = w.omega != 0 ? Vec3(w.omega * w.rot_axis.cross(contact - w.pivot)) : Vec3::Zero();
  const Vec3 vrel = v_[i] - vwall - (cri * w_[i]).cross(s.n);
  s.vn = vrel.dot(s.n);
  s.vt = vrel - s.vn * s.n;
  s.w_rel = w_[i] - w.omega * w.rot_axis;
  ContactHistory& h = wall_hist_[key];
  double kt = 0, gt = 0;
  double fn = NormalHertz::Calculate(c, s, &kt, &gt);
  if (opt_.contact.cohesion == "sjkr") fn += CohesionSjkr::Calculate(c, s);
  Vec3 ft = Vec3::Zero();
  if (opt_.contact.tangential == "history") ft = TangentialHistory::Calculate(c, s, fn, kt, gt, dt_, h);
  f_[i] += fn * s.n + ft;
  t_[i] += cri * (-s.n.cross(ft));
  if (opt_.contact.rolling == "epsd2") t_[i] += RollingEpsd2::Calculate(c, s, fn, kt, dt_, h);
}

void World::ComputeForces() {
  forces_ready_ = true;
  for (int i = 0; i < size(); ++i) {
    f_[i] = m_[i] * opt_.gravity;
    t_[i].setZero();
  }
  if (dirty_) RebuildNeighbours();
  for (const auto& [i, j] : neighbours_) PairContact(i, j);
  for (int k = 0; k < static_cast<int>(walls_.size()); ++k) {
    const PlaneWall w = WallAt(k, time_);
    for (int i = 0; i < size(); ++i) WallContact(k, i, w);
  }
}

void World::Step() {
  if (dt_ == 0) throw InputError(card_.file(), "world has no particles");
  if (!forces_ready_) ComputeForces();
  const double h = 0.5 * dt_;
  double max_disp2 = 0;
  for (int i = 0; i < size(); ++i) {
    v_[i] += h * f_[i] / m_[i];
    if (!lock_[i]) w_[i] += h * t_[i] / inertia_[i];
    x_[i] += dt_ * v_[i];
    if (!x_at_build_.empty()) max_disp2 = std::max(max_disp2, (x_[i] - x_at_build_[i]).squaredNorm());
  }
  if (4 * max_disp2 > skin_ * skin_) dirty_ = true;
  time_ += dt_;
  ComputeForces();
  for (int i = 0; i < size(); ++i) {
    v_[i] += h * f_[i] / m_[i];
    if (!lock_[i]) w_[i] += h * t_[i] / inertia_[i];
  }
}

void World::Advance(double seconds) {
  const double end = time_ + seconds;
  while (time_ < end - 0.5 * dt_) Step();
}

double World::KineticEnergy() const {
  double e = 0;
  for (int i = 0; i < size(); ++i) e += 0.5 * m_[i] * v_[i].squaredNorm() + 0.5 * inertia_[i] * w_[i].squaredNorm();
  return e;
}

double World::PotentialEnergy() const {
  double e = 0;
  for (int i = 0; i < size(); ++i) e -= m_[i] * opt_.gravity.dot(x_[i]);
  return e;
}

double World::ElasticEnergy() const {
  double e = 0;
  for (const auto& [i, j] : neighbours_) {
    const double delta = r_[i] + r_[j] - (x_[i] - x_[j]).norm();
    if (delta > 0 && table_.has(mat_[i], mat_[j]))
      e += NormalHertz::Energy(table_(mat_[i], mat_[j]), r_[i] * r_[j] / (r_[i] + r_[j]), delta);
  }
  for (int k = 0; k < static_cast<int>(walls_.size()); ++k) {
    const PlaneWall w = WallAt(k, time_);
    for (int i = 0; i < size(); ++i) {
      const double delta = r_[i] - (x_[i] - w.point).dot(w.normal);
      if (delta > 0 && table_.has(mat_[i], w.material)) e += NormalHertz::Energy(table_(mat_[i], w.material), r_[i], delta);
    }
  }
  return e;
}

}  // namespace burdencal::sim
