// Discrepancy diagnosis (issue #12, `burdencal diagnose`): where the base model — constant
// restitution, no air drag, sliding friction equal to μs, a constant rolling resistance (EPSD2),
// the physics our DEM and the measurements assume — disagrees with a lab session beyond its
// noise, which nested extension explains it, and what the extension gains on held-out data.
//
// Every clip is measured by the same operators as `burdencal measure`; each yields observables
// that the base model predicts exactly (the restitution of every bounce at its impact speed,
// the drop's drag term k, a roll's deceleration rate λ and its μr, a tilt's slide acceleration
// at the onset and its μs). The noise of each observable is the fit's own u combined with the
// scatter between repeats of one condition (same height, slope or tilt), estimated from the
// data. Each candidate extension is linear in its parameters over those observables (log e =
// log e₀ − p log v; k; λ with μr_app = μr + (1 + I/mr²) λ v̄ / (g cos θ); Δμ = μs − μk), so
// fits are weighted least squares, and the held-out error is the χ² of each condition (a whole
// drop height, slope or tilt repeat — never random points; a whole repeat when a pair has one
// height or slope) predicted from the others.
// A candidate is significant when the base's held-out χ² on its observables exceeds n by
// `min_sigma` √(2n) (the base fails there), its held-out χ² falls by ≥ `min_gain` (30 %), that fall
// per datum is ≥ `min_sigma` (3) standard errors of its own spread (for the heap candidates, each
// datum weighted by the inverse of its reduction's noise-model variance), and the Bayesian
// information criterion falls by ≥ `min_bic` (10). Two significant candidates whose held-out errors
// on the union of their observables differ by less than `min_sigma` standard errors are confounded.
// Heaps: given the heap calibration's result (`fit`, fit.json), every heap photo is tested
// against our DEM's heaps of its experiment at the calibrated card (CheckHeaps); a heap the
// model cannot reproduce is a discrepancy even when every clip fits. The heap-side causes
// (cohesion, shape, size distribution, wall friction) need DEM heaps with each extension and
// are listed as not informed unless `heap_candidates` brings them (cohesion, for validating
// heaps of two or more sizes: heap_candidates.h); its held-out error is the χ² of each size's
// photos against the DEM at the cohesion fitted on the other sizes. A heap discrepancy no
// candidate explains is `unexplained`, with the experiments that would inform the others.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "burdencal/calib/design.h"  // Chi2UpperTail

