// Discrepancy diagnosis: see diagnosis.h.
#include "burdencal/calib/diagnosis.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <utility>

#include "burdencal/calib/problem.h"
#include "burdencal/constants.h"
#include "burdencal/imaging/drop.h"
#include "burdencal/imaging/roll.h"
#include "burdencal/imaging/session.h"
#include "burdencal/imaging/tilt.h"
#include "burdencal/imaging/tracker.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/card.h"
#include "burdencal/sim/scenarios.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::calib {

bool DiagnoseOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (threads < 1) return fail("--threads must be >= 1");
  if (!(min_gain > 0 && min_gain < 1)) return fail("min_gain must be in (0, 1)");
  if (!(min_sigma > 0)) return fail("min_sigma must be > 0");
  if (!(min_bic >= 0)) return fail("min_bic must be >= 0");
  if (!(adequacy_p > 0 && adequacy_p < 0.5)) return fail("adequacy_p must be in (0, 0.5)");
  if (!(explains_p >= adequacy_p && explains_p < 0.5))
    return fail("explains_p must be in [adequacy_p, 0.5)");
  return true;
}

namespace {

constexpr const char* kCor = "restitution";         // y = log e, x = log(v_in / 1 m/s)
constexpr const char* kDrag = "drag_per_m";         // the drop fit's k (1/m)
constexpr const char* kDecel = "decel_rate_per_s";  // a roll's λ = −s⃛ / s̈
constexpr const char* kMuR = "rolling_friction";  // a roll's μr, x = (1 + I/mr²) v̄ / (g cos θ)
constexpr const char* kDmu = "slide_onset_dmu";   // a tilt's a₀ / (g cos θ₀) = μs − μk
constexpr const char* kMuS = "static_friction";   // a tilt's μs

// The operators' systematic floor per observable: what a clip of the base physics reads beyond
// its fit's u, from the virtual lab's control sessions (rendered with motion blur, shot noise and
// codec; the controls of the test "diagnose: each hidden effect named" keep every residual
// inside them). A lab's repeat scatter, when larger, takes over.
double OperatorFloor(const std::string& q) {
  if (q == kCor) return 1e-3;    // log e (0.1 % of e)
  if (q == kDrag) return 5e-3;   // 1/m (short drops read up to +0.007)
  if (q == kDecel) return 0.05;  // 1/s (a textured ball on a 15° slope reads up to −0.06)
  if (q == kMuR) return 2e-3;
  if (q == kDmu) return 5e-3;
  if (q == kMuS) return 3e-3;
  return 0;
}

// What each cause needs and the experiment that would tell it from its neighbours.
struct CauseInfo {
  const char* name;
  const char* needs;
  const char* separating;
};
const std::vector<CauseInfo>& Causes() {
  static const std::vector<CauseInfo> c = {
      {"velocity_dependent_restitution",
       "drops of one pair from >= 2 heights (or repeats of one height with >= 2 bounces in view)",
       "drops from a third height (impact speeds outside the fitted range)"},
      {"air_drag", "drops of one pair from >= 2 heights or 2 repeats of one",
       "a drop from a greater height, or of a lighter particle of the same size"},
      {"kinetic_friction", ">= 2 tilts of one pair (with mm_per_px)",
       "a tilt filmed for longer after the onset (the slide's acceleration)"},
      {"rolling_damping", "rolls of one pair on >= 2 slopes",
       "rolls on a third slope, or from a higher start speed"},
      {"cohesion", "heaps of two sizes",
       "heaps of another size (a third when two were photographed), or more repeats of each"},
      {"shape", "heaps with porosity boxes", "the heap's porosity boxes (Fig. 30)"},
      {"size_distribution", "heaps with porosity boxes", "a sieve analysis of the sample"},
      {"wall_friction", "heaps of two sizes on one table surface",
       "a heap on a second table surface, or the table's friction measured by a tilt of the "
       "particle on it"}};
  return c;
}
const CauseInfo& Cause(const std::string& name) {
  for (const auto& c : Causes())
    if (name == c.name) return c;
  throw std::logic_error("unknown cause " + name);
}

}  // namespace

const std::vector<std::string>& HeapCauses() {
  static const std::vector<std::string> c = {"cohesion", "shape", "size_distribution",
                                             "wall_friction"};
  return c;
}
bool IsHeapCause(const std::string& name) {
  return std::find(HeapCauses().begin(), HeapCauses().end(), name) != HeapCauses().end();
}

