// Rolling friction from a rolling-slope track: see roll.h.
#include "burdencal/imaging/roll.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "burdencal/constants.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/level.h"
#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool RollOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(mm_per_px > 0) || !std::isfinite(mm_per_px))
    return fail("--mm-per-px must be a positive number");
  if (!(diameter_mm > 0) || !std::isfinite(diameter_mm))
    return fail("--diameter-mm must be a positive number");
  if (!(slope_deg >= 0 && slope_deg < 90)) return fail("--slope-deg must be in (0, 90)");
  if (!(inertia_factor >= 0 && inertia_factor <= 1))
    return fail("--inertia-factor must be in [0, 1]");
  if (!(gravity_mps2 > 0)) return fail("gravity must be > 0");
  return true;
}

nlohmann::json RollSummary::ToJson() const {
  return {{"mu_r", mu_r},
          {"mu_r_u", mu_r_u},
          {"mu_r_eq17", mu_r_eq17},
          {"mu_r_eq17_m", mu_r_eq17_m},
          {"mu_r_note",
           "mu_r: energy balance with rotational energy (dimensionless, LIGGGHTS "
           "coefficientRollingFriction); mu_r_eq17: thesis Eq. 17 as printed divided "
           "by r; mu_r_eq17_m: Eq. 17 as printed (m)"},
          {"slope_deg", slope_deg},
          {"slope_u_deg", slope_u_deg},
          {"slope_source", slope_source},
          {"slope_track_deg", slope_track_deg},
          {"level_deg", level_source == "scene" ? nlohmann::json(level_deg) : nlohmann::json()},
          {"level_source", level_source},
          {"slope_line_deg",
           slope_line_deg > 0 ? nlohmann::json(slope_line_deg) : nlohmann::json(nullptr)},
          {"v1_mps", v1_mps},
          {"v2_mps", v2_mps},
          {"segment_m", segment_m},
          {"accel_mps2", accel_mps2},
          {"accel_mps2_u", accel_u_mps2},
          {"residual_rms_px", residual_rms_px},
          {"decel_rate_per_s", decel_rate_per_s},
          {"decel_rate_u_per_s", decel_rate_u_per_s},
          {"frames_used", frames_used},
          {"inertia_factor", options.inertia_factor},
          {"diameter_mm", options.diameter_mm},
          {"mm_per_px", options.mm_per_px}};
}

