// Rotating-drum free surface: see drum.h.
#include "burdencal/imaging/drum.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "burdencal/constants.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/media.h"
#include "burdencal/io/error.h"

namespace burdencal::imaging {

namespace {

// The window's edge to sub-pixel, from Hough's circle (quantized to a pixel, and drawn to
// whichever edge of a dark rim its accumulator prefers: the window's or the rim's outer one,
// a rim's width further out). Along 360 rays from the centre, the radial intensity within
// ±8 px of Hough's radius; the edge is the innermost local maximum of |dI/dr| above
// `min_step` (per px, over one pixel), refined by a parabola through its
// neighbours. A circle fitted to those points by least squares (Kåsa's algebraic fit) gives
// the centre and radius; with fewer than 90 rays seen, Hough's circle stands.
void RefineWindowEdge(const cv::Mat& gray, double min_step, DrumSummary* d) {
  // Sampled from the photo as it is: a dark rim a few pixels wide has two edges, and a blur
  // merges them into one peak (at the outer edge where the powder, darker than the rim, meets it).
  const double step = 0.25, half = 8;
  const int n = static_cast<int>(2 * half / step) + 1;
  std::vector<double> xs, ys;
  for (int k = 0; k < 360; ++k) {
    const double th = k * kPi / 180, ux = std::cos(th), uy = std::sin(th);
    std::vector<double> v(n);
    bool inside = true;
    for (int i = 0; i < n && inside; ++i) {
      const double r = d->radius_px - half + i * step;
      const double x = d->cx_px + r * ux, y = d->cy_px + r * uy;
      inside = x >= 0 && y >= 0 && x <= gray.cols - 2 && y <= gray.rows - 2;
      if (!inside) break;
      const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
      const double fx = x - x0, fy = y - y0;
      v[i] = (1 - fy) * ((1 - fx) * gray.at<float>(y0, x0) + fx * gray.at<float>(y0, x0 + 1)) +
             fy * ((1 - fx) * gray.at<float>(y0 + 1, x0) + fx * gray.at<float>(y0 + 1, x0 + 1));
    }
    if (!inside) continue;
    // |dI/dr| per px by central differences over one pixel (four samples).
    std::vector<double> g(n, 0.0);
    for (int i = 2; i + 2 < n; ++i) g[i] = std::abs(v[i + 2] - v[i - 2]) / (4 * step);
    for (int i = 3; i + 3 < n; ++i) {
      if (g[i] < min_step || g[i] < g[i - 1] || g[i] < g[i + 1]) continue;
      const double den = g[i - 1] - 2 * g[i] + g[i + 1];
      const double off = den < 0 ? 0.5 * (g[i - 1] - g[i + 1]) / den : 0.0;
      const double r = d->radius_px - half + (i + off) * step;
      xs.push_back(d->cx_px + r * ux), ys.push_back(d->cy_px + r * uy);
      break;
    }
  }
  if (xs.size() < 90) return;
  // Kåsa: x² + y² + D x + E y + F = 0 in the least-squares sense.
  Eigen::MatrixXd A(xs.size(), 3);
  Eigen::VectorXd b(xs.size());
  for (size_t i = 0; i < xs.size(); ++i) {
    A(i, 0) = xs[i], A(i, 1) = ys[i], A(i, 2) = 1;
    b(i) = -(xs[i] * xs[i] + ys[i] * ys[i]);
  }
  const Eigen::Vector3d p = A.colPivHouseholderQr().solve(b);
  const double cx = -p(0) / 2, cy = -p(1) / 2, r2 = cx * cx + cy * cy - p(2);
  if (!(r2 > 0)) return;
  const double r = std::sqrt(r2);
  if (std::hypot(cx - d->cx_px, cy - d->cy_px) > half || std::abs(r - d->radius_px) > half) return;
  d->cx_px = cx, d->cy_px = cy, d->radius_px = r;
}

}  // namespace

bool DrumOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(mm_per_px >= 0) || !std::isfinite(mm_per_px)) return fail("--mm-per-px must be > 0");
  if (polarity != "dark" && polarity != "light")
    return fail("--polarity must be one of dark, light");
  if (!(drum_radius_px >= 0) || !std::isfinite(drum_radius_px) || !std::isfinite(drum_cx_px) ||
      !std::isfinite(drum_cy_px))
    return fail("--drum must be cx,cy,r in px with r > 0");
  return true;
}

