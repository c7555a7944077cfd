// Side view of a simulated heap: see side_view.h.
#include "burdencal/datasets/side_view.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::datasets {

void RenderHeapSideView(const std::vector<Eigen::Vector3d>& x, const std::vector<double>& r,
                        const SideViewOptions& o, const std::string& path) {
  std::vector<double> xs;
  double zmax = 0, rmax = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (x[i].z() < 0) continue;
    xs.push_back(x[i].x());
    zmax = std::max(zmax, x[i].z() + r[i]);
    rmax = std::max(rmax, r[i]);
  }
  if (xs.empty()) throw InputError(path, "no sphere on the table to render");
  // The frame: the central range holding view_fraction of the spheres (by distance from the
  // median), so that the few that slid far across the table do not stretch the picture. Every
  // sphere is drawn, as a camera sees it: strays lie on the free table in the margins, and
  // those beyond the frame are cut by the image border.
  std::vector<double> sorted = xs;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double xmed = sorted[sorted.size() / 2];
  for (double& v : sorted) v = std::abs(v - xmed);
  const size_t q = std::min(sorted.size() - 1,
                            static_cast<size_t>(std::ceil(o.view_fraction * sorted.size())) - 1);
  std::nth_element(sorted.begin(), sorted.begin() + q, sorted.end());
  const double half = sorted[q] + rmax;
  const double xmin = xmed - half, xmax = xmed + half;
  const int ss = 3;
  const double px_per_m = 1000.0 / o.mm_per_px;
  const double width_m = (xmax - xmin) * (1 + 2 * o.margin_fraction);
  const int W = std::max(o.min_width, static_cast<int>(width_m * px_per_m));
  // Orthographic camera looking along +y, tilted down by ε: a point's image height is
  // z cos ε + y sin ε, its depth y cos ε − z sin ε. The table top (z = 0, |y| ≤ half its depth)
  // spans the band between its back and front edges; below it, the table's front face.
  const double eps = o.camera_elevation_deg * M_PI / 180, ce = std::cos(eps), se = std::sin(eps);
  const double band_half_px = 0.5 * width_m * se * px_per_m;
  const int table_row = static_cast<int>(zmax * px_per_m * 1.6 + band_half_px) + 20;
  const int front_row = table_row + static_cast<int>(std::lround(band_half_px));
  const int back_row = table_row - static_cast<int>(std::lround(band_half_px));
  const int H = front_row + std::max(40, table_row / 3);
  const double x0 = 0.5 * (xmin + xmax) - 0.5 * W / px_per_m;  // world x of column 0
  cv::Mat canvas(H * ss, W * ss, CV_32F, cv::Scalar(0.8));
  canvas.rowRange(back_row * ss, front_row * ss).setTo(0.62);
  canvas.rowRange(front_row * ss, H * ss).setTo(0.5);
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<float> shade(0.12f, 0.32f);
  // Far spheres first (painter's order by depth), so nearer ones cover them.
  std::vector<size_t> order(x.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return x[a].y() * ce - x[a].z() * se > x[b].y() * ce - x[b].z() * se;
  });
  const int shift = 4;  // sub-pixel circle centres
  for (size_t i : order) {
    if (x[i].z() < 0) continue;
    const float grey = shade(rng);
    const double cx = (x[i].x() - x0) * px_per_m * ss,
                 cy = (table_row - (x[i].z() * ce + x[i].y() * se) * px_per_m) * ss;
    cv::circle(canvas,
               cv::Point(static_cast<int>(cx * (1 << shift)), static_cast<int>(cy * (1 << shift))),
               static_cast<int>(r[i] * px_per_m * ss * (1 << shift)), grey, cv::FILLED, cv::LINE_AA,
               shift);
  }
  cv::Mat small, u8;
  cv::resize(canvas, small, cv::Size(W, H), 0, 0, cv::INTER_AREA);
  small.convertTo(u8, CV_8U, 255.0);
  const auto tmp = io::TempPathFor(path);
  if (!cv::imwrite(tmp.string(), u8)) throw InputError(path, "cannot write side view");
  io::CommitTemp(tmp, path);
}

}  // namespace burdencal::datasets