namespace {

// The slope surface in the background image: the straight edge parallel to the centre path
// (within 3°) and one particle radius from it, on the side away from the image top. Edge
// pixels (`edges`, EdgeMap of the background; empty without one) within ±2 px of the predicted
// surface line are fitted by total least squares; returns false when no such edge exists (plain
// backdrop, no background model). The angle is signed (SignedAngleDeg).
bool SlopeLineFromBackground(const cv::Mat& edges, const Eigen::Vector2d& p0,
                             const Eigen::Vector2d& u, double radius_px, double* angle_deg,
                             double* angle_u_deg) {
  if (edges.empty()) return false;
  Eigen::Vector2d nrm(-u.y(), u.x());
  if (nrm.y() < 0) nrm = -nrm;  // towards larger image y: below the path
  std::vector<Eigen::Vector2d> pts;
  for (int r = 0; r < edges.rows; ++r)
    for (int c = 0; c < edges.cols; ++c) {
      if (!edges.at<uint8_t>(r, c)) continue;
      const Eigen::Vector2d q = Eigen::Vector2d(c, r) - p0;
      if (std::abs(q.dot(nrm) - radius_px) <= 2.0 + 0.1 * radius_px)
        pts.push_back(Eigen::Vector2d(c, r));
    }
  if (pts.size() < 30) return false;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es = ScatterOf(pts);
  const Eigen::Vector2d dir = es.eigenvectors().col(1);
  const double ang = SignedAngleDeg(dir);
  if (std::abs(ang - SignedAngleDeg(u)) > 3.0) return false;
  // Angular standard error of a TLS line: σ_perp / (√n · σ_along).
  const double var_perp = es.eigenvalues()(0) / pts.size(),
               var_along = es.eigenvalues()(1) / pts.size();
  *angle_deg = ang;
  *angle_u_deg = std::sqrt(var_perp / var_along / pts.size()) * kDegPerRad;
  return true;
}

}  // namespace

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
  RollSummary out;
  // Angles are read against the scene's level line when it has one (a rolled camera tilts the
  // slope and the level alike), else against the image's rows.
  const cv::Mat edges = track.background.empty() ? cv::Mat() : EdgeMap(track.background);
  double level = 0;
  if (!edges.empty() && FindLevelLine(edges, &level)) {
    out.level_deg = level;
    out.level_source = "scene";
  }
  const double track_deg = std::abs(SignedAngleDeg(u) - level);
  const double track_u_deg = std::sqrt(line.cov(1, 1)) * (opt.mm_per_px / 1000.0) * kDegPerRad;

  out.options = opt;
  out.slope_track_deg = track_deg;
  double line_deg = 0, line_u = 0;
  const double r_px = 0.5 * opt.diameter_mm / opt.mm_per_px;
  if (SlopeLineFromBackground(edges, Eigen::Vector2d(xx[0], yy[0]), u, r_px, &line_deg, &line_u))
    out.slope_line_deg = line_deg = std::abs(line_deg - level);
  if (opt.slope_deg > 0) {
    out.slope_deg = opt.slope_deg;
    out.slope_u_deg = 0;
    out.slope_source = "given";
  } else if (out.slope_line_deg > 0) {
    out.slope_deg = line_deg;
    out.slope_u_deg = line_u;
    out.slope_source = "line";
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
  {
    // λ = −6 c₃ / (2 c₂) about the mid time; its u by the delta method on (c₂, c₃). The
    // positions are every found centre (not the inliers of the quadratic fits above: a
    // decelerating roll departs from a parabola most at its ends, so those inliers would select
    // the frames that hide the cubic term), with outliers trimmed against a cubic (LMedS).
    std::vector<double> ta, sa;
    for (size_t i = 0; i < t.size(); ++i)
      ta.push_back(t[i]),
          sa.push_back(Eigen::Vector2d(x[i] - xx[0], y[i] - yy[0]).dot(u) * opt.mm_per_px / 1000.0);
    const double tm = 0.5 * (ta.front() + ta.back());
    std::vector<double> tc_all(ta.size());
    for (size_t i = 0; i < ta.size(); ++i) tc_all[i] = ta[i] - tm;
    const PolyFit cf_all = FitPolynomialLmeds(tc_all, sa, 3);
    std::vector<double> tc, sc;
    for (size_t i = 0; i < ta.size(); ++i)
      if (cf_all.inlier[i]) tc.push_back(tc_all[i]), sc.push_back(sa[i]);
    const PolyFit cf = FitPolynomial(tc, sc, 3);
    const double c2 = cf.coef[2], c3 = cf.coef[3];
    out.decel_rate_per_s = -3 * c3 / c2;
    const Eigen::Vector2d grad(3 * c3 / (c2 * c2), -3 / c2);
    // The residuals of a rolling, textured ball are not white (its surface pattern moves the
    // centroid once per turn), so the variance is inflated by the lag-1 autocorrelation ρ of
    // the residuals, (1 + ρ) / (1 − ρ): the effective number of independent frames.
    double num = 0, den = 0, prev = 0;
    for (size_t i = 0; i < tc.size(); ++i) {
      const double r = sc[i] - cf.Eval(tc[i]);
      if (i) num += r * prev;
      den += r * r;
      prev = r;
    }
    const double rho = den > 0 ? std::clamp(num / den, 0.0, 0.99) : 0.0;
    out.decel_rate_u_per_s =
        std::sqrt(std::max(0.0, grad.dot(cf.cov.block<2, 2>(2, 2) * grad)) * (1 + rho) / (1 - rho));
  }
  const double th = out.slope_deg / kDegPerRad, g = opt.gravity_mps2;
  const double dv2 = out.v2_mps * out.v2_mps - out.v1_mps * out.v1_mps;
  const double L = out.segment_m;
  // Energy balance (DESIGN.md): μr = tanθ − (1 + I/(m r²)) (v₂² − v₁²) / (2 g L cosθ).
  const double k = 1 + opt.inertia_factor;
  out.mu_r = std::tan(th) - k * dv2 / (2 * g * L * std::cos(th));
  // (v₂² − v₁²)/(2L) equals the fitted a, so the uncertainty follows from a and θ.
  const double dmu_da = -k / (g * std::cos(th));
  const double dmu_dth =
      1 / std::pow(std::cos(th), 2) - k * a * std::sin(th) / (g * std::pow(std::cos(th), 2));
  out.mu_r_u = std::hypot(dmu_da * a_u, dmu_dth * out.slope_u_deg / kDegPerRad);
  // Thesis Eq. 17 as printed: μr = [2gL sinθ − (v₂² − v₁²)] r / (2 g cosθ L).
  out.mu_r_eq17 = (2 * g * L * std::sin(th) - dv2) / (2 * g * std::cos(th) * L);
  out.mu_r_eq17_m = out.mu_r_eq17 * 0.5 * opt.diameter_mm / 1000.0;
  return out;
}

}  // namespace burdencal::imaging
