// The heap-side candidates of the diagnosis: see heap_candidates.h.
#include "burdencal/calib/heap_candidates.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "burdencal/calib/design.h"
#include "burdencal/calib/diagnosis.h"
#include "burdencal/calib/run_database.h"
#include "burdencal/constants.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/card.h"

using nlohmann::json;

namespace burdencal::calib {

bool HeapCandidateOptions::IsValid(std::string* error) const {
  if (!fit.IsValid(error)) return false;
  if (!(max_bond > 0) || !std::isfinite(max_bond))
    return *error = "max_bond must be a positive number", false;
  if (!(adequacy_p > 0 && adequacy_p < 1)) return *error = "adequacy_p must be in (0, 1)", false;
  for (const auto& c : causes)
    if (c != "cohesion" && c != "shape" && c != "size_distribution" && c != "wall_friction")
      return *error = fmt::format(
                 "unknown heap candidate '{}' (cohesion, shape, size_distribution, wall_friction)",
                 c),
             false;
  for (const auto& k : shape_kinds)
    if (k != "cone" && k != "cylinder")
      return *error = fmt::format("unknown shape kind '{}' (cone, cylinder)", k), false;
  if (shape_kinds.empty() && std::find(causes.begin(), causes.end(), "shape") != causes.end())
    return *error = "the shape candidate needs at least one shape kind (cone, cylinder)", false;
  if (!(aspect_lo > 0 && aspect_lo < aspect_hi) || !std::isfinite(aspect_hi))
    return *error = "the aspect bounds must be 0 < lo < hi", false;
  if (!(wall_friction_lo >= 0 && wall_friction_lo < wall_friction_hi) ||
      !std::isfinite(wall_friction_hi))
    return *error = "the wall friction bounds must be 0 <= lo < hi", false;
  if (!(size_width_hi > 0 && size_width_hi <= 0.5))
    return *error = "the size width's upper bound must be in (0, 0.5]", false;
  return true;
}

double CohesionBondScale(const sim::Material& m, double d) {
  const double rho = m.density_kgm3, e = m.youngs_modulus_pa, nu = m.poisson_ratio;
  const double weight = rho * kStandardGravity * M_PI * d * d * d / 6;
  const double r_eff = d / 4, e_eff = e / (2 * (1 - nu * nu));
  // Hertz: F = (4/3) E* √R* δ^(3/2) (Johnson 1985, Eq. 4.22) at F = W.
  const double delta = std::pow(3 * weight / (4 * e_eff * std::sqrt(r_eff)), 2.0 / 3.0);
  return weight / (2 * M_PI * r_eff * delta);
}

namespace {

// Heaps of one size: the same count and funnel (the experiment's inputs without its id).
std::string SizeOf(const HeapExperiment& h) {
  json e = h.ExperimentJson();
  e.erase("id");
  return e.dump();
}

// The photos (`&HeapGroupCheck::photos`) or beakers (`::porosities`) of a group whose condition
// is in `only` (every one when empty).
template <typename Check>
json ChecksOf(const std::vector<HeapGroupCheck>& groups, const std::string& group,
              std::vector<Check> HeapGroupCheck::*what, const std::set<std::string>& only = {}) {
  json a = json::array();
  for (const auto& g : groups)
    if (g.group == group)
      for (const auto& c : g.*what)
        if (only.empty() || only.count(c.condition)) a.push_back(c.ToJson());
  return a;
}
json PhotosOf(const std::vector<HeapGroupCheck>& groups, const std::string& group,
              const std::set<std::string>& only = {}) {
  return ChecksOf(groups, group, &HeapGroupCheck::photos, only);
}
json PorositiesOf(const std::vector<HeapGroupCheck>& groups, const std::string& group,
                  const std::set<std::string>& only) {
  return ChecksOf(groups, group, &HeapGroupCheck::porosities, only);
}

// Whether material `m` is one of heap h's two (its particles' or its table's).
bool OfHeap(const HeapExperiment& h, const std::string& m) {
  return m == h.material || m == h.surface;
}

// Fits a candidate's variant problem `v` (its `fitted` flags set): the budget is per heap
// condition fitted, so a fit on every fold has as many per condition as those that leave one
// out; progress lines carry `label`; the DEM runs are counted into `new_runs` and `reused`.
FitSummary CalibrateVariant(const CalibrationProblem& v, RunDatabase& db, const FitOptions& fit,
                            const std::string& label, int* new_runs, int* reused) {
  int n_fitted = 0;
  for (const auto& h : v.heaps) n_fitted += h.fitted;
  FitOptions fo = fit;
  fo.budget = fit.budget * std::max(1, n_fitted);
  if (fit.progress)
    fo.progress = [&](const std::string& line) { fit.progress(label + " " + line); };
  const FitSummary s = Calibrate(v, db, fo);
  *new_runs += s.n_dem_runs, *reused += s.n_dem_runs_reused;
  return s;
}

bool Has(const std::vector<std::string>& v, const std::string& x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

// The packing candidates (heap_candidates.h): per sphere material whose failing heaps miss
// their beakers, one shape entry per clump kind and one size_distribution entry; both are
// judged against the same sphere fits, made once.
void PackingCandidates(const CalibrationProblem& p, const std::vector<HeapGroupCheck>& groups,
                       const std::string& db_prefix, const HeapCandidateOptions& o, json* out) {
  // The materials, with the worst beaker miss each (the reason names it).
  std::map<std::string, const HeapPorosityCheck*> missed;
  for (const auto& g : groups)
    for (const auto& pc : g.porosities)
      if (g.fails && std::abs(pc.z) > 3 &&
          (!missed.count(pc.material) || std::abs(pc.z) > std::abs(missed[pc.material]->z)))
        missed[pc.material] = &pc;
  for (const auto& [m, miss] : missed) {
    const std::string pair = m + "-" + m;
    const json& shape0 = p.card["materials"][m]["shape"];
    const std::string kind0 = shape0.value("kind", "sphere");
    const std::string saw = fmt::format("{}: beakers {:.4f}, DEM {:.4f} (z {:+.1f})",
                                        miss->condition, miss->value, miss->dem_mean, miss->z);
    auto skip = [&](const std::string& cause, const std::string& why) {
      out->push_back({{"name", cause},
                      {"material", m},
                      {"pair", pair},
                      {"informed", false},
                      {"reason", fmt::format("{}; {}", saw, why)}});
    };
    // Which of the two this material can be tried for.
    std::vector<std::string> causes;
    if (Has(o.causes, "shape")) {
      if (kind0 != "sphere")
        skip("shape",
             fmt::format("{} is already a {} clump (its aspect is the fit's to free)", m, kind0));
      else
        causes.push_back("shape");
    }
    if (Has(o.causes, "size_distribution")) {
      if (kind0 != "sphere")
        skip("size_distribution",
             fmt::format("{} is a {} clump (a size distribution is of spheres)", m, kind0));
      else if (shape0.contains("size_distribution"))
        skip("size_distribution", fmt::format("{} has a size distribution in the card already", m));
      else if (miss->z > 0)
        skip("size_distribution",
             "the beakers read looser than the DEM; a spread of sizes packs closer, not looser");
      else
        causes.push_back("size_distribution");
    }
    if (causes.empty()) continue;
    auto skip_all = [&](const std::string& why) {
      for (const auto& c : causes) skip(c, why);
    };
    // The base problem: this material's heaps, the free values that act on them.
    CalibrationProblem base = p;
    base.heaps.clear();
    for (const auto& h : p.heaps)
      if (h.material == m && h.measured && h.n_particles > 0) base.heaps.push_back(h);
    base.free.clear();
    for (const auto& f : p.free)
      for (const auto& h : base.heaps) {
        if (!f.OfMaterial() && f.ActsOn(h)) {
          base.free.push_back(f);
          break;
        }
      }
    // Folds: whole conditions, else the repeats of the one condition. A fold of repeats is the
    // condition without repeat k, fitted, beside repeat k, validated: one experiment, so both
    // share one run key and the held-out repeat's heaps are those of the fit's verification.
    struct Fold {
      std::string held_out;
      std::vector<HeapExperiment> heaps;
      json fitted_on = json::array();
    };
    std::vector<Fold> folds;
    std::string units;
    if (base.heaps.size() >= 2) {
      units = "conditions";
      for (const auto& h : base.heaps) {
        Fold f{h.id, base.heaps};
        for (const auto& x : base.heaps)
          if (x.id != h.id) f.fitted_on.push_back(x.id);
        folds.push_back(f);
      }
    } else if (base.heaps.size() == 1 && base.heaps[0].repeat_ids.size() >= 2) {
      units = "repeats";
      const HeapExperiment& c = base.heaps[0];
      for (size_t k = 0; k < c.repeat_ids.size(); ++k) {
        Fold f{c.repeat_ids[k], {RepeatsBut(c, k), RepeatOf(c, k)}};
        for (const auto& id : f.heaps[0].repeat_ids) f.fitted_on.push_back(id);
        folds.push_back(f);
      }
    } else {
      skip_all(
          fmt::format("needs heaps of {} at two conditions or two repeats (a fold to hold out); "
                      "the session has one photo",
                      m));
      continue;
    }
    std::vector<std::string> base_names;
    for (const auto& f : base.free) base_names.push_back(f.name);
    const std::string base_free =
        base_names.empty() ? "nothing" : fmt::format("{}", fmt::join(base_names, ", "));
    int new_runs = 0, reused = 0;
    // Fits `q` on fold `fold` (its held-out condition validated), or on every condition (null);
    // the value and u of `param` (the extension's) when it is free.
    auto fit_on = [&](const CalibrationProblem& q, RunDatabase& db, const Fold* fold,
                      const std::string& label, const std::string& param) {
      CalibrationProblem v = q;
      v.heaps = fold ? fold->heaps : base.heaps;
      const std::set<std::string> held_out =
          fold ? std::set<std::string>{fold->held_out} : std::set<std::string>{};
      for (auto& h : v.heaps) h.fitted = !v.free.empty() && !held_out.count(h.id);
      const FitSummary s = CalibrateVariant(v, db, o.fit, label, &new_runs, &reused);
      const auto checks = CheckHeaps(s.ToJson(), o.adequacy_p, "candidate fit");
      const std::string group = !v.free.empty() && held_out.empty() ? "fitted" : "validation:" + m;
      json r = {{"status", s.status},
                {"message", s.message},
                {"params", s.params},
                {"photos", PhotosOf(checks, group, held_out)},
                {"porosities", PorositiesOf(checks, group, held_out)}};
      // Nothing free: the card was validated, not fitted; whether the DEM reproduced the heaps
      // is the heap test's answer, not the fit's "converged".
      if (v.free.empty()) {
        bool fails = false;
        for (const auto& g : checks) fails |= g.group == group && g.fails;
        r["status"] = fails ? "validation_failed" : "validated";
      }
      if (s.params.contains(param)) {
        r["value"] = s.params[param]["value"];
        r["u"] = s.params[param]["u"];
        // The misfit's Δχ² = 1 interval along the parameter: a one-sided test of a bound
        // reads the side toward it.
        r["interval"] = {s.params[param]["lo"], s.params[param]["hi"]};
      }
      return r;
    };
    auto folds_of = [&](const CalibrationProblem& q, RunDatabase& db, const std::string& label,
                        const std::string& param, json* out_folds, json* all) {
      *out_folds = json::array();
      for (const auto& f : folds) {
        json r = fit_on(q, db, &f, label, param);
        r["held_out"] = {f.held_out};
        r["fitted_on"] = f.fitted_on;
        out_folds->push_back(r);
      }
      *all = fit_on(q, db, nullptr, label, param);
    };
    json base_folds, base_all;
    const std::string base_db = fmt::format("{}-shape-{}-sphere.h5", db_prefix, m);
    try {
      RunDatabase db(base_db, base.Fingerprint());
      folds_of(base, db, "packing (spheres)", "", &base_folds, &base_all);
    } catch (const InputError& x) {
      skip_all(fmt::format("the sphere fits that hold out a fold could not run: {}", x.what()));
      continue;
    }
    const double d = shape0.value("diameter_m", 0.0);
    const int base_new = new_runs, base_reused = reused;
    // One extension: `ext` (its parameter `f` last in free) fitted fold by fold into `e`.
    auto extend = [&](CalibrationProblem ext, const FreeParameter& f, json e,
                      const std::string& db_path, const std::string& label,
                      const std::string& what) {
      new_runs = base_new, reused = base_reused;  // each entry counts the spheres' and its own
      std::vector<std::string> free_names = base_names;
      free_names.push_back(f.name);
      ext.free.push_back(f);
      e.update({{"material", m},
                {"diameter_m", d},
                {"pair", pair},
                {"informed", false},
                {"param", f.name},
                {"lo", f.lo},
                {"hi", f.hi},
                {"free", free_names},
                {"units", units},
                {"base_folds", base_folds},
                {"base_all", base_all},
                {"db", db_path},
                {"base_db", base_db}});
      try {
        RunDatabase db(db_path, ext.Fingerprint());
        json ext_folds, all;
        folds_of(ext, db, label, f.name, &ext_folds, &all);
        e["folds"] = ext_folds, e["all"] = all;
      } catch (const InputError& x) {
        e["reason"] = fmt::format("{}; the {} fits could not run: {}", saw, what, x.what());
        out->push_back(e);
        return;
      }
      e["informed"] = true;
      e["n_dem_runs"] = new_runs;
      e["n_dem_runs_reused"] = reused;
      e["reason"] = fmt::format(
          "{}; spheres vs {} in [{:g}, {:g}] (free beside {}), each of {} {} "
          "held out in turn",
          saw, what, f.lo, f.hi, base_free, folds.size(), units);
      out->push_back(e);
    };
    if (Has(causes, "shape"))
      for (const auto& kind : o.shape_kinds) {
        CalibrationProblem ext = base;
        ext.card["materials"][m]["shape"] = {
            {"kind", kind}, {"diameter_m", d}, {"height_m", 0.5 * (o.aspect_lo + o.aspect_hi) * d}};
        FreeParameter f;
        f.name = m + ".shape.aspect", f.aspect = true, f.material = m;
        f.lo = o.aspect_lo, f.hi = o.aspect_hi;
        extend(ext, f, {{"name", "shape"}, {"kind", kind}},
               fmt::format("{}-shape-{}-{}.h5", db_prefix, m, kind), "shape (" + kind + ")",
               kind + " clumps of aspect");
      }
    if (Has(causes, "size_distribution")) {
      FreeParameter f;
      f.name = m + ".shape.size_width", f.size_width = true, f.material = m;
      f.lo = 0, f.hi = o.size_width_hi;
      // Another bound is another problem (its fingerprint holds the bounds): its runs go to a
      // database of their own, so the default's database is never refused.
      const std::string bound = o.size_width_hi == HeapCandidateOptions().size_width_hi
                                    ? ""
                                    : fmt::format("-w{:g}", o.size_width_hi);
      extend(base, f, {{"name", "size_distribution"}, {"off", 0.0}, {"one_sided", true}},
             fmt::format("{}-size_distribution-{}{}.h5", db_prefix, m, bound), "size distribution",
             "spheres spread in size (relative sd by mass)");
    }
  }
}

}  // namespace

namespace {

// One value of a pair of a validating material, freed and held out one heap size at a time: the
// cohesion of its self pair, or its static friction on a table surface (wall_friction).
struct SizeFoldValue {
  std::string cause, material, pair;
  FreeParameter param;
  double off = 0;          // the card's value: the base model
  bool one_sided = false;  // the off value is a bound (no cohesion)
  std::string range;       // the reason's account of the bounds
  json extra = json::object();
};

// Fits `v` on the heaps `heaps` of one validating group (the card as validated, nothing else
// free): each size held out in turn, then every size (heap_candidates.h's entry).
void SizeFoldCandidate(const CalibrationProblem& p, const std::vector<HeapGroupCheck>& groups,
                       const HeapGroupCheck& g, const std::vector<HeapExperiment>& heaps,
                       const SizeFoldValue& v, const std::string& db_prefix,
                       const HeapCandidateOptions& o, json* out) {
  json e = {{"name", v.cause},
            {"material", v.material},
            {"pair", v.pair},
            {"informed", false},
            {"base", PhotosOf(groups, g.group)}};
  CalibrationProblem q = p;
  q.heaps = heaps;
  std::map<std::string, std::vector<const HeapExperiment*>> by_size;
  for (const auto& h : q.heaps) by_size[SizeOf(h)].push_back(&h);
  if (by_size.size() < 2) {
    e["reason"] = fmt::format(
        "needs heaps of {} at two sizes (particle count or funnel){}; the session has {}",
        v.material, v.cause == "wall_friction" ? " on one table surface" : "", by_size.size());
    out->push_back(e);
    return;
  }
  q.free = {v.param};
  const FreeParameter& f = v.param;
  const std::string db_path =
      fmt::format("{}-{}-{}.h5", db_prefix, v.cause, v.cause == "cohesion" ? v.material : v.pair);
  e.update({{"param", f.name},
            {"lo", f.lo},
            {"hi", f.hi},
            {"off", v.off},
            {"one_sided", v.one_sided},
            {"db", db_path},
            {"folds", json::array()}});
  e.update(v.extra);
  RunDatabase db(db_path, q.Fingerprint());
  int new_runs = 0, reused = 0;
  auto fit_on = [&](const std::set<std::string>& held_out) {
    CalibrationProblem w = q;
    for (auto& h : w.heaps) h.fitted = !held_out.count(h.id);
    const FitSummary s = CalibrateVariant(w, db, o.fit, v.cause, &new_runs, &reused);
    json r = {{"status", s.status}, {"message", s.message}};
    if (s.params.contains(f.name)) {
      r["value"] = s.params[f.name]["value"];
      r["u"] = s.params[f.name]["u"];
    }
    const auto checks = CheckHeaps(s.ToJson(), o.adequacy_p, "candidate fit");
    r["photos"] = PhotosOf(checks, held_out.empty() ? "fitted" : "validation:" + v.material);
    return r;
  };
  try {
    for (const auto& [size, hs] : by_size) {
      std::set<std::string> held_out;
      json fitted_on = json::array(), left = json::array();
      for (const auto* h : hs) held_out.insert(h->id), left.push_back(h->id);
      for (const auto& h : q.heaps)
        if (!held_out.count(h.id)) fitted_on.push_back(h.id);
      json r = fit_on(held_out);
      r["held_out"] = left;
      r["fitted_on"] = fitted_on;
      e["folds"].push_back(r);
    }
    e["all"] = fit_on({});
  } catch (const InputError& x) {
    // A fit that cannot run (a budget below its start design, say) leaves the candidate
    // untested; the diagnosis of everything else stands.
    e["reason"] = fmt::format("the {} fits could not run: {}", v.cause, x.what());
    out->push_back(e);
    return;
  }
  e["informed"] = true;
  e["n_dem_runs"] = new_runs;
  e["n_dem_runs_reused"] = reused;
  e["reason"] = fmt::format("{} heap conditions of {} at {} sizes, each size held out in turn; {}",
                            q.heaps.size(), v.material, by_size.size(), v.range);
  out->push_back(e);
}

// The card's key of the pair of a and b ("a-b" or "b-a"), empty when it has neither.
std::string PairKey(const json& card, const std::string& a, const std::string& b) {
  if (!card.contains("pairs")) return "";
  for (const std::string& k : {a + "-" + b, b + "-" + a})
    if (card["pairs"].contains(k)) return k;
  return "";
}

}  // namespace

json FitHeapCandidates(const CalibrationProblem& p, const json& fit, const std::string& db_prefix,
                       const HeapCandidateOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("diagnose", err);
  json out = json::array();
  const std::vector<HeapGroupCheck> groups = CheckHeaps(fit, o.adequacy_p, "fit.json");
  // The card with any free values set (LoadProblem checked it is complete there).
  const json card = p.CardAt(p.Values(Eigen::VectorXd::Constant(p.free.size(), 0.5)));
  for (const auto& g : groups) {
    if (g.group.rfind("validation:", 0) != 0) continue;
    const std::string m = g.material;
    // The variant problems: the card as validated, only this material's heaps (the others do
    // not depend on it).
    std::vector<HeapExperiment> heaps;
    for (const auto& h : p.heaps)
      if (h.material == m && !h.fitted && h.measured && h.n_particles > 0) heaps.push_back(h);
    for (const std::string cause : {"cohesion", "wall_friction"}) {
      if (!Has(o.causes, cause)) continue;
      if (!g.fails) {
        out.push_back(
            {{"name", cause},
             {"material", m},
             {"pair", cause == std::string("cohesion") ? m + "-" + m : ""},
             {"informed", false},
             {"base", PhotosOf(groups, g.group)},
             {"reason", fmt::format("the heaps of {} agree with the DEM at the card (chi2 {:.1f} "
                                    "on {} dof, p {:.2g}): no extension tried",
                                    m, g.chi2, g.dof, g.p)}});
        continue;
      }
      if (cause == std::string("cohesion")) {
        SizeFoldValue v;
        v.cause = cause, v.material = m, v.pair = m + "-" + m;
        if (!card["pairs"].contains(v.pair)) {
          out.push_back({{"name", cause},
                         {"material", m},
                         {"pair", v.pair},
                         {"informed", false},
                         {"reason", fmt::format("the card has no pair {}", v.pair)}});
          continue;
        }
        FreeParameter& f = v.param;
        f.name = v.pair + ".cohesion_energy_density_jm3";
        f.card_path = fmt::format("/pairs/{}/cohesion_energy_density_jm3", v.pair);
        f.pair_a = f.pair_b = m;
        f.lo = 0;
        const sim::MaterialCard materials = sim::MaterialCard::FromJson(card, p.manifest);
        const double k_w =
            heaps.empty()
                ? 0.0
                : CohesionBondScale(materials.material(materials.MaterialIndex(m, "heap")),
                                    heaps.front().diameter_m);
        f.hi = o.max_bond * k_w;
        v.one_sided = true;
        v.extra = {{"bond_scale_jm3", k_w}};
        v.range = fmt::format("cohesion in [0, {:.3g}] J/m^3 ({:g} k_W)", f.hi, o.max_bond);
        SizeFoldCandidate(p, groups, g, heaps, v, db_prefix, o, &out);
        continue;
      }
      // wall_friction: the material's sliding friction on each table surface its heaps stand on.
      std::set<std::string> surfaces;
      for (const auto& h : heaps) surfaces.insert(h.surface);
      for (const auto& surface : surfaces) {
        SizeFoldValue v;
        v.cause = cause, v.material = m, v.pair = PairKey(card, m, surface);
        std::vector<HeapExperiment> on;
        for (const auto& h : heaps)
          if (h.surface == surface) on.push_back(h);
        if (v.pair.empty() || surface == m || !card["pairs"][v.pair].contains("static_friction")) {
          out.push_back(
              {{"name", cause},
               {"material", m},
               {"pair", v.pair},
               {"informed", false},
               {"reason", fmt::format("the card has no static friction of {} on {}", m, surface)}});
          continue;
        }
        FreeParameter& f = v.param;
        f.name = v.pair + ".static_friction";
        f.card_path = fmt::format("/pairs/{}/static_friction", v.pair);
        f.pair_a = m, f.pair_b = surface;
        f.lo = o.wall_friction_lo, f.hi = o.wall_friction_hi;
        v.off = card["pairs"][v.pair]["static_friction"];
        v.range = fmt::format(
            "the {} static friction (particle on table, apart from particle on particle: {:g}) in "
            "[{:g}, {:g}], the card's {:g}",
            v.pair, card["pairs"].value(m + "-" + m, json::object()).value("static_friction", NAN),
            f.lo, f.hi, v.off);
        SizeFoldCandidate(p, groups, g, on, v, db_prefix, o, &out);
      }
    }
  }
  if (Has(o.causes, "shape") || Has(o.causes, "size_distribution"))
    PackingCandidates(p, groups, db_prefix, o, &out);
  return out;
}

json ExtensionOnHeaps(const CalibrationProblem& p, const json& fit, const json& extended_card,
                      const std::string& cause, const std::string& db_prefix,
                      const HeapCandidateOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("heap candidates", err);
  // A heap cause was fitted and verified in DEM heaps already (its `diagnosed` values are the
  // clump's or the cohesion's fit, not an extension of the spheres' card).
  if (cause.empty() || cause == "unexplained" || IsHeapCause(cause)) return nullptr;
  // The extension's values (those the diagnosis marked `diagnosed`), applied to the problem's
  // card; the rest of the diagnosis's card is its own re-estimate of the clips, not the fit's.
  CalibrationProblem v = p;
  json changed = json::object();
  std::set<std::string> touched_materials;
  std::vector<std::pair<std::string, std::string>> touched_pairs;
  for (const auto& [key, section, name, field, prov] : DiagnosedValues(extended_card)) {
    if ((section != "pairs" && section != "materials") || field.find('.') != std::string::npos)
      continue;  // a clump's shape is a heap cause's own extension
    const json value = extended_card[section][name][field];
    changed[name + "." + field] = value;
    v.card[section][name][field] = value;
    if (section == "materials") {
      touched_materials.insert(name);
    } else {
      const auto dash = name.find('-');
      touched_pairs.emplace_back(name.substr(0, dash), name.substr(dash + 1));
    }
  }
  auto touches = [&](const HeapExperiment& h) {
    for (const auto& m : touched_materials)
      if (OfHeap(h, m)) return true;
    for (const auto& [a, b] : touched_pairs)
      if (OfHeap(h, a) && OfHeap(h, b)) return true;
    return false;
  };
  v.heaps.clear();
  for (const auto& h : p.heaps)
    if (h.measured && h.n_particles > 0 && touches(h)) v.heaps.push_back(h);
  if (v.heaps.empty()) return nullptr;
  // The free values that act on those heaps are refitted with the extension; a heap none acts
  // on validates the extended card.
  v.free.clear();
  for (const auto& f : p.free)
    for (const auto& h : v.heaps)
      if (f.ActsOn(h)) {
        v.free.push_back(f);
        break;
      }
  v.MarkFitted();
  json conditions = json::array(), free = json::array();
  for (const auto& h : v.heaps) conditions.push_back(h.id);
  for (const auto& f : v.free) free.push_back(f.name);
  const std::string db_path = db_prefix + "-extension-" + cause + ".h5";
  RunDatabase db(db_path, v.Fingerprint());
  int new_runs = 0, reused = 0;
  const FitSummary s =
      CalibrateVariant(v, db, o.fit, "extension " + cause + ":", &new_runs, &reused);
  const auto ext_checks = CheckHeaps(s.ToJson(), o.adequacy_p, "extension fit");
  const auto base_checks = CheckHeaps(fit, o.adequacy_p, "fit.json");
  // The base's checks by photo and by condition, each extended check against its own.
  std::map<std::string, const HeapPhotoCheck*> base_photo;
  std::map<std::string, const HeapPorosityCheck*> base_porosity;
  for (const auto& g : base_checks) {
    for (const auto& b : g.photos) base_photo[b.photo] = &b;
    for (const auto& b : g.porosities) base_porosity[b.condition] = &b;
  }
  json photos = json::array(), porosities = json::array();
  double chi2_base = 0, chi2_ext = 0;
  int n = 0;
  for (const auto& g : ext_checks) {
    for (const auto& e : g.photos) {
      const auto it = base_photo.find(e.photo);
      if (it == base_photo.end()) continue;
      const HeapPhotoCheck& b = *it->second;
      photos.push_back({{"photo", e.photo},
                        {"condition", e.condition},
                        {"material", e.material},
                        {"fitted", e.fitted},
                        {"angle_deg", e.angle_deg},
                        {"angle_u_deg", e.angle_u_deg},
                        {"dem_base_deg", b.dem_angle_deg},
                        {"z_base", b.z},
                        {"dem_extended_deg", e.dem_angle_deg},
                        {"dem_extended_se_deg", e.dem_se_deg},
                        {"sigma_extended_deg", e.sigma_deg},
                        {"z_extended", e.z}});
      chi2_base += b.z * b.z, chi2_ext += e.z * e.z, ++n;
    }
    for (const auto& e : g.porosities) {
      const auto it = base_porosity.find(e.condition);
      if (it == base_porosity.end()) continue;
      const HeapPorosityCheck& b = *it->second;
      porosities.push_back({{"condition", e.condition},
                            {"value", e.value},
                            {"dem_base", b.dem_mean},
                            {"z_base", b.z},
                            {"dem_extended", e.dem_mean},
                            {"z_extended", e.z}});
      chi2_base += b.z * b.z, chi2_ext += e.z * e.z, ++n;
    }
  }
  const int dof = std::max(0, n - static_cast<int>(v.free.size()));
  const double p_base = Chi2UpperTail(chi2_base, dof), p_ext = Chi2UpperTail(chi2_ext, dof);
  return {{"cause", cause},
          {"changed", changed},
          {"conditions", conditions},
          {"free", free},
          {"status", s.status},
          {"message", s.message},
          {"params", s.params},
          {"photos", photos},
          {"porosities", porosities},
          {"chi2_base", chi2_base},
          {"chi2_extended", chi2_ext},
          {"n", n},
          {"dof", dof},
          {"p_base", p_base},
          {"p_extended", p_ext},
          {"consistent", n > 0 && p_ext >= o.adequacy_p},
          {"n_dem_runs", new_runs},
          {"n_dem_runs_reused", reused},
          {"db", db_path}};
}

}  // namespace burdencal::calib