namespace burdencal::calib {

struct DiagnoseOptions {
  int threads = 1;           // clips measured in parallel
  double min_gain = 0.3;     // held-out χ² reduction a significant extension must reach
  double min_sigma = 3;      // ... in standard errors of the per-datum reduction
  double min_bic = 10;       // ... and the BIC reduction on all data
  double adequacy_p = 1e-3;  // base χ² of a quantity below this p-value is a discrepancy
  // A heap candidate explains the heaps when the DEM at its value fitted on every fold passes the
  // heap test at this p-value (SetExplainsData in the .cpp): by default the test that made the
  // heaps a discrepancy. It was 1e-2 while the heap variance was estimated per condition (a
  // wrong card's cohesion then read p 6e-3); pooled, that cohesion reads 0.047 and its gain
  // refuses it, and over 48 benchmark sessions the right causes read p 0.0078-0.99, the wrong
  // ones below 3e-7 (docs/cli.md). Must lie in [adequacy_p, 0.5).
  double explains_p = 1e-3;
  std::function<void(const std::string&)> progress;  // one line per measured clip
  // The heap calibration of the session (fit.json: targets, verified, validation); null: the
  // heaps are not tested; {"error": why}: the fit could not run (recorded in the evidence).
  nlohmann::json fit = nullptr;
  // The heap-side candidates fitted on DEM heaps (FitHeapCandidates, heap_candidates.h); null:
  // not tried, and those causes are listed as not informed.
  nlohmann::json heap_candidates = nullptr;
  bool IsValid(std::string* error) const;
};

// One measured number the base model predicts (y in model space: log e for restitution).
struct Observation {
  std::string experiment, condition, quantity, pair, family;  // family: drop | roll | tilt
  std::string fold;  // what is held out with it: its condition, or its clip (see the .cpp)
  int slot = 0;      // bounce index within a drop (repeats are matched by it)
  double y = 0, u = 0;
  double x = 0;      // covariate: log(v_in / 1 m/s) for restitution, μr's λ factor for rolls
  double sigma = 0;  // total noise: u ⊕ the repeat scatter of its quantity
};

struct Candidate {
  std::string name;
  std::vector<std::string> quantities;  // the observables it changes
  bool informed = false;
  std::string reason;                                // why it is not informed, or what it rests on
  nlohmann::json params = nlohmann::json::object();  // value, u, off value per parameter
  double base_heldout_error = 0, heldout_error = 0, gain = 0, gain_sigma = 0;
  // The held-out χ² terms the two errors sum (per datum, or per fold where a fold is judged
  // whole), in the same order: gain_sigma is their paired differences' mean over its se
  // (for heap candidates, the differences of their square roots, the held-out distances, each
  // weighted by its inverse noise-model variance: see JudgeHeldOut).
  std::vector<double> base_heldout_terms, heldout_terms;
  double criterion = 0;  // ΔBIC (extension − base) on all data of its quantities
  int n_data = 0;
  bool significant = false, suggestive = false, excludes_off = false;
  bool base_fails = false;  // the base's held-out χ² exceeds n + min_sigma √(2n)
  // Heap candidates: the DEM at the extension fitted on every fold passes the heap test at
  // p ≥ explains_p, required to be significant or suggestive (SetExplainsData in the .cpp).
  std::optional<bool> explains_data;
  double explains_chi2 = 0, explains_p = 0;  // that heap test: χ², its p-value on explains_dof
  int explains_dof = 0;
  nlohmann::json ToJson() const;
};

struct Diagnosis {
  std::string verdict;  // adequate | discrepancy | not_identifiable
  std::string cause;    // a candidate name, "unexplained", or "" (null)
  std::vector<std::string> confounded_with;
  std::vector<Candidate> candidates;
  double base_heldout_error = 0, extended_heldout_error = 0;
  nlohmann::json evidence = nlohmann::json::object();
  nlohmann::json separating_experiment = nullptr;
  // The real DEM at the extended optimum (step 4): per clip of the cause, our DEM's run with the
  // base card and with the extended one, read by the clip's operator; χ² of each against the
  // measured observables. `skipped` (with why) when the DEM has no piece for the cause.
  nlohmann::json verification = nullptr;
  nlohmann::json card;  // the base card from the measurements, extended by the cause
  std::vector<Observation> observations;
  nlohmann::json ToJson() const;
  std::string BriefReport() const;
};

// One heap photo against our DEM's heaps of its experiment at the calibrated card: the mean of
// the fit's verification runs (fitted heaps) or validation runs (the others). The photo is one
// view of one filling, so its noise is the spread of one heap (heap_sd: the DEM's single side
// views, which hold the operator's own noise on a rendered view, view_u, pooled with the photos)
// ⊕ what the photo's regression u exceeds view_u by ⊕ the standard error of the DEM's mean:
// σ² = heap_sd² + max(0, u² − view_u²) + se².
struct HeapPhotoCheck {
  std::string photo, condition, material;  // condition: the fit's heap (one experiment)
  bool fitted = false;                     // a free parameter was fitted to it
  double angle_deg = 0, angle_u_deg = 0;   // the photo's reading
  double dem_angle_deg = 0, dem_se_deg = 0, view_sd_deg = 0, view_u_deg = 0;
  int dem_seeds = 0;
  // The single heap's spread: the DEM's single views pooled with the photos about their own
  // condition's mean, over every condition of the material in the group (each by its degrees of
  // freedom; the photos' part net of their u beyond the views'). Under the model both are single
  // views of independent fillings. dem_se_deg is floored at heap_sd / √dem_seeds.
  double photos_sd_deg = 0, heap_sd_deg = 0;
  double sigma_deg = 0, z = 0;  // z = (photo − DEM) / sigma
  nlohmann::json ToJson() const;
};

// One condition's beaker porosity (thesis §4.1.2, Eq. 14) against our DEM's heaps of it: the
// beakers are the mean of `n_heaps` heaps, each with its measurement u and the filling's seed
// spread, so σ² = (u² + dem_sd²) / n_heaps + dem_se².
struct HeapPorosityCheck {
  std::string condition, material, box;  // box: "mean", the box index or the boxes ("[0,1]")
  bool fitted = false;
  double value = 0, u = 0;  // the beakers' mean and their u (root mean square over heaps)
  int n_heaps = 1;
  double dem_mean = 0, dem_sd = 0, dem_se = 0;  // dem_se floored at filling_sd / √dem_seeds
  int dem_seeds = 0;
  // One filling's porosity sd: the DEM sd pooled over the material's conditions in the group
  // and, for the fitted heaps, the fit's repeated fillings (seed_noise_porosity).
  double filling_sd = 0;
  double sigma = 0, z = 0;  // z = (beakers − DEM) / sigma
  nlohmann::json ToJson() const;
};

// χ² of a group of photos and beaker porosities: the fitted heaps together (dof = photos +
// porosities − free parameters), each validating material apart (dof = photos + porosities).
struct HeapGroupCheck {
  std::string group, material;  // group: "fitted" or "validation:MATERIAL"
  std::vector<HeapPhotoCheck> photos;
  std::vector<HeapPorosityCheck> porosities;
  double chi2 = 0, p = 1;
  int dof = 0;
  bool fails = false;  // p < adequacy_p
};

// The heap checks of a fit.json; a heap whose DEM has fewer than 2 seeds is left out and named
// in `skipped`. InputError naming `file` when fit.json lacks a field it needs.
std::vector<HeapGroupCheck> CheckHeaps(const nlohmann::json& fit, double adequacy_p,
                                       const std::string& file,
                                       std::vector<std::string>* skipped = nullptr);

// A heap-side candidate (an entry of FitHeapCandidates, heap_candidates.h) judged by the
// diagnosis's held-out rule: `cohesion` photo by photo against the card, `shape` fold by fold
// (a held-out heap's angles and beakers) against the spheres fitted without it.
// The causes only DEM heaps can test (cohesion, shape, size_distribution, wall_friction), in the
// order the diagnosis lists them; the others are the clips' causes.
const std::vector<std::string>& HeapCauses();
bool IsHeapCause(const std::string& name);

Candidate JudgeHeapCandidate(const nlohmann::json& entry, const DiagnoseOptions& options);

// A shape tried as several clump kinds of one material: `chosen` (the kind of largest held-out
// gain) gains params.other_kinds (each other kind's held-out error, gain, significance, aspect)
// and params.kind_confounded_with, the kinds that are significant too and whose held-out error
// is within min_sigma √max(1, chosen's) of the chosen one's (the rule between candidates):
// then the heaps show a shape, not which one. Anything else is left as it is.
void CompareShapeKinds(const std::vector<Candidate>& tried, const DiagnoseOptions& options,
                       Candidate* chosen);

// A value the diagnosis put in its card: a provenance entry marked `diagnosed`, its key
// "pairs.A-B.field" or "materials.M.field" (a clump's "materials.M.shape.height_m") split at
// its first two dots.
struct DiagnosedValue {
  std::string key, section, name, field;
  nlohmann::json provenance;
};
std::vector<DiagnosedValue> DiagnosedValues(const nlohmann::json& card);

// The diagnosis's card made complete: the fit's card (`fitted`, a complete burdencal.card/1)
// with every value `diagnosis_card` marks `diagnosed` in its provenance put in its place (a
// pair's value under the fitted card's key for the pair, whichever order; a clump's whole
// shape; a material's field) with that provenance. The fit's other values stay as fitted: they
// are the card the extension's DEM heaps ran with. The result is checked by
// sim::MaterialCard::FromJson; InputError naming `file` when it does not hold (a μk above the
// fitted μs, say).
nlohmann::json ExtendedCard(const nlohmann::json& fitted, const nlohmann::json& diagnosis_card,
                            const std::string& file);

// Measures and diagnoses the session. InputError (exit 2) for a bad manifest or a session too
// thin to inform any candidate (the message lists what would be needed).
Diagnosis Diagnose(const std::string& session_dir, const DiagnoseOptions& options);

}  // namespace burdencal::calib
