// The heap-side candidates of the discrepancy diagnosis (issue #12): extensions that only DEM
// heaps with the extension can test. Today: `cohesion`, the SJKR cohesion energy density of a
// material's self pair (LIGGGHTS's `cohesion sjkr`, sim/contact.h).
//
// It is tried for a material whose heaps validate a complete card (its rolling friction known or
// measured, nothing fitted to them), fail the diagnosis's heap test (CheckHeaps, p below
// `adequacy_p`), and were photographed at two or more sizes (experiments that differ in particle
// count or funnel): one size alone cannot tell cohesion from a wrong card, because any value
// that lifts one heap explains it. Leave one size out: the cohesion is fitted by the heap
// calibration (Calibrate: design, GP surrogate, NLopt + Ceres, DEM verification) on the other
// sizes, and the left-out size's photos are compared with DEM heaps at that value (held out);
// then it is fitted on every size, and the DEM at that value is step 4's verification. The
// bounds are [0, max_bond · k_W], k_W the energy density at which the SJKR force of two
// particles at their weight's Hertz overlap equals the weight (Bond number 1; 2.8e5 J/m³ for a
// 14 mm pellet of 3990 kg/m³ at 5e7 Pa). With the caps on the Hertz force (LIGGGHTS's sjkr), a
// 300-pellet heap's angle rises from ~9° to ~13° at 0.75 k_W and ~28° at 1.5 k_W, and the
// default funnel jams at 2.5 k_W (measured, docs/cli.md): hence 2 k_W.
//
// `wall_friction` (the particle's sliding friction on the table apart from its friction on other
// particles) is tried on the same heaps, under the same rule, once per table surface: the
// static friction of the material's pair with the surface is freed in [wall_friction_lo,
// wall_friction_hi] around the card's value (its off value). The table holds the heap's bottom
// layer, so its friction acts through the foot: a 300-pellet heap (μs 0.4, μr 0.2 on steel) reads
// 10.2° at a table μs of 0.4, 11.1° at 0.8 and 0.9° at 0.15, a 600-pellet heap 14.7°, 16.5° and
// 0.5° (seed 500, measured). Cohesion only lifts a heap; a slippery table flattens it.
//
// `shape` (the thesis's Fig. 30: a sphere proxy meets the angle with its rolling friction but not
// the heap's packing) is tried for a material of spheres whose heaps fail the heap test with
// beakers the DEM misses by more than 3 σ. Its extension: the particle becomes a cone or
// cylinder clump (each kind in `shape_kinds` apart) whose aspect (height/diameter) is free in
// `aspect_bounds` beside the base model's free values that act on the material's heaps. Folds
// are the material's heap conditions when it has two or more, else the repeats of its one
// condition (a photo with its beakers). Base and extension are each fitted leaving one fold out
// and compared on it (angle and beakers), then fitted on everything; the extension's fit on
// everything is the verification.
//
// `size_distribution` (a sample of several sizes fitted as one: the thesis's Table 3 sieves
// pellets 10–16 mm) shares the shape's folds and its sphere fits, and is tried where the beakers
// read denser than the DEM by more than 3 σ: smaller spheres fill the larger ones' voids, so a
// spread of sizes packs closer than one size (a shape's clumps pack looser). Its extension: the
// spheres spread in size about the material's diameter (SizeDistributionOfWidth, width w free in
// [0, size_width_hi] beside the base model's free values); a weighed sample (`mass_kg`) keeps its
// mass, so the count follows w. Its off value, 0, is a bound: the interval test is one-sided.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "burdencal/calib/calibration.h"
#include "burdencal/calib/problem.h"
#include "burdencal/sim/card.h"

