// Angle of repose and profile from a heap photo: see heap.h.
#include "burdencal/imaging/heap.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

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
  if (roi_w != 0 || roi_h != 0 || roi_x != 0 || roi_y != 0) {
    if (roi_x < 0 || roi_y < 0) return fail("--roi x,y must not be negative");
    if (roi_w < 40 || roi_h < 40) return fail("--roi needs a width and height of at least 40 px");
  }
  if (polarity != "auto" && polarity != "dark" && polarity != "light")
    return fail("--polarity must be dark, light or auto (is '" + polarity + "')");
  if (flank != "both" && flank != "left" && flank != "right")
    return fail("--flank must be left, right or both (is '" + flank + "')");
  if (!(camera_elevation_deg >= 0 && camera_elevation_deg < 30))
    return fail("--camera-elevation-deg must be in [0, 30)");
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
      {"angle_u_fit_deg", angle_u_fit_deg},
      {"angle_u_sides_deg", angle_u_sides_deg},
      {"angle_u_band_deg", angle_u_band_deg},
      {"polarity", polarity},
      {"flank", flank},
      {"angle_left_deg", angle_left_deg},
      {"angle_left_u_deg", angle_left_u_deg},
      {"angle_right_deg", angle_right_deg},
      {"angle_right_u_deg", angle_right_u_deg},
      {"table_angle_deg", table_angle_deg},
      {"camera_elevation_deg", camera_elevation_deg},
      {"table_band_px", table_band_px},
      {"funnel_neck_px", funnel_neck_px > 0 ? nlohmann::json(funnel_neck_px) : nlohmann::json()},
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

// The flank's angle from its silhouette slope m' seen at camera elevation ε (heap.h, 5):
// tan α = √(m'² / cos²ε + tan²ε); at ε = 0 simply atan m'.
Flank FitFlank(const std::vector<double>& x, const std::vector<double>& h, const std::string& src,
               const char* side, double elevation_rad) {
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
  const double seen = std::abs(f.coef[1]), c = std::cos(elevation_rad);
  const double te = std::tan(elevation_rad);
  const double slope = std::sqrt(seen * seen / (c * c) + te * te);
  out.angle_deg = std::atan(slope) * kDegPerRad;
  // dα/dm' = (m' / cos²ε) / (tan α (1 + tan²α)); at ε = 0, 1 / (1 + m'²).
  const double dslope = slope > 0 ? seen / (c * c) / slope : 1.0 / (c * c);
  out.u_deg = std::sqrt(var) * dslope / (1 + slope * slope) * kDegPerRad;
  out.n = static_cast<int>(x.size());
  return out;
}

// The table line. Per column, the up-to-three strongest local maxima of |∂I/∂y| below the top
// fifth are edge candidates (sub-pixel rows); the line through candidates of two columns far
// apart that the most columns support (a candidate within 1.5 px) is the table: the table's
// edge runs across the whole width — behind the heap it is the heap's own foot line on the
// table — while a stray particle, the heap's flanks or a wall's texture hold a few columns
// only. Its candidates are then fitted robustly. The line must be supported in at least a
// tenth of each half of the image; otherwise the photo has no straight table line and says so.
struct EdgeCandidate {
  double row, strength;
};
using EdgeColumns = std::vector<std::vector<EdgeCandidate>>;  // per image column

EdgeColumns FindEdgeCandidates(const cv::Mat& gy, const std::string& path) {
  const int W = gy.cols, H = gy.rows;
  EdgeColumns col(W);
  std::vector<double> strongest;
  for (int c = 2; c < W - 2; ++c) {
    std::vector<EdgeCandidate> peaks;
    for (int r = std::max(2, H / 5); r < H - 2; ++r) {
      const double v = std::abs(gy.at<float>(r, c));
      const double a = std::abs(gy.at<float>(r - 1, c)), d = std::abs(gy.at<float>(r + 1, c));
      if (v <= 0 || v < a || v <= d) continue;
      const double den = a - 2 * v + d;
      peaks.push_back({r + (den < 0 ? 0.5 * (a - d) / den : 0.0), v});
    }
    std::sort(peaks.begin(), peaks.end(), [](const EdgeCandidate& x, const EdgeCandidate& y) {
      return x.strength > y.strength;
    });
    if (peaks.size() > 3) peaks.resize(3);
    if (!peaks.empty()) strongest.push_back(peaks[0].strength);
    col[c] = peaks;
  }
  if (strongest.size() < 20) throw InputError(path, "no straight table line found (no edges)");
  // Candidates weaker than a fifth of the median column's strongest edge are texture or noise.
  std::nth_element(strongest.begin(), strongest.begin() + strongest.size() / 2, strongest.end());
  const double floor = 0.2 * strongest[strongest.size() / 2];
  for (auto& peaks : col)
    peaks.erase(std::remove_if(peaks.begin(), peaks.end(),
                               [&](const EdgeCandidate& k) { return k.strength < floor; }),
                peaks.end());
  return col;
}