namespace {
// What would inform the heap-side causes, for a heap the base model cannot reproduce.
std::string HeapCausesNeed() {
  std::vector<std::string> v;
  for (const auto& c : HeapCauses()) v.push_back(fmt::format("{} ({})", Cause(c).separating, c));
  return fmt::format("{}", fmt::join(v, "; "));
}

// The held-out judgement of a candidate from each datum's held-out χ² term under the base
// model and under the extension; `c`'s criterion and excludes_off must be set. A relative gain
// on data the base already fits within their noise means nothing: the base's held-out χ² must
// exceed its expectation n by min_sigma of its spread √(2n). `n_terms`, when given, is the
// number of χ² terms when each entry sums a fold's (a held-out heap's angle and beakers).
//
// `distance_var`, when given (heap candidates), switches gain_sigma to the terms' square roots:
// each datum's reduction is the fall of its held-out distance √χ²_b − √χ²_x, in noise units.
// The χ² reduction χ²_b − χ²_x has a noise sd of about 2|z_b|, so it grows with the misfit: on
// six photos at z_b 2–9 the few farthest photos set the spread, and a discrepancy read as
// insignificant because it is large (cohesion, seeds 9, 10 and 12 of the heap benchmark:
// 2.1–2.7 σ, with the photos 1.6–9.2 σ off at the card and 0.1–2.1 σ under the extension). The
// square root is the χ²'s variance-stabilising transform: |z| has a noise sd of about 1 whatever
// the misfit. The reductions are averaged with weights 1/distance_var (DistanceReductionVariance,
// the noise model's variance of each), and gain_sigma is that weighted mean over its standard error
// Σ w (d − d̄)² / ((n − 1) Σ w) (the scale of the spread still from the data). `gain` stays the
// relative fall of the summed χ².
void JudgeHeldOut(const std::vector<double>& base, const std::vector<double>& ext,
                  const DiagnoseOptions& opt, Candidate* c, int n_terms = 0,
                  const std::vector<double>* distance_var = nullptr) {
  const double n = static_cast<double>(base.size());
  const double terms = n_terms > 0 ? n_terms : n;
  std::vector<double> w(base.size(), 1.0), d(base.size());
  for (size_t i = 0; i < w.size(); ++i) {
    if (distance_var) {
      w[i] = 1 / std::max((*distance_var)[i], 1e-12);
      d[i] = std::sqrt(std::max(0.0, base[i])) - std::sqrt(std::max(0.0, ext[i]));
    } else {
      d[i] = base[i] - ext[i];
    }
  }
  double sb = 0, sc = 0, sw = 0, mean = 0, var = 0;
  for (size_t i = 0; i < base.size(); ++i)
    sb += base[i], sc += ext[i], sw += w[i], mean += w[i] * d[i];
  mean /= sw;
  for (size_t i = 0; i < base.size(); ++i) var += w[i] * std::pow(d[i] - mean, 2);
  c->base_heldout_error = sb;
  c->heldout_error = sc;
  c->base_heldout_terms = base;
  c->heldout_terms = ext;
  c->gain = sb > 0 ? (sb - sc) / sb : 0;
  const double se = std::sqrt(var / (std::max(1.0, n - 1) * sw));
  c->gain_sigma = se > 0 ? mean / se : (mean > 0 ? 1e9 : 0);
  c->base_fails = sb > terms + opt.min_sigma * std::sqrt(2 * terms);
  // A candidate whose caller set explains_data (the heap candidates, SetExplainsData) must also
  // explain what it is tried on; the clip candidates have no such test.
  const bool explains = c->explains_data.value_or(true);
  c->significant = c->base_fails && explains && c->gain >= opt.min_gain &&
                   c->gain_sigma >= opt.min_sigma && -c->criterion >= opt.min_bic &&
                   c->excludes_off;
  c->suggestive = !c->significant && c->base_fails && explains && c->gain >= opt.min_gain &&
                  c->gain_sigma >= 0.5 * opt.min_sigma;
}

// One held-out datum of the base model and the extension (a photo's angle or a beaker's
// porosity): z = (y − DEM) / σ, with σ² = the datum's own noise v ⊕ the DEM mean's se²
// (HeapPhotoCheck, HeapPorosityCheck).
struct HeldOutPair {
  double zb, sb, eb, zx, sx, ex;
};

HeldOutPair PairOf(const json& b, const json& x) {
  const bool photo = b.contains("sigma_deg");
  const char* sk = photo ? "sigma_deg" : "sigma";
  const char* ek = photo ? "dem_se_deg" : "dem_se";
  return {b.at("z"), std::max(1e-12, b.at(sk).get<double>()), b.at(ek),
          x.at("z"), std::max(1e-12, x.at(sk).get<double>()), x.at(ek)};
}

// The variance, under the noise model, of a fold's distance reduction √S_b − √S_x, S = Σ z²
// over its data (one photo: |z_b| − |z_x|). To first order in each y and in the DEM means,
// ∂√S/∂y = z / (σ √S), so var = Σ (z_b/(σ_b√S_b) − z_x/(σ_x√S_x))² v + (z_b e_b/(σ_b√S_b))² +
// (z_x e_x/(σ_x√S_x))², with v the larger of the two models' own noise σ² − e²: the datum is
// taken as noisy as the noisier model says. A distance of 0 has no slope; it is floored at 1e-9.
double DistanceReductionVariance(const std::vector<HeldOutPair>& fold) {
  double s_b = 0, s_x = 0;
  for (const auto& p : fold) s_b += p.zb * p.zb, s_x += p.zx * p.zx;
  const double rb = std::max(1e-9, std::sqrt(s_b)), rx = std::max(1e-9, std::sqrt(s_x));
  double var = 0;
  for (const auto& p : fold) {
    const double v = std::max(p.sb * p.sb - p.eb * p.eb, p.sx * p.sx - p.ex * p.ex);
    const double gb = p.zb / (p.sb * rb), gx = p.zx / (p.sx * rx);
    var += std::pow(gb - gx, 2) * v + std::pow(gb * p.eb, 2) + std::pow(gx * p.ex, 2);
  }
  return var;
}

// A fold's data matched to the same datum of the other model's fold (its photos by id, its
// beakers by condition and box); false when one has no match.
bool MatchFold(const json& base_fold, const json& fold, std::vector<HeldOutPair>* pairs) {
  for (const char* k : {"photos", "porosities"}) {
    auto key = [&](const json& t) {
      return std::string(k) == "photos" ? t.value("photo", "")
                                        : t.value("condition", "") + "/" + t.value("box", "");
    };
    std::map<std::string, json> x;
    for (const auto& t : fold.value(k, json::array())) x[key(t)] = t;
    for (const auto& t : base_fold.value(k, json::array())) {
      if (!x.count(key(t))) return false;
      pairs->push_back(PairOf(t, x[key(t)]));
    }
  }
  return true;
}

// A heap-side candidate from its DEM fits (FitHeapCandidates' entry): the base's held-out error
// is each photo's χ² against the DEM at the card (nothing was fitted to it), the extension's
// each photo's χ² against the DEM at the value fitted on the other sizes.
// The packing candidates (FitHeapCandidates' `shape` and `size_distribution` entries): per
// fold, the held-out heap's χ² (its photos' angles and its beakers) under the spheres fitted
// without it and under the extension (a clump, spread sizes) fitted without it; BIC from the
// fits on every fold (one parameter more). A shape's off value is the sphere, which is no point
// of the aspect's range, so "the interval excludes the off value" reads: fitted on every fold,
// the real DEM verified the clump at its optimum (status converged or ambiguous) and did not
// verify the spheres at theirs. A size width's is its bound 0 (below, one-sided).
double Chi2Of(const json& fold, int* terms) {
  double x = 0;
  for (const char* k : {"photos", "porosities"})
    for (const auto& t : fold.value(k, json::array()))
      x += std::pow(t.at("z").get<double>(), 2), ++*terms;
  return x;
}

// Whether the DEM at the extension fitted on every fold passes the heap test that made the heaps
// a discrepancy (χ² of the photos and beakers), at p ≥ explains_p (by default that test's own
// threshold). Else a candidate that only narrows the misfit would be named: on the heap
// benchmark's seed 47, a hidden cohesion, wall friction gains 43 % at 8.6 σ while the DEM at the
// μs fitted on both sizes leaves the heaps at p 2e-8 (docs/cli.md). The held-out folds are not
// the test here: each predicts from a value fitted on one size, whose own uncertainty their σ
// leaves out, so a right extension can miss them by 2–3 σ (a wall friction: held-out χ² 45.9
// on 6, while the DEM at the μs fitted on both sizes reads 3.7).
void SetExplainsData(double chi2, int n, const DiagnoseOptions& opt, Candidate* c) {
  c->explains_chi2 = chi2, c->explains_dof = n;
  c->explains_p = n > 0 ? Chi2UpperTail(chi2, n) : 0.0;
  c->explains_data = n > 0 && c->explains_p >= opt.explains_p;
}

Candidate PackingCandidateOf(const json& e, const DiagnoseOptions& opt) {
  Candidate c;
  c.name = e.value("name", "shape");
  c.quantities = {"heap_angle", "heap_porosity"};
  c.reason = e.value("reason", "");
  if (!e.value("informed", false)) return c;
  const json &bf = e.at("base_folds"), &xf = e.at("folds");
  std::vector<double> base, held, var;
  int n_terms = 0;
  for (size_t i = 0; i < bf.size() && i < xf.size(); ++i) {
    int nb = 0, nx = 0;
    const double sb = Chi2Of(bf[i], &nb), sx = Chi2Of(xf[i], &nx);
    std::vector<HeldOutPair> pairs;
    const bool matched = MatchFold(bf[i], xf[i], &pairs);
    if (nb == 0 || nb != nx || !matched) {
      c.reason += fmt::format(
          "; fold {} has no held-out DEM heaps of both models (fewer than 2 "
          "seeds finished)",
          bf[i].value("held_out", json::array()).dump());
      return c;
    }
    base.push_back(sb), held.push_back(sx), n_terms += nb;
    var.push_back(DistanceReductionVariance(pairs));
  }
  const json &all = e.at("all"), &base_all = e.at("base_all");
  const bool size = c.name == "size_distribution";
  if (base.empty() || !all.contains("value") || !all["u"].is_number()) {
    c.reason += size ? "; the fit on every fold gave no size width"
                     : "; the clump fit on every fold gave no aspect";
    return c;
  }
  c.informed = true;
  c.n_data = n_terms;
  int n_all = 0, n_base_all = 0;
  const double chi2_all = Chi2Of(all, &n_all), chi2_base_all = Chi2Of(base_all, &n_base_all);
  c.criterion = chi2_all + std::log(std::max(1, n_all)) - chi2_base_all;
  const double value = all["value"], u = all["u"];
  auto verified = [](const json& fit) {
    const std::string s = fit.value("status", "");
    return s == "converged" || s == "ambiguous" || s == "validated";
  };
  SetExplainsData(chi2_all, n_all, opt, &c);
  c.params = {{"status", all.value("status", "")},
              {"base_status", base_all.value("status", "")},
              {"diameter_m", e.value("diameter_m", 0.0)},
              {"material", e.at("material")},
              {"pair", e.at("pair")},
              {"fitted", all.value("params", json::object())}};
  if (size) {
    // One size is the bound w = 0 of the width: the test is one-sided, on the side toward it.
    // That side's σ is the distance to the lower end of the misfit's Δχ² = 1 interval (the
    // profile's 1σ; u, when the fit gave no interval), not u: u is the larger of the local
    // curvature's and half the interval, and a misfit flat up to the upper bound (spread sizes
    // beyond the truth pack little closer) made it 0.43 where the lower side reads 0.08 and
    // the spheres lie 3.9σ off on the beakers. The DEM must have verified the spread sizes.
    const bool has_interval = all.contains("interval") && all["interval"].is_array() &&
                              all["interval"].size() == 2 && all["interval"][0].is_number();
    const double lower = has_interval ? value - all["interval"][0].get<double>() : u;
    c.excludes_off = verified(all) && value > 1.645 * lower;
    c.params["size_width"] = {{"value", value}, {"u", u}, {"off", 0.0}};
    if (has_interval) c.params["size_width"]["interval"] = all["interval"];
  } else {
    c.excludes_off = verified(all) && !verified(base_all);
    c.params["aspect"] = {{"value", value}, {"u", u}, {"off", "sphere"}};
    c.params["kind"] = e.at("kind");
  }
  JudgeHeldOut(base, held, opt, &c, n_terms, &var);
  return c;
}

Candidate HeapCandidateOf(const json& e, const DiagnoseOptions& opt) {
  if (e.contains("base_folds") || e.value("name", "") == "shape" ||
      e.value("name", "") == "size_distribution")
    return PackingCandidateOf(e, opt);
  Candidate c;
  c.name = e.at("name");
  c.quantities = {"heap_angle"};
  c.reason = e.value("reason", "");
  if (!e.value("informed", false)) return c;
  std::map<std::string, json> at_card, held_out;
  for (const auto& ph : e.at("base")) at_card[ph.at("photo")] = ph;
  for (const auto& f : e.at("folds"))
    for (const auto& ph : f.at("photos")) held_out[ph.at("photo")] = ph;
  std::vector<double> base, held, var;
  for (const auto& [photo, b] : at_card) {
    if (!held_out.count(photo)) {
      c.reason +=
          fmt::format("; photo {} has no held-out DEM heaps (fewer than 2 seeds finished)", photo);
      return c;
    }
    const json& x = held_out[photo];
    base.push_back(std::pow(b.at("z").get<double>(), 2));
    held.push_back(std::pow(x.at("z").get<double>(), 2));
    var.push_back(DistanceReductionVariance({PairOf(b, x)}));
  }
  const json& all = e.at("all");
  if (base.empty() || !all.contains("value") || !all["u"].is_number()) {
    c.reason += "; the fit on every size gave no value";
    return c;
  }
  c.informed = true;
  const double n = static_cast<double>(base.size());
  c.n_data = static_cast<int>(base.size());
  double chi2_base = 0, chi2_all = 0;
  for (double x : base) chi2_base += x;
  for (const auto& ph : all.at("photos")) chi2_all += std::pow(ph.at("z").get<double>(), 2);
  c.criterion = (chi2_all + std::log(n)) - chi2_base;  // one parameter more than the card's none
  SetExplainsData(chi2_all, static_cast<int>(all.at("photos").size()), opt, &c);
  const double value = all["value"], u = all["u"];
  // The off value is the card's (no cohesion: 0; a table friction: the card's). Where it is a
  // bound the test is one-sided, as the value cannot pass it.
  const double off = e.value("off", 0.0);
  c.excludes_off =
      e.value("one_sided", true) ? value - off > 1.645 * u : std::abs(value - off) > 1.96 * u;
  const std::string param = e.at("param").get<std::string>();
  const std::string field = param.substr(param.find('.') + 1);
  c.params = {{field, {{"value", value}, {"u", u}, {"off", off}}}, {"pair", e.at("pair")}};
  JudgeHeldOut(base, held, opt, &c, 0, &var);
  return c;
}

// One linear model: a column per parameter, a feature per observation (0 when the column does
// not touch it); an observation no column touches is predicted 0.
struct LinearModel {
  std::vector<std::string> params;
  std::vector<std::function<double(const Observation&)>> columns;
};

auto Is(const char* q) {
  return [q](const Observation& o) { return o.quantity == q ? 1.0 : 0.0; };
}

// The base model's columns for a set of quantities.
LinearModel BaseModel(const std::set<std::string>& quantities) {
  LinearModel m;
  if (quantities.count(kCor)) m.params.push_back("log_restitution"), m.columns.push_back(Is(kCor));
  if (quantities.count(kMuR)) m.params.push_back("rolling_friction"), m.columns.push_back(Is(kMuR));
  if (quantities.count(kMuS)) m.params.push_back("static_friction"), m.columns.push_back(Is(kMuS));
  return m;
}

struct FitResult {
  Eigen::VectorXd theta;
  Eigen::MatrixXd cov;
  bool ok = false;
};

FitResult FitWls(const LinearModel& m, const std::vector<const Observation*>& obs) {
  FitResult f;
  const int p = static_cast<int>(m.columns.size());
  f.theta = Eigen::VectorXd::Zero(p);
  f.cov = Eigen::MatrixXd::Zero(p, p);
  if (p == 0) {
    f.ok = true;
    return f;
  }
  Eigen::MatrixXd A(obs.size(), p);
  Eigen::VectorXd b(obs.size());
  for (size_t i = 0; i < obs.size(); ++i) {
    for (int k = 0; k < p; ++k) A(i, k) = m.columns[k](*obs[i]) / obs[i]->sigma;
    b(i) = obs[i]->y / obs[i]->sigma;
  }
  const Eigen::MatrixXd AtA = A.transpose() * A;
  Eigen::FullPivLU<Eigen::MatrixXd> lu(AtA);
  if (lu.rank() < p) return f;  // a parameter the training data do not determine
  f.theta = lu.solve(A.transpose() * b);
  f.cov = lu.inverse();
  f.ok = true;
  return f;
}

double Predict(const LinearModel& m, const Eigen::VectorXd& theta, const Observation& o) {
  double y = 0;
  for (size_t k = 0; k < m.columns.size(); ++k) y += theta[k] * m.columns[k](o);
  return y;
}

std::string FoldOf(const Observation& o) { return o.fold; }

// Held-out squared residuals per observation (folds = conditions); false when some fold
// cannot be predicted from the others.
bool HeldOut(const LinearModel& m, const std::vector<const Observation*>& obs,
             std::vector<double>* r2) {
  std::set<std::string> folds;
  for (const auto* o : obs) folds.insert(FoldOf(*o));
  r2->assign(obs.size(), 0.0);
  for (const auto& f : folds) {
    std::vector<const Observation*> train;
    for (const auto* o : obs)
      if (FoldOf(*o) != f) train.push_back(o);
    const FitResult fit = FitWls(m, train);
    if (!fit.ok) return false;
    for (size_t i = 0; i < obs.size(); ++i)
      if (FoldOf(*obs[i]) == f) {
        const double r = (obs[i]->y - Predict(m, fit.theta, *obs[i])) / obs[i]->sigma;
        (*r2)[i] = r * r;
      }
  }
  return true;
}

double Chi2(const LinearModel& m, const FitResult& fit,
            const std::vector<const Observation*>& obs) {
  double c = 0;
  for (const auto* o : obs) {
    const double r = (o->y - Predict(m, fit.theta, *o)) / o->sigma;
    c += r * r;
  }
  return c;
}

struct Clip {
  json entry;
  std::string id, type, media, pair, condition, error;
  std::vector<Observation> obs;
  json summary;
};

// Checks an entry's fields (so a bad manifest fails before any clip is measured).
void CheckEntry(Clip& c, const std::string& dir, const std::string& mf) {
  const json& e = c.entry;
  c.id = e.value("id", "");
  if (c.id.empty()) throw InputError(mf, "an experiment lacks its 'id'");
  c.type = e.value("type", "");
  if (!e.contains("media") || !e["media"].is_string())
    throw InputError(mf, fmt::format("experiment '{}': field 'media' missing", c.id));
  c.media = (fs::path(dir) / e["media"].get<std::string>()).string();
  c.pair = e.value("pair", e.value("material", std::string("unknown")));
  if (c.type == "drop") {
    imaging::ManifestNumber(e, "fps", mf, c.id), imaging::ManifestNumber(e, "mm_per_px", mf, c.id);
    c.condition =
        fmt::format("{} drop h={:g} m", c.pair, imaging::ManifestNumber(e, "height_m", mf, c.id));
  } else if (c.type == "roll") {
    imaging::ManifestNumber(e, "fps", mf, c.id), imaging::ManifestNumber(e, "mm_per_px", mf, c.id);
    imaging::ManifestNumber(e, "diameter_mm", mf, c.id);
    const double slope =
        e.contains("slope_deg") ? imaging::ManifestNumber(e, "slope_deg", mf, c.id) : 0.0;
    c.condition = fmt::format("{} roll slope={:g} deg", c.pair, slope);
  } else if (c.type == "tilt") {
    imaging::ManifestNumber(e, "fps", mf, c.id);
    if (e.contains("mm_per_px")) imaging::ManifestNumber(e, "mm_per_px", mf, c.id);
    c.condition = fmt::format("{} tilt", c.pair);
  } else if (c.type != "heap") {
    throw InputError(mf, fmt::format("experiment '{}': unknown type '{}' (drop, roll, tilt, heap)",
                                     c.id, c.type));
  }
}

// The drop operator as the diagnosis reads every drop, clip or DEM rerun: the drag term fitted
// and allowed below zero (noise about no drag), the release height from the manifest.
imaging::DropOptions DiagnosisDropOptions(const json& entry, double mm_per_px) {
  imaging::DropOptions o;
  o.mm_per_px = mm_per_px;
  o.fit_drag = true;
  o.drag_may_be_negative = true;
  o.drop_height_m = entry["height_m"].get<double>();
  return o;
}

void MeasureClip(Clip& c) {
  const json& e = c.entry;
  auto add = [&](const char* q, double y, double u, double x = 0, int slot = 0) {
    Observation o;
    o.experiment = c.id, o.condition = c.condition, o.quantity = q, o.pair = c.pair;
    o.family = c.type;
    o.y = y, o.u = u, o.x = x, o.slot = slot;
    c.obs.push_back(o);
  };
  if (c.type == "drop") {
    const imaging::Track t = imaging::TrackParticle(c.media, e["fps"].get<double>());
    const imaging::DropOptions o = DiagnosisDropOptions(e, e["mm_per_px"].get<double>());
    const imaging::DropSummary s = imaging::MeasureDrop(t, o, c.media);
    json imps = json::array();
    for (size_t j = 0; j < s.impacts.size(); ++j) {
      const auto& im = s.impacts[j];
      add(kCor, std::log(im.cor), im.cor_u / im.cor, std::log(im.v_in_mps), static_cast<int>(j));
      imps.push_back({{"v_in_mps", im.v_in_mps}, {"cor", im.cor}, {"cor_u", im.cor_u}});
    }
    add(kDrag, s.drag_per_m, s.drag_u_per_m);
    c.summary = {{"impacts", imps},
                 {"drag_per_m", s.drag_per_m},
                 {"drag_u_per_m", s.drag_u_per_m},
                 {"noise_px", s.residual_rms_px}};
  } else if (c.type == "roll") {
    const imaging::Track t = imaging::TrackParticle(c.media, e["fps"].get<double>());
    imaging::RollOptions o;
    o.mm_per_px = e["mm_per_px"].get<double>();
    o.diameter_mm = e["diameter_mm"].get<double>();
    o.slope_deg = e.value("slope_deg", 0.0);
    o.inertia_factor = e.value("inertia_factor", 0.4);
    const imaging::RollSummary s = imaging::MeasureRoll(t, o, c.media);
    // A viscous torque lowers the clip's mean acceleration by λ v̄, which the constant-μr
    // balance reads as μr + (1 + I/mr²) λ v̄ / (g cos θ).
    const double vbar = 0.5 * (s.v1_mps + s.v2_mps);
    const double factor =
        (1 + o.inertia_factor) * vbar / (kStandardGravity * std::cos(s.slope_deg / kDegPerRad));
    add(kDecel, s.decel_rate_per_s, s.decel_rate_u_per_s);
    add(kMuR, s.mu_r, s.mu_r_u, factor);
    c.summary = {{"mu_r", s.mu_r},
                 {"mu_r_u", s.mu_r_u},
                 {"slope_deg", s.slope_deg},
                 {"decel_rate_per_s", s.decel_rate_per_s},
                 {"decel_rate_u_per_s", s.decel_rate_u_per_s},
                 {"noise_px", s.residual_rms_px}};
  } else if (c.type == "tilt") {
    const imaging::TiltSummary s = imaging::MeasureTilt(c.media, e["fps"].get<double>(), {});
    add(kMuS, s.mu_s, s.mu_s_u);
    // The slide's scatter before the onset: the DEM rerun's series gets as much (see TrackOf).
    c.summary = {{"mu_s", s.mu_s},
                 {"mu_s_u", s.mu_s_u},
                 {"tilt_rate_deg_s", s.tilt_rate_deg_s},
                 {"start_deg", s.onset_angle_deg - std::abs(s.tilt_rate_deg_s) * s.onset_t_s},
                 {"noise_px", s.slide_noise_px}};
    if (e.contains("mm_per_px")) {
      // The slide runs down the plane (negative along it): a₀ = g (μs − μk) cos θ₀.
      const double scale = e["mm_per_px"].get<double>() / 1000.0 /
                           (kStandardGravity * std::cos(s.onset_angle_deg / kDegPerRad));
      add(kDmu, -s.onset_accel_px_s2 * scale, s.onset_accel_u_px_s2 * scale);
      c.summary["static_minus_kinetic"] = -s.onset_accel_px_s2 * scale;
      c.summary["static_minus_kinetic_u"] = s.onset_accel_u_px_s2 * scale;
    }
  }
}

// The scatter between repeats of one condition beyond the fits' own u, per quantity of a pair:
// pooled over groups (condition, bounce) of >= 2 repeats, σ² = Σ[Σ(y − ȳ)² − (n − 1) ū²] / Σ(n −
// 1), floored at 0. Returns -1 when no quantity of that kind has repeats.
std::map<std::string, double> RepeatScatter(const std::vector<Observation>& obs, json* evidence) {
  std::map<std::string, std::map<std::string, std::vector<const Observation*>>> groups;
  for (const auto& o : obs)
    groups[o.pair + "|" + o.quantity][fmt::format("{}|{}", o.condition, o.slot)].push_back(&o);
  std::map<std::string, double> out;
  for (const auto& [key, g] : groups) {
    double num = 0, dof = 0;
    for (const auto& [k, v] : g) {
      if (v.size() < 2) continue;
      double mean = 0, u2 = 0;
      for (const auto* o : v) mean += o->y, u2 += o->u * o->u;
      mean /= v.size(), u2 /= v.size();
      double ss = 0;
      for (const auto* o : v) ss += (o->y - mean) * (o->y - mean);
      num += ss - (v.size() - 1) * u2;
      dof += v.size() - 1;
    }
    out[key] = dof > 0 ? std::sqrt(std::max(0.0, num / dof)) : -1;
    (*evidence)[key] = {{"repeat_scatter", dof > 0 ? json(out[key]) : json(nullptr)},
                        {"repeat_dof", dof},
                        {"operator_floor", OperatorFloor(key.substr(key.find('|') + 1))}};
  }
  return out;
}

// The DEM card of one pair for the verification runs: the manifest's materials when it has
// them, else a sphere of the clip's diameter with the thesis's pellet density and the heap
// calibration's reduced stiffness (a single-particle clip is insensitive to the stiffness:
// it sets only the contact's duration); the pair's values from the base card.
json VerificationCard(const json& manifest, const std::string& pair, double diameter_m,
                      const json& pair_values) {
  const std::string a = pair.substr(0, pair.find('-')), b = pair.substr(pair.find('-') + 1);
  json card = {{"format", "burdencal.card/1"}, {"materials", json::object()}};
  for (const std::string& name : {a, b}) {
    json m = {{"density_kgm3", 3990}, {"youngs_modulus_pa", 5e7}, {"poisson_ratio", 0.25}};
    if (manifest.contains("materials") && manifest["materials"].contains(name))
      for (const char* k : {"density_kgm3", "youngs_modulus_pa", "poisson_ratio"})
        if (manifest["materials"][name].contains(k)) m[k] = manifest["materials"][name][k];
    m["shape"] = {{"kind", "sphere"}, {"diameter_m", diameter_m}};
    card["materials"][name] = m;
  }
  json p = {{"restitution", pair_values.value(kCor, 0.5)},
            {"static_friction", pair_values.value(kMuS, 0.5)},
            {"rolling_friction", pair_values.value(kMuR, 0.0)}};
  card["pairs"][pair] = p;
  return card;
}

// A DEM trajectory as the camera's track: centres in pixels (y down) at the clip's scale, with
// the clip's own residual scatter added (seeded): the operators' robust fits trim by the noise
// they see, and a noise-free track would be read through a narrower window than the clip.
imaging::Track TrackOf(const std::vector<sim::Sample>& samples, double mm_per_px, double x0_px,
                       double y0_px, double noise_px) {
  imaging::Track t;
  const double px_per_m = 1000.0 / mm_per_px;
  std::mt19937_64 rng(20261216);
  std::normal_distribution<double> jitter(0.0, std::max(noise_px, 1e-6));
  for (size_t k = 0; k < samples.size(); ++k) {
    imaging::TrackPoint p;
    p.frame = static_cast<int>(k);
    p.t_s = samples[k].t_s;
    p.found = true;
    p.x_px = x0_px + samples[k].x.x() * px_per_m + jitter(rng);
    p.y_px = y0_px - samples[k].x.z() * px_per_m + jitter(rng);
    t.points.push_back(p);
  }
  t.segmentation = "dem";
  return t;
}
}  // namespace

