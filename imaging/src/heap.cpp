// Angle of repose and profile from a heap photo: see heap.h.
#include "burdencal/imaging/heap.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "burdencal/constants.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/media.h"
#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool HeapOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(mm_per_px >= 0) || !std::isfinite(mm_per_px))
    return fail("--mm-per-px must be a positive number");
  if (!(checker_square_mm >= 0)) return fail("--checker-square-mm must be positive");
  if (!(foot_fraction >= 0 && foot_fraction < apex_fraction && apex_fraction <= 1))
    return fail("need 0 <= foot_fraction < apex_fraction <= 1");
  if (!(margin_fraction > 0.02 && margin_fraction < 0.4))
    return fail("margin_fraction must be in (0.02, 0.4)");
  return true;
}

nlohmann::json HeapSummary::ToJson() const {
  const bool scaled = mm_per_px > 0;
  nlohmann::json prof = nlohmann::json::array();
  const double k = scaled ? mm_per_px : 1.0;
  for (const auto& [x, h] : profile_px) prof.push_back({x * k, h * k});
  nlohmann::json j = {
      {"angle_deg", angle_deg},
      {"angle_u_deg", angle_u_deg},
      {"angle_left_deg", angle_left_deg},
      {"angle_left_u_deg", angle_left_u_deg},
      {"angle_right_deg", angle_right_deg},
      {"angle_right_u_deg", angle_right_u_deg},
      {"table_angle_deg", table_angle_deg},
      {"height_px", height_px},
      {"base_px", base_px},
      {"angle_height_base_deg", angle_height_base_deg},
      {"scale_source", scale_source},
      {"flank_rule", "straight part: heights between 20% and 80% of the heap height"}};
  if (scaled) {
    j["mm_per_px"] = mm_per_px;
    j["height_mm"] = height_px * mm_per_px;
    j["base_mm"] = base_px * mm_per_px;
    j["profile_mm"] = prof;
  } else {
    j["height_mm"] = nullptr;
    j["base_mm"] = nullptr;
    j["profile_px"] = prof;
  }
  return j;
}

