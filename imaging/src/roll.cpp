// Rolling friction from a rolling-slope track: see roll.h.
#include "burdencal/imaging/roll.h"

#include <cmath>

#include "burdencal/constants.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool RollOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(mm_per_px > 0) || !std::isfinite(mm_per_px)) return fail("--mm-per-px must be a positive number");
  if (!(diameter_mm > 0) || !std::isfinite(diameter_mm)) return fail("--diameter-mm must be a positive number");
  if (!(slope_deg >= 0 && slope_deg < 90)) return fail("--slope-deg must be in (0, 90)");
  if (!(inertia_factor >= 0 && inertia_factor <= 1)) return fail("--inertia-factor must be in [0, 1]");
  if (!(gravity_mps2 > 0)) return fail("gravity must be > 0");
  return true;
}

nlohmann::json RollSummary::ToJson() const {
  return {{"mu_r", mu_r},
          {"mu_r_u", mu_r_u},
          {"mu_r_eq17", mu_r_eq17},
          {"mu_r_eq17_m", mu_r_eq17_m},
          {"mu_r_note", "mu_r: energy balance with rotational energy (dimensionless, LIGGGHTS "
                        "coefficientRollingFriction); mu_r_eq17: thesis Eq. 17 as printed divided "
                        "by r; mu_r_eq17_m: Eq. 17 as printed (m)"},
          {"slope_deg", slope_deg},
          {"slope_u_deg", slope_u_deg},
          {"slope_source", slope_source},
          {"v1_mps", v1_mps},
          {"v2_mps", v2_mps},
          {"segment_m", segment_m},
          {"accel_mps2", accel_mps2},
          {"accel_mps2_u", accel_u_mps2},
          {"residual_rms_px", residual_rms_px},
          {"frames_used", frames_used},
          {"inertia_factor", options.inertia_factor},
          {"diameter_mm", options.diameter_mm},
          {"mm_per_px", options.mm_per_px}};
}

RollSummary MeasureRoll(const Track& track, const RollOptions& opt, const std::string& source) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(source, err);
  std::vector<double> t, x, y;
  for (const auto& p : track.points)
    if (p.found && !p.touches_border) t.push_back(p.t_s), x.push_back(p.x_px), y.push_back(p.y_px);
  if (t.size() < 8) throw InputError(source, "particle found in fewer than 8 frames");
  const PolyFit fx = FitPolynomialLmeds(t, x, 2), fy = FitPolynomialLmeds(t, y, 2);
  std::vector<double> tt, xx, yy;
  for (size_t i = 0; i < t.size(); ++i)
    if (fx.inlier[i] && fy.inlier[i]) tt.push_back(t[i]), xx.push_back(x[i]), yy.push_back(y[i]);
  const size_t n = tt.size();
  if (n < 8) throw InputError(source, "fewer than 8 consistent positions on the slope");
  // Path direction u (down the slope) and the perpendicular offset as a line fit.
  Eigen::Vector2d d(xx.back() - xx.front(), yy.back() - yy.front());
  if (d.norm() < 5) throw InputError(source, "the particle does not roll (moves less than 5 px)");
  Eigen::Vector2d u = d.normalized();
  for (int it = 0; it < 2; ++it) {
    // Refine u from a line fit of the cross-track offset against the along-track distance.
    const Eigen::Vector2d nrm(-u.y(), u.x());
    std::vector<double> s(n), q(n);
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d p(xx[i] - xx[0], yy[i] - yy[0]);
      s[i] = p.dot(u);
      q[i] = p.dot(nrm);
    }
    const PolyFit line = FitPolynomial(s, q, 1);
    const double slope = line.coef[1];
    u = (u + slope * nrm).normalized();
  }
  const Eigen::Vector2d nrm(-u.y(), u.x());
  std::vector<double> s(n), q(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d p(xx[i] - xx[0], yy[i] - yy[0]);
    s[i] = p.dot(u) * opt.mm_per_px / 1000.0;
    q[i] = p.dot(nrm);
  }
  const PolyFit line = FitPolynomial(s, q, 1);  // residual slope (≈ 0) and its uncertainty
  const double track_deg = std::abs(std::atan2(-u.y(), std::abs(u.x()))) * kDegPerRad;
  const double track_u_deg = std::sqrt(line.cov(1, 1)) * (opt.mm_per_px / 1000.0) * kDegPerRad;

  RollSummary out;
  out.options = opt;
  if (opt.slope_deg > 0) {
    out.slope_deg = opt.slope_deg;
    out.slope_u_deg = 0;
    out.slope_source = "given";
  } else {
    out.slope_deg = track_deg;
    out.slope_u_deg = track_u_deg;
    out.slope_source = "track";
  }
  const PolyFit sf = FitPolynomial(tt, s, 2);
  const double a = 2 * sf.coef[2], a_u = 2 * std::sqrt(sf.cov(2, 2));
  const double t1 = tt.front(), t2 = tt.back();
  out.v1_mps = sf.Deriv(t1);
  out.v2_mps = sf.Deriv(t2);
  out.segment_m = sf.Eval(t2) - sf.Eval(t1);
  out.accel_mps2 = a;
  out.accel_u_mps2 = a_u;
  out.residual_rms_px = sf.rms * 1000.0 / opt.mm_per_px;
  out.frames_used = static_cast<int>(n);
  const double th = out.slope_deg / kDegPerRad, g = opt.gravity_mps2;
  const double dv2 = out.v2_mps * out.v2_mps - out.v1_mps * out.v1_mps;
  const double L = out.segment_m;
  // Energy balance (DESIGN.md): μr = tanθ − (1 + I/(m r²)) (v₂² − v₁²) / (2 g L cosθ).
  const double k = 1 + opt.inertia_factor;
  out.mu_r = std::tan(th) - k * dv2 / (2 * g * L * std::cos(th));
  // (v₂² − v₁²)/(2L) equals the fitted a, so the uncertainty follows from a and θ.
  const double dmu_da = -k / (g * std::cos(th));
  const double dmu_dth = 1 / std::pow(std::cos(th), 2) - k * a * std::sin(th) / (g * std::pow(std::cos(th), 2));
  out.mu_r_u = std::hypot(dmu_da * a_u, dmu_dth * out.slope_u_deg / kDegPerRad);
  // Thesis Eq. 17 as printed: μr = [2gL sinθ − (v₂² − v₁²)] r / (2 g cosθ L).
  out.mu_r_eq17 = (2 * g * L * std::sin(th) - dv2) / (2 * g * std::cos(th) * L);
  out.mu_r_eq17_m = out.mu_r_eq17 * 0.5 * opt.diameter_mm / 1000.0;
  return out;
}

}  // namespace burdencal::imaging
