// The calibration problem of a lab session (issue #11): the complete material card the DEM
// runs with, which of its values are free (with bounds), and the heap experiments with their
// geometry and measured targets. Read from the session's manifest.json (burdencal.session/1):
//   "materials": {NAME: {density_kgm3, youngs_modulus_pa, poisson_ratio, shape}}  (card form)
//   "known":     {"A-B": {static_friction, rolling_friction, restitution}}
//   "fit":       {"free": ["A-B.rolling_friction", "M.shape.aspect", ...],
//                 "bounds": {NAME: [lo, hi]}}
//   heap experiments: "material", "surface", "n_particles" | "mass_kg", "funnel" (mm, deg).
// Values measured by the session's own clips win over `known`; `fit.free` defaults to the
// rolling friction of every heap material whose self pair has no measured one (bounds [0, 0.8]).
// Every error is an InputError naming manifest.json and the field.
#pragma once

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/sim/card.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::calib {

struct HeapExperiment;

struct FreeParameter {
  std::string name;       // as in the manifest: "sinter-sinter.rolling_friction"
  std::string card_path;  // JSON pointer into the card: "/pairs/sinter-sinter/rolling_friction"
  double lo = 0, hi = 0;
  bool aspect = false;         // M.shape.aspect: the card's height_m = aspect × diameter_m
  bool size_width = false;     // M.shape.size_width: a sphere's SizeDistributionOfWidth
  std::string material;        // for aspect and size_width
  std::string pair_a, pair_b;  // for a pair value: its two materials
  // A free value the session also measured (a tilt's μs, say): the measurement is a Gaussian
  // prior of the fit (a residual (x − value)/u beside the heaps'), so that one angle does not
  // have to separate μs from μr alone.
  bool has_prior = false;
  double prior_value = 0, prior_u = 0;
  // Whether the value acts in heap h: an aspect or size width in its material's heaps, a pair
  // value when both its materials are the heap's (particle or table).
  bool ActsOn(const HeapExperiment& h) const;
  bool OfMaterial() const { return aspect || size_width; }
};

// The size distribution of spheres of mass-mean diameter d whose diameters spread by w
// (relative standard deviation by mass, 0 <= w < 1/√3): three classes d (1 − √3 w), d,
// d (1 + √3 w) of mass fractions 1/6, 2/3, 1/6, the three-point Gauss–Hermite rule of a normal
// distribution of the diameter (mean and the first five moments exact; Abramowitz & Stegun
// 25.4.46), as the card's `shape.size_distribution`. Null for w = 0 (one size).
nlohmann::json SizeDistributionOfWidth(double d, double w);

// The number of particles of material `mi` in a sample of `mass_kg`: the mass over the mean
// particle's (a clump's template volume; a size distribution's classes weighted by number).
int ParticlesOfMass(const sim::MaterialCard& materials, int mi, double mass_kg);

// A free shape kind (manifest `MATERIAL.shape.kind` in fit.free, its kinds in
// `fit.choices.NAME`, default sphere, cylinder and cone): a discrete choice, which no surrogate
// interpolates. Each kind is a problem of its own (CalibrationProblem::WithShapeKind), fitted
// apart and compared by the heap test (shape_kind.h).
struct ShapeKindChoice {
  std::string name;      // "sinter.shape.kind"
  std::string material;  // "sinter"
  std::vector<std::string> kinds;
};

struct HeapExperiment {
  std::string id, media, material, surface;
  // The id its DEM runs are keyed by (ExperimentJson), when not its own: a repeat held out as a
  // condition of its own (RepeatOf) is the same experiment, so its runs are its condition's.
  std::string run_id;
  std::string RunId() const { return run_id.empty() ? id : run_id; }
  int n_particles = 0;
  // The sample's mass when the manifest gives `mass_kg`: the count then follows the particles'
  // mean mass at each point of the fit (HeapRunInputs), as a free size distribution changes it.
  double mass_kg = 0;
  std::optional<sim::FunnelSpec> funnel;
  imaging::HeapOptions photo;  // mm_per_px, roi, polarity, flank (not part of a run's inputs)
  double diameter_m = 0;       // of the material's particles
  bool fitted = false;         // a free parameter acts on it; else it validates the card
  // The photo's measurement (imaging's MeasureHeap), the target of the fit.
  bool measured = false;
  std::string error;  // why it could not be measured
  double angle_deg = 0, angle_u_deg = 0, angle_left_deg = 0, angle_right_deg = 0;
  RadialProfile profile;
  // Repeats: heap photos of the same material, surface, count and funnel are one condition
  // (runs are keyed by the first id); the target is their mean angle and mean profile, and
  // `angle_u_deg` the root-mean-square of their own uncertainties.
  std::vector<std::string> repeat_ids;
  // Each photo's own reading (aligned with repeat_ids): the diagnosis tests photo by photo.
  std::vector<double> repeat_angle_deg, repeat_angle_u_deg;
  // The heap's bottom porosity as the lab measured it (manifest `porosity`: {value, u, box};
  // thesis §4.1.2: beakers buried along a bottom line, Eq. 14 by drainage), a second target
  // beside the angle. It is compared with the simulated heap's five bottom boxes (Eq. 15): their
  // mean `porosity_mean` (Fig. 30's average porosity) when `porosity_boxes` is empty, else the
  // mean of the boxes listed (0 at the axis; manifest `box`: K or [K, ...], beakers at several
  // places of the line read as their mean). Over repeats: the mean of those that give it, u
  // their root mean square (PoolPorosity derives the four pooled fields from the repeats', so
  // they cannot disagree).
  bool has_porosity = false;
  double porosity = 0, porosity_u = 0;
  std::vector<int> porosity_boxes;
  int porosity_repeats = 0;
  // The boxes as the JSON outputs name them: "mean", K, or [K, ...].
  nlohmann::json PorosityBoxJson() const;
  // What a heap run's observables (`bpd`, `porosity_mean`) say of the boxes the beakers stand
  // for: the mean of those boxes, or `porosity_mean`; NaN where the run lacks one.
  double PorosityOfRun(const nlohmann::json& observables) const;
  // Each photo's beakers (aligned with repeat_ids; NaN where a photo gave none): a diagnosis
  // that holds out one repeat needs the others' own values.
  std::vector<double> repeat_porosity, repeat_porosity_u;
  void PoolPorosity();
  nlohmann::json ExperimentJson() const;  // geometry and count: part of a run's inputs
};

struct CalibrationProblem {
  std::string manifest;  // path, for errors
  std::string session_dir;
  nlohmann::json card;        // burdencal.card/1 with every pair the heaps touch
  nlohmann::json provenance;  // per card value
  std::vector<FreeParameter> free;
  std::vector<HeapExperiment> heaps;
  std::optional<ShapeKindChoice> kind_choice;

  // The problem with the free kind set to `kind` (one of kind_choice's): the material's shape
  // becomes that kind (a sphere of its diameter; a cylinder or cone of its diameter and the
  // manifest's height_m, else the card's default 10/14), a sphere drops a free aspect, and
  // kind_choice is cleared. InputError for a kind outside the choices.
  CalibrationProblem WithShapeKind(const std::string& kind) const;
  // Sets each heap's `fitted`: whether a free value acts on it (FreeParameter::ActsOn).
  void MarkFitted();

  // Hash of everything the runs depend on except the free values: the card with the free
  // values blanked, the free parameters and their bounds, each heap's geometry (and a free
  // kind's choices, the kind blanked: every kind's runs share one database).
  std::string Fingerprint() const;
  // Parameter values for a point of the unit cube, and the card there.
  Eigen::VectorXd Values(const Eigen::VectorXd& unit) const;
  nlohmann::json CardAt(const Eigen::VectorXd& values) const;
  nlohmann::json ParamsJson(const Eigen::VectorXd& values) const;  // {name: value}
};

// Repeat k of a condition as a condition of its own (id, angle, beakers of that photo; the
// profile and the left/right angles stay the condition's means, which are not kept per photo).
// Its runs are the condition's (run_id): every fold shares one set of DEM heaps.
HeapExperiment RepeatOf(const HeapExperiment& h, size_t k);
// The condition without its repeat k (h has two or more): the others' ids, angles and beakers
// (their mean the target), its id the first of them, its runs the condition's. Beside RepeatOf
// it is the fold that holds out repeat k: fitted on the rest, validated on k, one set of runs.
HeapExperiment RepeatsBut(const HeapExperiment& h, size_t k);

// One heap experiment of a manifest (`e`), its geometry and count checked against the card's
// materials (not measured): for `burdencal sim heap --session S --experiment ID`.
HeapExperiment ParseHeapExperiment(const nlohmann::json& e, const sim::MaterialCard& materials,
                                   const std::string& manifest, const std::string& session_dir);

// `measured_card`: the partial card of RunSession (pairs measured by the session's clips, with
// provenance). Heap photos are measured here (profiles included).
CalibrationProblem LoadProblem(const std::string& session_dir, const nlohmann::json& measured_card);

// The card of a heap run: the heap's two materials and the pairs between them only, so a run
// (and its database key) does not change with values it does not use.
nlohmann::json HeapRunCard(const nlohmann::json& full_card, const std::string& material,
                           const std::string& surface);

// The time step of a heap run of `material` (a fraction of the Rayleigh time): the sim's rule
// (sim::HeapRayleighFraction), read off a run card: 0.15 for spheres, 0.5 for clumps.
double HeapRunRayleighFraction(const nlohmann::json& run_card, const std::string& material);

// The inputs of one heap run, as stored in the run database and hashed into its key.
nlohmann::json HeapRunInputs(const CalibrationProblem& p, const HeapExperiment& h,
                             const Eigen::VectorXd& values, uint64_t seed);

// Measures the heap's photo (imaging's MeasureHeap, the profile binned by a particle diameter)
// into `h` (angles, profile, measured = true); InputError when it cannot be read.
imaging::HeapSummary MeasureHeapPhoto(HeapExperiment* h);

// The DEM heap of `inputs` (HeapRunInputs) on `threads` threads: the card, the scenario and the
// finished heap (InputError when it does not come to rest), then its observables (InputError
// when the funnel jammed or no view can be measured); a LIGGGHTS rerun of the same filling
// needs all three (burdencal validate).
struct HeapDemRun {
  sim::MaterialCard card;
  sim::ScenarioOptions options;
  sim::HeapResult heap;
};
HeapDemRun SimulateHeapDem(const nlohmann::json& inputs, int threads);
nlohmann::json MeasureHeapDem(const HeapDemRun& run, const nlohmann::json& inputs, int threads,
                              const std::string& scratch_dir);

// Runs the DEM heap of `inputs` (HeapRunInputs) on `threads` threads, renders and measures it.
// Returns the observables JSON (HeapObservables::ToJson plus bpd, porosity, coordination); a
// heap that does not come to rest or cannot be measured raises InputError with the reason.
nlohmann::json SimulateHeapRun(const nlohmann::json& inputs, int threads,
                               const std::string& scratch_dir);

}  // namespace burdencal::calib