// Columns with an edge candidate within 1.5 px of the line row0 + slope · column (and those
// candidates, when asked).
int LineSupport(const EdgeColumns& col, double row0, double slope, std::vector<double>* xs,
                std::vector<double>* ys) {
  int n = 0;
  for (int c = 0; c < static_cast<int>(col.size()); ++c) {
    double best = 1.5;
    const EdgeCandidate* hit = nullptr;
    for (const auto& k : col[c]) {
      const double d = std::abs(k.row - (row0 + slope * c));
      if (d <= best) best = d, hit = &k;
    }
    if (!hit) continue;
    ++n;
    if (xs) xs->push_back(c), ys->push_back(hit->row);
  }
  return n;
}

// Enough support on each half of the image for a table edge.
bool SupportedOnBothSides(const std::vector<double>& xs, int W, int* left_n, int* right_n) {
  *left_n = *right_n = 0;
  for (double x : xs) (x < 0.5 * W ? *left_n : *right_n)++;
  const int need = std::max(10, W / 20);
  return *left_n >= need && *right_n >= need;
}

// Both outer tenths of the image hold at least 3 supporting columns: a table edge runs across
// the whole photo, the flat bottom of a heap's base ellipse seen from above does not.
bool SpansTheImage(const std::vector<double>& xs, int W) {
  int l = 0, r = 0;
  for (double x : xs) l += x<0.1 * W, r += x> 0.9 * W;
  return l >= 3 && r >= 3;
}

// `across`: the two RANSAC columns come from the outer tenths, so the line spans the image
// (a camera above table level, where the heap's flat base ellipse must not pass for a table
// edge); otherwise from the outer 40 % of each side.
PolyFit FindTableLine(const EdgeColumns& col, const std::string& path, bool across) {
  const int W = static_cast<int>(col.size());
  auto support = [&](double row0, double slope, std::vector<double>* xs, std::vector<double>* ys) {
    return LineSupport(col, row0, slope, xs, ys);
  };
  // Two columns from the outer 40 % (or tenth) of each side: a line through them spans the
  // image.
  std::mt19937 rng(12345);
  const double outer = across ? 0.1 : 0.4;
  std::uniform_int_distribution<int> left(2, std::max(3, static_cast<int>(outer * W))),
      right(std::min(W - 4, static_cast<int>((1 - outer) * W)), W - 3);
  int best_n = 0;
  double best_row0 = 0, best_slope = 0;
  for (int trial = 0; trial < 600; ++trial) {
    const int a = left(rng), b = right(rng);
    if (col[a].empty() || col[b].empty()) continue;
    const EdgeCandidate& ka = col[a][rng() % col[a].size()];
    const EdgeCandidate& kb = col[b][rng() % col[b].size()];
    const double slope = (kb.row - ka.row) / (b - a);
    if (std::abs(slope) > 0.2) continue;  // a table within ±11° of the image rows
    const double row0 = ka.row - slope * a;
    const int n = support(row0, slope, nullptr, nullptr);
    if (n > best_n) best_n = n, best_row0 = row0, best_slope = slope;
  }
  std::vector<double> xs, ys;
  support(best_row0, best_slope, &xs, &ys);
  int left_n = 0, right_n = 0;
  if (!SupportedOnBothSides(xs, W, &left_n, &right_n))
    throw InputError(path, fmt::format("no straight table line found (the best line is supported "
                                       "by {} columns on the left and {} on the right, of {} "
                                       "needed on each side)",
                                       left_n, right_n, std::max(10, W / 20)));
  const PolyFit table = FitPolynomialRobust(xs, ys, 1, 3.0);
  if (table.rms > 2.0)
    throw InputError(path,
                     fmt::format("the table line is not straight (rms {:.2f} px)", table.rms));
  return table;
}

