// The heap-side candidates of the diagnosis: see heap_candidates.h.
#include "burdencal/calib/heap_candidates.h"

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <set>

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

json PhotosOf(const std::vector<HeapGroupCheck>& groups, const std::string& group) {
  json a = json::array();
  for (const auto& g : groups)
    if (g.group == group)
      for (const auto& c : g.photos) a.push_back(c.ToJson());
  return a;
}

}  // namespace

json FitHeapCandidates(const CalibrationProblem& p, const json& fit, const std::string& db_prefix,
                       const HeapCandidateOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("diagnose", err);
  json out = json::array();
  const std::vector<HeapGroupCheck> groups = CheckHeaps(fit, o.adequacy_p, "fit.json");
  for (const auto& g : groups) {
    if (g.group.rfind("validation:", 0) != 0) continue;
    const std::string m = g.material, pair = m + "-" + m;
    json e = {{"name", "cohesion"},
              {"material", m},
              {"pair", pair},
              {"informed", false},
              {"base", PhotosOf(groups, g.group)}};
    if (!g.fails) {
      e["reason"] = fmt::format(
          "the heaps of {} agree with the DEM at the card (chi2 {:.1f} on {} dof, p {:.2g}): "
          "no extension tried",
          m, g.chi2, g.dof, g.p);
      out.push_back(e);
      continue;
    }
    // The variant problems: the card as validated, the pair's cohesion free, only this
    // material's heaps (the others do not depend on it).
    CalibrationProblem q = p;
    q.heaps.clear();
    for (const auto& h : p.heaps)
      if (h.material == m && !h.fitted && h.measured && h.n_particles > 0) q.heaps.push_back(h);
    std::map<std::string, std::vector<const HeapExperiment*>> by_size;
    for (const auto& h : q.heaps) by_size[SizeOf(h)].push_back(&h);
    if (by_size.size() < 2 || !p.card["pairs"].contains(pair)) {
      e["reason"] = fmt::format(
          "needs heaps of {} at two sizes (particle count or funnel); the session has {}", m,
          by_size.size());
      out.push_back(e);
      continue;
    }
    q.free.clear();
    FreeParameter f;
    f.name = pair + ".cohesion_energy_density_jm3";
    f.card_path = fmt::format("/pairs/{}/cohesion_energy_density_jm3", pair);
    f.pair_a = f.pair_b = m;
    f.lo = 0;
    // The card with any free values set (LoadProblem checked it is complete there).
    const sim::MaterialCard materials = sim::MaterialCard::FromJson(
        p.CardAt(p.Values(Eigen::VectorXd::Constant(p.free.size(), 0.5))), p.manifest);
    const double k_w = CohesionBondScale(materials.material(materials.MaterialIndex(m, "heap")),
                                         q.heaps.front().diameter_m);
    f.hi = o.max_bond * k_w;
    q.free.push_back(f);
    const std::string db_path = fmt::format("{}-cohesion-{}.h5", db_prefix, m);
    e.update({{"param", f.name},
              {"lo", f.lo},
              {"hi", f.hi},
              {"bond_scale_jm3", k_w},
              {"db", db_path},
              {"folds", json::array()}});
    RunDatabase db(db_path, q.Fingerprint());
    int new_runs = 0, reused = 0;
    auto fit_on = [&](const std::set<std::string>& held_out) {
      CalibrationProblem v = q;
      for (auto& h : v.heaps) h.fitted = !held_out.count(h.id);
      FitOptions fo = o.fit;
      // The budget is per heap condition fitted: the fit on every size has as many per size as
      // the fits that leave one out.
      int n_fitted = 0;
      for (const auto& h : v.heaps) n_fitted += h.fitted;
      fo.budget = o.fit.budget * n_fitted;
      if (o.fit.progress)
        fo.progress = [&](const std::string& line) { o.fit.progress("cohesion " + line); };
      const FitSummary s = Calibrate(v, db, fo);
      new_runs += s.n_dem_runs, reused += s.n_dem_runs_reused;
      const json sj = s.ToJson();
      json r = {{"status", s.status}, {"message", s.message}};
      if (s.params.contains(f.name)) {
        r["value"] = s.params[f.name]["value"];
        r["u"] = s.params[f.name]["u"];
      }
      const auto checks = CheckHeaps(sj, o.adequacy_p, "candidate fit");
      r["photos"] = PhotosOf(checks, held_out.empty() ? "fitted" : "validation:" + m);
      return r;
    };
    try {
      for (const auto& [size, heaps] : by_size) {
        std::set<std::string> held_out;
        json fitted_on = json::array(), left = json::array();
        for (const auto* h : heaps) held_out.insert(h->id), left.push_back(h->id);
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
      e["reason"] = fmt::format("the cohesion fits could not run: {}", x.what());
      out.push_back(e);
      continue;
    }
    e["informed"] = true;
    e["n_dem_runs"] = new_runs;
    e["n_dem_runs_reused"] = reused;
    e["reason"] = fmt::format(
        "{} heap conditions of {} at {} sizes, each size held out in turn; cohesion in [0, {:.3g}] "
        "J/m^3 ({:g} k_W)",
        q.heaps.size(), m, by_size.size(), f.hi, o.max_bond);
    out.push_back(e);
  }
  return out;
}

}  // namespace burdencal::calib
