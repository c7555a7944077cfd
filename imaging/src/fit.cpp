// Least-squares kernels: see fit.h.
#include "burdencal/imaging/fit.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "burdencal/io/error.h"

namespace burdencal::imaging {

double PolyFit::Eval(double t) const {
  double v = 0, p = 1;
  for (int k = 0; k < coef.size(); ++k, p *= t) v += coef[k] * p;
  return v;
}

double PolyFit::Deriv(double t) const {
  double v = 0, p = 1;
  for (int k = 1; k < coef.size(); ++k, p *= t) v += k * coef[k] * p;
  return v;
}

double StudentT95(int df) {
  static const double kTable[] = {6.314, 2.920, 2.353, 2.132, 2.015,
                                  1.943, 1.895, 1.860, 1.833, 1.812};
  return df >= 1 && df <= 10 ? kTable[df - 1] : 1.645 + 1.6 / df;
}

namespace {
PolyFit FitMasked(const std::vector<double>& t, const std::vector<double>& y, int degree,
                  const std::vector<bool>& use) {
  const int p = degree + 1;
  int n = 0;
  for (bool u : use) n += u;
  if (n <= p) throw InputError("", "too few samples for the fit");
  Eigen::MatrixXd A(n, p);
  Eigen::VectorXd b(n);
  for (size_t i = 0, r = 0; i < t.size(); ++i) {
    if (!use[i]) continue;
    double q = 1;
    for (int k = 0; k < p; ++k, q *= t[i]) A(r, k) = q;
    b(r++) = y[i];
  }
  PolyFit f;
  const Eigen::MatrixXd AtA = A.transpose() * A;
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(AtA);
  f.coef = ldlt.solve(A.transpose() * b);
  const Eigen::VectorXd res = A * f.coef - b;
  const double s2 = res.squaredNorm() / (n - p);
  f.cov = ldlt.solve(Eigen::MatrixXd::Identity(p, p)) * s2;
  f.rms = std::sqrt(res.squaredNorm() / n);
  f.n = n;
  f.inlier = use;
  return f;
}
}  // namespace

PolyFit FitPolynomial(const std::vector<double>& t, const std::vector<double>& y, int degree) {
  return FitMasked(t, y, degree, std::vector<bool>(t.size(), true));
}

PolyFit FitPolynomialRobust(const std::vector<double>& t, const std::vector<double>& y, int degree,
                            double k_mad) {
  std::vector<bool> use(t.size(), true);
  PolyFit f = FitMasked(t, y, degree, use);
  for (int iter = 0; iter < 10; ++iter) {
    std::vector<double> r;
    for (size_t i = 0; i < t.size(); ++i)
      if (use[i]) r.push_back(std::abs(y[i] - f.Eval(t[i])));
    std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
    const double sigma = std::max(1.4826 * r[r.size() / 2], 1e-9);
    std::vector<bool> next(t.size());
    int n = 0;
    for (size_t i = 0; i < t.size(); ++i) {
      next[i] = std::abs(y[i] - f.Eval(t[i])) <= k_mad * sigma;
      n += next[i];
    }
    if (next == use || n <= degree + 2) break;
    use = next;
    f = FitMasked(t, y, degree, use);
  }
  return f;
}

PolyFit FitPolynomialLmeds(const std::vector<double>& t, const std::vector<double>& y, int degree) {
  const size_t n = t.size(), p = static_cast<size_t>(degree) + 1;
  if (n <= p + 1) return FitPolynomial(t, y, degree);
  std::mt19937_64 rng(12345);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  double best_med = 1e300;
  Eigen::VectorXd best;
  std::vector<double> r2(n);
  const int trials = static_cast<int>(std::min<size_t>(500, n * n));
  for (int k = 0; k < trials; ++k) {
    std::vector<size_t> idx;
    while (idx.size() < p) {
      const size_t i = pick(rng);
      if (std::find(idx.begin(), idx.end(), i) == idx.end()) idx.push_back(i);
    }
    Eigen::MatrixXd A(p, p);
    Eigen::VectorXd b(p);
    for (size_t r = 0; r < p; ++r) {
      double q = 1;
      for (size_t c = 0; c < p; ++c, q *= t[idx[r]]) A(r, c) = q;
      b(r) = y[idx[r]];
    }
    const Eigen::FullPivLU<Eigen::MatrixXd> lu(A);
    if (!lu.isInvertible()) continue;
    const Eigen::VectorXd c = lu.solve(b);
    for (size_t i = 0; i < n; ++i) {
      double v = 0, q = 1;
      for (size_t j = 0; j < p; ++j, q *= t[i]) v += c[j] * q;
      r2[i] = (y[i] - v) * (y[i] - v);
    }
    std::nth_element(r2.begin(), r2.begin() + n / 2, r2.end());
    if (r2[n / 2] < best_med) best_med = r2[n / 2], best = c;
  }
  if (best.size() == 0) return FitPolynomial(t, y, degree);
  const double scale = 1.4826 * (1 + 5.0 / (n - p)) * std::sqrt(best_med);
  std::vector<bool> use(n);
  int m = 0;
  for (size_t i = 0; i < n; ++i) {
    double v = 0, q = 1;
    for (size_t j = 0; j < p; ++j, q *= t[i]) v += best[j] * q;
    use[i] = std::abs(y[i] - v) <= std::max(2.5 * scale, 1e-6);
    m += use[i];
  }
  if (m <= static_cast<int>(p)) return FitPolynomial(t, y, degree);
  PolyFit f = FitMasked(t, y, degree, use);
  f.inlier = use;
  return f;
}

PathSummary SummarizePath(const Track& track) {
  std::vector<double> t, x, y;
  for (const auto& p : track.points) {
    if (!p.found) continue;
    t.push_back(p.t_s);
    x.push_back(p.x_px);
    y.push_back(p.y_px);
  }
  if (t.size() < 4) throw InputError("", "fewer than 4 frames with a particle: no path fit");
  // Trim gross outliers first with least-median fits of x(t) and y(t).
  const PolyFit fx = FitPolynomialLmeds(t, x, 2), fy = FitPolynomialLmeds(t, y, 2);
  std::vector<double> tt, xx, yy;
  for (size_t i = 0; i < t.size(); ++i) {
    if (!fx.inlier[i] || !fy.inlier[i]) continue;
    tt.push_back(t[i]);
    xx.push_back(x[i]);
    yy.push_back(y[i]);
  }
  const size_t n = tt.size();
  if (n < 4) throw InputError("", "fewer than 4 consistent particle positions: no path fit");
  Eigen::Vector2d mean(0, 0);
  for (size_t i = 0; i < n; ++i) mean += Eigen::Vector2d(xx[i], yy[i]);
  mean /= static_cast<double>(n);
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d d = Eigen::Vector2d(xx[i], yy[i]) - mean;
    c += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(c);
  Eigen::Vector2d u = es.eigenvectors().col(1);
  // Orient along the motion.
  if ((Eigen::Vector2d(xx.back(), yy.back()) - Eigen::Vector2d(xx.front(), yy.front())).dot(u) < 0)
    u = -u;
  const Eigen::Vector2d nrm(-u.y(), u.x());
  std::vector<double> s(n);
  double perp2 = 0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d d = Eigen::Vector2d(xx[i], yy[i]) - mean;
    s[i] = d.dot(u);
    perp2 += std::pow(d.dot(nrm), 2);
  }
  PathSummary out;
  out.n_used = static_cast<int>(n);
  double ang = std::atan2(-u.y(), u.x()) * 180.0 / M_PI;  // y up
  if (ang > 90) ang -= 180;
  if (ang <= -90) ang += 180;
  out.direction_deg = ang;
  out.perpendicular_rms_px = std::sqrt(perp2 / n);
  const PolyFit lin = FitPolynomial(tt, s, 1);
  out.speed_px_s = lin.coef[1];
  out.speed_u_px_s = std::sqrt(lin.cov(1, 1));
  out.linear_rms_px = lin.rms;
  if (n >= 5) {
    const PolyFit quad = FitPolynomial(tt, s, 2);
    out.accel_px_s2 = 2 * quad.coef[2];
    out.accel_u_px_s2 = 2 * std::sqrt(quad.cov(2, 2));
  }
  return out;
}

}  // namespace burdencal::imaging