// The table top seen from an elevated camera is a band between two parallel edges; the table
// line is one of them (the heap's texture hides both behind the heap, so either may win).
// The other is the edge parallel to it, above or below, that the most columns support on both
// halves and across the image. Returns the band's height in px (square to the edges) and sets
// `front_offset_px` to the rows from the table line down to the front edge (0 when the table
// line is the front edge).
double FindTableBand(const EdgeColumns& col, const PolyFit& table, int H, const std::string& path,
                     double* front_offset_px) {
  const int W = static_cast<int>(col.size());
  int best_n = 0, best_d = 0;
  for (int d = -H / 2; d < H / 2; ++d) {
    if (std::abs(d) < 3) continue;
    std::vector<double> xs, ys;
    LineSupport(col, table.coef[0] - d, table.coef[1], &xs, &ys);
    int l = 0, r = 0;
    if (SupportedOnBothSides(xs, W, &l, &r) && SpansTheImage(xs, W) &&
        static_cast<int>(xs.size()) > best_n)
      best_n = static_cast<int>(xs.size()), best_d = d;
  }
  if (best_n == 0)
    throw InputError(path,
                     "--camera-elevation-deg is given but no table band is seen (no edge "
                     "parallel to the table line above it on both sides of the heap)");
  std::vector<double> xs, ys;
  LineSupport(col, table.coef[0] - best_d, table.coef[1], &xs, &ys);
  double mean_offset = 0;  // rows from the partner up to the table line, mean over its columns
  for (size_t i = 0; i < xs.size(); ++i) mean_offset += (table.Eval(xs[i]) - ys[i]) / xs.size();
  *front_offset_px = std::max(0.0, -mean_offset);  // the partner below: it is the front edge
  return std::abs(mean_offset) * std::cos(std::atan(table.coef[1]));
}

