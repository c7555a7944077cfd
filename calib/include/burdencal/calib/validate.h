// Validation of an exported card in the real engine (issue #13, `burdencal validate`). For each
// heap condition of a lab session (its funnel, count, material and surface), `seeds` fillings are
// run by our DEM and the same fillings by Debian's LIGGGHTS from a fixed-funnel deck that
// includes the exported materials.in (serially, or under `mpirun -np N`); both finished heaps
// are rendered and measured by the operator that reads the lab photo, so the three angles —
// photo, LIGGGHTS, ours — are read the same way. A LIGGGHTS run that fails raises EngineError
// with LIGGGHTS's own error line.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "burdencal/calib/export.h"

namespace burdencal::calib {

// The external engine failed (exit code 4 at the CLI): what() holds its own error line.
class EngineError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Runs LIGGGHTS on the deck DIR/DECK (serially for np 1, else `MPIRUN -np np`, as root with
// --allow-run-as-root), its output in DIR/log.liggghts. Returns the wall time in seconds; throws
// EngineError naming `what`, the log's error line and the log when LIGGGHTS fails or leaves no
// DIR/final.dump.
double RunLiggghtsDeck(const std::string& dir, const std::string& deck, int np,
                       const std::string& liggghts, const std::string& mpirun,
                       const std::string& what);

struct ValidateOptions {
  int np = 1;       // LIGGGHTS ranks; > 1 runs `mpirun -np np liggghts`
  int seeds = 3;    // fillings per heap condition (the target is a mean of >= 3)
  int threads = 1;  // our DEM's threads
  std::string liggghts = "liggghts";
  std::string mpirun = "mpirun";
  std::string work_dir;    // decks, dumps, logs and views (required)
  std::string export_dir;  // where the LIGGGHTS export is written once the session is read
                           // (required, absolute); the decks include its materials.in
  std::function<void(const std::string&)> progress;  // one line per finished run
  // A heap experiment without its count (n_particles or mass_kg) cannot be rerun: an error by
  // default; skipped (and listed) when set, as `burdencal run` does for a heap it did not fit.
  bool skip_uncounted = false;
  bool IsValid(std::string* error) const;
};

// One heap photo of the session against the card in both engines.
struct HeapValidation {
  std::string id, condition;  // condition: the first photo of its geometry (runs shared)
  double angle_measured_deg = 0, angle_measured_u_deg = 0;
  std::vector<double> angle_liggghts_deg, angle_ours_deg;  // per seed
  std::vector<double> profile_rms_mm;                      // LIGGGHTS vs photo, per seed
  int n_particles = 0, n_lost_liggghts = 0;  // LIGGGHTS: spheres missing from the final dump
  double wall_s = 0, wall_ours_s = 0;        // LIGGGHTS's and our total over the seeds
  int np = 1;
  nlohmann::json ToJson() const;
};

// The photos of one condition pooled: the lab's expected angle, which one photo (one heap, one
// view) fixes only to its own u, against LIGGGHTS's mean over the condition's seeds.
//   measured: the photos' mean M; its u the larger of their scatter's standard error (n - 1
//     dof) and √(Σ uᵢ²) / n from the photos' own u (then taken as exact, infinite dof).
//   bound: |L − M| + t₀.₉₅(ν) · √(se_L² + u_M²), ν by Welch–Satterthwaite (rounded down), the
//     issue's 1° target shown when bound ≤ 1.
// Null numbers (and no claim) with fewer than 2 seeds.
nlohmann::json ConditionValidationJson(const std::vector<const HeapValidation*>& photos);

struct ValidateSummary {
  std::vector<HeapValidation> heaps;
  std::vector<std::string> skipped;  // heap experiments without a count (skip_uncounted)
  double wall_s = 0;
  nlohmann::json ToJson() const;  // heaps, conditions (ConditionValidationJson), ...
  std::string BriefReport() const;
  // The heaps grouped by condition, in the order of their first photo.
  std::vector<std::vector<const HeapValidation*>> Conditions() const;
};

// Validates `card` (completed by PrepareExport) on every heap experiment of `session` whose
// count is known. InputError for a bad session or a heap the card cannot simulate;
// EngineError when LIGGGHTS fails.
ValidateSummary ValidateCard(const ExportCard& card, const std::string& session,
                             const ValidateOptions& options);

}  // namespace burdencal::calib
