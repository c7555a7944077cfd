// Static friction from a tilting-plane video: see tilt.h.
#include "burdencal/imaging/tilt.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <nlopt.hpp>
#include <opencv2/imgproc.hpp>

#include "burdencal/constants.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/level.h"
#include "burdencal/imaging/media.h"
#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool TiltOptions::IsValid(std::string* error) const {
  if (!(max_slide_px > 2)) {
    if (error) *error = "max_slide_px must be > 2";
    return false;
  }
  return true;
}

nlohmann::json TiltSummary::ToJson() const {
  nlohmann::json per = nlohmann::json::array();
  for (size_t i = 0; i < t_s.size(); ++i)
    per.push_back(
        {t_s[i],
         std::isfinite(angle_deg[i]) ? nlohmann::json(angle_deg[i]) : nlohmann::json(nullptr),
         std::isfinite(slide_px[i]) ? nlohmann::json(slide_px[i]) : nlohmann::json(nullptr)});
  return {{"mu_s", mu_s},
          {"mu_s_u", mu_s_u},
          {"onset_angle_deg", onset_angle_deg},
          {"onset_angle_u_deg", onset_angle_u_deg},
          {"onset_t_s", onset_t_s},
          {"onset_t_u_s", onset_t_u_s},
          {"onset_accel_px_s2", onset_accel_px_s2},
          {"slide_noise_px", slide_noise_px},
          {"onset_accel_u_px_s2", onset_accel_u_px_s2},
          {"tilt_rate_deg_s", tilt_rate_deg_s},
          {"plane_angle_rms_deg", plane_angle_rms_deg},
          {"level_deg", level_source == "scene" ? nlohmann::json(level_deg) : nlohmann::json()},
          {"level_source", level_source},
          {"frames", frames},
          {"frames_used", frames_used},
          {"per_frame_columns", {"t_s", "plane_angle_deg", "plate_along_plane_px"}},
          {"per_frame", per}};
}

