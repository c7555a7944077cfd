// Single-particle lab experiments in the DEM: see scenarios.h.
#include "burdencal/sim/scenarios.h"

#include <Eigen/Dense>
#include <cmath>

#include "burdencal/io/error.h"

namespace burdencal::sim {

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;
}

double DiameterOf(const MaterialCard& card, const ScenarioOptions& o) {
  if (o.diameter_m > 0) return o.diameter_m;
  const double d = card.material(o.material).diameter_m;
  return d > 0 ? d : 0.014;
}

DropResult SimulateDrop(const MaterialCard& card, const ScenarioOptions& o, double height_m,
                        int max_impacts) {
  if (!(height_m > 0)) throw InputError(card.file(), "--height-m must be > 0");
  World world(card, o.sim);
  const double r = 0.5 * DiameterOf(card, o);
  world.AddSphere({Vec3(0, 0, height_m + r), Vec3::Zero(), Vec3::Zero(), r, o.material});
  PlaneWall plate;
  plate.material = o.surface;
  world.AddPlane(plate);
  DropResult out;
  out.dt_s = world.dt();
  const double t_fall = std::sqrt(2 * height_m / 9.80665);
  const double t_max = t_fall * 4 + 0.5;
  double next_sample = 0;
  bool in_contact = false;
  double v_in = 0, t_in = 0;
  while (world.time() < t_max && static_cast<int>(out.impacts.size()) < max_impacts) {
    if (world.time() >= next_sample - 1e-12) {
      out.trajectory.push_back({world.time(), world.x(0), world.v(0)});
      next_sample += 1.0 / o.sample_fps;
    }
    const Vec3 v_before = world.v(0);
    world.Step();
    ++out.steps;
    const bool touching = world.contact_count() > 0;
    if (touching && !in_contact) {
      v_in = std::abs(v_before.z());
      t_in = world.time();
    }
    if (!touching && in_contact) {
      const double v_out = world.v(0).z();
      out.impacts.push_back({0.5 * (t_in + world.time()), v_in, v_out, v_out / v_in});
      if (v_out < 0.02) break;
    }
    in_contact = touching;
  }
  return out;
}

RollResult SimulateRoll(const MaterialCard& card, const ScenarioOptions& o, double slope_deg,
                        double duration_s) {
  if (!(slope_deg > 0 && slope_deg < 90))
    throw InputError(card.file(), "--slope-deg must be in (0, 90)");
  World world(card, o.sim);
  const double r = 0.5 * DiameterOf(card, o);
  const double th = slope_deg * kDeg;
  // Slope through the origin, descending along +x: normal (sinθ, 0, cosθ).
  const Vec3 n(std::sin(th), 0, std::cos(th)), down(std::cos(th), 0, -std::sin(th));
  // Start resting on the surface (overlap of the static load, so no drop transient).
  world.AddSphere({r * n, Vec3::Zero(), Vec3::Zero(), r, o.material});
  PlaneWall slope;
  slope.normal = n;
  slope.material = o.surface;
  world.AddPlane(slope);
  RollResult out;
  out.dt_s = world.dt();
  double next_sample = 0;
  while (world.time() < duration_s) {
    if (world.time() >= next_sample - 1e-12) {
      out.trajectory.push_back({world.time(), world.x(0), world.v(0)});
      out.s_m.push_back((world.x(0) - r * n).dot(down));
      next_sample += 1.0 / o.sample_fps;
    }
    world.Step();
    ++out.steps;
  }
  out.rolls = out.s_m.back() > r;
  out.accel_mps2 = RollAcceleration(out);
  return out;
}

double RollAcceleration(const RollResult& r) {
  // Fit s = s0 + v0 t + a t²/2 on the last three quarters (after the contact settles).
  const size_t n0 = r.s_m.size() / 4;
  if (r.s_m.size() < n0 + 3 || r.trajectory.size() != r.s_m.size())
    throw std::invalid_argument("roll: too few samples to fit an acceleration");
  Eigen::MatrixXd A(r.s_m.size() - n0, 3);
  Eigen::VectorXd b(r.s_m.size() - n0);
  for (size_t i = n0; i < r.s_m.size(); ++i) {
    const double t = r.trajectory[i].t_s;
    A.row(i - n0) << 1, t, 0.5 * t * t;
    b(i - n0) = r.s_m[i];
  }
  return A.colPivHouseholderQr().solve(b)[2];
}

bool SlideOnset::Add(double t, double v) {
  if (t0_ >= 0) return true;
  if (t <= 0.05) return false;
  if (t_quarter_ < 0 && v > 2.5e-4) t_quarter_ = t, v_quarter_ = v;
  if (t_quarter_ >= 0 && v > 1e-3) {
    const double a = std::sqrt(v_quarter_), b = std::sqrt(v);
    t0_ = t_quarter_ - (t - t_quarter_) * a / std::max(b - a, 1e-12);
    return true;
  }
  return false;
}

TiltResult SimulateTilt(const MaterialCard& card, const ScenarioOptions& o, double start_deg,
                        double rate_deg_s, double max_deg, double after_onset_s) {
  if (!(rate_deg_s > 0)) throw InputError(card.file(), "tilt rate must be > 0");
  World world(card, o.sim);
  const double r = 0.5 * DiameterOf(card, o);
  // Plane through the origin tilted by start_deg about y (descending along +x), turning at
  // rate about the y axis through the origin. The particle is glued to its plate: it turns
  // with the plane (spin locked at the plane's rate, so the contact point moves with the
  // plane; a particle held at zero spin would slip by r·ω at the contact all along) and starts
  // with the plane's velocity at its centre.
  const double th0 = start_deg * kDeg, omega = rate_deg_s * kDeg;
  const Vec3 n(std::sin(th0), 0, std::cos(th0)), axis(0, 1, 0);
  const Vec3 start = r * n;
  world.AddSphere({start, omega * axis.cross(start), omega * axis, r, o.material, true});
  PlaneWall plane;
  plane.normal = n;
  plane.material = o.surface;
  plane.rot_axis = axis;  // right-handed about +y: increases the tilt
  plane.omega = omega;
  world.AddPlane(plane);
  TiltResult out;
  out.dt_s = world.dt();
  const double t_max = (max_deg - start_deg) / rate_deg_s;
  double next_sample = 0;
  // Position s along the plane in the plane's frame: constant while the particle sticks (up to
  // µm of elastic creep).
  double s_prev = 0;
  bool have_prev = false;
  SlideOnset onset;
  double t_stop = t_max;
  while (world.time() < t_stop) {
    const PlaneWall w = world.WallAt(0, world.time());
    const Vec3 dir = w.normal.cross(w.rot_axis).normalized();  // along the plane
    const double s = world.x(0).dot(dir);
    const double ang = start_deg + rate_deg_s * world.time();
    if (world.time() >= next_sample - 1e-12) {
      out.trajectory.push_back({world.time(), world.x(0), world.v(0)});
      out.plane_deg.push_back(ang);
      out.slide_m.push_back(s);
      next_sample += 1.0 / o.sample_fps;
    }
    if (out.onset_angle_deg < 0 && have_prev &&
        onset.Add(world.time(), std::abs(s - s_prev) / world.dt())) {
      out.onset_angle_deg = start_deg + rate_deg_s * onset.time_s();
      if (!(after_onset_s > 0)) break;
      t_stop = world.time() + after_onset_s;
    }
    s_prev = s;
    have_prev = true;
    world.Step();
    ++out.steps;
  }
  return out;
}

}  // namespace burdencal::sim