// A funnel resting on the apex (the fixed-funnel method: poured until the heap reaches the
// outlet) joins the heap's silhouette: above the apex the component goes on as the outlet and
// widens into the funnel, its arm and its stand. A heap narrows upward: from its widest row
// in the component's lower half (the footing, or with the camera above table level the base
// ellipse's widest row), the run of heap pixels in each row — the run that overlaps the one
// below — never widens by more than the surface's roughness. When it does for 3 rows in a
// row, by more than tol = max(6 px, 6 % of the footing) over the narrowest run below, that
// narrowest run is the neck if it is at most a third of the footing and the widening starts
// within max(tol, twice the neck's width) above it: the heap ends at the lowest row within
// tol of the neck, and every pixel of the component above that row, with whatever only the
// funnel connects (its arm, its stand), is no longer heap. Returns the neck's row, or -1
// (nothing changed).
int CutAtFunnelNeck(cv::Mat& labels, int heap) {
  const int H = labels.rows, W = labels.cols;
  // The runs of heap pixels in each row, found once.
  std::vector<std::vector<std::pair<int, int>>> runs_of(H);
  int top = -1, bottom = -1;
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      if (labels.at<int>(r, c) != heap) continue;
      int e = c;
      while (e + 1 < W && labels.at<int>(r, e + 1) == heap) ++e;
      runs_of[r].emplace_back(c, e);
      c = e;
    }
    if (!runs_of[r].empty()) bottom = r, top = top < 0 ? r : top;
  }
  if (bottom < 0) return -1;
  // The footing: the widest run in the lower half of the component (with the camera above
  // table level, the base ellipse widens upward from its lowest point to the heap's axis).
  std::pair<int, int> run{0, -1};
  int start = bottom;
  for (int r = bottom; r >= (top + bottom) / 2; --r)
    for (const auto& q : runs_of[r])
      if (q.second - q.first > run.second - run.first) run = q, start = r;
  const double footing_width = run.second - run.first + 1;
  const double tol = std::max(6.0, 0.06 * footing_width);
  std::vector<std::pair<int, int>> path;  // the run of each row, from `start` upward
  for (int r = start; r >= 0; --r) {
    std::pair<int, int> best{0, -1};
    int overlap = 0;
    for (const auto& q : runs_of[r]) {
      const int o = std::min(q.second, run.second) - std::max(q.first, run.first) + 1;
      if (o > overlap) overlap = o, best = q;
    }
    if (overlap <= 0) break;
    path.push_back(run = best);
  }
  auto width = [&](size_t i) { return path[i].second - path[i].first + 1.0; };
  double narrowest = 1e300;
  int wider = 0;
  size_t widening = 0;
  for (size_t i = 0; i < path.size() && !widening; ++i) {
    if (width(i) > narrowest + tol) {
      if (++wider == 3) widening = i;
    } else {
      wider = 0;
    }
    if (!wider) narrowest = std::min(narrowest, width(i));
  }
  if (!widening) return -1;
  size_t neck = 0;
  while (width(neck) > narrowest + tol) ++neck;
  // An outlet is narrow beside the heap's footing and widens into its funnel at once; a wall
  // or a rod beside a half-heap stays narrow far above the heap (whatever joins it higher up
  // is no funnel).
  if (narrowest > footing_width / 3 ||
      static_cast<double>(widening - 2 - neck) > std::max(tol, 2 * narrowest))
    return -1;
  const int neck_row = start - static_cast<int>(neck);
  // Above the neck nothing is heap; below it, only what still connects to the footing.
  cv::Mat below = labels == heap;
  below.rowRange(0, neck_row).setTo(0);
  cv::Mat parts;
  cv::connectedComponents(below, parts, 8, CV_32S);
  const int footing = parts.at<int>(start, path.front().first);
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c)
      if (labels.at<int>(r, c) == heap && parts.at<int>(r, c) != footing) labels.at<int>(r, c) = 0;
  return neck_row;
}

