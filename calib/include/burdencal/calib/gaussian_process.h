// Gaussian-process regression of one DEM observable over the free parameters (the surrogate of
// issue #11), in the shape of scikit-learn's GaussianProcessRegressor / GPyTorch's ExactGP: a
// kernel object, a Gaussian likelihood with a noise term, Fit() then Predict(mean, variance),
// and leave-one-out as a first-class report (Rasmussen & Williams 2006, §2.2, §5.4.2).
//
// Inputs are scaled to the unit cube by the parameter bounds and warped per input by a
// Kumaraswamy CDF w(x) = 1 − (1 − xᵃ)ᵇ (Snoek et al. 2014, "Input warping for Bayesian
// optimization of non-stationary functions"): a heap's angle rises steeply at small rolling
// friction and levels off at large, which no stationary kernel follows. The kernel is Matérn
// 5/2 on the warped inputs with one length scale per input (ARD) and a signal variance; a, b
// and the rest are learned together. The mean is a constant estimated by
// generalised least squares. The noise variance is at least the measured seed-to-seed variance
// (the nugget: a DEM heap is chaotic, so the surrogate must not interpolate noise) and may grow
// above it if the data say so. Hyperparameters maximise the log marginal likelihood (NLopt
// BOBYQA from a seeded set of starts).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>

namespace burdencal::calib {

struct Matern52Kernel {
  double signal_variance = 1;
  Eigen::VectorXd length_scales;  // per input, in unit-cube units
  double operator()(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const;
};

struct GaussianProcessOptions {
  double noise_variance = 0;  // the nugget (seed variance); > 0 required
  bool learn_noise = true;    // let the noise grow above the nugget
  bool warp_inputs = true;    // learn a Kumaraswamy warp per input (a, b in [0.5, 2])
  int restarts = 8;           // starts of the ML-II search
  uint64_t seed = 1;
  // Length scales in warped unit-cube units: below 0.2 a GP of ten-odd noisy heaps chases the seed
  // noise (steps and dips no heap physics has).
  double min_length_scale = 0.2, max_length_scale = 20;
  bool IsValid(std::string* error) const;
};

struct LeaveOneOut {
  Eigen::VectorXd mean, variance;  // predictive, each point left out in turn
  double rmse = 0, q2 = 0;         // q2 = 1 − Σ(y − ŷ₋ᵢ)² / Σ(y − ȳ)²
};

class GaussianProcess {
 public:
  // X: one row per run, in unit-cube coordinates; y: the observable.
  void Fit(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, const GaussianProcessOptions& o);
  // Latent mean and variance (without the noise) at x (unit cube).
  void Predict(const Eigen::VectorXd& x, double* mean, double* variance) const;
  LeaveOneOut LeaveOneOutReport() const;
  double log_marginal_likelihood() const { return lml_; }
  double noise_variance() const { return noise_; }
  double mean_constant() const { return m_; }
  const Matern52Kernel& kernel() const { return k_; }
  const Eigen::VectorXd& warp_a() const { return warp_a_; }
  const Eigen::VectorXd& warp_b() const { return warp_b_; }
  int size() const { return static_cast<int>(y_.size()); }

 private:
  // Builds the Cholesky factor and weights for the given hyperparameters; returns the LML.
  double Condition(const Matern52Kernel& k, double noise);
  Eigen::VectorXd Warp(const Eigen::VectorXd& x) const;
  Eigen::MatrixXd X_raw_, X_;  // inputs as given, and warped
  Eigen::VectorXd warp_a_, warp_b_;
  Eigen::VectorXd y_, alpha_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  Matern52Kernel k_;
  double noise_ = 0, m_ = 0, lml_ = 0;
};

}  // namespace burdencal::calib