json HeapPhotoCheck::ToJson() const {
  return {{"photo", photo},
          {"condition", condition},
          {"material", material},
          {"fitted", fitted},
          {"angle_deg", angle_deg},
          {"angle_u_deg", angle_u_deg},
          {"dem_angle_deg", dem_angle_deg},
          {"dem_se_deg", dem_se_deg},
          {"dem_seeds", dem_seeds},
          {"view_sd_deg", view_sd_deg},
          {"view_u_deg", view_u_deg},
          {"photos_sd_deg", photos_sd_deg},
          {"heap_sd_deg", heap_sd_deg},
          {"sigma_deg", sigma_deg},
          {"z", z}};
}

json HeapPorosityCheck::ToJson() const {
  return {{"condition", condition}, {"material", material},
          {"fitted", fitted},       {"box", box},
          {"porosity", value},      {"porosity_u", u},
          {"n_heaps", n_heaps},     {"dem_porosity", dem_mean},
          {"dem_sd", dem_sd},       {"dem_se", dem_se},
          {"dem_seeds", dem_seeds}, {"filling_sd", filling_sd},
          {"sigma", sigma},         {"z", z}};
}

namespace {
// `other` explains the held-out data about as well as `chosen`: their held-out errors differ by
// less than min_sigma of the spread of their difference (√max(1, χ²) of the chosen's).
bool ExplainsAsWell(const Candidate& other, const Candidate& chosen, const DiagnoseOptions& opt) {
  return std::abs(other.heldout_error - chosen.heldout_error) <
         opt.min_sigma * std::sqrt(std::max(1.0, chosen.heldout_error));
}
}  // namespace

