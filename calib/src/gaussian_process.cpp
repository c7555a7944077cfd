// Gaussian-process surrogate: see gaussian_process.h.
#include "burdencal/calib/gaussian_process.h"

#include <cmath>
#include <nlopt.hpp>
#include <random>
#include <stdexcept>

namespace burdencal::calib {

namespace {
constexpr double kLog2Pi = 1.8378770664093453;
}

double Matern52Kernel::operator()(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const {
  // k(r) = σ² (1 + √5 r + 5r²/3) exp(−√5 r), r the length-scaled distance (R&W Eq. 4.17).
  const double r = ((a - b).array() / length_scales.array()).matrix().norm();
  const double s = std::sqrt(5.0) * r;
  return signal_variance * (1 + s + s * s / 3) * std::exp(-s);
}

bool GaussianProcessOptions::IsValid(std::string* error) const {
  if (!(noise_variance > 0 && std::isfinite(noise_variance)))
    return *error = "the surrogate's noise variance must be > 0 (from seed repeats)", false;
  if (restarts < 1) return *error = "restarts must be >= 1", false;
  if (!(min_length_scale > 0 && max_length_scale > min_length_scale))
    return *error = "length-scale bounds must satisfy 0 < min < max", false;
  return true;
}

double GaussianProcess::Condition(const Matern52Kernel& k, double noise) {
  const int n = static_cast<int>(y_.size());
  Eigen::MatrixXd K(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j)
      K(i, j) = K(j, i) = k(X_.row(i).transpose(), X_.row(j).transpose());
  K.diagonal().array() += noise;
  llt_.compute(K);
  if (llt_.info() != Eigen::Success) return -1e300;
  // Constant mean by generalised least squares: m = 1ᵀK⁻¹y / 1ᵀK⁻¹1.
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(n);
  const Eigen::VectorXd kinv1 = llt_.solve(ones);
  m_ = kinv1.dot(y_) / kinv1.sum();
  const Eigen::VectorXd r = y_.array() - m_;
  alpha_ = llt_.solve(r);
  const Eigen::MatrixXd L = llt_.matrixL();
  const double logdet = 2 * L.diagonal().array().log().sum();
  return -0.5 * r.dot(alpha_) - 0.5 * logdet - 0.5 * n * kLog2Pi;
}

Eigen::VectorXd GaussianProcess::Warp(const Eigen::VectorXd& x) const {
  Eigen::VectorXd w(x.size());
  for (int j = 0; j < x.size(); ++j) {
    const double u = std::clamp(x[j], 0.0, 1.0);
    w[j] = 1 - std::pow(1 - std::pow(u, warp_a_[j]), warp_b_[j]);
  }
  return w;
}

void GaussianProcess::Fit(const Eigen::MatrixXd& X, const Eigen::VectorXd& y,
                          const GaussianProcessOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw std::invalid_argument(err);
  if (X.rows() != y.size() || X.rows() < 2) throw std::invalid_argument("a GP needs >= 2 points");
  X_raw_ = X, X_ = X, y_ = y;
  const int d = static_cast<int>(X.cols());
  warp_a_ = warp_b_ = Eigen::VectorXd::Ones(d);
  const int nw = o.warp_inputs ? 2 * d : 0;
  double var_y = (y.array() - y.mean()).square().sum() / std::max<Eigen::Index>(1, y.size() - 1);
  var_y = std::max(var_y, o.noise_variance);
  // θ = (log σf², log ℓ₁..ℓ_d [, log(extra noise / nugget)] [, log a₁, log b₁, ...]).
  const int ni = 1 + d + (o.learn_noise ? 1 : 0);
  const int np = ni + nw;
  auto unpack = [&](const std::vector<double>& t, Matern52Kernel* k, double* noise) {
    k->signal_variance = std::exp(t[0]);
    k->length_scales.resize(d);
    for (int j = 0; j < d; ++j) k->length_scales[j] = std::exp(t[1 + j]);
    *noise = o.noise_variance * (o.learn_noise ? 1 + std::exp(t[1 + d]) : 1.0);
    for (int j = 0; j < nw / 2; ++j)
      warp_a_[j] = std::exp(t[ni + 2 * j]), warp_b_[j] = std::exp(t[ni + 2 * j + 1]);
    for (int i = 0; i < X_raw_.rows(); ++i) X_.row(i) = Warp(X_raw_.row(i).transpose()).transpose();
  };
  std::vector<double> lo(np), hi(np);
  lo[0] = std::log(var_y * 1e-3), hi[0] = std::log(var_y * 1e2);
  for (int j = 0; j < d; ++j)
    lo[1 + j] = std::log(o.min_length_scale), hi[1 + j] = std::log(o.max_length_scale);
  if (o.learn_noise) lo[1 + d] = std::log(1e-6), hi[1 + d] = std::log(1e2);
  for (int j = ni; j < np; ++j) lo[j] = std::log(0.5), hi[j] = std::log(2.0);
  auto objective = [&](const std::vector<double>& t) {
    Matern52Kernel k;
    double noise;
    unpack(t, &k, &noise);
    return Condition(k, noise);
  };
  struct Ctx {
    decltype(objective)* f;
  } ctx{&objective};
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u(0, 1);
  double best = -1e300;
  std::vector<double> best_t;
  for (int s = 0; s < o.restarts; ++s) {
    std::vector<double> t(np);
    if (s == 0) {
      t[0] = std::log(var_y);
      for (int j = 0; j < d; ++j) t[1 + j] = std::log(0.3);
      if (o.learn_noise) t[1 + d] = std::log(1e-3);
      for (int j = ni; j < np; ++j) t[j] = 0;  // no warp
    } else {
      for (int i = 0; i < np; ++i) t[i] = lo[i] + u(rng) * (hi[i] - lo[i]);
    }
    nlopt::opt opt(nlopt::LN_BOBYQA, np);
    opt.set_lower_bounds(lo);
    opt.set_upper_bounds(hi);
    opt.set_max_objective([](const std::vector<double>& x, std::vector<double>&,
                             void* data) { return (*static_cast<Ctx*>(data)->f)(x); },
                          &ctx);
    opt.set_xtol_rel(1e-4);
    opt.set_maxeval(400);
    double val = -1e300;
    try {
      opt.optimize(t, val);
    } catch (const std::exception&) {
      val = objective(t);  // a roundoff stop keeps its last point
    }
    if (val > best) best = val, best_t = t;
  }
  unpack(best_t, &k_, &noise_);
  lml_ = Condition(k_, noise_);
}

void GaussianProcess::Predict(const Eigen::VectorXd& x, double* mean, double* variance) const {
  const int n = static_cast<int>(y_.size());
  Eigen::VectorXd ks(n);
  const Eigen::VectorXd w = Warp(x);
  for (int i = 0; i < n; ++i) ks[i] = k_(w, X_.row(i).transpose());
  *mean = m_ + ks.dot(alpha_);
  if (variance) {
    const Eigen::VectorXd v = llt_.matrixL().solve(ks);
    *variance = std::max(0.0, k_.signal_variance - v.squaredNorm());
  }
}

LeaveOneOut GaussianProcess::LeaveOneOutReport() const {
  // Closed form (R&W Eq. 5.12): μ₋ᵢ = yᵢ − [K⁻¹r]ᵢ / [K⁻¹]ᵢᵢ, σ²₋ᵢ = 1 / [K⁻¹]ᵢᵢ (the
  // constant mean held at its full-data value).
  const int n = static_cast<int>(y_.size());
  const Eigen::MatrixXd kinv = llt_.solve(Eigen::MatrixXd::Identity(n, n));
  LeaveOneOut out;
  out.mean.resize(n), out.variance.resize(n);
  double ss = 0, st = 0;
  const double ybar = y_.mean();
  for (int i = 0; i < n; ++i) {
    out.variance[i] = 1 / kinv(i, i);
    out.mean[i] = y_[i] - alpha_[i] / kinv(i, i);
    ss += (y_[i] - out.mean[i]) * (y_[i] - out.mean[i]);
    st += (y_[i] - ybar) * (y_[i] - ybar);
  }
  out.rmse = std::sqrt(ss / n);
  out.q2 = st > 0 ? 1 - ss / st : 0;
  return out;
}

}  // namespace burdencal::calib
