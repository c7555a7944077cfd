// imaging/fit: polynomial fits, their covariance, and outlier-robust variants.
#include <catch2/catch.hpp>
#include <random>

#include "burdencal/imaging/fit.h"

using namespace burdencal::imaging;

TEST_CASE("polynomial fit recovers coefficients and an honest covariance", "[unit]") {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0, 0.1);
  // Repeat: the scatter of the fitted c2 must match the reported standard error.
  double sum2 = 0, ustd = 0;
  const int reps = 200;
  for (int r = 0; r < reps; ++r) {
    std::vector<double> t, y;
    for (int i = 0; i < 50; ++i)
      t.push_back(i * 0.02), y.push_back(1 + 2 * t.back() - 4.9 * t.back() * t.back() + n(rng));
    const PolyFit f = FitPolynomial(t, y, 2);
    sum2 += std::pow(f.coef[2] + 4.9, 2);
    ustd += std::sqrt(f.cov(2, 2));
  }
  const double scatter = std::sqrt(sum2 / reps), reported = ustd / reps;
  CHECK(scatter == Approx(reported).epsilon(0.15));
}

TEST_CASE("least-median fit ignores 40% gross outliers", "[unit]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-200, 200);
  std::vector<double> t, y;
  for (int i = 0; i < 30; ++i) {
    t.push_back(i);
    y.push_back(i % 5 < 2 ? u(rng) : 10 + 3 * i);
  }
  const PolyFit f = FitPolynomialLmeds(t, y, 1);
  CHECK(f.coef[1] == Approx(3.0).margin(1e-9));
  CHECK(f.coef[0] == Approx(10.0).margin(1e-9));
  const PolyFit plain = FitPolynomial(t, y, 1);
  CHECK(std::abs(plain.coef[1] - 3.0) > 0.05);  // the plain fit is fooled: the test can fail
}
