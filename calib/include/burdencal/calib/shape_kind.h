// A free shape kind (issue #11: `MATERIAL.shape.kind`, a discrete choice among sphere, cylinder
// and cone). No surrogate interpolates between kinds, so each kind is a calibration of its own:
// the problem with that kind set (CalibrationProblem::WithShapeKind: a sphere drops a free
// aspect, a clump keeps it), fitted by Calibrate with the full budget each, every kind's runs in
// the one database (their cards differ, so their keys do). The kinds are then judged by the same
// heap test the diagnosis uses (CheckHeaps: every photo and beaker porosity against the DEM
// heaps at the kind's fitted card, the photo's σ its single-view spread), and compared by the
// Bayesian information criterion BIC = χ² + k ln n (Schwarz 1978; k the kind's free values, n
// the photos and beakers), so a clump's extra aspect must pay for itself. The least BIC wins;
// another kind within ΔBIC < 2 ("not worth more than a bare mention", Kass & Raftery 1995)
// cannot be told from it, and the fit says `ambiguous`, naming it. One angle alone never
// decides a kind (a sphere's μr meets any angle, thesis §3.3.2); a beaker porosity can (Fig. 30).
// A kind whose heap test fails (p below FitOptions::mismatch_p on n − k dof) is `rejected`; when
// the least-BIC kind is rejected too, no kind reproduces the heaps and the status is `mismatch`.
#pragma once

#include <nlohmann/json.hpp>

#include "burdencal/calib/calibration.h"
#include "burdencal/calib/problem.h"
#include "burdencal/calib/run_database.h"

namespace burdencal::calib {

struct ShapeKindFit {
  // The chosen kind's fit (its card carries the kind, provenance `fitted`), with the kind
  // choice's status and message where the choice is ambiguous or every kind fails.
  FitSummary summary;
  CalibrationProblem problem;  // the chosen kind's (what diagnose and validate go on with)
  // fit.json's `shape_kind`: {name, material, choices, value, rule, ambiguous, confounded_with,
  //   kinds: {KIND: {status, message, params, n_dem_runs, n_dem_runs_reused, chi2, n, k, dof,
  //                  p, bic, delta_bic, rejected, decided, photos, porosities}}}
  nlohmann::json choice;
};

// The choice itself, from each kind's heap test: χ² on n photos and beakers with k free values.
struct KindScore {
  std::string kind;
  double chi2 = 0;
  int n = 0, k = 0;
  // Filled by DecideShapeKind:
  double bic = 0, p = 1, delta_bic = 0;
  bool decided = false;   // its test saw every photo and beaker (n is the largest of the kinds)
  bool rejected = false;  // p < mismatch_p on n − k > 0 dof
};
struct KindDecision {
  int best = -1;  // index into the scores: the least BIC of the decided kinds, else 0
  bool decided = false;
  std::vector<std::string> tied;  // decided kinds within ΔBIC < 2 of the best
  bool mismatch = false;          // the best is rejected
};
KindDecision DecideShapeKind(std::vector<KindScore>* scores, double mismatch_p);

// `p` must have a kind_choice. The budget, threads and seeds of `o` apply to each kind's fit;
// `o.progress` lines carry the kind.
ShapeKindFit CalibrateShapeKinds(const CalibrationProblem& p, RunDatabase& db, const FitOptions& o);

}  // namespace burdencal::calib