// At camera level the heap ends at the table line: below it, under the heap, the table looks
// as it does beside the heap. A heap that goes on below the line in its own grey stands on a
// table top seen from above, and the line is the band's back edge: refused with the hint, so
// that its upper part is never read as the heap.
void RequireHeapEndsAtTable(const cv::Mat& level, const cv::Mat& labels, int heap, int table_row,
                            const std::string& path) {
  const int below = std::min(level.rows - 1, table_row + 3);
  std::vector<float> heap_grey, beside, under;
  for (int c = 0; c < level.cols; ++c) {
    bool stands = false;
    for (int r = std::max(0, table_row - 4); r < table_row; ++r) {
      stands = stands || labels.at<int>(r, c) == heap;
      if (labels.at<int>(r, c) == heap) heap_grey.push_back(level.at<float>(r, c));
    }
    const float v = level.at<float>(below, c);
    if (v < 0) continue;  // outside the levelled photo
    (stands ? under : beside).push_back(v);
  }
  if (heap_grey.empty() || beside.size() < 10 || under.empty()) return;
  auto median = [](std::vector<float> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const float h = median(heap_grey), t = median(beside);
  const auto like_heap = std::count_if(under.begin(), under.end(),
                                       [&](float v) { return std::abs(v - h) < std::abs(v - t); });
  if (2 * like_heap > static_cast<long>(under.size()))
    throw InputError(path,
                     "the heap goes on below the table line (if the camera looks down on the "
                     "table top, give --camera-elevation-deg)");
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
  cv::Mat gray = ReadStill(path);
  if (opt.roi_w > 0) {
    if (opt.roi_x + opt.roi_w > gray.cols || opt.roi_y + opt.roi_h > gray.rows)
      throw InputError(path,
                       fmt::format("--roi {},{},{},{} extends beyond the {}x{} photo", opt.roi_x,
                                   opt.roi_y, opt.roi_w, opt.roi_h, gray.cols, gray.rows));
    gray = gray(cv::Rect(opt.roi_x, opt.roi_y, opt.roi_w, opt.roi_h)).clone();
  }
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

  // 1. Table line: the straight edge with the most support across the whole width.
  cv::Mat smooth, gy;
  cv::GaussianBlur(gray, smooth, {0, 0}, 1.5);
  cv::Sobel(smooth, gy, CV_32F, 0, 1, 3);
  const int W = gray.cols, H = gray.rows;
  const EdgeColumns edges = FindEdgeCandidates(gy, path);
  const double elevation = opt.camera_elevation_deg / kDegPerRad;
  PolyFit table = FindTableLine(edges, path, elevation > 0);
  out.camera_elevation_deg = opt.camera_elevation_deg;
  if (elevation > 0) {
    double front_offset = 0;
    out.table_band_px = FindTableBand(edges, table, H, path, &front_offset);
    table.coef[0] += front_offset;  // the table line is the band's front edge
  }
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
  // Polarity: the heap is the class the backdrop is not, and the backdrop fills the top rows.
  bool light_heap = opt.polarity == "light";
  if (opt.polarity == "auto") {
    int dark = 0, seen = 0;
    for (int r = 0; r < std::max(3, table_row / 10); ++r)
      for (int c = 0; c < W; ++c)
        if (valid.at<uint8_t>(r, c)) ++seen, dark += above.at<float>(r, c) < thr;
    light_heap = 2 * dark > seen;
  }
  out.polarity = light_heap ? "light" : "dark";
  cv::Mat mask = (light_heap ? (above > thr) : (above < thr)) & valid;
  const int k = std::max(3, H / 150) | 1;
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  cv::morphologyEx(mask, mask, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  cv::Mat labels, stats, cents;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, cents, 8, CV_32S);
  // The heap stands on the table with the widest footing (columns it covers in the last rows
  // above the table, or on the table top's band seen from above): a stray particle or a
  // funnel's stand stands on a narrow one.
  const int foot_rows = 4 + static_cast<int>(std::ceil(out.table_band_px));
  std::vector<int> footing(n, 0), last_column(n, -1);
  for (int c = 0; c < W; ++c)
    for (int r = std::max(0, table_row - foot_rows); r < table_row; ++r) {
      const int l = labels.at<int>(r, c);
      if (l > 0 && last_column[l] != c) last_column[l] = c, ++footing[l];
    }
  int heap = -1, area = 0;
  for (int i = 1; i < n; ++i) {
    if (footing[i] == 0) continue;  // must stand on the table
    if (heap < 0 || footing[i] > footing[heap] ||
        (footing[i] == footing[heap] && stats.at<int>(i, cv::CC_STAT_AREA) > area))
      area = stats.at<int>(i, cv::CC_STAT_AREA), heap = i;
  }
  if (heap < 0 || area < 200)
    throw InputError(path, elevation > 0
                               ? "no heap found on the table"
                               : "no heap found on the table (if the camera looks down on the "
                                 "table top, give --camera-elevation-deg)");
  const int neck_row = CutAtFunnelNeck(labels, heap);
  const cv::Rect box = cv::boundingRect(labels == heap);
  const int bx = box.x, bw = box.width, by = box.y, bh = box.height;
  // Heights are measured from the row of the heap's base plane through its axis: the table
  // line at camera level; from above, R sin ε above the heap's lowest point (heap.h, 5), R
  // half the width (all of it for a half-heap).
  if (elevation == 0) RequireHeapEndsAtTable(level, labels, heap, table_row, path);
  const double base_radius_px = opt.flank == "both" ? 0.5 * bw : bw;
  const double base_row =
      elevation > 0 ? by + bh - 0.5 - base_radius_px * std::sin(elevation) : centre.y;
  out.flank = opt.flank;
  const bool wall_left = opt.flank == "right", wall_right = opt.flank == "left";
  if ((bx <= 1 && !wall_left) || (bx + bw >= W - 1 && !wall_right) || by <= 1)
    throw InputError(path, opt.flank == "both"
                               ? "heap touches the image border"
                               : fmt::format("heap touches the image border beyond the wall's "
                                             "side (measuring its {} flank)",
                                             opt.flank));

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
    const double h = base_row - y;  // at camera level the table lies at row centre.y
    px.push_back(c);
    ph.push_back(h);
  }
  if (px.size() < 20) throw InputError(path, "heap too narrow to measure");
  out.funnel_neck_px = neck_row >= 0 ? base_row - neck_row : 0;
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
  // The apex is seen at H cos ε; the silhouette's heights are scaled back by the same factor.
  out.height_px = hmax / std::cos(elevation);
  out.base_px = px.back() - px.front() + 1;
  out.angle_height_base_deg = std::atan2(2 * out.height_px, out.base_px) * kDegPerRad;
  for (size_t i = 0; i < px.size(); ++i)
    out.profile_px.emplace_back(px[i] - px[apex], ph[i] / std::cos(elevation));

  // 4. Flanks on their straight parts; the straight part's choice is varied by ± 0.05.
  auto flank_in = [&](double foot, double top, bool left) {
    std::vector<double> x, h;
    for (size_t i = 0; i < px.size(); ++i) {
      if (ph[i] < foot * hmax || ph[i] > top * hmax || (i < apex) != left) continue;
      x.push_back(px[i]), h.push_back(ph[i]);
    }
    return std::make_pair(x, h);
  };
  const bool use_left = opt.flank != "right", use_right = opt.flank != "left";
  auto angle_in = [&](double foot, double top, bool* ok) {
    double sum = 0;
    int sides = 0;
    *ok = true;
    for (const bool left : {true, false}) {
      if (!(left ? use_left : use_right)) continue;
      const auto [x, h] = flank_in(foot, top, left);
      if (x.size() < 8) return *ok = false, 0.0;
      sum += FitFlank(x, h, path, left ? "left" : "right", elevation).angle_deg, ++sides;
    }
    return sum / sides;
  };
  Flank L, R;
  out.angle_left_deg = out.angle_left_u_deg = NAN;
  out.angle_right_deg = out.angle_right_u_deg = NAN;
  if (use_left) {
    const auto [x, h] = flank_in(opt.foot_fraction, opt.apex_fraction, true);
    L = FitFlank(x, h, path, "left", elevation);
    out.angle_left_deg = L.angle_deg, out.angle_left_u_deg = L.u_deg;
  }
  if (use_right) {
    const auto [x, h] = flank_in(opt.foot_fraction, opt.apex_fraction, false);
    R = FitFlank(x, h, path, "right", elevation);
    out.angle_right_deg = R.angle_deg, out.angle_right_u_deg = R.u_deg;
  }
  if (use_left && use_right) {
    out.angle_deg = 0.5 * (L.angle_deg + R.angle_deg);
    out.angle_u_fit_deg = 0.5 * std::hypot(L.u_deg, R.u_deg);
    out.angle_u_sides_deg = 0.5 * std::abs(L.angle_deg - R.angle_deg);
  } else {
    const Flank& F = use_left ? L : R;
    out.angle_deg = F.angle_deg, out.angle_u_fit_deg = F.u_deg;
    out.base_px *= 2;  // the half-heap's footprint is half a cone's base
    out.angle_height_base_deg = std::atan2(2 * out.height_px, out.base_px) * kDegPerRad;
  }
  std::vector<double> alternatives = {out.angle_deg};  // the nominal straight part, fitted above
  for (const double df : {-0.05, 0.0, 0.05})
    for (const double da : {-0.05, 0.0, 0.05}) {
      if (df == 0 && da == 0) continue;
      const double foot = std::max(0.0, opt.foot_fraction + df);
      const double top = std::min(1.0, opt.apex_fraction + da);
      bool ok = false;
      if (top - foot < 0.3) continue;
      const double a = angle_in(foot, top, &ok);
      if (ok) alternatives.push_back(a);
    }
  if (alternatives.size() >= 2) {
    double m = 0, v = 0;
    for (double a : alternatives) m += a / alternatives.size();
    for (double a : alternatives) v += (a - m) * (a - m) / (alternatives.size() - 1);
    out.angle_u_band_deg = std::sqrt(v);
  }
  out.angle_u_deg = std::sqrt(out.angle_u_fit_deg * out.angle_u_fit_deg +
                              out.angle_u_sides_deg * out.angle_u_sides_deg +
                              out.angle_u_band_deg * out.angle_u_band_deg);
  return out;
}

}  // namespace burdencal::imaging