void CompareShapeKinds(const std::vector<Candidate>& tried, const DiagnoseOptions& opt,
                       Candidate* chosen) {
  Candidate& c = *chosen;
  if (!c.informed || c.name != "shape" || !c.params.contains("kind")) return;
  json kinds = json::array(), confounded = json::array();
  for (const auto& h : tried) {
    if (!h.informed || h.name != "shape" ||
        h.params.value("material", "") != c.params.value("material", "") ||
        h.params["kind"] == c.params["kind"])
      continue;
    kinds.push_back({{"kind", h.params["kind"]},
                     {"heldout_error", h.heldout_error},
                     {"gain", h.gain},
                     {"gain_sigma", h.gain_sigma},
                     {"significant", h.significant},
                     {"aspect", h.params["aspect"]}});
    if (c.significant && h.significant && ExplainsAsWell(h, c, opt))
      confounded.push_back(h.params["kind"]);
  }
  c.params["other_kinds"] = kinds;
  c.params["kind_confounded_with"] = confounded;
}

Candidate JudgeHeapCandidate(const json& entry, const DiagnoseOptions& options) {
  return HeapCandidateOf(entry, options);
}

std::vector<HeapGroupCheck> CheckHeaps(const json& fit, double adequacy_p, const std::string& file,
                                       std::vector<std::string>* skipped) {
  auto number = [&](const json& j, const char* key, const std::string& where) {
    if (!j.contains(key) || !j[key].is_number())
      throw InputError(file, fmt::format("{}: field '{}' missing or not a number", where, key));
    return j[key].get<double>();
  };
  std::map<std::string, HeapGroupCheck> groups;
  struct HeapVariancePool {
    double ss = 0;  // Σ dof × variance
    int dof = 0;
  };
  std::map<std::pair<std::string, std::string>, HeapVariancePool> pools;  // group, material
  std::map<std::pair<std::string, std::string>, HeapVariancePool> porosity_pools;
  std::set<std::string> porous_fitted_materials;
  // What a reading's regression u adds beyond the DEM views' own (view_u): max(0, u² − view_u²).
  auto extra_var = [](double u, double view_u) { return std::max(0.0, u * u - view_u * view_u); };
  auto add = [&](const std::string& id, const json& dem, const json& photos, bool fitted) {
    const std::string where = fmt::format("{}.{}", fitted ? "verified" : "validation", id);
    if (dem.value("n_seeds", 0) < 2) {
      if (skipped) skipped->push_back(fmt::format("{}: fewer than 2 DEM seeds", id));
      return;
    }
    const std::string material = photos.at("experiment").at("material");
    HeapGroupCheck& g = groups[fitted ? "fitted" : "validation:" + material];
    g.group = fitted ? "fitted" : "validation:" + material;
    g.material =
        fitted ? (g.material.empty() || g.material == material ? material : "several") : material;
    const json ids = photos.value("photos", json::array({id}));
    const json a = photos.value("photos_angle_deg", json::array());
    const json u = photos.value("photos_angle_u_deg", json::array());
    if (a.size() != ids.size() || u.size() != ids.size())
      throw InputError(file, fmt::format("{}: 'photos_angle_deg' and 'photos_angle_u_deg' must "
                                         "list one reading per photo",
                                         where));
    // Three DEM fillings can read a spread well below the heaps' own (0.53° against 1.35° over
    // eleven fillings of 300 pellets); the photos of the condition are more fillings of it.
    // Older fit.json files lack the single views' spread: the seed spread of the 4-view mean
    // stands in (smaller, so the test errs toward a discrepancy, never toward hiding one).
    const double view_sd = dem.contains("view_angle_sd_deg")
                               ? dem["view_angle_sd_deg"].get<double>()
                               : number(dem, "angle_deg_sd", where);
    const double view_u = dem.value("view_angle_u_deg", 0.0);
    // The views' spread is weighed by the fillings, not the views: the four views of one filling
    // share its heap (their between-filling part is one draw), so twelve views of three fillings
    // know that part no better than three heaps do. Weighed by the views, three fillings outweigh
    // two photos 11 to 1 and the test alarms at 0.9-15 % for a nominal 0.1 % (the model under
    // "Why the controls fail the heap test", docs/cli.md); by fillings at 0.9-6.7 %.
    const int nu_views = std::max(1, dem["n_seeds"].get<int>() - 1);
    double photos_mean = 0, photos_ss = 0, extra_mean = 0;
    for (size_t k = 0; k < ids.size(); ++k) photos_mean += a[k].get<double>() / ids.size();
    for (size_t k = 0; k < ids.size(); ++k) {
      photos_ss += std::pow(a[k].get<double>() - photos_mean, 2);
      extra_mean += extra_var(u[k].get<double>(), view_u) / ids.size();
    }
    const int nu_photos = static_cast<int>(ids.size()) - 1;
    const double photos_var = nu_photos > 0 ? photos_ss / nu_photos : 0.0;
    // The single heap's variance is pooled over the material's conditions in this group (each
    // by its degrees of freedom), not estimated per condition: three fillings and three photos
    // give one condition 4 dof, and 46 controls of one card read a 300-pellet photo's σ at
    // 0.38-1.98° (median 0.90°) where the photos scattered by 1.24° across sessions, failing
    // the test on 5 of 46 at its nominal 1e-3 (docs/cli.md, "Controls at the current rules").
    // The photos of both sizes scattered alike there (1.24° and 1.23°).
    HeapVariancePool& pool = pools[{g.group, material}];
    pool.ss += nu_views * view_sd * view_sd + nu_photos * std::max(0.0, photos_var - extra_mean);
    pool.dof += nu_views + nu_photos;
    for (size_t k = 0; k < ids.size(); ++k) {
      HeapPhotoCheck c;
      c.photo = ids[k], c.condition = id, c.material = material, c.fitted = fitted;
      c.angle_deg = a[k], c.angle_u_deg = u[k];
      c.dem_angle_deg = number(dem, "angle_deg_mean", where);
      c.dem_se_deg = number(dem, "angle_deg_se", where);
      c.dem_seeds = dem["n_seeds"];
      c.view_sd_deg = view_sd;
      // The views' spread already holds the operator's regression noise on rendered views
      // (view_angle_u_deg); the photo adds only what its own u exceeds it by.
      c.view_u_deg = view_u;
      c.photos_sd_deg = std::sqrt(photos_var);
      g.photos.push_back(c);  // heap_sd_deg, sigma_deg and z once every condition is pooled
    }
    // The beakers' porosity: a target of a fitted heap, a measurement beside a validating one.
    const char* pkey = fitted ? "porosity" : "porosity_measured";
    if (!photos.contains(pkey)) return;
    const json& pm = photos[pkey];
    if (!dem.contains("porosity_mean")) {
      if (skipped) skipped->push_back(fmt::format("{}: fewer than 2 DEM porosities", id));
      return;
    }
    HeapPorosityCheck c;
    c.condition = id, c.material = material, c.fitted = fitted;
    const std::string pwhere = fmt::format("{}.{}.{}", fitted ? "targets" : "validation", id, pkey);
    c.value = number(pm, "value", pwhere), c.u = number(pm, "u", pwhere);
    c.box = pm.contains("box")
                ? (pm["box"].is_string() ? pm["box"].get<std::string>() : pm["box"].dump())
                : "mean";
    c.n_heaps = pm.value("n_heaps", 1);
    c.dem_mean = number(dem, "porosity_mean", where);
    c.dem_sd = number(dem, "porosity_sd", where);
    c.dem_se = number(dem, "porosity_se", where);  // the fit writes all three together
    c.dem_seeds = static_cast<int>(dem.value("porosities", json::array()).size());
    // Pooled as the angles are: three fillings gave a 3000-pellet heap's two axis boxes an sd
    // of 0.0039 where 58 fillings of the same card spread by 0.0065 (docs/cli.md,
    // size_distribution).
    HeapVariancePool& fillings = porosity_pools[{g.group, material}];
    fillings.ss += std::max(0, c.dem_seeds - 1) * c.dem_sd * c.dem_sd;
    fillings.dof += std::max(0, c.dem_seeds - 1);
    if (fitted) porous_fitted_materials.insert(material);
    g.porosities.push_back(c);  // sigma and z once every condition is pooled
  };
  auto object = [&](const char* key) {  // fit.json leaves an empty section null
    return fit.contains(key) && fit[key].is_object() ? fit[key] : json::object();
  };
  const json targets = object("targets"), verified = object("verified"),
             validation = object("validation");
  for (const auto& [id, dem] : verified.items())
    if (targets.contains(id)) add(id, dem, targets[id], true);
  for (const auto& [id, dem] : validation.items()) add(id, dem, dem, false);
  for (auto& [name, g] : groups)
    for (auto& c : g.photos) {
      const HeapVariancePool& pool = pools.at({g.group, c.material});
      const double heap_var = pool.dof > 0 ? pool.ss / pool.dof : 0.0;
      c.heap_sd_deg = std::sqrt(heap_var);
      // The DEM's mean is no surer than its fillings' heaps: three fillings whose 4-view means
      // agree by chance claimed a se of 0.046° while reading 0.9° below 138 photos of the same
      // condition (docs/cli.md). Its se is floored at √(heap variance / fillings), the se of the
      // mean of that many single views of independent fillings.
      c.dem_se_deg = std::max(c.dem_se_deg, std::sqrt(heap_var / std::max(1, c.dem_seeds)));
      c.sigma_deg = std::sqrt(heap_var + extra_var(c.angle_u_deg, c.view_u_deg) +
                              c.dem_se_deg * c.dem_se_deg);
      c.z = (c.angle_deg - c.dem_angle_deg) / c.sigma_deg;
      g.chi2 += c.z * c.z;
    }
  // The fit's repeated fillings (its seed noise of the porosity target, calibration.cpp) are
  // more fillings of the fitted heaps' DEM: they join that pool when those heaps are of one
  // material (the seed noise is pooled over the porous fitted heaps).
  const double fit_por_sd = fit.value("seed_noise_porosity", json()).is_number()
                                ? fit["seed_noise_porosity"].get<double>()
                                : 0.0;
  const int fit_por_dof = fit.value("seed_noise_porosity_dof", json()).is_number_integer()
                              ? fit["seed_noise_porosity_dof"].get<int>()
                              : 0;
  if (fit_por_dof > 0 && porous_fitted_materials.size() == 1) {
    HeapVariancePool& pool = porosity_pools[{"fitted", *porous_fitted_materials.begin()}];
    pool.ss += fit_por_dof * fit_por_sd * fit_por_sd;
    pool.dof += fit_por_dof;
  }
  for (auto& [name, g] : groups)
    for (auto& c : g.porosities) {
      const HeapVariancePool& pool = porosity_pools.at({g.group, c.material});
      const double filling_var = pool.dof > 0 ? pool.ss / pool.dof : c.dem_sd * c.dem_sd;
      c.filling_sd = std::sqrt(filling_var);
      c.dem_se = std::max(c.dem_se, std::sqrt(filling_var / std::max(1, c.dem_seeds)));
      // The lab's heaps scatter as the DEM's fillings do; each beaker adds its own u.
      c.sigma = std::sqrt((c.u * c.u + filling_var) / std::max(1, c.n_heaps) + c.dem_se * c.dem_se);
      c.z = (c.value - c.dem_mean) / c.sigma;
      g.chi2 += c.z * c.z;
    }
  std::vector<HeapGroupCheck> out;
  const int free = static_cast<int>(object("params").size());
  for (auto& [name, g] : groups) {
    g.dof =
        static_cast<int>(g.photos.size() + g.porosities.size()) - (g.group == "fitted" ? free : 0);
    g.p = Chi2UpperTail(g.chi2, g.dof);
    g.fails = g.dof > 0 && g.p < adequacy_p;
    out.push_back(g);
  }
  return out;
}