namespace {

struct Flank {
  double angle_deg = 0, u_deg = 0;
  int n = 0;
};

Flank FitFlank(const std::vector<double>& x, const std::vector<double>& h, const std::string& src,
               const char* side) {
  if (x.size() < 8)
    throw InputError(
        src, fmt::format("{} flank has only {} columns in its straight part", side, x.size()));
  const PolyFit f = FitPolynomial(x, h, 1);
  // Lag-1 autocorrelation of the residuals inflates the variance: (1 + ρ) / (1 − ρ).
  double num = 0, den = 0;
  std::vector<double> r(x.size());
  for (size_t i = 0; i < x.size(); ++i) r[i] = h[i] - f.Eval(x[i]);
  for (size_t i = 0; i < r.size(); ++i) den += r[i] * r[i];
  for (size_t i = 1; i < r.size(); ++i) num += r[i] * r[i - 1];
  const double rho = den > 0 ? std::clamp(num / den, 0.0, 0.95) : 0.0;
  const double var = f.cov(1, 1) * (1 + rho) / (1 - rho);
  Flank out;
  const double slope = std::abs(f.coef[1]);
  out.angle_deg = std::atan(slope) * kDegPerRad;
  out.u_deg = std::sqrt(var) / (1 + slope * slope) * kDegPerRad;
  out.n = static_cast<int>(x.size());
  return out;
}

// Sub-pixel row of the strongest edge in column `c` of the gradient image between rows.
bool EdgeInColumn(const cv::Mat& gy, int c, int r0, int r1, double* row, double* strength) {
  int best = -1;
  double bv = 0;
  for (int r = std::max(1, r0); r < std::min(gy.rows - 1, r1); ++r) {
    const double v = std::abs(gy.at<float>(r, c));
    if (v > bv) bv = v, best = r;
  }
  if (best < 1 || best >= gy.rows - 1) return false;
  const double a = std::abs(gy.at<float>(best - 1, c)), b = bv,
               d = std::abs(gy.at<float>(best + 1, c));
  const double den = a - 2 * b + d;
  *row = best + (den < 0 ? 0.5 * (a - d) / den : 0.0);
  *strength = bv;
  return true;
}

double ScaleFromCheckerboard(const cv::Mat& gray, const HeapOptions& o, const std::string& src) {
  cv::Mat u8;
  gray.convertTo(u8, CV_8U, 255.0);
  std::vector<cv::Point2f> corners;
  const cv::Size pattern(o.checker_cols, o.checker_rows);
  if (!cv::findChessboardCorners(u8, pattern, corners,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
    throw InputError(src, fmt::format("no {}x{} checkerboard found for the scale", o.checker_cols,
                                      o.checker_rows));
  cv::cornerSubPix(u8, corners, {5, 5}, {-1, -1},
                   {cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3});
  // Mean spacing of neighbouring corners along rows and columns.
  double sum = 0;
  int n = 0;
  for (int r = 0; r < o.checker_rows; ++r)
    for (int c = 0; c < o.checker_cols; ++c) {
      const auto& p = corners[r * o.checker_cols + c];
      if (c + 1 < o.checker_cols) sum += cv::norm(corners[r * o.checker_cols + c + 1] - p), ++n;
      if (r + 1 < o.checker_rows) sum += cv::norm(corners[(r + 1) * o.checker_cols + c] - p), ++n;
    }
  return o.checker_square_mm / (sum / n);
}

}  // namespace

HeapSummary MeasureHeap(const std::string& path, const HeapOptions& opt) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(path, err);
  const cv::Mat gray = ReadStill(path);
  double mn, mx;
  cv::minMaxLoc(gray, &mn, &mx);
  if (mx - mn < 0.02) throw InputError(path, "image is blank (no contrast)");
  HeapSummary out;
  if (opt.mm_per_px > 0) {
    out.mm_per_px = opt.mm_per_px;
    out.scale_source = "given";
  } else if (opt.checker_square_mm > 0) {
    out.mm_per_px = ScaleFromCheckerboard(gray, opt, path);
    out.scale_source = "checkerboard";
  } else {
    out.scale_source = "none";
  }

  // 1. Table line from the outer columns.
  cv::Mat smooth, gy;
  cv::GaussianBlur(gray, smooth, {0, 0}, 1.5);
  cv::Sobel(smooth, gy, CV_32F, 0, 1, 3);
  const int W = gray.cols, H = gray.rows;
  const int margin = std::max(4, static_cast<int>(opt.margin_fraction * W));
  std::vector<double> xs, ys;
  for (int c = 2; c < W - 2; ++c) {
    if (c >= margin && c < W - margin) continue;
    double row, strength;
    if (EdgeInColumn(gy, c, H / 5, H - 2, &row, &strength)) xs.push_back(c), ys.push_back(row);
  }
  if (xs.size() < 10) throw InputError(path, "no table line found at the image sides");
  const PolyFit table = FitPolynomialRobust(xs, ys, 1, 3.0);
  int left_in = 0, right_in = 0;
  for (size_t i = 0; i < xs.size(); ++i)
    if (table.inlier[i]) (xs[i] < W / 2 ? left_in : right_in)++;
  if (left_in < 4 || right_in < 4 || table.rms > 2.0)
    throw InputError(path, "heap touches the image border (no straight table line on both sides)");
  const double tilt = std::atan(table.coef[1]);
  out.table_angle_deg = -tilt * kDegPerRad;

  // 2. Rotate so the table is horizontal (about the table point at the image centre).
  const cv::Point2f centre(0.5f * (W - 1), static_cast<float>(table.Eval(0.5 * (W - 1))));
  const cv::Mat rot = cv::getRotationMatrix2D(centre, tilt * kDegPerRad, 1.0);
  cv::Mat level;
  cv::warpAffine(gray, level, rot, gray.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                 cv::Scalar(-1));
  const int table_row = static_cast<int>(std::floor(centre.y));
  if (table_row < 10) throw InputError(path, "table line too close to the top of the image");
  // Otsu above the table on valid pixels.
  cv::Mat above = level.rowRange(0, table_row);
  cv::Mat valid = above >= 0;
  cv::Mat u8;
  above.convertTo(u8, CV_8U, 255.0);
  std::vector<uint8_t> vals;
  for (int r = 0; r < u8.rows; ++r)
    for (int c = 0; c < u8.cols; ++c)
      if (valid.at<uint8_t>(r, c)) vals.push_back(u8.at<uint8_t>(r, c));
  cv::Mat v(vals, false), vbin;
  const double t8 = cv::threshold(v, vbin, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  const double thr = t8 / 255.0;
  cv::Mat mask = (above < thr) & valid;
  const int k = std::max(3, H / 150) | 1;
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  cv::morphologyEx(mask, mask, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  cv::Mat labels, stats, cents;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, cents, 8, CV_32S);
  int heap = -1, area = 0;
  for (int i = 1; i < n; ++i) {
    const int bottom = stats.at<int>(i, cv::CC_STAT_TOP) + stats.at<int>(i, cv::CC_STAT_HEIGHT);
    if (bottom < table_row - 3) continue;  // must stand on the table
    if (stats.at<int>(i, cv::CC_STAT_AREA) > area)
      area = stats.at<int>(i, cv::CC_STAT_AREA), heap = i;
  }
  if (heap < 0 || area < 200) throw InputError(path, "no heap found on the table");
  const int bx = stats.at<int>(heap, cv::CC_STAT_LEFT), bw = stats.at<int>(heap, cv::CC_STAT_WIDTH);
  const int by = stats.at<int>(heap, cv::CC_STAT_TOP);
  if (bx <= 1 || bx + bw >= W - 1 || by <= 1)
    throw InputError(path, "heap touches the image border");

  // 3. Profile with sub-pixel top edges.
  std::vector<double> px, ph;
  for (int c = bx; c < bx + bw; ++c) {
    int top = -1;
    for (int r = 0; r < table_row; ++r)
      if (labels.at<int>(r, c) == heap) {
        top = r;
        break;
      }
    if (top < 0) continue;
    double y = top;
    if (top >= 1) {
      const double a = level.at<float>(top - 1, c), b = level.at<float>(top, c);
      if (a >= thr && b < thr && a != b) y = top - 1 + (a - thr) / (a - b);
    }
    const double h = centre.y - y;  // the table lies at row centre.y after levelling
    px.push_back(c);
    ph.push_back(h);
  }
  if (px.size() < 20) throw InputError(path, "heap too narrow to measure");
  // Apex: maximum of a running median over ~1 % of the width.
  const int win = std::max(2, static_cast<int>(px.size() / 100));
  size_t apex = 0;
  double hmax = -1;
  for (size_t i = 0; i < ph.size(); ++i) {
    std::vector<double> w;
    for (size_t j = (i >= static_cast<size_t>(win) ? i - win : 0);
         j <= std::min(ph.size() - 1, i + win); ++j)
      w.push_back(ph[j]);
    std::nth_element(w.begin(), w.begin() + w.size() / 2, w.end());
    if (w[w.size() / 2] > hmax) hmax = w[w.size() / 2], apex = i;
  }
  out.height_px = hmax;
  out.base_px = px.back() - px.front() + 1;
  out.angle_height_base_deg = std::atan2(2 * hmax, out.base_px) * 180 / M_PI;
  for (size_t i = 0; i < px.size(); ++i) out.profile_px.emplace_back(px[i] - px[apex], ph[i]);

  // 4. Flanks on their straight parts.
  std::vector<double> lx, lh, rx, rh;
  for (size_t i = 0; i < px.size(); ++i) {
    if (ph[i] < opt.foot_fraction * hmax || ph[i] > opt.apex_fraction * hmax) continue;
    (i < apex ? lx : rx).push_back(px[i]);
    (i < apex ? lh : rh).push_back(ph[i]);
  }
  const Flank L = FitFlank(lx, lh, path, "left"), R = FitFlank(rx, rh, path, "right");
  out.angle_left_deg = L.angle_deg, out.angle_left_u_deg = L.u_deg;
  out.angle_right_deg = R.angle_deg, out.angle_right_u_deg = R.u_deg;
  out.angle_deg = 0.5 * (L.angle_deg + R.angle_deg);
  out.angle_u_deg = 0.5 * std::hypot(L.u_deg, R.u_deg);
  return out;
}

}  // namespace burdencal::imaging