nlohmann::json DrumSummary::ToJson() const {
  nlohmann::json prof = nlohmann::json::array();
  for (const auto& [x, y] : profile) prof.push_back({x, y});
  nlohmann::json j = {
      {"angle_deg", angle_deg},
      {"angle_u_deg", angle_u_deg},
      {"angle_u_fit_deg", angle_u_fit_deg},
      {"angle_u_window_deg", angle_u_window_deg},
      {"surface_rises_to", surface_rises_to},
      {"drum", {{"cx_px", cx_px}, {"cy_px", cy_px}, {"radius_px", radius_px}}},
      {"drum_source", drum_source},
      {"fill_fraction", fill_fraction},
      {"max_profile_radius", max_profile_radius},
      {"profile_r", prof},
      {"angle_rule", "slope at the centre of a quintic through the surface within +-0.4 R"}};
  j["mm_per_px"] = mm_per_px > 0 ? nlohmann::json(mm_per_px) : nlohmann::json();
  j["radius_mm"] = mm_per_px > 0 ? nlohmann::json(radius_px * mm_per_px) : nlohmann::json();
  return j;
}

DrumSummary MeasureDrum(const std::string& path, const DrumOptions& opt) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(path, err);
  const cv::Mat gray = ReadStill(path);
  double mn, mx;
  cv::minMaxLoc(gray, &mn, &mx);
  if (mx - mn < 0.02) throw InputError(path, "image is blank (no contrast)");
  const int W = gray.cols, H = gray.rows;
  DrumSummary out;
  out.mm_per_px = opt.mm_per_px;

  // 1. The drum's window.
  if (opt.drum_radius_px > 0) {
    out.cx_px = opt.drum_cx_px, out.cy_px = opt.drum_cy_px, out.radius_px = opt.drum_radius_px;
    out.drum_source = "given";
    if (out.cx_px - out.radius_px < -1 || out.cx_px + out.radius_px > W + 1 ||
        out.cy_px - out.radius_px < -1 || out.cy_px + out.radius_px > H + 1)
      throw InputError(path, fmt::format("--drum {},{},{} extends beyond the {}x{} photo",
                                         out.cx_px, out.cy_px, out.radius_px, W, H));
  } else {
    cv::Mat g8, blurred;
    gray.convertTo(g8, CV_8U, 255.0);
    cv::GaussianBlur(g8, blurred, {0, 0}, 2.0);
    const int side = std::min(W, H);
    std::vector<cv::Vec3f> circles;
    cv::HoughCircles(blurred, circles, cv::HOUGH_GRADIENT, 1, side, 100, 30,
                     static_cast<int>(0.3 * side), static_cast<int>(0.52 * side));
    if (circles.empty())
      throw InputError(path,
                       "no drum window found (no circle of radius 0.3-0.5 of the photo's shorter "
                       "side; give --drum cx,cy,r)");
    const auto best = *std::max_element(circles.begin(), circles.end(),
                                        [](const auto& a, const auto& b) { return a[2] < b[2]; });
    out.cx_px = best[0], out.cy_px = best[1], out.radius_px = best[2];
    out.drum_source = "hough";
    RefineWindowEdge(gray, 0.05 * (mx - mn), &out);
  }
  const double R = out.radius_px, cx = out.cx_px, cy = out.cy_px, inner = 0.97 * R;

  // 2. Powder and air inside the window: Otsu's threshold over the window's pixels.
  std::vector<uint8_t> inside_values;
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c)
      if (std::hypot(c - cx, r - cy) <= inner)
        inside_values.push_back(static_cast<uint8_t>(std::lround(255 * gray.at<float>(r, c))));
  if (inside_values.size() < 400) throw InputError(path, "drum window too small to measure");
  const cv::Mat values(1, static_cast<int>(inside_values.size()), CV_8U, inside_values.data());
  cv::Mat ignored;
  const double thr =
      cv::threshold(values, ignored, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU) / 255.0;
  const bool dark = opt.polarity == "dark";
  auto powder = [&](double v) { return dark ? v < thr : v > thr; };
  long n_powder = 0;
  for (const uint8_t v : inside_values) n_powder += powder(v / 255.0);
  out.fill_fraction = static_cast<double>(n_powder) / inside_values.size();
  if (out.fill_fraction < 0.05 || out.fill_fraction > 0.95)
    throw InputError(path, fmt::format("the drum holds no free surface: powder fills {:.0f} % of "
                                       "the window (is --polarity right?)",
                                       100 * out.fill_fraction));

  // 3. The free surface: per column, the first air-to-powder crossing going down.
  std::vector<double> xs, ys;  // centre-relative, px, y up
  for (int c = static_cast<int>(std::ceil(cx - inner)); c <= static_cast<int>(cx + inner); ++c) {
    if (c < 0 || c >= W) continue;
    const double half = std::sqrt(std::max(0.0, inner * inner - (c - cx) * (c - cx)));
    const int top = std::max(0, static_cast<int>(std::ceil(cy - half)));
    const int bottom = std::min(H - 1, static_cast<int>(std::floor(cy + half)));
    if (bottom - top < 4 || powder(gray.at<float>(top, c))) continue;  // no air above
    for (int r = top + 1; r <= bottom; ++r) {
      const double a = gray.at<float>(r - 1, c), b = gray.at<float>(r, c);
      if (!powder(b)) continue;
      const double y = a != b ? r - 1 + (a - thr) / (a - b) : r;
      const double dx = c - cx, dy = cy - y;
      if (std::hypot(dx, dy) <= 0.95 * R) xs.push_back(dx), ys.push_back(dy);
      break;
    }
  }
  if (xs.size() < 20) throw InputError(path, "no free surface found across the drum");
  for (size_t i = 0; i < xs.size(); ++i) {
    out.profile.emplace_back(xs[i] / R, ys[i] / R);
    out.max_profile_radius = std::max(out.max_profile_radius, std::hypot(xs[i], ys[i]) / R);
  }

  // 4. The angle of the surface through the centre.
  auto slope_in = [&](double half_width, double* se) {
    std::vector<double> x, y;
    for (size_t i = 0; i < xs.size(); ++i)
      if (std::abs(xs[i]) <= half_width * R) x.push_back(xs[i]), y.push_back(ys[i]);
    if (x.size() < 8)
      throw InputError(path, fmt::format("the surface near the drum centre has only {} columns "
                                         "(within {:.1f} R)",
                                         x.size(), half_width));
    const PolyFit f = FitPolynomial(x, y, 5);
    if (se) *se = std::sqrt(f.cov(1, 1));
    return f.coef[1];
  };
  double se = 0;
  const double m = slope_in(0.4, &se);
  out.angle_deg = std::atan(std::abs(m)) * kDegPerRad;
  out.surface_rises_to = m < 0 ? "left" : "right";
  out.angle_u_fit_deg = se / (1 + m * m) * kDegPerRad;
  double sum = 0, ss = 0;
  std::vector<double> alternatives = {out.angle_deg};
  for (const double w : {0.3, 0.5})
    alternatives.push_back(std::atan(std::abs(slope_in(w, nullptr))) * kDegPerRad);
  for (double a : alternatives) sum += a / alternatives.size();
  for (double a : alternatives) ss += (a - sum) * (a - sum) / (alternatives.size() - 1);
  out.angle_u_window_deg = std::sqrt(ss);
  out.angle_u_deg = std::hypot(out.angle_u_fit_deg, out.angle_u_window_deg);
  return out;
}

}  // namespace burdencal::imaging