json Candidate::ToJson() const {
  json j = {{"name", name},
            {"quantities", quantities},
            {"informed", informed},
            {"reason", reason},
            {"params", params}};
  if (informed) {
    j["base_heldout_error"] = base_heldout_error;
    j["heldout_error"] = heldout_error;
    j["base_heldout_terms"] = base_heldout_terms;
    j["heldout_terms"] = heldout_terms;
    j["gain"] = gain;
    j["gain_sigma"] = gain_sigma;
    j["criterion"] = {{"name", "delta_bic"}, {"value", criterion}};
    j["n_data"] = n_data;
    j["excludes_off"] = excludes_off;
    j["base_fails"] = base_fails;
    if (explains_data) {
      j["explains_data"] = *explains_data;
      j["explains"] = {{"chi2", explains_chi2}, {"dof", explains_dof}, {"p", explains_p}};
    }
  } else {
    j["heldout_error"] = nullptr;
    j["gain"] = nullptr;
    j["criterion"] = nullptr;
  }
  j["significant"] = significant;
  j["suggestive"] = suggestive;
  return j;
}

json Diagnosis::ToJson() const {
  json c = json::array();
  for (const auto& k : candidates) c.push_back(k.ToJson());
  return {{"format", "burdencal.diagnosis/1"},
          {"verdict", verdict},
          {"cause", cause.empty() ? json(nullptr) : json(cause)},
          {"confounded_with", confounded_with},
          {"candidates", c},
          {"base_heldout_error", base_heldout_error},
          {"extended_heldout_error", extended_heldout_error},
          {"evidence", evidence},
          {"separating_experiment", separating_experiment},
          {"verification", verification}};
}

std::string Diagnosis::BriefReport() const {
  std::string s = fmt::format("diagnosis: {}", verdict);
  if (!cause.empty()) s += fmt::format(" — cause {}", cause);
  if (!confounded_with.empty())
    s += fmt::format(" (confounded with {})", fmt::join(confounded_with, ", "));
  // The held-out errors are the chosen extension's; without one there is nothing to compare.
  const bool extended = !cause.empty() && cause != "unexplained";
  s += extended ? fmt::format("; held-out χ² {:.1f} (base) → {:.1f} (extended)\n",
                              base_heldout_error, extended_heldout_error)
                : std::string("\n");
  for (const auto& k : candidates) {
    if (!k.informed) continue;
    // An extension that extrapolates wildly on a held-out fold (e(v) from repeats of one height)
    // has a gain of minus thousands of per cent; its factor reads better.
    const std::string gain = k.gain >= -9.99 ? fmt::format("{:+6.1f} %", 100 * k.gain)
                                             : fmt::format("held-out error × {:.3g}", 1 - k.gain);
    // Why a heap candidate that gains is not named: the explains check (SetExplainsData).
    std::string tail;
    if (k.significant)
      tail = "  significant";
    else if (k.base_fails && k.explains_data == false && k.explains_dof > 0)
      tail = fmt::format(
          "  the DEM at its fit on all heaps does not explain them (χ² {:.1f} on {}, "
          "p {:.2g})",
          k.explains_chi2, k.explains_dof, k.explains_p);
    else if (k.base_fails && k.explains_data == false)
      tail = "  its fit on all heaps gave no DEM heaps to test";
    s += fmt::format("  {:32s} gain {} ({:.1f} σ), ΔBIC {:+.1f}{}\n", k.name, gain, k.gain_sigma,
                     k.criterion, tail);
    // What a significant extension measured: its parameters with their u.
    if (k.significant) {
      // A shape names its material and clump kind, the others their pair.
      const std::string of =
          k.params.contains("kind") && k.params.contains("material")
              ? fmt::format(" ({} as {} clumps)", k.params["material"].get<std::string>(),
                            k.params["kind"].get<std::string>())
          : k.params.contains("pair") && k.params["pair"].is_string()
              ? " (" + k.params["pair"].get<std::string>() + ")"
              : "";
      for (const auto& [name, v] : k.params.items())
        if (v.is_object() && v.contains("value") && v["value"].is_number())
          s += fmt::format("      {} = {:.4g} ± {:.2g}{}\n", name, v["value"].get<double>(),
                           v.value("u", NAN), of);
      if (k.params.contains("kind_confounded_with") && !k.params["kind_confounded_with"].empty())
        s += fmt::format(
            "      the heaps show a shape but not its kind: {} clumps explain them "
            "as well\n",
            fmt::join(k.params["kind_confounded_with"].get<std::vector<std::string>>(), ", "));
    }
  }
  if (evidence.contains("base_chi2"))
    for (const auto& q : evidence["base_chi2"])
      if (q.value("quantity", "").rfind("heap_angle", 0) == 0)
        s += fmt::format("  heaps {:<20} chi2 {:.1f} on {} dof (p = {:.2g}){}\n",
                         q["group"].get<std::string>(), q["chi2"].get<double>(),
                         q["dof"].get<int>(), q["p"].get<double>(),
                         q["fails"].get<bool>() ? "  the DEM does not reproduce them" : "");
  if (evidence.contains("heap_discrepancies"))
    for (const auto& h : evidence["heap_discrepancies"]) s += "    " + h.get<std::string>() + "\n";
  if (!separating_experiment.is_null())
    s += "  would separate: " + separating_experiment.get<std::string>() + "\n";
  if (verification.contains("chi2_base"))
    s += fmt::format("  DEM rerun ({} observables): chi2 {:.1f} (base) -> {:.1f} (extended)\n",
                     verification["n"].get<int>(), verification["chi2_base"].get<double>(),
                     verification["chi2_extended"].get<double>());
  else if (verification.contains("skipped"))
    s += "  DEM rerun: " + verification["skipped"].get<std::string>() + "\n";
  if (verification.contains("heaps")) {
    const json& h = verification["heaps"];
    if (h.contains("skipped")) {
      s += "  heaps with the extension: not rerun (" + h["skipped"].get<std::string>() + ")\n";
    } else if (h.value("n", 0) > 0) {
      s += fmt::format(
          "  heaps with the extension ({}): chi2 {:.1f} (base) -> {:.1f} (extended) on {} dof, "
          "p = {:.2g}: {}\n",
          h["changed"].dump(), h["chi2_base"].get<double>(), h["chi2_extended"].get<double>(),
          h["dof"].get<int>(), h["p_extended"].get<double>(),
          h["consistent"].get<bool>() ? "the heaps do not contradict it"
                                      : "the heaps contradict it (see verification.heaps)");
      for (const auto& ph : h["photos"])
        s += fmt::format(
            "    {}: photo {:.2f} deg, DEM base {:.2f} (z {:+.1f}), extended {:.2f} "
            "(z {:+.1f})\n",
            ph["photo"].get<std::string>(), ph["angle_deg"].get<double>(),
            ph["dem_base_deg"].get<double>(), ph["z_base"].get<double>(),
            ph["dem_extended_deg"].get<double>(), ph["z_extended"].get<double>());
    }
  }
  return s;
}

