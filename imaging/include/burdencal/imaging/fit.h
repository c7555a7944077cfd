// Least-squares kernels shared by the measurements: polynomial fits with covariance, robust
// (outlier-trimmed) fits, the straight-path summary of a track, and the Student t quantile of
// the equivalence claims.
//
// Covariances are the textbook (JᵀJ)⁻¹ s², s² = SSR / (n − p), so an uncertainty reported
// downstream comes from the scatter of the data actually fitted, not from a constant.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "burdencal/imaging/tracker.h"

namespace burdencal::imaging {

// The one-sided 95 % quantile of Student's t with `df` ≥ 1 degrees of freedom (tables to 10,
// then 1.645 + 1.6/df, within 0.006 of the tables from 11 on): an equivalence claim "A equals
// B within T" holds when |mean difference| + t·se ≤ T.
double StudentT95(int df);

struct PolyFit {
  Eigen::VectorXd coef;  // c0 + c1 t + c2 t² + ...
  Eigen::MatrixXd cov;
  double rms = 0.0;  // residual rms
  int n = 0;
  std::vector<bool> inlier;  // per input sample
  double Eval(double t) const;
  double Deriv(double t) const;
};

// Ordinary least squares y ≈ Σ c_k (t − t0)^k about t0 = 0. Requires n > degree + 1.
PolyFit FitPolynomial(const std::vector<double>& t, const std::vector<double>& y, int degree);

// Repeats the fit, dropping samples whose residual exceeds `k_mad` robust sigmas, until stable.
PolyFit FitPolynomialRobust(const std::vector<double>& t, const std::vector<double>& y, int degree,
                            double k_mad = 4.0);

// Least median of squares (Rousseeuw 1984) followed by FitPolynomialRobust on its inliers:
// survives up to half the samples being gross outliers (a hand crossing the view, a second
// object). Subsets are drawn from a fixed-seed generator, so the result is repeatable.
PolyFit FitPolynomialLmeds(const std::vector<double>& t, const std::vector<double>& y, int degree);

// Straight-path summary of a track: principal direction of the found centres, distance along
// it s(t), the rms perpendicular residual, and constant-velocity / constant-acceleration fits of
// s(t) (outliers trimmed). Speeds are in px/s; multiply by the scale for physical units.
struct PathSummary {
  int n_used = 0;
  double direction_deg = 0.0;  // angle of the path in the image, x right, y up, (-90, 90]
  double perpendicular_rms_px = 0.0;
  double speed_px_s = 0.0, speed_u_px_s = 0.0;    // linear fit of s(t)
  double accel_px_s2 = 0.0, accel_u_px_s2 = 0.0;  // quadratic fit of s(t)
  double linear_rms_px = 0.0;                     // residual of the linear fit of s(t)
};
PathSummary SummarizePath(const Track& track);

}  // namespace burdencal::imaging
