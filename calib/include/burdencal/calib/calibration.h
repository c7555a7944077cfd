// The heap calibration (issue #11, thesis §4.2.1 automated): finds the free parameters at which
// our DEM's heaps, seen through the same camera and measurement as the lab photo, match it.
//
// 1. Design: a maximin Latin hypercube of `initial_points` (default 2d + 3) plus
//    `seed_repeats` runs at the centre of the box, whose spread is the seed noise.
// 2. Surrogate: one Gaussian process per fitted heap (its angle), the seed variance its nugget;
//    a second one on its bottom-box porosity when the lab measured it (manifest `porosity`).
// 3. Infill: the point of largest expected improvement of the misfit, weighed by the chance
//    that a run there finishes where runs have failed (FeasibleProbability, design.h), until
//    the surrogate at its optimum is sure to within half a seed standard deviation or no run
//    promises a gain.
// 4. Fit: NLopt DIRECT-L on the surrogate's misfit, then a Ceres polish of the residuals (each
//    weighted by measurement + seed + surrogate variance) with ceres::Covariance for u. Where
//    runs failed, the misfit adds −2 ln P(a run finishes) (0 without failures), so the optimum
//    does not sit where no run could be measured.
// 5. Bracket: before verifying, runs on both sides of the optimum along each axis within
//    δ = 3u (5–25 % of the range) where no run lies yet, then the fit is repeated.
// 6. Verify: `verify_seeds` real DEM heaps at the optimum; `converged` when every fitted heap's
//    mean angle is within max(0.5°, 2σ) of its measured angle, σ² the DEM mean's se² plus the
//    target's own noise (photos and their heaps' seed noise), and its mean porosity within
//    max(porosity_tolerance, 2σ) of the beakers' (the same σ, beakers' u). Else the
//    verification runs join the data and the search goes on, within `budget` DEM runs.
// Every run goes through the RunDatabase: a run already there is reused, never repeated, so a
// fit killed at any moment and started again ends as an uninterrupted one.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "burdencal/calib/problem.h"
#include "burdencal/calib/run_database.h"

namespace burdencal::calib {

struct FitOptions {
  int budget = 40;       // DEM heap runs this fit may request (reused ones included)
  int threads = 1;       // OpenMP threads of each DEM run
  int verify_seeds = 3;  // seeds of the verification at the optimum (>= 3)
  int seed_repeats = 3;  // runs at the design centre that measure the seed noise (>= 2)
  // The same when a fitted heap has a porosity target (>= seed_repeats): a box porosity's seed
  // variance from three runs is known to a factor of about three (a 500-cone heap's axis box:
  // sd 0.0037 from three repeats where seven seeds give 0.0085), and the fit's uncertainty of
  // a shape stands on it.
  int seed_repeats_porosity = 6;
  // Fillings of a validating heap (nothing of it fitted) whose beakers the lab measured, when
  // more than verify_seeds: the beakers' σ takes one filling's porosity spread from them
  // (CheckHeaps, diagnosis.h), and a validating heap has no fit's repeats to pool with. Three
  // fillings of a 3000-pellet heap's two axis boxes spread by 0.0039 where 58 spread by 0.0065.
  int validation_seeds_porosity = 6;
  int initial_points = 0;        // Latin-hypercube points; 0: 2d + 3
  double min_seed_sd_deg = 0.1;  // floor on the measured seed noise
  // The same floor for a heap's porosity (a 1000-cone heap's mean box porosity varied by 0.002
  // from seed to seed), and the verification's porosity tolerance: |DEM − beakers| within
  // max(porosity_tolerance, 2 standard errors), about a beaker's own precision.
  double min_seed_sd_porosity = 0.001;
  double porosity_tolerance = 0.01;
  // After a verification misses, the fit stops as `mismatch` when even the surrogate's best
  // point (the verification's runs included) leaves χ² beyond this tail probability on
  // targets − free parameters degrees of freedom: the model cannot reproduce the heaps
  // anywhere within the bounds (a sphere proxy's packing against a cone's beakers). It needs
  // more targets than free parameters (a porosity beside an angle, or several conditions).
  double mismatch_p = 1e-3;
  std::string scratch;  // folder for the runs' side views
  // Called after every DEM run and at each stage: one line (runs done of the budget, best so
  // far, ETA).
  std::function<void(const std::string&)> progress;
  bool IsValid(std::string* error) const;
};

struct FitSummary {
  std::string status = "failed";  // converged | budget_spent | ambiguous | mismatch | failed
  std::string message;
  nlohmann::json params;      // {name: {value, u, lo, hi, bounds}}
  int n_dem_runs = 0;         // new runs this call
  int n_dem_runs_reused = 0;  // found in the database
  int n_campaign_runs = 0;    // campaign runs of the database used beside them
  nlohmann::json targets;     // per fitted heap: measured angle left/right/mean and profile
  nlohmann::json verified;    // per fitted heap: the DEM rerun at the fitted point
  nlohmann::json brackets =
      nlohmann::json::array();  // points run around the optimum: params, iteration
  double seed_noise_deg = 0;
  double seed_noise_porosity = 0;  // when a fitted heap has a porosity target
  // Degrees of freedom of the two (runs at one point, pooled over points and heaps, less one
  // per point).
  int seed_noise_dof = 0, seed_noise_porosity_dof = 0;
  nlohmann::json surrogate;  // kind, loo_rmse_deg, loo_q2 (per heap)
  nlohmann::json identifiability;
  nlohmann::json validation;  // heaps not fitted: simulated vs measured angle at the card
  nlohmann::json card;        // burdencal.card/1 at the fitted point, with provenance
  double wall_s = 0;
  nlohmann::json ToJson() const;
  std::string BriefReport() const;
  int ExitCode() const;  // 0 converged | ambiguous, 3 budget_spent, 4 failed, 5 mismatch
};

FitSummary Calibrate(const CalibrationProblem& problem, RunDatabase& db, const FitOptions& o);

}  // namespace burdencal::calib
