// Where to run the DEM next: a space-filling start and the infill criterion (issue #11).
//
// The start is a maximin Latin hypercube in the unit cube (McKay et al. 1979; the best of
// `tries` seeded hypercubes by the smallest pairwise distance, Morris & Mitchell 1995).
// Infill maximises the expected improvement of the misfit χ²(x) = Σₖ (fₖ(x) − tₖ)² / sₖ² over the
// best predicted misfit so far, fₖ ~ N(μₖ(x), σₖ²(x)) from the surrogates: the "expected
// improvement for a target" generalised to several observables (Ranjan et al. 2008 for one),
// evaluated with fixed common random numbers so that it is deterministic and smooth in x.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <vector>

namespace burdencal::calib {

// n points in [0, 1]^d, one per stratum of every axis.
Eigen::MatrixXd LatinHypercube(int n, int d, uint64_t seed, int tries = 64);

// The points that bracket x along each axis i before a fit is verified: x ± δᵢ eᵢ, clipped to
// the cube, for each side that the runs do not cover yet. `runs` holds one matrix per fitted
// heap (a row per finished run); a side is covered when every heap has a run on that side of
// x at a distance in [δᵢ/4, δᵢ] along i and within δⱼ of x along every other axis j. A side
// closer than δᵢ/4 to the cube's face needs no bracket.
std::vector<Eigen::VectorXd> MissingBrackets(const std::vector<Eigen::MatrixXd>& runs,
                                             const Eigen::VectorXd& x,
                                             const Eigen::VectorXd& delta);

// Predictions of every observable at a point: means and latent variances.
using SurrogatePrediction =
    std::function<void(const Eigen::VectorXd& x, Eigen::VectorXd* mean, Eigen::VectorXd* var)>;

class MisfitModel {
 public:
  // targets tₖ and their noise sₖ² (measurement + seed), without the surrogate's variance.
  MisfitModel(SurrogatePrediction predict, Eigen::VectorXd targets, Eigen::VectorXd noise_var);
  // χ² at the surrogate means, the surrogate variance added to the noise: the weighting of
  // the fit (Kennedy & O'Hagan 2001's "code uncertainty").
  double MeanMisfit(const Eigen::VectorXd& x) const;
  // Residuals (μₖ − tₖ) / √(sₖ² + σₖ²) (the Ceres polish's residual block).
  Eigen::VectorXd Residuals(const Eigen::VectorXd& x) const;
  // E[max(0, best − χ²(f))], χ² with the noise only.
  double ExpectedImprovement(const Eigen::VectorXd& x, double best) const;
  int observables() const { return static_cast<int>(t_.size()); }

 private:
  SurrogatePrediction predict_;
  Eigen::VectorXd t_, s2_;
  Eigen::MatrixXd z_;  // common standard-normal draws, one row per draw
};

// The chance that a DEM run at x finishes (a heap forms: a cohesive funnel can jam), from the
// runs so far at `ok` and `failed` (unit cube): a kernel estimate with Gaussian weights of
// width `length` and a prior of `prior` successful runs, so a point far from every run counts
// as feasible and the estimate is exactly 1 when no run failed. The infill's expected
// improvement is weighed by it (EI × P(feasible): Gelbart, Snoek & Adams 2014), so a region
// where runs fail is not requested again and again: a failed run adds no datum, so the
// surrogate stays uncertain there and the EI alone keeps pointing at it.
double FeasibleProbability(const Eigen::VectorXd& x, const std::vector<Eigen::VectorXd>& ok,
                           const std::vector<Eigen::VectorXd>& failed, double length = 0.05,
                           double prior = 0.05);

// Minimises f over the unit cube: NLopt DIRECT-L (global), then BOBYQA from its best point.
// Returns the minimiser; `value` receives f there.
Eigen::VectorXd MinimiseOnCube(const std::function<double(const Eigen::VectorXd&)>& f, int d,
                               int max_evals, double* value);

// P(χ²(k) > chi2), exact for integer k; 1 for k <= 0.
double Chi2UpperTail(double chi2, int k);

}  // namespace burdencal::calib