namespace {

struct FrameMeasure {
  bool ok = false;
  double angle_deg = 0;  // plane angle, image x right / y up
  double along_px = 0;   // plate centroid along the plane, from the plane centroid
};

int LargestComponent(const cv::Mat& mask, cv::Mat& labels, cv::Mat& stats) {
  cv::Mat centroids;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  int best = -1, area = 0;
  for (int i = 1; i < n; ++i)
    if (stats.at<int>(i, cv::CC_STAT_AREA) > area)
      area = stats.at<int>(i, cv::CC_STAT_AREA), best = i;
  return best;
}

// The plane's pose in the image: centre of its mid-line, direction (y down), half thickness and
// half length (px).
struct PlanePose {
  bool ok = false;
  double cx = 0, cy = 0, phi = 0, half_thick = 0, half_len = 0;
};

// A component is a plane when it is a bar: its second moments' axes differ by a factor of 20.
bool IsBar(const cv::Moments& m) {
  const double l1 = m.mu20 + m.mu02,
               l2 = std::sqrt(4 * m.mu11 * m.mu11 + std::pow(m.mu20 - m.mu02, 2));
  return (l1 - l2) > 0 && (l1 + l2) / (l1 - l2) >= 20;
}

// A light plane (the rendered rigs): its pose from the second moments of its component, which
// the dark plate on it does not join.
PlanePose PoseFromMoments(const cv::Moments& pm) {
  PlanePose p;
  p.cx = pm.m10 / pm.m00, p.cy = pm.m01 / pm.m00;
  p.phi = 0.5 * std::atan2(2 * pm.mu11, pm.mu20 - pm.mu02);
  const double l1 = pm.mu20 + pm.mu02,
               l2 = std::sqrt(4 * pm.mu11 * pm.mu11 + std::pow(pm.mu20 - pm.mu02, 2));
  p.half_thick = std::sqrt(3.0 * (l1 - l2) / 2 / pm.m00);  // from the minor moment
  p.half_len = std::sqrt(3.0 * (l1 + l2) / 2 / pm.m00);
  p.ok = true;
  return p;
}

// A dark plane before a light wall (a lab's plain scene): a dark block on it joins its
// component and would tilt its moments, so the pose comes from the plane's lower face, which the
// slider never touches. The moments give a first axis; along it, the lowest pixel of each
// 1-px column of the component is a point of the lower face; a robust line through them is the
// face; the thickness is the median extent of the columns (the block covers a minority).
PlanePose PoseFromLowerFace(const cv::Mat& mask, const cv::Moments& pm) {
  const PlanePose rough = PoseFromMoments(pm);
  const double ux = std::cos(rough.phi), uy = std::sin(rough.phi);
  double nx = -uy, ny = ux;  // normal, oriented up (−y)
  if (ny > 0) nx = -nx, ny = -ny;
  std::map<int, std::pair<double, double>> columns;  // a bin -> (lowest b, highest b)
  for (int r = 0; r < mask.rows; ++r) {
    const uint8_t* row = mask.ptr<uint8_t>(r);
    for (int c = 0; c < mask.cols; ++c) {
      if (!row[c]) continue;
      const double a = (c - rough.cx) * ux + (r - rough.cy) * uy;
      const double b = (c - rough.cx) * nx + (r - rough.cy) * ny;
      auto [it, fresh] = columns.try_emplace(static_cast<int>(std::lround(a)), b, b);
      if (!fresh)
        it->second.first = std::min(it->second.first, b),
        it->second.second = std::max(it->second.second, b);
    }
  }
  PlanePose p;
  if (columns.size() < 20) return p;
  std::vector<double> a, lower, extent;
  for (const auto& [k, v] : columns)
    a.push_back(k), lower.push_back(v.first), extent.push_back(v.second - v.first + 1);
  const PolyFit face = FitPolynomialRobust(a, lower, 1);
  std::nth_element(extent.begin(), extent.begin() + extent.size() / 2, extent.end());
  const double thick = extent[extent.size() / 2];
  const double slope = face.coef[1], a_mid = 0.5 * (a.front() + a.back());
  // The face's direction in the image, and the mid-line's centre half a thickness above it.
  p.phi = std::atan2(uy + slope * ny, ux + slope * nx);
  const double b_mid = face.Eval(a_mid) + 0.5 * thick;
  p.cx = rough.cx + a_mid * ux + b_mid * nx;
  p.cy = rough.cy + a_mid * uy + b_mid * ny;
  p.half_thick = 0.5 * thick;
  p.half_len = 0.5 * (a.back() - a.front() + 1);
  p.ok = true;
  return p;
}

FrameMeasure MeasureFrame(const cv::Mat& gray) {
  FrameMeasure m;
  cv::Mat u8;
  gray.convertTo(u8, CV_8U, 255.0);
  cv::Mat bright;
  cv::threshold(u8, bright, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  // The plane is the largest component of one Otsu class that is a bar: the light class first
  // (a light plane before a darker backdrop), else the dark one (a dark plane before a light
  // wall).
  PlanePose pose;
  for (const bool light : {true, false}) {
    cv::Mat labels, stats;
    const cv::Mat cls = light ? bright : ~bright;
    const int plane = LargestComponent(cls, labels, stats);
    if (plane < 0) continue;
    const cv::Mat plane_mask = labels == plane;
    const cv::Moments pm = cv::moments(plane_mask, true);
    if (pm.m00 < 100 || !IsBar(pm)) continue;
    pose = light ? PoseFromMoments(pm) : PoseFromLowerFace(plane_mask, pm);
    break;
  }
  if (!pose.ok) return m;
  const double cx = pose.cx, cy = pose.cy, phi = pose.phi;
  m.angle_deg = -phi * kDegPerRad;
  // The plate sits on the plane: search a band above the plane's top face, as deep as the plane
  // is long / 6, and take the dark Otsu class of that band.
  const double ux = std::cos(phi), uy = std::sin(phi);  // along the plane, image axes
  double nx = -uy, ny = ux;                             // normal; orient it upwards (−y)
  if (ny > 0) nx = -nx, ny = -ny;
  const double half_thick = pose.half_thick, half_len = pose.half_len;
  const double depth = std::max(10.0, half_len / 3);
  cv::Mat band(u8.size(), CV_8U, cv::Scalar(0));
  std::vector<uint8_t> vals;
  for (int r = 0; r < u8.rows; ++r)
    for (int c = 0; c < u8.cols; ++c) {
      const double b = (c - cx) * nx + (r - cy) * ny, a = (c - cx) * ux + (r - cy) * uy;
      if (b > half_thick + 1 && b < half_thick + depth && std::abs(a) < half_len) {
        band.at<uint8_t>(r, c) = 255;
        vals.push_back(u8.at<uint8_t>(r, c));
      }
    }
  if (vals.size() < 50) return m;
  cv::Mat v(vals, false);
  double t_dark = cv::threshold(v, v.clone(), 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  // Before a textured wall Otsu can split the wall's own blotches (the plate is a small part of
  // the band): the plate must also lie 4 robust sigmas below the band's median, the wall's level.
  {
    std::vector<uint8_t> w = vals;
    std::nth_element(w.begin(), w.begin() + w.size() / 2, w.end());
    const double median = w[w.size() / 2];
    for (auto& x : w) x = static_cast<uint8_t>(std::abs(x - median));
    std::nth_element(w.begin(), w.begin() + w.size() / 2, w.end());
    t_dark = std::min(t_dark, median - 4 * 1.4826 * std::max<double>(1, w[w.size() / 2]));
  }
  cv::Mat dark = (u8 < t_dark) & band;
  cv::morphologyEx(dark, dark, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  // The plate rests on the plane: the largest dark component with pixels within 4 px of the top
  // face (a dark blotch of a textured wall in the band does not touch it).
  cv::Mat dl, ds, centroids;
  const int n = cv::connectedComponentsWithStats(dark, dl, ds, centroids, 8, CV_32S);
  std::vector<uint8_t> on_face(n, 0);
  for (int r = 0; r < dl.rows; ++r)
    for (int c = 0; c < dl.cols; ++c) {
      const int k = dl.at<int>(r, c);
      if (k <= 0 || on_face[k]) continue;
      if ((c - cx) * nx + (r - cy) * ny < half_thick + 5) on_face[k] = 1;
    }
  int plate = -1, area = 0;
  for (int k = 1; k < n; ++k)
    if (on_face[k] && ds.at<int>(k, cv::CC_STAT_AREA) > area)
      area = ds.at<int>(k, cv::CC_STAT_AREA), plate = k;
  if (plate < 0) return m;
  const cv::Moments qm = cv::moments(dl == plate, true);
  if (qm.m00 < 20) return m;
  const double px = qm.m10 / qm.m00, py = qm.m01 / qm.m00;
  // Orient u up the slope (towards smaller image y).
  const double sgn = uy > 0 ? -1.0 : 1.0;
  m.along_px = sgn * ((px - cx) * ux + (py - cy) * uy);
  m.ok = true;
  return m;
}

// For fixed t0: least squares of s = s0 + c2 τ² + c3 τ³ (τ = max(t − t0, 0)); returns SSR.
double HingeSsr(const std::vector<double>& t, const std::vector<double>& s, double t0,
                Eigen::Vector3d* coef = nullptr) {
  Eigen::MatrixXd A(t.size(), 3);
  Eigen::VectorXd b(t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    const double tau = std::max(0.0, t[i] - t0);
    A.row(i) << 1.0, tau * tau, tau * tau * tau;
    b(i) = s[i];
  }
  const Eigen::Vector3d c = A.colPivHouseholderQr().solve(b);
  if (coef) *coef = c;
  return (A * c - b).squaredNorm();
}

}  // namespace

TiltSummary MeasureTilt(const std::string& media, double fps, const TiltOptions& opt) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(media, err);
  if (!(fps > 0) || !std::isfinite(fps))
    throw InputError(media, fmt::format("--fps must be > 0 (got {})", fps));
  // One pass over the clip. The level line is the first frame's (level_from < 0) or one given
  // (its angle and centre row); the base below it is backdrop to the plane's segmentation.
  // Returns the last frame as read (the level check below needs it).
  auto pass = [&](TiltSummary& out, int level_from, double level_deg, double level_row) {
    auto reader = MediaReader::Open(media);
    cv::Mat f, last, below_level;
    int i = 0;
    double range = 0;
    auto mask_below = [&](double angle, double row) {
      out.level_source = "scene";
      out.level_deg = angle;
      out.level_row_px = row;
      const double t = std::tan(angle / kDegPerRad), cc = 0.5 * (f.cols - 1);
      below_level = cv::Mat::zeros(f.size(), CV_8U);
      for (int r = 0; r < f.rows; ++r)
        for (int c = 0; c < f.cols; ++c)
          if (r > row - (c - cc) * t - 2) below_level.at<uint8_t>(r, c) = 255;
    };
    while (reader->Next(f)) {
      double mn, mx;
      cv::minMaxLoc(f, &mn, &mx);
      range = std::max(range, mx - mn);
      f.copyTo(last);
      if (i == 0) {
        double angle = 0, row = 0;
        if (level_from < 0 && FindLevelLine(EdgeMap(f), &angle, &row)) mask_below(angle, row);
        if (level_from > 0) mask_below(level_deg, level_row);
      }
      if (!below_level.empty()) {
        std::vector<float> v(f.begin<float>(), f.end<float>());
        std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
        f.setTo(v[v.size() / 2], below_level);
      }
      const FrameMeasure m = MeasureFrame(f);
      out.t_s.push_back(i / fps);
      out.angle_deg.push_back(m.ok ? m.angle_deg : NAN);
      out.slide_px.push_back(m.ok ? m.along_px : NAN);
      ++i;
    }
    out.frames = i;
    if (i == 0) throw InputError(media, "media contains no frames");
    if (range < 1e-3) throw InputError(media, "all frames are blank (no contrast)");
    return last;
  };
  TiltSummary out;
  const cv::Mat last = pass(out, -1, 0, 0);
  // The level line must be the fixed base's: the same line in the last frame. A plane that
  // starts within 5 deg of level can pass for it in the first frame and has turned away by
  // the last; then the last frame's own level line is used (or none, the image's rows).
  double angle = 0, row = 0;
  const bool found_last = out.level_source == "scene" && FindLevelLine(EdgeMap(last), &angle, &row);
  const bool confirmed =
      found_last && std::abs(angle - out.level_deg) <= 0.3 && std::abs(row - out.level_row_px) <= 3;
  if (out.level_source == "scene" && !confirmed) {
    out = TiltSummary();
    pass(out, found_last ? 1 : 0, angle, row);
  }
  // Plane angles read against the scene's level line (the fixed base), so a rolled camera
  // does not tilt them.
  if (out.level_source == "scene")
    for (double& a : out.angle_deg) a -= out.level_deg;
  AnalyzeTiltSeries(&out, fps, opt, media);
  return out;
}

void AnalyzeTiltSeries(TiltSummary* summary, double fps, const TiltOptions& opt,
                       const std::string& media) {
  TiltSummary& out = *summary;
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(media, err);
  if (!(fps > 0) || !std::isfinite(fps))
    throw InputError(media, fmt::format("--fps must be > 0 (got {})", fps));
  if (out.angle_deg.size() != out.t_s.size() || out.slide_px.size() != out.t_s.size())
    throw InputError(media, "the tilt series must give an angle and a slide for every time");
  std::vector<double> t, a, s;
  for (size_t k = 0; k < out.t_s.size(); ++k)
    if (std::isfinite(out.angle_deg[k]))
      t.push_back(out.t_s[k]), a.push_back(out.angle_deg[k]), s.push_back(out.slide_px[k]);
  if (t.size() < 10)
    throw InputError(media, "no tilting plane with a particle plate found (fewer than 10 frames)");

  // Angle line θ(t).
  const PolyFit af = FitPolynomialRobust(t, a, 1);
  out.tilt_rate_deg_s = af.coef[1];
  out.plane_angle_rms_deg = af.rms;
  if (std::abs(out.tilt_rate_deg_s) * (t.back() - t.front()) < 0.5)
    throw InputError(media, "the plane does not tilt (less than 0.5 degrees over the clip)");

  // Rough onset: first frame whose displacement from the early median exceeds 8 noise sigmas.
  const size_t n0 = std::max<size_t>(5, t.size() / 10);
  std::vector<double> early(s.begin(), s.begin() + n0);
  std::nth_element(early.begin(), early.begin() + n0 / 2, early.end());
  const double s_early = early[n0 / 2];
  std::vector<double> dev;
  for (size_t k = 0; k < n0; ++k) dev.push_back(std::abs(s[k] - s_early));
  std::nth_element(dev.begin(), dev.begin() + n0 / 2, dev.end());
  out.slide_noise_px = 1.4826 * dev[n0 / 2];
  const double noise = std::max(out.slide_noise_px, 0.02);
  size_t moved = t.size();
  for (size_t k = 0; k < t.size(); ++k)
    if (std::abs(s[k] - s_early) > std::max(8 * noise, 1.0)) {
      // Require it to stay moved (not a glitch).
      bool stays = true;
      for (size_t q = k; q < std::min(t.size(), k + 3); ++q)
        stays &= std::abs(s[q] - s_early) > std::max(8 * noise, 1.0);
      if (stays) {
        moved = k;
        break;
      }
    }
  if (moved == t.size()) throw InputError(media, "the particle plate never slides in the clip");
  size_t end = moved;
  while (end < t.size() && std::abs(s[end] - s_early) < opt.max_slide_px) ++end;
  std::vector<double> tf(t.begin(), t.begin() + end), sf(s.begin(), s.begin() + end);
  out.frames_used = static_cast<int>(tf.size());
  // Profile of SSR over t0: a grid over the frames before the rough onset, then NLopt.
  const double dt = 1.0 / fps;
  double best_t0 = t[moved], best = 1e300;
  for (double t0 = t[moved] - 60 * dt; t0 <= t[moved]; t0 += 0.25 * dt) {
    if (t0 < tf.front()) continue;
    const double r = HingeSsr(tf, sf, t0);
    if (r < best) best = r, best_t0 = t0;
  }
  nlopt::opt solver(nlopt::LN_BOBYQA, 1);
  solver.set_lower_bounds(std::vector<double>{best_t0 - 1.0 * dt});
  solver.set_upper_bounds(std::vector<double>{best_t0 + 1.0 * dt});
  solver.set_xtol_abs(1e-6 * dt);
  std::pair<std::vector<double>*, std::vector<double>*> data(&tf, &sf);
  solver.set_min_objective(
      [](const std::vector<double>& x, std::vector<double>&, void* data) {
        auto* d = static_cast<std::pair<std::vector<double>*, std::vector<double>*>*>(data);
        return HingeSsr(*d->first, *d->second, x[0]);
      },
      &data);
  std::vector<double> x{best_t0};
  double minf = best;
  try {
    solver.optimize(x, minf);
  } catch (const std::exception&) {
    // Keep the grid optimum: BOBYQA can stop on a flat profile.
  }
  const double t0 = minf <= best ? x[0] : best_t0;
  const double ssr0 = std::min(minf, best);
  const double s2 = ssr0 / std::max<double>(1, tf.size() - 4);
  // Profile curvature: ΔSSR = s² at ±σ(t0).
  const double h = 0.25 * dt;
  const double curv = (HingeSsr(tf, sf, t0 + h) - 2 * ssr0 + HingeSsr(tf, sf, t0 - h)) / (h * h);
  {
    // Covariance of (s₀, c₂, c₃) at the fitted onset: (AᵀA)⁻¹ s².
    Eigen::MatrixXd A(tf.size(), 3);
    for (size_t i = 0; i < tf.size(); ++i) {
      const double tau = std::max(0.0, tf[i] - t0);
      A.row(i) << 1.0, tau * tau, tau * tau * tau;
    }
    Eigen::Vector3d c;
    HingeSsr(tf, sf, t0, &c);
    const Eigen::Matrix3d cov = (A.transpose() * A).inverse() * s2;
    out.onset_accel_px_s2 = 2 * c[1];
    out.onset_accel_u_px_s2 = 2 * std::sqrt(std::max(0.0, cov(1, 1)));
  }
  out.onset_t_s = t0;
  out.onset_t_u_s = curv > 0 ? std::sqrt(2 * s2 / curv) : dt;
  out.onset_angle_deg = af.Eval(t0);
  const double var_line = af.cov(0, 0) + 2 * t0 * af.cov(0, 1) + t0 * t0 * af.cov(1, 1);
  out.onset_angle_u_deg = std::sqrt(var_line + std::pow(out.tilt_rate_deg_s * out.onset_t_u_s, 2));
  const double th = std::abs(out.onset_angle_deg) / kDegPerRad;
  out.mu_s = std::tan(th);
  out.mu_s_u = out.onset_angle_u_deg / kDegPerRad / std::pow(std::cos(th), 2);
  out.onset_angle_deg = std::abs(out.onset_angle_deg);
}

}  // namespace burdencal::imaging
