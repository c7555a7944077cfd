// A free shape kind, fitted kind by kind and chosen by the heap test's BIC: see shape_kind.h.
#include "burdencal/calib/shape_kind.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "burdencal/calib/design.h"
#include "burdencal/calib/diagnosis.h"
#include "burdencal/io/error.h"

using nlohmann::json;

namespace burdencal::calib {

namespace {
constexpr double kBicTie = 2.0;  // Kass & Raftery (1995): ΔBIC < 2 is not worth a mention

struct KindResult {
  CalibrationProblem problem;
  FitSummary fit;
  KindScore score;
  json photos = json::array(), porosities = json::array();
};

// The heap test of a kind's fit on its material's photos and beakers.
void Judge(KindResult* r, const std::string& material, double mismatch_p) {
  KindScore& sc = r->score;
  const auto groups = CheckHeaps(r->fit.ToJson(), mismatch_p, "the " + sc.kind + " fit");
  for (const auto& g : groups) {
    for (const auto& ph : g.photos)
      if (ph.material == material) sc.chi2 += ph.z * ph.z, ++sc.n, r->photos.push_back(ph.ToJson());
    for (const auto& pc : g.porosities)
      if (pc.material == material)
        sc.chi2 += pc.z * pc.z, ++sc.n, r->porosities.push_back(pc.ToJson());
  }
  for (const auto& f : r->problem.free)
    sc.k +=
        std::any_of(r->problem.heaps.begin(), r->problem.heaps.end(),
                    [&](const HeapExperiment& h) { return h.material == material && f.ActsOn(h); });
}
}  // namespace

KindDecision DecideShapeKind(std::vector<KindScore>* scores, double mismatch_p) {
  KindDecision d;
  int n_max = 0;
  for (const auto& s : *scores) n_max = std::max(n_max, s.n);
  for (size_t i = 0; i < scores->size(); ++i) {
    KindScore& s = (*scores)[i];
    s.decided = n_max > 0 && s.n == n_max;
    s.bic = s.n > 0 ? s.chi2 + s.k * std::log(static_cast<double>(s.n))
                    : std::numeric_limits<double>::infinity();
    s.p = Chi2UpperTail(s.chi2, s.n - s.k);  // 1 for no dof
    s.rejected = s.n > s.k && s.p < mismatch_p;
    if (s.decided && (d.best < 0 || s.bic < (*scores)[d.best].bic)) d.best = static_cast<int>(i);
  }
  d.decided = d.best >= 0;
  if (!d.decided) d.best = 0;
  const KindScore& best = (*scores)[d.best];
  for (auto& s : *scores) {
    s.delta_bic = s.bic - best.bic;
    if (d.decided && &s != &best && s.decided && s.delta_bic < kBicTie) d.tied.push_back(s.kind);
  }
  d.mismatch = d.decided && best.rejected;
  return d;
}

ShapeKindFit CalibrateShapeKinds(const CalibrationProblem& p, RunDatabase& db,
                                 const FitOptions& o) {
  if (!p.kind_choice) throw InputError(p.manifest, "no free shape kind to fit");
  const auto t0 = std::chrono::steady_clock::now();
  const ShapeKindChoice& c = *p.kind_choice;
  std::vector<KindResult> results;
  for (const auto& kind : c.kinds) {
    KindResult r;
    r.score.kind = kind;
    r.problem = p.WithShapeKind(kind);
    FitOptions ko = o;
    if (o.progress)
      ko.progress = [&](const std::string& line) { o.progress("kind " + kind + ": " + line); };
    r.fit = Calibrate(r.problem, db, ko);
    Judge(&r, c.material, o.mismatch_p);
    if (o.progress)
      o.progress(
          fmt::format("kind {}: {} after {} new runs; heap test chi2 {:.2f} on {} photos "
                      "and beakers, {} free",
                      kind, r.fit.status, r.fit.n_dem_runs, r.score.chi2, r.score.n, r.score.k));
    results.push_back(std::move(r));
  }
  std::vector<KindScore> scores;
  for (const auto& r : results) scores.push_back(r.score);
  const KindDecision d = DecideShapeKind(&scores, o.mismatch_p);
  const KindResult& best = results[d.best];
  const KindScore& bs = scores[d.best];

  ShapeKindFit out{best.fit, best.problem, json::object()};
  FitSummary& s = out.summary;
  json kinds = json::object();
  int new_runs = 0, reused = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    const KindResult& r = results[i];
    const KindScore& k = scores[i];
    new_runs += r.fit.n_dem_runs, reused += r.fit.n_dem_runs_reused;
    kinds[k.kind] = {{"status", r.fit.status},
                     {"message", r.fit.message},
                     {"params", r.fit.params},
                     {"n_dem_runs", r.fit.n_dem_runs},
                     {"n_dem_runs_reused", r.fit.n_dem_runs_reused},
                     {"chi2", k.chi2},
                     {"n", k.n},
                     {"k", k.k},
                     {"dof", k.n - k.k},
                     {"p", k.p},
                     {"bic", k.decided ? json(k.bic) : json()},
                     {"delta_bic", k.decided && d.decided ? json(k.delta_bic) : json()},
                     {"decided", k.decided},
                     {"rejected", k.rejected},
                     {"photos", r.photos},
                     {"porosities", r.porosities}};
  }
  s.n_dem_runs = new_runs, s.n_dem_runs_reused = reused;
  s.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!d.decided) {
    s.message = fmt::format(
        "no kind's fit reached a DEM verification, so the kind is undecided "
        "({} kept); {}",
        bs.kind, s.message);
  } else if (d.mismatch) {
    s.status = "mismatch";
    s.message = fmt::format(
        "no kind reproduces the heaps: the best, {}, fails the heap test "
        "(chi2 {:.1f} on {} dof, p = {:.2g})",
        bs.kind, bs.chi2, bs.n - bs.k, bs.p);
  } else if (!d.tied.empty()) {
    if (s.status == "converged") s.status = "ambiguous";
    s.message = fmt::format("the heaps cannot tell {} from {} (delta BIC < {:g}); {} kept: {}",
                            bs.kind, fmt::join(d.tied, ", "), kBicTie, bs.kind, s.message);
  } else {
    s.message = fmt::format("{} (BIC {:.1f}, every other kind {:g} or more above): {}", bs.kind,
                            bs.bic, kBicTie, s.message);
  }
  s.card["provenance"][fmt::format("materials.{}.shape.kind", c.material)] = {
      {"source", "fitted"},
      {"choices", c.kinds},
      {"method", "heap calibration kind by kind, the least BIC of the heap test (burdencal fit)"}};
  out.choice = {
      {"name", c.name},
      {"material", c.material},
      {"choices", c.kinds},
      {"value", bs.kind},
      {"decided", d.decided},
      {"rule", fmt::format("each kind fitted apart; the heap test's BIC = chi2 + k ln n on the "
                           "material's photos and beakers; the least wins, a kind within "
                           "delta BIC < {:g} ties with it; a kind whose test has p < {:g} is "
                           "rejected",
                           kBicTie, o.mismatch_p)},
      {"ambiguous", !d.tied.empty()},
      {"confounded_with", d.tied},
      {"kinds", kinds}};
  return out;
}

}  // namespace burdencal::calib
