// Design and infill: see design.h.
#include "burdencal/calib/design.h"

#include <algorithm>
#include <cmath>
#include <nlopt.hpp>
#include <numeric>
#include <random>

namespace burdencal::calib {

Eigen::MatrixXd LatinHypercube(int n, int d, uint64_t seed, int tries) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::MatrixXd best;
  double best_dist = -1;
  for (int t = 0; t < tries; ++t) {
    Eigen::MatrixXd X(n, d);
    for (int j = 0; j < d; ++j) {
      std::vector<int> perm(n);
      std::iota(perm.begin(), perm.end(), 0);
      std::shuffle(perm.begin(), perm.end(), rng);
      for (int i = 0; i < n; ++i) X(i, j) = (perm[i] + u(rng)) / n;
    }
    double dmin = 1e300;
    for (int a = 0; a < n; ++a)
      for (int b = a + 1; b < n; ++b) dmin = std::min(dmin, (X.row(a) - X.row(b)).norm());
    if (dmin > best_dist) best_dist = dmin, best = X;
  }
  return best;
}

std::vector<Eigen::VectorXd> MissingBrackets(const std::vector<Eigen::MatrixXd>& runs,
                                             const Eigen::VectorXd& x,
                                             const Eigen::VectorXd& delta) {
  const int d = static_cast<int>(x.size());
  std::vector<Eigen::VectorXd> missing;
  for (int i = 0; i < d; ++i)
    for (int side : {-1, 1}) {
      const double target = std::clamp(x[i] + side * delta[i], 0.0, 1.0);
      if (std::abs(target - x[i]) < 0.25 * delta[i]) continue;
      bool covered = true;
      for (const auto& X : runs) {
        bool found = false;
        for (int r = 0; r < X.rows() && !found; ++r) {
          const Eigen::VectorXd off = X.row(r).transpose() - x;
          found = side * off[i] >= 0.25 * delta[i] && side * off[i] <= delta[i] + 1e-12;
          for (int j = 0; j < d && found; ++j)
            if (j != i) found = std::abs(off[j]) <= delta[j];
        }
        covered &= found;
      }
      if (covered) continue;
      Eigen::VectorXd b = x;
      b[i] = target;
      missing.push_back(b);
    }
  return missing;
}

MisfitModel::MisfitModel(SurrogatePrediction predict, Eigen::VectorXd targets,
                         Eigen::VectorXd noise_var)
    : predict_(std::move(predict)), t_(std::move(targets)), s2_(std::move(noise_var)) {
  std::mt19937_64 rng(20261216);
  std::normal_distribution<double> g;
  z_.resize(256, t_.size());
  for (int i = 0; i < z_.rows(); i += 2)  // antithetic pairs: the mean draw is exactly zero
    for (int k = 0; k < z_.cols(); ++k) z_(i, k) = g(rng), z_(i + 1, k) = -z_(i, k);
}

double MisfitModel::MeanMisfit(const Eigen::VectorXd& x) const {
  return Residuals(x).squaredNorm();
}

Eigen::VectorXd MisfitModel::Residuals(const Eigen::VectorXd& x) const {
  Eigen::VectorXd m, v;
  predict_(x, &m, &v);
  return ((m - t_).array() / (s2_ + v).array().sqrt()).matrix();
}

double MisfitModel::ExpectedImprovement(const Eigen::VectorXd& x, double best) const {
  Eigen::VectorXd m, v;
  predict_(x, &m, &v);
  const Eigen::ArrayXd sd = v.array().sqrt();
  double sum = 0;
  for (int i = 0; i < z_.rows(); ++i) {
    const Eigen::ArrayXd f = m.array() + sd * z_.row(i).transpose().array();
    const double chi2 = ((f - t_.array()).square() / s2_.array()).sum();
    sum += std::max(0.0, best - chi2);
  }
  return sum / z_.rows();
}

double FeasibleProbability(const Eigen::VectorXd& x, const std::vector<Eigen::VectorXd>& ok,
                           const std::vector<Eigen::VectorXd>& failed, double length,
                           double prior) {
  if (failed.empty()) return 1.0;
  auto weight = [&](const std::vector<Eigen::VectorXd>& pts) {
    double w = 0;
    for (const auto& q : pts) w += std::exp(-(x - q).squaredNorm() / (2 * length * length));
    return w;
  };
  const double w_ok = prior + weight(ok);
  return w_ok / (w_ok + weight(failed));
}

Eigen::VectorXd MinimiseOnCube(const std::function<double(const Eigen::VectorXd&)>& f, int d,
                               int max_evals, double* value) {
  struct Ctx {
    const std::function<double(const Eigen::VectorXd&)>* f;
  } ctx{&f};
  auto call = [](const std::vector<double>& x, std::vector<double>&, void* data) {
    return (*static_cast<Ctx*>(data)->f)(Eigen::Map<const Eigen::VectorXd>(x.data(), x.size()));
  };
  std::vector<double> x(d, 0.5);
  double val = f(Eigen::VectorXd::Constant(d, 0.5));
  for (auto algo : {nlopt::GN_DIRECT_L, nlopt::LN_BOBYQA}) {
    nlopt::opt opt(algo, d);
    opt.set_lower_bounds(std::vector<double>(d, 0.0));
    opt.set_upper_bounds(std::vector<double>(d, 1.0));
    opt.set_min_objective(call, &ctx);
    opt.set_maxeval(algo == nlopt::GN_DIRECT_L ? max_evals : max_evals / 2);
    opt.set_xtol_rel(1e-6);
    std::vector<double> y = x;
    double v = val;
    try {
      opt.optimize(y, v);
    } catch (const std::exception&) {
      v = f(Eigen::Map<const Eigen::VectorXd>(y.data(), d));
    }
    if (v <= val) val = v, x = y;
  }
  if (value) *value = val;
  return Eigen::Map<const Eigen::VectorXd>(x.data(), d);
}

// Abramowitz and Stegun 1964, 26.4.4 and 26.4.5 (exact for integer k):
// with h = χ²/2, Q = e^−h Σ_{i<k/2} h^i / i! for even k, and
// Q = erfc(√h) + e^−h Σ_{j=1}^{(k−1)/2} h^(j−½) / Γ(j+½) for odd k.
double Chi2UpperTail(double chi2, int k) {
  if (k <= 0 || chi2 <= 0) return 1.0;
  const double h = chi2 / 2;
  if (k % 2 == 0) {
    double term = std::exp(-h), q = term;
    for (int i = 1; i < k / 2; ++i) q += (term *= h / i);
    return q;
  }
  double q = std::erfc(std::sqrt(h));
  double term = std::sqrt(h) * std::exp(-h) * 2 / std::sqrt(M_PI);  // j = 1: Γ(3/2) = √π / 2
  for (int j = 1; j <= (k - 1) / 2; ++j) q += term, term *= h / (j + 0.5);
  return q;
}

}  // namespace burdencal::calib