namespace burdencal::calib {

struct HeapCandidateOptions {
  FitOptions
      fit;  // threads, verification seeds, scratch, progress; budget per heap condition fitted
  double max_bond = 2;       // upper bound of the cohesion, in units of k_W
  double adequacy_p = 1e-3;  // the heap test (CheckHeaps) that must fail first
  // Which heap-side candidates are fitted (each costs DEM heap runs): cohesion, shape,
  // size_distribution, wall_friction.
  std::vector<std::string> causes = {"cohesion", "shape", "size_distribution", "wall_friction"};
  std::vector<std::string> shape_kinds = {"cone", "cylinder"};  // clump kinds the shape tries
  double aspect_lo = 0.45, aspect_hi = 1.0;  // the aspect's bounds (the thesis's 10/14 inside)
  // The table friction's bounds: from a polished plate to a rough one (Coulomb μ of burden on
  // steel or rubber lies within; thesis Table 4's sinter–steel 0.52).
  double wall_friction_lo = 0.05, wall_friction_hi = 1.0;
  // The size width's upper bound (relative sd of the diameter by mass): the smallest class is
  // then 0.48 d, and the time step (set by it) 0.48 of one size's.
  double size_width_hi = 0.3;
  bool IsValid(std::string* error) const;
};

// k_W of a material's self pair (J/m³), for spheres of its diameter d: W / (2π R* δ_W),
// W = ρ g π d³ / 6, R* = d / 4, δ_W = (3 W / (4 E* √R*))^(2/3) (Hertz), E* = E / (2 (1 − ν²));
// SJKR's area is 2π R* δ. A scale for the bound, not a model of a clump's contacts.
double CohesionBondScale(const sim::Material& material, double diameter_m);

// The candidates of the session's heaps: an array with one entry per validating material,
//   {name: "cohesion", material, pair, informed, reason, param, lo, hi, bond_scale_jm3,
//    base: [per photo: photo, condition, angle_deg, dem_angle_deg, sigma_deg, z] (the card),
//    folds: [{held_out: [conditions], fitted_on: [conditions], value, u, status,
//             photos: [... the held-out photos against the DEM at value]}],
//    all: {value, u, status, photos: [... every photo against the DEM at value]},
//    n_dem_runs, n_dem_runs_reused, db, off (0), one_sided (true)}
// A `wall_friction` entry has the same fields (pair: the material's pair with the table,
// param "PAIR.static_friction", off: the card's value, one_sided false; no bond_scale_jm3), one
// per material and table surface, its runs in DB_PREFIX-wall_friction-PAIR.h5.
// A `shape` entry (one per material and kind):
//   {name: "shape", material, kind, pair (the material's self pair), informed, reason, param
//    ("M.shape.aspect"), lo, hi, diameter_m, free: [names], units: "conditions" | "repeats",
//    base_folds / folds: [{held_out, fitted_on, status, params, value, u, photos, porosities}]
//    (base: the spheres; folds: the clump), base_all / all: {status, params, value, u, photos,
//    porosities} (fitted on every fold; a base with nothing free is `validated` or
//    `validation_failed` by the heap test), n_dem_runs, n_dem_runs_reused, db, base_db}
// A `size_distribution` entry (one per material) has the shape's fields without `kind` (param
// "M.shape.size_width", off 0, one_sided true), its runs in DB_PREFIX-size_distribution-M.h5.
// The spheres' fits of both are in DB_PREFIX-shape-M-sphere.h5.
// `fit` is the session's fit.json (its validation runs are the base); each material's runs go to
// the run database DB_PREFIX-cohesion-MATERIAL.h5 (created; a second call reuses its runs).
// InputError for bad options or a budget below a fit's start design.
nlohmann::json FitHeapCandidates(const CalibrationProblem& problem, const nlohmann::json& fit,
                                 const std::string& db_prefix, const HeapCandidateOptions& options);

// Step 4 of a clip cause on the heaps: an extension found in the clips (μk from tilts, e(v) from
// drops, drag, rolling damping) acts in every heap of its pair's materials too, and a card that
// meets the clips but misses the heaps is no better card. The extension's values (those
// `extended_card`, the diagnosis's card, marks `diagnosed` in its provenance) are applied to the
// problem; the heaps they touch are rerun by the heap calibration (their free values refitted
// where they act, else the card validated, `verify_seeds` DEM heaps each, six beside beakers)
// into the run database DB_PREFIX-extension-CAUSE.h5, and the heap test (CheckHeaps) compares
// them photo by photo and beaker by beaker with the base's (`fit`, the session's fit.json):
//   {cause, changed: {"PAIR.field" | "MATERIAL.field": value}, conditions, free, status, params,
//    photos: [{photo, condition, material, fitted, angle_deg, angle_u_deg, dem_base_deg, z_base,
//              dem_extended_deg, dem_extended_se_deg, sigma_extended_deg, z_extended}],
//    porosities: [{condition, value, dem_base, z_base, dem_extended, z_extended}],
//    chi2_base, chi2_extended, n, dof (n less the refitted values), p_base, p_extended,
//    consistent (p_extended >= adequacy_p), n_dem_runs, n_dem_runs_reused, db}
// Null for a heap cause (IsHeapCause: verified in DEM heaps already), for no cause or
// `unexplained`, and when the extension changes no simulated heap's card.
nlohmann::json ExtensionOnHeaps(const CalibrationProblem& problem, const nlohmann::json& fit,
                                const nlohmann::json& extended_card, const std::string& cause,
                                const std::string& db_prefix, const HeapCandidateOptions& options);

}  // namespace burdencal::calib
