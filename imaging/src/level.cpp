// The scene's level line: see level.h.
#include "burdencal/imaging/level.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "burdencal/constants.h"

namespace burdencal::imaging {

cv::Mat EdgeMap(const cv::Mat& gray) {
  cv::Mat u8, edges;
  gray.convertTo(u8, CV_8U, 255.0);
  cv::GaussianBlur(u8, u8, {5, 5}, 1.2);
  cv::Canny(u8, edges, 20, 60);
  return edges;
}

double SignedAngleDeg(Eigen::Vector2d dir) {
  if (dir.x() < 0) dir = -dir;
  return std::atan2(-dir.y(), dir.x()) * kDegPerRad;
}

Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> ScatterOf(const std::vector<Eigen::Vector2d>& pts) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& q : pts) mean += q;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& q : pts) cov += (q - mean) * (q - mean).transpose();
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov);
}

bool FindLevelLine(const cv::Mat& edges, double* angle_deg, double* centre_row) {
  std::vector<cv::Vec2f> lines;
  cv::HoughLines(edges, lines, 1, CV_PI / 1800, static_cast<int>(0.6 * edges.cols), 0, 0,
                 CV_PI / 2 - 5 * CV_PI / 180, CV_PI / 2 + 5 * CV_PI / 180);
  if (lines.empty()) return false;  // the strongest comes first
  const double rho = lines[0][0], theta = lines[0][1];
  const Eigen::Vector2d nrm(std::cos(theta), std::sin(theta));
  std::vector<Eigen::Vector2d> pts;
  int c_min = edges.cols, c_max = -1;
  for (int r = 0; r < edges.rows; ++r)
    for (int c = 0; c < edges.cols; ++c)
      if (edges.at<uint8_t>(r, c) && std::abs(nrm.dot(Eigen::Vector2d(c, r)) - rho) <= 2.0) {
        pts.emplace_back(c, r);
        c_min = std::min(c_min, c), c_max = std::max(c_max, c);
      }
  if (pts.size() < 30 || c_max - c_min < 0.6 * edges.cols) return false;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es = ScatterOf(pts);
  *angle_deg = SignedAngleDeg(es.eigenvectors().col(1));
  if (centre_row) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& q : pts) mean += q / static_cast<double>(pts.size());
    *centre_row =
        mean.y() - (0.5 * (edges.cols - 1) - mean.x()) * std::tan(*angle_deg / kDegPerRad);
  }
  return true;
}

}  // namespace burdencal::imaging