Diagnosis Diagnose(const std::string& dir, const DiagnoseOptions& opt) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError("diagnose", err);
  const fs::path mpath = fs::path(dir) / "manifest.json";
  const std::string mf = mpath.string();
  const json manifest = io::ReadJsonFile(mpath);
  if (manifest.value("format", "") != "burdencal.session/1")
    throw InputError(mf, "field 'format' must be \"burdencal.session/1\"");
  if (!manifest.contains("experiments") || !manifest["experiments"].is_array() ||
      manifest["experiments"].empty())
    throw InputError(mf, "field 'experiments' must be a non-empty list");
  std::vector<Clip> clips;
  for (const auto& e : manifest["experiments"]) {
    Clip c;
    c.entry = e;
    CheckEntry(c, dir, mf);
    if (c.type != "heap") clips.push_back(std::move(c));
  }

  // Measure the clips, `threads` at a time; results land in manifest order.
  std::atomic<size_t> next{0}, done{0};
  std::mutex progress_mutex;
  auto worker = [&]() {
    for (size_t i; (i = next++) < clips.size();) {
      try {
        MeasureClip(clips[i]);
      } catch (const InputError& e) {
        clips[i].error = e.what();
        clips[i].obs.clear();
      }
      if (opt.progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        opt.progress(fmt::format("measured {}/{} clips ({}{})", ++done, clips.size(), clips[i].id,
                                 clips[i].error.empty() ? "" : ": failed"));
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::min<int>(opt.threads, static_cast<int>(clips.size())); ++t)
    pool.emplace_back(worker);
  for (auto& t : pool) t.join();

  Diagnosis d;
  json measured = json::array();
  for (const auto& c : clips) {
    json m = {{"id", c.id}, {"type", c.type}, {"condition", c.condition}};
    if (c.error.empty())
      m.update(c.summary);
    else
      m["error"] = c.error;
    measured.push_back(m);
    d.observations.insert(d.observations.end(), c.obs.begin(), c.obs.end());
  }
  d.evidence["measured"] = measured;
  // Folds: whole conditions (a drop height, a roll slope) when a pair's experiments of one kind
  // span >= 2 of them, else whole repeats (each clip; successive bounces of one drop still
  // span impact speeds). Tilts of one pair are one condition: their repeats are the folds.
  {
    std::map<std::string, std::set<std::string>> conditions;
    for (const auto& o : d.observations) conditions[o.pair + "|" + o.family].insert(o.condition);
    for (auto& o : d.observations)
      o.fold = conditions[o.pair + "|" + o.family].size() >= 2 ? o.condition : o.experiment;
  }
  json noise = json::object();
  const auto scatter = RepeatScatter(d.observations, &noise);
  for (auto& o : d.observations) {
    const double s = scatter.at(o.pair + "|" + o.quantity);
    o.sigma = std::sqrt(o.u * o.u + std::pow(std::max(0.0, s), 2) +
                        std::pow(OperatorFloor(o.quantity), 2));
  }
  d.evidence["noise"] = noise;

  // Base χ² per quantity of each pair (the adequacy test).
  std::set<std::string> pairs;
  for (const auto& o : d.observations) pairs.insert(o.pair);
  auto select = [&](const std::string& pair, const std::set<std::string>& q) {
    std::vector<const Observation*> v;
    for (const auto& o : d.observations)
      if (o.pair == pair && q.count(o.quantity)) v.push_back(&o);
    return v;
  };
  json adequacy = json::array();
  bool base_fails = false;
  for (const auto& pair : pairs)
    for (const char* q : {kCor, kDrag, kDecel, kMuR, kDmu, kMuS}) {
      const auto obs = select(pair, {q});
      if (obs.empty()) continue;
      const LinearModel m = BaseModel({q});
      const FitResult fit = FitWls(m, obs);
      const double chi2 = Chi2(m, fit, obs);
      const int dof = static_cast<int>(obs.size() - m.columns.size());
      const double p = Chi2UpperTail(chi2, dof);
      const bool fails = dof > 0 && p < opt.adequacy_p;
      base_fails |= fails;
      adequacy.push_back({{"pair", pair},
                          {"quantity", q},
                          {"n", obs.size()},
                          {"chi2", chi2},
                          {"dof", dof},
                          {"p", p},
                          {"fails", fails}});
    }
  // The heaps against our DEM at the calibrated card.
  std::vector<HeapGroupCheck> heap_checks;
  if (opt.fit.is_object() && opt.fit.contains("error")) {
    d.evidence["heaps_skipped"] = {"the heap fit failed: " + opt.fit["error"].get<std::string>()};
  } else if (!opt.fit.is_null()) {
    std::vector<std::string> skipped;
    heap_checks = CheckHeaps(opt.fit, opt.adequacy_p, "fit.json", &skipped);
    json photos = json::array(), porosities = json::array(), unexplained = json::array();
    for (const auto& g : heap_checks) {
      json ids = json::array(), pids = json::array();
      for (const auto& c : g.photos) photos.push_back(c.ToJson()), ids.push_back(c.photo);
      for (const auto& c : g.porosities)
        porosities.push_back(c.ToJson()), pids.push_back(c.condition);
      // A group with beaker porosities tests angle and porosity together (one χ²).
      json entry = {{"pair", g.material},
                    {"quantity", g.porosities.empty() ? "heap_angle" : "heap_angle_porosity"},
                    {"group", g.group},
                    {"experiments", ids},
                    {"n", g.photos.size() + g.porosities.size()},
                    {"chi2", g.chi2},
                    {"dof", g.dof},
                    {"p", g.p},
                    {"fails", g.fails}};
      if (!g.porosities.empty()) entry["porosity_conditions"] = pids;
      adequacy.push_back(entry);
      base_fails |= g.fails;
      if (g.fails) {
        for (const auto& c : g.photos)
          if (std::abs(c.z) > 3)
            unexplained.push_back(fmt::format("{}: photo {:.2f}°, DEM {:.2f}° (z {:+.1f})", c.photo,
                                              c.angle_deg, c.dem_angle_deg, c.z));
        for (const auto& c : g.porosities)
          if (std::abs(c.z) > 3)
            unexplained.push_back(fmt::format("{}: beaker porosity {:.4f}, DEM {:.4f} (z {:+.1f})",
                                              c.condition, c.value, c.dem_mean, c.z));
      }
    }
    d.evidence["heaps"] = photos;
    if (!porosities.empty()) d.evidence["heap_porosities"] = porosities;
    if (!skipped.empty()) d.evidence["heaps_skipped"] = skipped;
    if (!unexplained.empty()) d.evidence["heap_discrepancies"] = unexplained;
  }
  d.evidence["base_chi2"] = adequacy;

  // Candidates per pair (a pair's name is added when the session has several).
  struct Spec {
    const char* name;
    std::vector<const char*> quantities;
    LinearModel model;
  };
  auto specs = [&]() {
    std::vector<Spec> s;
    LinearModel vdr{
        {"log_restitution", "velocity_exponent"},
        {Is(kCor), [](const Observation& o) { return o.quantity == kCor ? -o.x : 0.0; }}};
    s.push_back({"velocity_dependent_restitution", {kCor}, vdr});
    s.push_back({"air_drag", {kDrag}, LinearModel{{"drag_per_m"}, {Is(kDrag)}}});
    s.push_back({"kinetic_friction", {kDmu}, LinearModel{{"static_minus_kinetic"}, {Is(kDmu)}}});
    LinearModel damp{{"rolling_friction", "rolling_damping"},
                     {Is(kMuR), [](const Observation& o) {
                        return o.quantity == kDecel ? 1.0 : o.quantity == kMuR ? o.x : 0.0;
                      }}};
    s.push_back({"rolling_damping", {kDecel, kMuR}, damp});
    return s;
  }();
  for (const auto& spec : specs) {
    Candidate best;  // over pairs: the pair with the largest held-out gain speaks
    best.name = spec.name;
    best.quantities.assign(spec.quantities.begin(), spec.quantities.end());
    best.reason = std::string("needs ") + Cause(spec.name).needs;
    bool any = false;
    for (const auto& pair : pairs) {
      const std::set<std::string> qs(spec.quantities.begin(), spec.quantities.end());
      const auto obs = select(pair, qs);
      std::set<std::string> folds;
      for (const auto* o : obs) folds.insert(FoldOf(*o));
      if (folds.size() < 2 || obs.size() <= spec.model.columns.size()) continue;
      const LinearModel base = BaseModel(qs);
      std::vector<double> rb, rc;
      if (!HeldOut(base, obs, &rb) || !HeldOut(spec.model, obs, &rc)) continue;
      Candidate c;
      c.name = spec.name;
      c.quantities = best.quantities;
      c.informed = true;
      c.n_data = static_cast<int>(obs.size());
      std::set<std::string> ids;
      for (const auto* o : obs) ids.insert(o->experiment);
      c.reason = fmt::format("{} ({} observations in {} conditions of {}: {})", pair, obs.size(),
                             folds.size(), pair, fmt::join(ids, ", "));
      const FitResult fb = FitWls(base, obs), fc = FitWls(spec.model, obs);
      const double n = static_cast<double>(obs.size());
      c.criterion = (Chi2(spec.model, fc, obs) + spec.model.columns.size() * std::log(n)) -
                    (Chi2(base, fb, obs) + base.columns.size() * std::log(n));
      // The extension's own parameter is the model's last column; its off value is 0.
      const int k = static_cast<int>(spec.model.columns.size()) - 1;
      const double value = fc.theta[k], u = std::sqrt(std::max(0.0, fc.cov(k, k)));
      c.excludes_off = std::abs(value) > 1.96 * u;
      c.params = json::object();
      for (size_t q = 0; q < spec.model.params.size(); ++q)
        c.params[spec.model.params[q]] = {{"value", fc.theta[q]},
                                          {"u", std::sqrt(std::max(0.0, fc.cov(q, q)))}};
      c.params[spec.model.params[k]]["off"] = 0.0;
      c.params["pair"] = pair;
      JudgeHeldOut(rb, rc, opt, &c);
      if (!any || c.gain > best.gain) best = c;
      any = true;
    }
    d.candidates.push_back(best);
  }
  for (const std::string& heap_cause : HeapCauses()) {
    Candidate c;
    c.name = heap_cause;
    c.reason = fmt::format(
        "needs {}; not tried: no heap the base model fails on informs it, or diagnose "
        "--heap-candidates left it out",
        Cause(heap_cause).needs);
    // Beakers the DEM misses are the evidence the packing causes need: say so, with the miss.
    const std::string packing = heap_cause == "shape" ? "a cone or cylinder clump's aspect"
                                : heap_cause == "size_distribution"
                                    ? "a width of the size distribution"
                                    : "";
    if (!packing.empty())
      for (const auto& g : heap_checks)
        for (const auto& pc : g.porosities)
          if (g.fails && std::abs(pc.z) > 3)
            c.reason = fmt::format(
                "{}: beakers {:.4f}, DEM {:.4f} (z {:+.1f}); its extension ({} fitted to angle "
                "and porosity) was not tried (diagnose --heap-candidates left it out)",
                pc.condition, pc.value, pc.dem_mean, pc.z, packing);
    std::vector<Candidate> tried_all;
    if (opt.heap_candidates.is_array())
      for (const auto& e : opt.heap_candidates) {
        if (e.value("name", "") != heap_cause) continue;
        Candidate h = HeapCandidateOf(e, opt);
        // Over materials, as over pairs: the one with the largest held-out gain speaks.
        if (tried_all.empty() || (h.informed && (!c.informed || h.gain > c.gain))) c = h;
        tried_all.push_back(std::move(h));
      }
    CompareShapeKinds(tried_all, opt, &c);
    d.candidates.push_back(c);
  }
  bool any_informed = false;
  for (const auto& c : d.candidates) any_informed |= c.informed;
  if (!any_informed && heap_checks.empty()) {
    std::vector<std::string> needs;
    for (const auto& c : Causes()) needs.push_back(fmt::format("{} ({})", c.needs, c.name));
    throw InputError(mf, fmt::format("too thin to diagnose: no candidate can be tested; it needs "
                                     "at least one of: {}",
                                     fmt::join(needs, "; ")));
  }

  // Verdict.
  std::vector<const Candidate*> sig;
  for (const auto& c : d.candidates)
    if (c.significant) sig.push_back(&c);
  std::sort(sig.begin(), sig.end(),
            [](const Candidate* a, const Candidate* b) { return a->gain > b->gain; });
  const Candidate* chosen = nullptr;
  if (!sig.empty()) {
    chosen = sig[0];
    d.verdict = "discrepancy";
    d.cause = chosen->name;
    for (size_t i = 1; i < sig.size(); ++i) {
      // Confounded: explains the same observables about as well (they share a quantity).
      bool share = false;
      for (const auto& q : sig[i]->quantities)
        share |= std::find(chosen->quantities.begin(), chosen->quantities.end(), q) !=
                 chosen->quantities.end();
      if (share && ExplainsAsWell(*sig[i], *chosen, opt)) d.confounded_with.push_back(sig[i]->name);
    }
    if (!d.confounded_with.empty()) d.separating_experiment = Cause(chosen->name).separating;
  } else {
    const Candidate* hint = nullptr;
    for (const auto& c : d.candidates)
      if (c.suggestive && (!hint || c.gain > hint->gain)) hint = &c;
    if (hint) {
      d.verdict = "not_identifiable";
      d.separating_experiment = Cause(hint->name).separating;
      d.evidence["suggestive"] = hint->name;
    } else if (base_fails) {
      d.verdict = "discrepancy";
      d.cause = "unexplained";
      if (d.evidence.contains("heap_discrepancies")) d.separating_experiment = HeapCausesNeed();
    } else {
      d.verdict = "adequate";
    }
  }

  // Held-out error of the whole session, base and extended (the cause's quantities replaced).
  for (const auto& pair : pairs) {
    for (const char* q : {kCor, kDrag, kDecel, kMuR, kDmu, kMuS}) {
      const auto obs = select(pair, {q});
      std::vector<double> r2;
      if (obs.empty() || !HeldOut(BaseModel({q}), obs, &r2)) continue;
      for (double x : r2) d.base_heldout_error += x;
    }
  }
  // A heap cause's photos join the session's held-out error (the base predicts them without a
  // fit, so their base χ² is held out as it stands).
  const bool chosen_is_heap =
      chosen && !chosen->quantities.empty() && chosen->quantities[0] == "heap_angle";
  if (chosen_is_heap) d.base_heldout_error += chosen->base_heldout_error;
  d.extended_heldout_error = d.base_heldout_error;
  if (chosen) d.extended_heldout_error += chosen->heldout_error - chosen->base_heldout_error;

  // The card: the base model's values per pair, extended by the cause.
  d.card = {
      {"format", "burdencal.card/1"}, {"pairs", json::object()}, {"provenance", json::object()}};
  for (const auto& pair : pairs)
    for (const char* q : {kCor, kMuR, kMuS}) {
      const auto obs = select(pair, {q});
      if (obs.empty()) continue;
      const LinearModel m = BaseModel({q});
      const FitResult f = FitWls(m, obs);
      double v = f.theta[0], u = std::sqrt(f.cov(0, 0));
      if (std::string(q) == kCor) u *= std::exp(v), v = std::exp(v);
      d.card["pairs"][pair][q] = v;
      d.card["provenance"][fmt::format("pairs.{}.{}", pair, q)] = {
          {"source", "measured"}, {"u", u}, {"method", "diagnosis base model, all clips"}};
    }
  if (chosen && chosen->informed) {
    const std::string pair = chosen->params["pair"];
    auto put = [&](const std::string& key, double v, double u, const std::string& law) {
      d.card["pairs"][pair][key] = v;
      d.card["provenance"][fmt::format("pairs.{}.{}", pair, key)] = {
          {"source", "diagnosed"}, {"u", u}, {"cause", chosen->name}, {"law", law}};
    };
    const json& p = chosen->params;
    // A packing cause's pair values fitted beside its own parameter (a μr that was free).
    auto put_fitted_beside = [&](const std::string& beside) {
      const json fitted = p.value("fitted", json::object());
      for (const auto& [name, v] : fitted.items()) {
        const auto dot = name.find('.');
        if (name.find(".shape.") != std::string::npos || dot == std::string::npos) continue;
        std::string key = name.substr(0, dot);
        const std::string field = name.substr(dot + 1);
        const auto dash = key.find('-');
        const std::string flipped = key.substr(dash + 1) + "-" + key.substr(0, dash);
        if (!d.card["pairs"].contains(key) && d.card["pairs"].contains(flipped)) key = flipped;
        if (!v.contains("value")) continue;
        d.card["pairs"][key][field] = v["value"];
        d.card["provenance"][fmt::format("pairs.{}.{}", key, field)] = {
            {"source", "diagnosed"},
            {"u", v.value("u", json())},
            {"cause", chosen->name},
            {"law", fmt::format("fitted beside {} (the sphere's proxy value replaced)", beside)}};
      }
    };
    if (chosen->name == "velocity_dependent_restitution") {
      const double le = p["log_restitution"]["value"], leu = p["log_restitution"]["u"];
      put("restitution", std::exp(le), std::exp(le) * leu, "e(v) = e0 (v / 1 m/s)^-p: e0");
      // Within the card's range (sim/card.h): a lab's drops are far inside it.
      put("restitution_velocity_exponent",
          std::clamp(p["velocity_exponent"]["value"].get<double>(), -0.5, 0.5),
          p["velocity_exponent"]["u"], "e(v) = e0 (v / 1 m/s)^-p: p");
    } else if (chosen->name == "air_drag") {
      // A material's property (the particle in air), not a pair's.
      const std::string mat = pair.substr(0, pair.find('-'));
      d.card["materials"][mat]["air_drag_per_m"] = p["drag_per_m"]["value"];
      d.card["provenance"][fmt::format("materials.{}.air_drag_per_m", mat)] = {
          {"source", "diagnosed"},
          {"u", p["drag_per_m"]["u"]},
          {"cause", chosen->name},
          {"law", "z'' = -g - k |v| v: k (1/m)"}};
    } else if (chosen->name == "kinetic_friction") {
      const double mus = d.card["pairs"][pair].value(kMuS, 0.0);
      // The card's rule (0 <= mu_k <= mu_s, sim/card.h): a slide faster than mu_s allows
      // cannot come from friction above mu_s.
      put("kinetic_friction",
          std::clamp(mus - p["static_minus_kinetic"]["value"].get<double>(), 0.0, mus),
          p["static_minus_kinetic"]["u"], "sliding friction below sticking: mu_k");
    } else if (chosen->name == "shape") {
      // The clump replaces the sphere; the values fitted beside its aspect replace the proxy's.
      const std::string mat = p["material"];
      json& shape = d.card["materials"][mat]["shape"];
      const double dia = p["diameter_m"];
      const double a = p["aspect"]["value"], au = p["aspect"]["u"];
      shape = {{"kind", p["kind"]}, {"diameter_m", dia}, {"height_m", a * dia}};
      d.card["provenance"][fmt::format("materials.{}.shape.height_m", mat)] = {
          {"source", "diagnosed"},
          {"u", au * dia},
          {"cause", chosen->name},
          {"law", fmt::format("{} clump: height = aspect x diameter, aspect {:.3f}",
                              p["kind"].get<std::string>(), a)}};
      put_fitted_beside("the clump's aspect");
    } else if (chosen->name == "size_distribution") {
      // The spheres spread in size; the values fitted beside the width replace one size's.
      const std::string mat = p["material"];
      const double dia = p["diameter_m"];
      const double w = p["size_width"]["value"], wu = p["size_width"]["u"];
      d.card["materials"][mat]["shape"]["size_distribution"] = SizeDistributionOfWidth(dia, w);
      d.card["provenance"][fmt::format("materials.{}.shape.size_distribution", mat)] = {
          {"source", "diagnosed"},
          {"u", wu},
          {"cause", chosen->name},
          {"law", fmt::format("diameters d (1 - sqrt(3) w), d, d (1 + sqrt(3) w) of mass "
                              "fractions 1/6, 2/3, 1/6 (d = {:g} m, width w = {:.3f} +- {:.3f}, "
                              "the relative sd of the diameter by mass)",
                              dia, w, wu)}};
      put_fitted_beside("the size distribution's width");
    } else if (chosen->name == "wall_friction") {
      put("static_friction", p["static_friction"]["value"], p["static_friction"]["u"],
          "Coulomb: |F_t| <= mu_s F_n between the particle and the table, apart from the "
          "particles' own mu_s");
    } else if (chosen->name == "cohesion") {
      put("cohesion_energy_density_jm3", p["cohesion_energy_density_jm3"]["value"],
          p["cohesion_energy_density_jm3"]["u"],
          "SJKR: F = k A, A = 2 pi R* delta (LIGGGHTS cohesion sjkr): k (J/m^3)");
    } else if (chosen->name == "rolling_damping") {
      put("rolling_friction", p["rolling_friction"]["value"], p["rolling_friction"]["u"],
          "constant rolling torque beside the viscous one");
      // c = λ (1 + I/mr²), with the inertia factor of the pair's rolls (0.4 a solid sphere).
      double k = 0;
      int n = 0;
      for (const auto& c : clips)
        if (c.type == "roll" && c.pair == pair) k += c.entry.value("inertia_factor", 0.4), ++n;
      const double scale = 1 + (n ? k / n : 0.4);
      put("rolling_damping_per_s", p["rolling_damping"]["value"].get<double>() * scale,
          p["rolling_damping"]["u"].get<double>() * scale,
          "viscous rolling torque M = -c m r^2 omega: c (1/s), lambda (1 + I/mr^2)");
    }
  }

  // Step 4: the real DEM at the extended optimum. Each condition of the cause's clips is rerun
  // by our DEM with the base card and with the extended one, its trajectory read by the same
  // operator as the clip, and the cause's observables compared with the measured ones.
  if (chosen) {
    d.verification = {{"cause", chosen->name}};
    const std::string pair = chosen->params["pair"];
    const json pv =
        d.card.contains("pairs") ? d.card["pairs"].value(pair, json::object()) : json::object();
    const std::string mat = pair.substr(0, pair.find('-'));
    json runs = json::array();
    double chi2_base = 0, chi2_ext = 0;
    int n = 0;
    auto compare = [&](const Observation& o, double base, double ext, const std::string& what) {
      const double rb = (o.y - base) / o.sigma, re = (o.y - ext) / o.sigma;
      chi2_base += rb * rb, chi2_ext += re * re, ++n;
      runs.push_back({{"experiment", o.experiment},
                      {"quantity", what},
                      {"measured", o.y},
                      {"dem_base", base},
                      {"dem_extended", ext},
                      {"sigma", o.sigma}});
    };
    // A heap cause's DEM heaps, fitted on every fold (`e`'s fit `what`), against the base's.
    auto heap_verification = [&](const json& e, const std::string& what) {
      d.verification["status"] = e["all"].value("status", "");
      d.verification["n_dem_runs"] = e.value("n_dem_runs", 0);
      d.verification["n_dem_runs_reused"] = e.value("n_dem_runs_reused", 0);
      if (runs.empty()) {
        d.verification["skipped"] = fmt::format(
            "the {} ended ({}) without DEM heaps at its value; a larger --budget "
            "lets it verify",
            what, e["all"].value("status", ""));
        return;
      }
      d.verification["runs"] = runs;
      d.verification["n"] = n;
      d.verification["chi2_base"] = chi2_base;
      d.verification["chi2_extended"] = chi2_ext;
      d.verification["gain"] = chi2_base > 0 ? (chi2_base - chi2_ext) / chi2_base : 0.0;
    };
    if (chosen->name == "air_drag" || chosen->name == "rolling_damping" ||
        chosen->name == "kinetic_friction" || chosen->name == "velocity_dependent_restitution") {
      for (const auto& c : clips) {
        if (!c.error.empty() || c.pair != pair) continue;
        const json& e = c.entry;
        const double d_m = e.value("diameter_mm", 14.0) / 1000.0;
        json base = VerificationCard(manifest, pair, d_m, pv), ext = base;
        sim::ScenarioOptions so;
        so.diameter_m = d_m;
        // 0.05 t_R (between the single-particle default 0.01 and the heaps' 0.15): the drag and
        // the rolling torques act in flight and in steady rolling, not within the impact.
        so.sim.rayleigh_fraction = 0.05;
        so.sample_fps = e["fps"].get<double>();
        const double mmpx = e.value("mm_per_px", 0.0);  // a tilt may lack it (no Δμ then)
        if (!(mmpx > 0)) continue;
        auto measured = [&](const char* q) -> const Observation* {
          for (const auto& o : d.observations)
            if (o.experiment == c.id && o.quantity == q) return &o;
          return nullptr;
        };
        if (chosen->name == "air_drag" && c.type == "drop") {
          ext["materials"][mat]["air_drag_per_m"] = d.card["materials"][mat]["air_drag_per_m"];
          double k_dem[2];
          for (int v = 0; v < 2; ++v) {
            const sim::MaterialCard card = sim::MaterialCard::FromJson(v ? ext : base, "dem");
            so.material = card.MaterialIndex(mat, "dem");
            so.surface = card.MaterialIndex(pair.substr(pair.find('-') + 1), "dem");
            const sim::DropResult r = sim::SimulateDrop(card, so, e["height_m"].get<double>(), 4);
            const imaging::DropOptions o = DiagnosisDropOptions(e, mmpx);
            k_dem[v] = imaging::MeasureDrop(
                           TrackOf(r.trajectory, mmpx, 128, 720, c.summary.value("noise_px", 0.0)),
                           o, "dem drop")
                           .drag_per_m;
          }
          if (const auto* o = measured(kDrag)) compare(*o, k_dem[0], k_dem[1], kDrag);
        } else if (chosen->name == "velocity_dependent_restitution" && c.type == "drop") {
          // The base card's e is the base model's constant (the extension refits it as e0);
          // each bounce of the DEM's drop, read by the drop operator, against the clip's
          // bounce of the same index.
          const auto e_obs = select(pair, {kCor});
          base["pairs"][pair]["restitution"] = std::exp(FitWls(BaseModel({kCor}), e_obs).theta[0]);
          ext["pairs"][pair]["restitution"] = pv.value(kCor, 0.5);
          ext["pairs"][pair]["restitution_velocity_exponent"] =
              pv.value("restitution_velocity_exponent", 0.0);
          // The single-particle step (0.01 t_R): at 0.05 t_R the stepped dashpot's own drift of
          // e with impact speed (step_restitution.h) is as large as the law's.
          so.sim.rayleigh_fraction = 0.01;
          // Without the lab's materials the default card's soft contact (5e7 Pa, ~2 ms) loses
          // 0.3-0.6 % of e to gravity within the contact, more than the law's drift between
          // bounces; a pellet's stiffness order (5 GPa) resolves the law to 0.05 %.
          for (json* cj : {&base, &ext})
            for (auto& [name, m] : (*cj)["materials"].items())
              if (!(manifest.contains("materials") && manifest["materials"].contains(name) &&
                    manifest["materials"][name].contains("youngs_modulus_pa")))
                m["youngs_modulus_pa"] = 5e9;
          int bounces = 0;
          for (const auto& o : d.observations)
            if (o.experiment == c.id && o.quantity == kCor) bounces = std::max(bounces, o.slot + 1);
          std::vector<double> log_e[2];
          for (int v = 0; v < 2; ++v) {
            const sim::MaterialCard card = sim::MaterialCard::FromJson(v ? ext : base, "dem");
            so.material = card.MaterialIndex(mat, "dem");
            so.surface = card.MaterialIndex(pair.substr(pair.find('-') + 1), "dem");
            const sim::DropResult r =
                sim::SimulateDrop(card, so, e["height_m"].get<double>(), bounces + 1);
            const imaging::DropOptions o = DiagnosisDropOptions(e, mmpx);
            for (const auto& im : imaging::MeasureDrop(TrackOf(r.trajectory, mmpx, 128, 720,
                                                               c.summary.value("noise_px", 0.0)),
                                                       o, "dem drop")
                                      .impacts)
              log_e[v].push_back(std::log(im.cor));
          }
          for (const auto& o : d.observations)
            if (o.experiment == c.id && o.quantity == kCor &&
                o.slot < static_cast<int>(std::min(log_e[0].size(), log_e[1].size())))
              compare(o, log_e[0][o.slot], log_e[1][o.slot], kCor);
        } else if (chosen->name == "rolling_damping" && c.type == "roll") {
          // The base card's μr is the base model's (the extension refits it beside λ).
          const auto mu_obs = select(pair, {kMuR});
          const LinearModel mu_model = BaseModel({kMuR});
          const double base_mu_r = FitWls(mu_model, mu_obs).theta[0];
          ext["pairs"][pair]["rolling_friction"] = pv.value(kMuR, 0.0);
          ext["pairs"][pair]["rolling_damping_per_s"] = pv.value("rolling_damping_per_s", 0.0);
          double lam[2], mur[2];
          for (int v = 0; v < 2; ++v) {
            json cj = v ? ext : base;
            if (!v) cj["pairs"][pair]["rolling_friction"] = base_mu_r;
            const sim::MaterialCard card = sim::MaterialCard::FromJson(cj, "dem");
            so.material = card.MaterialIndex(mat, "dem");
            so.surface = card.MaterialIndex(pair.substr(pair.find('-') + 1), "dem");
            const double slope = e.value("slope_deg", 30.0);
            const sim::RollResult r = sim::SimulateRoll(card, so, slope, 0.375);
            imaging::RollOptions o;
            o.mm_per_px = mmpx;
            o.diameter_mm = d_m * 1000;
            o.slope_deg = slope;
            const imaging::RollSummary m = imaging::MeasureRoll(
                TrackOf(r.trajectory, mmpx, 40, 60, c.summary.value("noise_px", 0.0)), o,
                "dem roll");
            lam[v] = m.decel_rate_per_s, mur[v] = m.mu_r;
          }
          if (const auto* o = measured(kDecel)) compare(*o, lam[0], lam[1], kDecel);
          if (const auto* o = measured(kMuR)) compare(*o, mur[0], mur[1], kMuR);
        } else if (chosen->name == "kinetic_friction" && c.type == "tilt") {
          // The plate glued to the plane from the clip's first angle (or lower, below) at its
          // tilt rate, its slide sampled at the clip's frame rate for 0.5 s after the onset and
          // read by the tilt's own onset and hinge fits (imaging::AnalyzeTiltSeries).
          const double mus = pv.value(kMuS, 0.5);
          ext["pairs"][pair]["kinetic_friction"] =
              std::clamp(pv.value("kinetic_friction", mus), 0.0, mus);
          const double rate = std::abs(c.summary.value("tilt_rate_deg_s", 2.0));
          // Seated below atan(μk) − 2°: the plate is set down on the plane, and a contact that
          // slips while it seats above atan(μk) would go on slipping (as a plate dropped on a
          // steep plane does).
          const double mu_k = ext["pairs"][pair]["kinetic_friction"].get<double>();
          const double start =
              std::min(c.summary.value("start_deg", 90.0), std::atan(mu_k) * kDegPerRad - 2);
          std::mt19937_64 rng(20261217);
          std::normal_distribution<double> jitter(0.0,
                                                  std::max(c.summary.value("noise_px", 0.0), 1e-6));
          double dmu[2];
          for (int v = 0; v < 2; ++v) {
            const sim::MaterialCard card = sim::MaterialCard::FromJson(v ? ext : base, "dem");
            so.material = card.MaterialIndex(mat, "dem");
            so.surface = card.MaterialIndex(pair.substr(pair.find('-') + 1), "dem");
            const sim::TiltResult r = sim::SimulateTilt(card, so, start, rate, 80, 0.5);
            imaging::TiltSummary ts;
            for (size_t k = 0; k < r.trajectory.size(); ++k) {
              ts.t_s.push_back(r.trajectory[k].t_s);
              ts.angle_deg.push_back(r.plane_deg[k]);
              // SimulateTilt's s runs up the plane, as the tilt operator's.
              ts.slide_px.push_back(r.slide_m[k] * 1000 / mmpx + jitter(rng));
            }
            imaging::AnalyzeTiltSeries(&ts, so.sample_fps, {}, "dem tilt");
            dmu[v] = -ts.onset_accel_px_s2 * mmpx / 1000 /
                     (kStandardGravity * std::cos(ts.onset_angle_deg / kDegPerRad));
          }
          if (const auto* o = measured(kDmu)) compare(*o, dmu[0], dmu[1], kDmu);
        }
        if (opt.progress) opt.progress(fmt::format("verified {} in the DEM", c.id));
      }
      d.verification["runs"] = runs;
      d.verification["n"] = n;
      d.verification["chi2_base"] = chi2_base;
      d.verification["chi2_extended"] = chi2_ext;
      d.verification["gain"] = chi2_base > 0 ? (chi2_base - chi2_ext) / chi2_base : 0.0;
    } else if (chosen->name == "cohesion" || chosen->name == "wall_friction") {
      // The DEM heaps at the card (the fit's validation runs) and at the value fitted on every
      // size (that fit's verification runs), each photo against both.
      for (const auto& e : opt.heap_candidates) {
        if (e.value("name", "") != chosen->name || e.value("pair", "") != pair) continue;
        std::map<std::string, json> ext;
        for (const auto& ph : e["all"]["photos"]) ext[ph["photo"]] = ph;
        for (const auto& b : e["base"]) {
          if (!ext.count(b["photo"])) continue;
          const json& x = ext[b["photo"]];
          const double zb = b["z"], zx = x["z"];
          chi2_base += zb * zb, chi2_ext += zx * zx, ++n;
          runs.push_back({{"experiment", b["photo"]},
                          {"condition", b["condition"]},
                          {"quantity", "heap_angle"},
                          {"measured", b["angle_deg"]},
                          {"dem_base", b["dem_angle_deg"]},
                          {"dem_extended", x["dem_angle_deg"]},
                          {"sigma_base", b["sigma_deg"]},
                          {"sigma_extended", x["sigma_deg"]}});
        }
        heap_verification(e, chosen->name + " fit on every size");
      }
    } else if (chosen->name == "shape" || chosen->name == "size_distribution") {
      // The DEM heaps of the spheres and of the extension (the clump, the spread sizes), each
      // fitted on every fold (their fits' verification runs), each photo and beaker against
      // both.
      for (const auto& e : opt.heap_candidates) {
        if (e.value("name", "") != chosen->name ||
            e.value("material", "") != chosen->params["material"] ||
            e.value("kind", "") != chosen->params.value("kind", ""))
          continue;
        for (const char* k : {"photos", "porosities"}) {
          std::map<std::string, json> ext;
          const bool photo = std::string(k) == "photos";
          for (const auto& x : e["all"].value(k, json::array()))
            ext[x.value(photo ? "photo" : "condition", "")] = x;
          for (const auto& b : e["base_all"].value(k, json::array())) {
            const std::string id = b.value(photo ? "photo" : "condition", "");
            if (!ext.count(id)) continue;
            const json& x = ext[id];
            const double zb = b["z"], zx = x["z"];
            chi2_base += zb * zb, chi2_ext += zx * zx, ++n;
            runs.push_back({{"experiment", id},
                            {"condition", b["condition"]},
                            {"quantity", photo ? "heap_angle" : "heap_porosity"},
                            {"measured", photo ? b["angle_deg"] : b["porosity"]},
                            {"dem_base", photo ? b["dem_angle_deg"] : b["dem_porosity"]},
                            {"dem_extended", photo ? x["dem_angle_deg"] : x["dem_porosity"]},
                            {"sigma_base", photo ? b["sigma_deg"] : b["sigma"]},
                            {"sigma_extended", photo ? x["sigma_deg"] : x["sigma"]}});
          }
        }
        heap_verification(e, chosen->name == "shape" ? "clump fit on every fold"
                                                     : "size distribution fit on every fold");
      }
    } else {
      d.verification["skipped"] =
          "our DEM has no " + chosen->name + " piece yet (sim/); the fit above is not rerun";
    }
  }
  d.evidence["rule"] = fmt::format(
      "significant: held-out chi2 down by >= {:.0f} %, that reduction >= {:g} standard errors of "
      "its per-datum spread (heap candidates: the fall of each datum's held-out distance "
      "sqrt(chi2), weighted by its inverse noise-model variance, and the DEM at the extension "
      "fitted on every fold passes the heap test at p >= {:g}), BIC down by >= {:g}, and the "
      "extension's 95 % interval excludes its "
      "off value; folds are whole conditions (a drop height, a roll slope, a tilt repeat)",
      100 * opt.min_gain, opt.min_sigma, opt.explains_p, opt.min_bic);
  return d;
}

std::vector<DiagnosedValue> DiagnosedValues(const json& card) {
  std::vector<DiagnosedValue> out;
  if (!card.is_object() || !card.contains("provenance")) return out;
  for (const auto& [key, prov] : card["provenance"].items()) {
    if (!prov.is_object() || prov.value("source", "") != "diagnosed") continue;
    const auto d1 = key.find('.'), d2 = key.find('.', d1 + 1);
    if (d1 == std::string::npos || d2 == std::string::npos) continue;
    out.push_back(
        {key, key.substr(0, d1), key.substr(d1 + 1, d2 - d1 - 1), key.substr(d2 + 1), prov});
  }
  return out;
}

json ExtendedCard(const json& fitted, const json& diagnosis_card, const std::string& file) {
  json card = fitted;
  if (!card.contains("provenance")) card["provenance"] = json::object();
  for (const auto& [key, section, name, field, prov] : DiagnosedValues(diagnosis_card)) {
    if (section == "materials") {
      const json& m = diagnosis_card["materials"][name];
      // A clump's shape is one object (kind, diameter, height): put whole.
      const std::string top = field.substr(0, field.find('.'));
      if (!m.contains(top))
        throw InputError(file, fmt::format("'{}' has a provenance but no value", key));
      card["materials"][name][top] = m[top];
      card["provenance"][key] = prov;
      continue;
    }
    if (section != "pairs") continue;
    if (!diagnosis_card["pairs"].contains(name) || !diagnosis_card["pairs"][name].contains(field))
      throw InputError(file, fmt::format("'{}' has a provenance but no value", key));
    const auto dash = name.find('-');
    std::string k = name;
    const std::string flipped = name.substr(dash + 1) + "-" + name.substr(0, dash);
    if (!card["pairs"].contains(k) && card["pairs"].contains(flipped)) k = flipped;
    card["pairs"][k][field] = diagnosis_card["pairs"][name][field];
    card["provenance"][fmt::format("pairs.{}.{}", k, field)] = prov;
  }
  try {
    sim::MaterialCard::FromJson(card, file);
  } catch (const InputError& e) {
    throw InputError(
        file, fmt::format("the fitted card extended by the diagnosis does not hold: {}", e.what()));
  }
  return card;
}

}  // namespace burdencal::calib
