// The scene's own horizontal: a level line (a bench, table or base edge across the frame) found
// in a still, so that slopes and plane angles read against it rather than against the image's
// rows, which a rolled camera tilts (issue #10).
//
// Edges are Canny's on the blurred still; the level line is the straight edge within 5° of the
// image's rows that the Hough transform supports most, kept when its edge pixels within 2 px
// span at least 60 % of the width, and refined by a total-least-squares fit of those pixels.
#pragma once

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <vector>

namespace burdencal::imaging {

// Canny edges of a CV_32F gray still in [0, 1] (Gaussian blur 5×5, σ 1.2; thresholds 20 / 60).
cv::Mat EdgeMap(const cv::Mat& gray);

// The signed angle (degrees, counter-clockwise on screen with y up) of a direction, oriented to
// point right: a horizontal world line seen by a camera rolled by ρ reads ρ, a slope of θ
// descending to the right reads ρ − θ.
double SignedAngleDeg(Eigen::Vector2d dir);

// The scatter of points about their mean, decomposed: the last eigenvector is the
// total-least-squares line's direction, the eigenvalues the scatter across and along it.
Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> ScatterOf(const std::vector<Eigen::Vector2d>& pts);

// The level line's signed angle in `edges` (EdgeMap) and, when asked, its row at the image's
// centre column; false when the scene has none.
bool FindLevelLine(const cv::Mat& edges, double* angle_deg, double* centre_row = nullptr);

}  // namespace burdencal::imaging
