// The heap calibration: see calibration.h.
#include "burdencal/calib/calibration.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "burdencal/calib/campaign.h"
#include "burdencal/calib/design.h"
#include "burdencal/calib/gaussian_process.h"
#include "burdencal/io/error.h"

using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace burdencal::calib {

bool FitOptions::IsValid(std::string* error) const {
  if (budget < 1) return *error = "--budget must be >= 1", false;
  if (threads < 1 || threads > 256) return *error = "--threads must be in [1, 256]", false;
  if (verify_seeds < 3 || verify_seeds > 50) return *error = "--seeds must be in [3, 50]", false;
  if (seed_repeats < 2) return *error = "seed_repeats must be >= 2", false;
  if (seed_repeats_porosity < seed_repeats)
    return *error = "seed_repeats_porosity must be >= seed_repeats", false;
  if (validation_seeds_porosity < 3 || validation_seeds_porosity > 50)
    return *error = "validation_seeds_porosity must be in [3, 50]", false;
  if (initial_points < 0) return *error = "initial_points must be >= 0", false;
  if (!(min_seed_sd_porosity > 0)) return *error = "min_seed_sd_porosity must be > 0", false;
  if (!(porosity_tolerance > 0)) return *error = "porosity_tolerance must be > 0", false;
  if (!(mismatch_p > 0 && mismatch_p < 1)) return *error = "mismatch_p must be in (0, 1)", false;
  if (scratch.empty()) return *error = "a scratch folder is needed", false;
  return true;
}

int FitSummary::ExitCode() const {
  if (status == "converged" || status == "ambiguous") return 0;
  if (status == "mismatch") return 5;
  return status == "budget_spent" ? 3 : 4;
}

json FitSummary::ToJson() const {
  return {
      {"format", "burdencal.fit/1"},
      {"status", status},
      {"message", message},
      {"params", params},
      {"n_dem_runs", n_dem_runs},
      {"n_dem_runs_reused", n_dem_runs_reused},
      {"n_campaign_runs", n_campaign_runs},
      {"targets", targets},
      {"verified", verified},
      {"brackets", brackets},
      {"seed_noise_deg", seed_noise_deg},
      {"seed_noise_porosity", seed_noise_porosity > 0 ? json(seed_noise_porosity) : json()},
      {"seed_noise_dof", seed_noise_dof},
      {"seed_noise_porosity_dof", seed_noise_porosity > 0 ? json(seed_noise_porosity_dof) : json()},
      {"surrogate", surrogate},
      {"identifiability", identifiability},
      {"validation", validation},
      {"wall_s", wall_s}};
}

std::string FitSummary::BriefReport() const {
  std::string s = fmt::format("fit: {} ({} new DEM runs, {} reused, {:.0f} s): {}\n", status,
                              n_dem_runs, n_dem_runs_reused, wall_s, message);
  for (const auto& [name, v] : params.items())
    s += fmt::format("  {:<34} {:.4f} ± {:.4f}  [{:.4f}, {:.4f}]\n", name, v["value"].get<double>(),
                     v["u"].is_number() ? v["u"].get<double>() : NAN, v["lo"].get<double>(),
                     v["hi"].get<double>());
  for (const auto& [id, v] : verified.items())
    s += fmt::format("  {:<34} DEM {:.2f} ± {:.2f} deg (n = {}) vs measured {:.2f} deg\n", id,
                     v["angle_deg_mean"].get<double>(), v["angle_deg_sd"].get<double>(),
                     v["n_seeds"].get<int>(), targets[id]["angle_deg"].get<double>());
  for (const auto& [id, v] : verified.items())
    if (v.contains("porosity_mean") && targets[id].contains("porosity"))
      s += fmt::format("  {:<34} DEM porosity {:.4f} ± {:.4f} vs measured {:.4f} ± {:.4f}\n", id,
                       v["porosity_mean"].get<double>(), v["porosity_sd"].get<double>(),
                       targets[id]["porosity"]["value"].get<double>(),
                       targets[id]["porosity"]["u"].get<double>());
  return s;
}

namespace {

// What a heap target compares: the photo's angle, or the beakers' porosity.
enum class Quantity { kAngle, kPorosity };

// Run r's value of q for heap h, NaN when the run has none: its angle, or the porosity of the
// boxes h's beakers stand for (HeapExperiment::PorosityOfRun).
double RunValue(const RunRecord& r, const HeapExperiment& h, Quantity q) {
  const json& o = r.observables;
  if (!r.ok()) return NAN;
  if (q == Quantity::kAngle)
    return o.contains("angle_deg") && o["angle_deg"].is_number() ? o["angle_deg"].get<double>()
                                                                 : NAN;
  return h.PorosityOfRun(o);
}

// Requests DEM runs through the database and keeps the counts and the progress line.
class Runner {
 public:
  Runner(const CalibrationProblem& p, RunDatabase& db, const FitOptions& o, FitSummary* s)
      : p_(p), db_(db), o_(o), s_(s), t0_(Clock::now()) {}
  int requested() const { return requested_; }
  // The surrogate's data: the database's campaign runs, then the runs this fit has requested,
  // in order. (Runs of other fits in the same database are not used, so a resumed fit retraces
  // an uninterrupted one exactly.)
  const std::vector<RunRecord>& sequence() const { return sequence_; }
  void AddCampaignRuns() {
    for (const auto& r : db_.runs())
      if (r.inputs.value("origin", "") == "campaign")
        in_sequence_.insert(r.key), sequence_.push_back(r), ++campaign_;
  }
  int campaign_runs() const { return campaign_; }
  int remaining() const { return o_.budget - requested_; }
  // The runs the progress lines count to: the budget when something is fitted (0 when not),
  // plus the validating heaps' fillings, which run outside the budget (`validate`).
  void Plan(int fit_runs, int validation_runs) { planned_ = fit_runs + validation_runs; }
  std::string best = "none yet";

  RunRecord Run(const HeapExperiment& h, const Eigen::VectorXd& values, uint64_t seed,
                const char* stage) {
    const json in = HeapRunInputs(p_, h, values, seed);
    const std::string key = RunKey(in, kHeapDemVersion);
    ++requested_;
    if (const RunRecord* r = db_.Find(key)) {
      ++s_->n_dem_runs_reused;
      // Once in the surrogate's data however often asked for: two heaps of one run id (a
      // condition and a repeat held out of it) ask for the same runs.
      if (in_sequence_.insert(key).second) sequence_.push_back(*r);
      Report(stage, h, *r, true);
      return *r;
    }
    const RunRecord rec = ExecuteRun(in, o_.threads, o_.scratch);
    db_.Add(rec);
    in_sequence_.insert(key);
    sequence_.push_back(rec);
    ++s_->n_dem_runs;
    new_wall_ += rec.wall_s;
    Report(stage, h, rec, false);
    return rec;
  }

  void Say(const std::string& line) const {
    if (o_.progress) o_.progress(line);
  }

 private:
  void Report(const char* stage, const HeapExperiment& h, const RunRecord& r, bool reused) {
    if (!o_.progress) return;
    const double per_run = s_->n_dem_runs ? new_wall_ / s_->n_dem_runs : 0;
    const double porosity = h.has_porosity ? RunValue(r, h, Quantity::kPorosity) : NAN;
    const std::string what =
        r.ok() ? fmt::format("angle {:.2f} deg", r.observables.value("angle_deg", 0.0)) +
                     (std::isfinite(porosity) ? fmt::format(", porosity {:.4f}", porosity) : "")
               : "failed: " + r.reason;
    o_.progress(fmt::format(
        "fit: run {}/{} ({}) {} seed {}: {}{}; best so far {}; {:.0f} s elapsed, ETA ≤ {:.0f} s",
        requested_, planned_, stage, h.id, r.seed, what,
        reused ? " (reused)" : fmt::format(" ({:.1f} s)", r.wall_s), best,
        std::chrono::duration<double>(Clock::now() - t0_).count(),
        per_run * std::max(0, planned_ - requested_)));
  }
  const CalibrationProblem& p_;
  RunDatabase& db_;
  const FitOptions& o_;
  FitSummary* s_;
  Clock::time_point t0_;
  int requested_ = 0;
  int planned_ = 0;
  double new_wall_ = 0;
  std::vector<RunRecord> sequence_;
  std::set<std::string> in_sequence_;
  int campaign_ = 0;
};

Eigen::VectorXd UnitOf(const CalibrationProblem& p, const json& params) {
  Eigen::VectorXd u(p.free.size());
  for (size_t i = 0; i < p.free.size(); ++i)
    u[i] = (params.at(p.free[i].name).get<double>() - p.free[i].lo) / (p.free[i].hi - p.free[i].lo);
  return u;
}

struct HeapData {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
};

// Every finished run of heap h among `runs` that gives q.
HeapData DataOf(const CalibrationProblem& p, const std::vector<RunRecord>& runs,
                const HeapExperiment& h, Quantity q = Quantity::kAngle) {
  std::vector<Eigen::VectorXd> xs;
  std::vector<double> ys;
  for (const auto& r : runs) {
    if (!r.ok() || r.inputs["experiment"]["id"] != h.RunId()) continue;
    const double y = RunValue(r, h, q);
    if (std::isfinite(y)) xs.push_back(UnitOf(p, r.inputs["params"])), ys.push_back(y);
  }
  HeapData d;
  d.X.resize(xs.size(), p.free.size());
  d.y.resize(ys.size());
  for (size_t i = 0; i < xs.size(); ++i) d.X.row(i) = xs[i].transpose(), d.y[i] = ys[i];
  return d;
}

// Pooled seed-to-seed variance of q over groups of runs of one heap at the same point.
double SeedVariance(const std::vector<RunRecord>& runs,
                    const std::vector<const HeapExperiment*>& heaps, Quantity q, int* dof) {
  std::map<std::string, std::vector<double>> groups;
  for (const auto& r : runs)
    for (const auto* h : heaps)
      if (r.ok() && r.inputs["experiment"]["id"] == h->RunId()) {
        const double y = RunValue(r, *h, q);
        if (std::isfinite(y)) groups[h->RunId() + r.inputs["params"].dump()].push_back(y);
      }
  double ss = 0;
  *dof = 0;
  for (const auto& [k, v] : groups) {
    if (v.size() < 2) continue;
    double m = 0;
    for (double a : v) m += a / v.size();
    for (double a : v) ss += (a - m) * (a - m);
    *dof += static_cast<int>(v.size()) - 1;
  }
  return *dof ? ss / *dof : 0;
}

// Ceres residual block over the surrogate: the misfit's weighted residuals at x (unit cube).
struct SurrogateResiduals {
  const MisfitModel* model;
  int d;
  bool operator()(double const* const* x, double* r) const {
    const Eigen::VectorXd res = model->Residuals(Eigen::Map<const Eigen::VectorXd>(x[0], d));
    for (int k = 0; k < res.size(); ++k) r[k] = res[k];
    return true;
  }
};

// Polishes x on the surrogate with Ceres; fills the covariance of x (unit cube) when it is
// computable (full rank).
Eigen::VectorXd Polish(const MisfitModel& model, const Eigen::VectorXd& x0, bool move,
                       Eigen::MatrixXd* cov, bool* cov_ok) {
  const int d = static_cast<int>(x0.size()), m = model.observables();
  std::vector<double> x(x0.data(), x0.data() + d);
  ceres::Problem problem;
  auto* dyn = new ceres::DynamicNumericDiffCostFunction<SurrogateResiduals>(
      new SurrogateResiduals{&model, d});
  dyn->AddParameterBlock(d);
  dyn->SetNumResiduals(m);
  problem.AddResidualBlock(dyn, nullptr, x.data());
  for (int i = 0; i < d; ++i) {
    problem.SetParameterLowerBound(x.data(), i, 0.0);
    problem.SetParameterUpperBound(x.data(), i, 1.0);
  }
  ceres::Solver::Options opts;
  opts.max_num_iterations = move ? 50 : 0;
  opts.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, &problem, &summary);
  Eigen::VectorXd out = Eigen::Map<Eigen::VectorXd>(x.data(), d);
  if (model.MeanMisfit(out) > model.MeanMisfit(x0)) out = x0;  // never worse than the start
  std::copy(out.data(), out.data() + d, x.data());
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.null_space_rank = -1;
  co.min_reciprocal_condition_number = 1e-10;
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> blocks = {{x.data(), x.data()}};
  *cov_ok = false;
  // A covariance needs at least as many residuals as parameters.
  if (m >= d && covariance.Compute(blocks, &problem)) {
    cov->resize(d, d);
    *cov_ok = covariance.GetCovarianceBlock(x.data(), x.data(), cov->data());
    if (*cov_ok) {
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(*cov);
      *cov_ok = es.eigenvalues().minCoeff() > 0 && es.eigenvalues().maxCoeff() < 1e6;
    }
  }
  return out;
}

}  // namespace

FitSummary Calibrate(const CalibrationProblem& p, RunDatabase& db, const FitOptions& o) {
  const auto t0 = Clock::now();
  FitSummary s;
  std::string err;
  if (!o.IsValid(&err)) throw InputError(p.manifest, err);
  Runner runner(p, db, o, &s);
  runner.AddCampaignRuns();
  s.n_campaign_runs = runner.campaign_runs();
  const int d = static_cast<int>(p.free.size());
  std::vector<const HeapExperiment*> fitted, validating;
  for (const auto& h : p.heaps) {
    if (h.fitted && !h.measured)
      throw InputError(h.media, "heap '" + h.id + "' cannot be fitted: " + h.error);
    if (h.fitted)
      fitted.push_back(&h);
    else if (h.measured && h.n_particles > 0)  // a heap without its count is not simulated
      validating.push_back(&h);
  }
  // A validating heap beside beakers is filled validation_seeds_porosity times (FitOptions).
  auto validation_seeds = [&](const HeapExperiment& h) {
    return h.has_porosity ? std::max(o.verify_seeds, o.validation_seeds_porosity) : o.verify_seeds;
  };
  int validation_runs = 0;
  for (const auto* h : validating) validation_runs += validation_seeds(*h);
  runner.Plan(d > 0 && !fitted.empty() ? o.budget : 0, validation_runs);
  // The fitted heaps whose porosity the lab measured: each a second target.
  std::vector<const HeapExperiment*> porous;
  for (const auto* h : fitted)
    if (h->has_porosity) porous.push_back(h);
  const int n_angle = static_cast<int>(fitted.size()), n_por = static_cast<int>(porous.size());
  for (const auto* h : fitted)
    s.targets[h->id] = {{"angle_deg", h->angle_deg},
                        {"angle_u_deg", h->angle_u_deg},
                        {"angle_left_deg", h->angle_left_deg},
                        {"angle_right_deg", h->angle_right_deg},
                        {"profile", h->profile.ToJson()},
                        {"photos", h->repeat_ids},
                        {"photos_angle_deg", h->repeat_angle_deg},
                        {"photos_angle_u_deg", h->repeat_angle_u_deg},
                        {"experiment", h->ExperimentJson()}};
  for (const auto* h : porous)
    s.targets[h->id]["porosity"] = {{"value", h->porosity},
                                    {"u", h->porosity_u},
                                    {"box", h->PorosityBoxJson()},
                                    {"n_heaps", h->porosity_repeats}};
  auto finish = [&](const Eigen::VectorXd& values) {
    s.card = p.CardAt(values);
    s.card["provenance"] = p.provenance;
    s.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  };
  // Runs `n_seeds` heaps of `h` at `values`; fills the verified entry.
  auto verify = [&](const HeapExperiment& h, const Eigen::VectorXd& values, uint64_t seed0,
                    const char* stage, int n_seeds) {
    std::vector<double> a, views, views_u, por;
    std::vector<std::vector<double>> prof;
    for (int j = 0; j < n_seeds; ++j) {
      const RunRecord r = runner.Run(h, values, seed0 + j, stage);
      if (!r.ok()) continue;
      a.push_back(r.observables["angle_deg"]);
      const double porosity = h.has_porosity ? RunValue(r, h, Quantity::kPorosity) : NAN;
      if (std::isfinite(porosity)) por.push_back(porosity);
      for (const auto& w : r.observables.value("views", json::array()))
        if (w.contains("angle_deg") && w["angle_deg"].is_number()) {
          views.push_back(w["angle_deg"]);
          if (w.contains("angle_u_deg") && w["angle_u_deg"].is_number())
            views_u.push_back(w["angle_u_deg"]);
        }
      std::vector<double> hv;
      for (const auto& v : r.observables["profile"]["h_mm"])
        hv.push_back(v.is_number() ? v.get<double>() : NAN);
      prof.push_back(hv);
    }
    json v = {{"n_seeds", a.size()}, {"params", p.ParamsJson(values)}};
    if (a.size() < 2) return v;
    double m = 0, ss = 0;
    for (double x : a) m += x / a.size();
    for (double x : a) ss += (x - m) * (x - m);
    const double sd = std::sqrt(ss / (a.size() - 1));
    RadialProfile mean_prof;
    mean_prof.r_mm = h.profile.r_mm;
    for (size_t b = 0; b < h.profile.r_mm.size(); ++b) {
      double sum = 0;
      int n = 0;
      for (const auto& pr : prof)
        if (b < pr.size() && std::isfinite(pr[b])) sum += pr[b], ++n;
      mean_prof.h_mm.push_back(n ? sum / n : NAN);
    }
    const double rms = ProfileRmsMm(mean_prof, h.profile);
    // One photo is one view of one filling: its spread about the mean is that of single views
    // over seeds and azimuths (seed and view noise), which the diagnosis's heap test needs.
    double vm = 0, vss = 0;
    for (double x : views) vm += x / views.size();
    for (double x : views) vss += (x - vm) * (x - vm);
    if (views.size() >= 2)
      v["view_angle_sd_deg"] = std::sqrt(vss / (views.size() - 1)), v["n_views"] = views.size();
    // The views' own regression u (root mean square): the part of that spread the operator
    // adds, which a photo's own u replaces.
    double uu = 0;
    for (double x : views_u) uu += x * x / views_u.size();
    if (!views_u.empty()) v["view_angle_u_deg"] = std::sqrt(uu);
    v.update({{"angle_deg_mean", m},
              {"angle_deg_sd", sd},
              {"angle_deg_se", sd / std::sqrt(a.size())},
              {"angles_deg", a},
              {"residual_deg", m - h.angle_deg},
              {"profile_rms_mm", std::isfinite(rms) ? json(rms) : json()},
              {"profile", mean_prof.ToJson()}});
    if (por.size() >= 2) {
      double pm = 0, pss = 0;
      for (double x : por) pm += x / por.size();
      for (double x : por) pss += (x - pm) * (x - pm);
      const double psd = std::sqrt(pss / (por.size() - 1));
      v.update({{"porosity_mean", pm},
                {"porosity_sd", psd},
                {"porosity_se", psd / std::sqrt(por.size())},
                {"porosities", por},
                {"porosity_residual", pm - h.porosity}});
    }
    return v;
  };
  auto validate = [&](const Eigen::VectorXd& values) {
    for (const auto* h : validating) {
      json v = verify(*h, values, 5000, "validation", validation_seeds(*h));
      v["angle_measured_deg"] = h->angle_deg;
      v["experiment"] = h->ExperimentJson();
      v["photos"] = h->repeat_ids;
      v["photos_angle_deg"] = h->repeat_angle_deg;
      v["photos_angle_u_deg"] = h->repeat_angle_u_deg;
      if (h->has_porosity)
        v["porosity_measured"] = {{"value", h->porosity},
                                  {"u", h->porosity_u},
                                  {"box", h->PorosityBoxJson()},
                                  {"n_heaps", h->porosity_repeats}};
      s.validation[h->id] = v;
    }
  };

  if (d == 0 || fitted.empty()) {
    // Nothing to fit: the card as given is validated on the heaps.
    const Eigen::VectorXd none = p.Values(Eigen::VectorXd::Constant(d, 0.5));
    validate(none);
    s.status = fitted.empty() && d > 0 ? "failed" : "converged";
    s.message = d == 0 ? "nothing is free: the card was validated on the heaps"
                       : "no heap experiment depends on the free parameters";
    finish(none);
    return s;
  }

  // 1. Design: Latin hypercube, then repeats at the centre (the seed noise).
  const int n0 = o.initial_points > 0 ? o.initial_points : 2 * d + 3;
  const Eigen::MatrixXd design = LatinHypercube(n0, d, 1);
  std::vector<Eigen::VectorXd> points;
  std::vector<uint64_t> seeds;
  for (int i = 0; i < n0; ++i) points.push_back(design.row(i).transpose()), seeds.push_back(1 + i);
  const int repeats = n_por ? o.seed_repeats_porosity : o.seed_repeats;
  for (int j = 0; j < repeats; ++j)
    points.push_back(Eigen::VectorXd::Constant(d, 0.5)), seeds.push_back(1000 + j);
  if (static_cast<int>(points.size() * fitted.size()) > o.budget)
    throw InputError(
        p.manifest,
        fmt::format("--budget {} is below the start design ({} runs: {} points + {} "
                    "seed repeats, for {} heap(s))",
                    o.budget, points.size() * fitted.size(), n0, repeats, fitted.size()));
  runner.Say(
      fmt::format("fit: {} free parameter(s), {} heap(s) to fit, budget {} DEM runs; start "
                  "design {} points + {} seed repeats",
                  d, fitted.size(), o.budget, n0, repeats));
  for (size_t i = 0; i < points.size(); ++i)
    for (const auto* h : fitted) runner.Run(*h, p.Values(points[i]), seeds[i], "design");

  Eigen::VectorXd x_star = Eigen::VectorXd::Constant(d, 0.5), last_verified;
  std::vector<GaussianProcess> gps(fitted.size());
  std::vector<int> prior_of;
  for (int i = 0; i < d; ++i)
    if (p.free[i].has_prior) prior_of.push_back(i);
  // Observables: the angles [0, n_angle), the porosities [n_angle, n_angle + n_por), then one
  // pseudo-observable per measured prior (its "prediction" is the parameter itself, exactly).
  const int n_heap_obs = n_angle + n_por;
  const int n_obs = n_heap_obs + static_cast<int>(prior_of.size());
  Eigen::VectorXd targets(n_obs), noise(n_obs);
  for (size_t j = 0; j < prior_of.size(); ++j) {
    const auto& f = p.free[prior_of[j]];
    targets[n_heap_obs + j] = f.prior_value;
    noise[n_heap_obs + j] = f.prior_u * f.prior_u;
  }
  std::vector<GaussianProcess> gps_por(porous.size());
  double seed_var = 0;
  int seed_dof = 0;
  bool verified_ok = false;
  bool just_missed = false;  // the last iteration's verification missed a target
  for (int it = 0;; ++it) {
    // 2. Surrogates.
    seed_var = std::max(SeedVariance(runner.sequence(), fitted, Quantity::kAngle, &seed_dof),
                        o.min_seed_sd_deg * o.min_seed_sd_deg);
    s.seed_noise_deg = std::sqrt(seed_var);
    s.seed_noise_dof = seed_dof;
    int por_dof = 0;
    const double seed_var_por =
        n_por ? std::max(SeedVariance(runner.sequence(), porous, Quantity::kPorosity, &por_dof),
                         o.min_seed_sd_porosity * o.min_seed_sd_porosity)
              : 0.0;
    if (n_por) s.seed_noise_porosity = std::sqrt(seed_var_por), s.seed_noise_porosity_dof = por_dof;
    s.surrogate = {{"kind", "gaussian_process/matern52-ard, constant mean, seed-noise nugget"}};
    std::vector<double> noise_angle(n_angle, 0.0);
    for (size_t k = 0; k < fitted.size(); ++k) {
      const HeapData data = DataOf(p, runner.sequence(), *fitted[k]);
      if (data.y.size() < 3) {
        s.status = "failed";
        s.message = fmt::format("heap '{}': fewer than 3 DEM runs finished (see burdencal runs)",
                                fitted[k]->id);
        finish(p.Values(x_star));
        return s;
      }
      GaussianProcessOptions go;
      go.noise_variance = seed_var;
      gps[k].Fit(data.X, data.y, go);
      const LeaveOneOut loo = gps[k].LeaveOneOutReport();
      s.surrogate["heaps"][fitted[k]->id] = {{"n_runs", data.y.size()},
                                             {"loo_rmse_deg", loo.rmse},
                                             {"loo_q2", loo.q2},
                                             {"noise_sd_deg", std::sqrt(gps[k].noise_variance())}};
      if (d == 1) {
        // The surrogate along its one parameter (for plots and for judging its fit).
        json curve = json::array();
        for (int q = 0; q <= 40; ++q) {
          double m, v;
          gps[k].Predict(Eigen::VectorXd::Constant(1, q / 40.0), &m, &v);
          curve.push_back({{p.free[0].name, p.Values(Eigen::VectorXd::Constant(1, q / 40.0))[0]},
                           {"angle_deg", m},
                           {"sd_deg", std::sqrt(v)}});
        }
        s.surrogate["heaps"][fitted[k]->id]["curve"] = curve;
      }
      s.surrogate["heaps"][fitted[k]->id]["warp_a"] = gps[k].warp_a();
      s.surrogate["heaps"][fitted[k]->id]["warp_b"] = gps[k].warp_b();
      s.surrogate["heaps"][fitted[k]->id]["length_scales"] = gps[k].kernel().length_scales;
      s.surrogate["loo_rmse_deg"] = loo.rmse;
      s.surrogate["loo_q2"] = loo.q2;
      targets[k] = fitted[k]->angle_deg;
      // Each photographed heap is one realisation: its seed noise adds to the measurement's,
      // and n repeats average both. The seed noise is the GP's own when that is larger: the
      // repeats measure it at the centre only, and a heap's scatter varies over the box (a
      // 500-cone heap's angle: sd 0.24° at aspect 0.725, 0.82° near 0.45).
      noise_angle[k] = std::max(seed_var, gps[k].noise_variance());
      noise[k] = (fitted[k]->angle_u_deg * fitted[k]->angle_u_deg + noise_angle[k]) /
                 fitted[k]->repeat_ids.size();
    }
    // The porosities: a GP each on the runs' box porosity, the pooled seed variance its nugget;
    // the beakers of `porosity_repeats` heaps average their own u and the seed noise.
    bool por_ok = true;
    std::vector<double> noise_por(n_por, 0.0);
    for (int k = 0; k < n_por; ++k) {
      const HeapExperiment& h = *porous[k];
      const HeapData data = DataOf(p, runner.sequence(), h, Quantity::kPorosity);
      if (data.y.size() < 3) {
        por_ok = false;
        s.status = "failed";
        s.message =
            fmt::format("heap '{}': fewer than 3 DEM runs gave the porosity of its box", h.id);
        break;
      }
      GaussianProcessOptions go;
      go.noise_variance = seed_var_por;
      gps_por[k].Fit(data.X, data.y, go);
      const LeaveOneOut loo = gps_por[k].LeaveOneOutReport();
      s.surrogate["heaps"][h.id]["porosity"] = {
          {"n_runs", data.y.size()},
          {"loo_rmse", loo.rmse},
          {"loo_q2", loo.q2},
          {"noise_sd", std::sqrt(gps_por[k].noise_variance())},
          {"length_scales", gps_por[k].kernel().length_scales}};
      targets[n_angle + k] = h.porosity;
      // The GP's own noise, at least the repeats' variance: three repeats at one point
      // estimate a variance only to a factor of about three (a 500-cone heap's axis box: 0.0037
      // from the repeats, 0.0069 from the GP over 30 runs).
      const double var_por = std::max(seed_var_por, gps_por[k].noise_variance());
      noise_por[k] = var_por;
      noise[n_angle + k] = (h.porosity_u * h.porosity_u + var_por) / h.porosity_repeats;
    }
    if (!por_ok) {
      finish(p.Values(x_star));
      return s;
    }
    auto predict = [&](const Eigen::VectorXd& x, Eigen::VectorXd* m, Eigen::VectorXd* v) {
      m->resize(n_obs), v->resize(n_obs);
      for (int k = 0; k < n_angle; ++k) gps[k].Predict(x, &(*m)[k], &(*v)[k]);
      for (int k = 0; k < n_por; ++k) gps_por[k].Predict(x, &(*m)[n_angle + k], &(*v)[n_angle + k]);
      const Eigen::VectorXd values = p.Values(x);
      for (size_t j = 0; j < prior_of.size(); ++j)
        (*m)[n_heap_obs + j] = values[prior_of[j]], (*v)[n_heap_obs + j] = 0;
    };
    const MisfitModel model(predict, targets, noise);
    // Where runs of the fitted heaps failed (a jammed funnel, a heap too flat to read), with
    // the chance that a run there finishes (FeasibleProbability; 1 without failures).
    std::vector<Eigen::VectorXd> ran_ok, ran_failed;
    for (const auto& r : runner.sequence())
      for (const auto* h : fitted)
        if (r.inputs["experiment"]["id"] == h->RunId())
          (r.ok() ? ran_ok : ran_failed).push_back(UnitOf(p, r.inputs["params"]));
    // 4. Fit on the surrogate: DIRECT-L, BOBYQA, then Ceres.
    // The misfit adds -2 ln P(a run finishes) (0 without failures): the surrogate misfit
    // weighs its residuals by its own variance, so a region where runs failed, which no datum
    // constrains, looks as good as a fit, and the optimum went there (a table friction fitted
    // to photos steeper than any DEM heap ended at mu_s 0.06, where the heaps were too flat to
    // read, instead of at its upper bound).
    auto penalised = [&](const Eigen::VectorXd& x) {
      return model.MeanMisfit(x) - 2 * std::log(FeasibleProbability(x, ran_ok, ran_failed));
    };
    // Once verified, the result is the verified point: the last pass only adds the
    // verification runs to the surrogate's report and the uncertainty.
    double chi2 = 0;
    if (!verified_ok) x_star = MinimiseOnCube(penalised, d, 400, &chi2);
    Eigen::MatrixXd cov;
    bool cov_ok = false;
    const Eigen::VectorXd x_start = verified_ok ? last_verified : x_star;
    x_star = Polish(model, x_start, !verified_ok, &cov, &cov_ok);
    if (penalised(x_star) > penalised(x_start)) x_star = x_start;  // the polish left the data
    chi2 = model.MeanMisfit(x_star);
    const Eigen::VectorXd values = p.Values(x_star);
    runner.best = fmt::format("{} (chi2 {:.2f})", p.ParamsJson(values).dump(), chi2);
    // Uncertainty and identifiability.
    json params = json::object();
    Eigen::VectorXd u = Eigen::VectorXd::Constant(d, NAN);
    if (cov_ok)
      for (int i = 0; i < d; ++i) u[i] = std::sqrt(cov(i, i)) * (p.free[i].hi - p.free[i].lo);
    // The valley: points whose surrogate misfit is within 1 of the minimum (Δχ² = 1).
    const Eigen::MatrixXd probe = LatinHypercube(d == 1 ? 401 : 2000, d, 7, 1);
    std::vector<std::pair<double, Eigen::VectorXd>> valley;
    Eigen::VectorXd vlo = x_star, vhi = x_star;
    for (int i = 0; i < probe.rows(); ++i) {
      const double c = model.MeanMisfit(probe.row(i).transpose());
      if (c <= chi2 + 1) {
        valley.emplace_back(c, probe.row(i).transpose());
        vlo = vlo.cwiseMin(probe.row(i).transpose());
        vhi = vhi.cwiseMax(probe.row(i).transpose());
      }
    }
    std::sort(valley.begin(), valley.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    json vj = json::array();
    for (size_t i = 0; i < valley.size() && i < 20; ++i)
      vj.push_back(
          {{"params", p.ParamsJson(p.Values(valley[i].second))}, {"chi2", valley[i].first}});
    json corr = json::array();
    double max_corr = 0;
    Eigen::MatrixXd C = Eigen::MatrixXd::Identity(d, d);
    if (cov_ok) {
      for (int i = 0; i < d; ++i)
        for (int j = 0; j < d; ++j) C(i, j) = cov(i, j) / std::sqrt(cov(i, i) * cov(j, j));
    } else if (valley.size() > 3) {
      // Without a covariance (fewer observables than parameters) the valley's own correlation.
      Eigen::MatrixXd V(valley.size(), d);
      for (size_t i = 0; i < valley.size(); ++i) V.row(i) = valley[i].second.transpose();
      const Eigen::MatrixXd c = V.rowwise() - V.colwise().mean();
      const Eigen::MatrixXd S = c.transpose() * c;
      for (int i = 0; i < d; ++i)
        for (int j = 0; j < d; ++j) C(i, j) = S(i, j) / std::sqrt(S(i, i) * S(j, j));
    }
    for (int i = 0; i < d; ++i) {
      corr.push_back(json::array());
      for (int j = 0; j < d; ++j) {
        corr.back().push_back(C(i, j));
        if (i != j) max_corr = std::max(max_corr, std::abs(C(i, j)));
      }
    }
    const bool ambiguous = d >= 2 && (!cov_ok || max_corr > 0.9);
    s.identifiability = {
        {"correlation", corr},
        {"valley", vj},
        {"valley_rule", "surrogate misfit within 1 of its minimum (delta chi2 = 1)"},
        {"ambiguous", ambiguous}};
    // The interval of each parameter: from the optimum along its axis (the others held) to
    // where the misfit has risen by 1 (Δχ² = 1, a 1σ interval). u is the larger of the local
    // covariance and half that interval, so a flat misfit (the angle insensitive to the
    // parameter there) cannot report a small u from a local slope.
    Eigen::VectorXd ilo = x_star, ihi = x_star;
    for (int i = 0; i < d; ++i) {
      for (int dir : {-1, 1}) {
        Eigen::VectorXd x = x_star;
        for (int k = 1; k <= 500; ++k) {
          const double xi = x_star[i] + dir * k * 0.002;
          if (xi < 0 || xi > 1) break;
          x[i] = xi;
          if (model.MeanMisfit(x) > chi2 + 1) break;
          (dir < 0 ? ilo : ihi)[i] = xi;
        }
      }
      const double half = 0.5 * (ihi[i] - ilo[i]) * (p.free[i].hi - p.free[i].lo);
      u[i] = std::isfinite(u[i]) ? std::max(u[i], half) : half;
    }
    for (int i = 0; i < d; ++i) {
      const auto& f = p.free[i];
      params[f.name] = {{"value", values[i]},
                        {"u", std::isfinite(u[i]) ? json(u[i]) : json()},
                        {"lo", f.lo + ilo[i] * (f.hi - f.lo)},
                        {"hi", f.lo + ihi[i] * (f.hi - f.lo)},
                        {"valley_lo", f.lo + vlo[i] * (f.hi - f.lo)},
                        {"valley_hi", f.lo + vhi[i] * (f.hi - f.lo)},
                        {"bounds", {f.lo, f.hi}}};
      if (f.has_prior)
        params[f.name]["prior"] = {
            {"value", f.prior_value}, {"u", f.prior_u}, {"source", "measured by this session"}};
    }
    s.params = params;
    // Right after a missed verification: can any point within the bounds meet the targets?
    const int dof = model.observables() - d;
    const double p_fit = Chi2UpperTail(chi2, dof);  // 1 for dof < 1
    if (just_missed && p_fit < o.mismatch_p) {
      s.status = "mismatch";
      s.message = fmt::format(
          "no point within the bounds reproduces the fitted heaps: at the best one the "
          "surrogate's chi2 is {:.1f} on {} dof (p = {:.2g}), the DEM's verification there "
          "included; `verified` shows what the model misses",
          chi2, dof, p_fit);
      runner.Say("fit: " + s.message);
      break;
    }
    just_missed = false;
    if (verified_ok) {
      s.status = ambiguous ? "ambiguous" : "converged";
      s.message = ambiguous ? "the heaps cannot separate the free parameters: see identifiability"
                            : "the DEM at the fitted point reproduces every fitted heap";
      break;
    }
    // 3. Stop rule, else infill.
    Eigen::VectorXd m, v;
    predict(x_star, &m, &v);
    const double sd_star = std::sqrt(v.head(n_angle).maxCoeff());
    // Sure: each surrogate's sd at the optimum below half its noise sd (the angles' and the
    // porosities' seed noise, each at least the GP's own).
    bool sure_noise = true;
    for (int k = 0; k < n_angle; ++k)
      sure_noise &= std::sqrt(v[k]) < 0.5 * std::sqrt(noise_angle[k]);
    for (int k = 0; k < n_por; ++k)
      sure_noise &= std::sqrt(v[n_angle + k]) < 0.5 * std::sqrt(noise_por[k]);
    const double sd_por_star = n_por ? std::sqrt(v.segment(n_angle, n_por).maxCoeff()) : 0.0;
    double best_data = 1e300;
    for (size_t k = 0; k < fitted.size(); ++k) {
      const HeapData data = DataOf(p, runner.sequence(), *fitted[k]);
      for (int i = 0; i < data.X.rows(); ++i)
        best_data = std::min(best_data, model.MeanMisfit(data.X.row(i).transpose()));
    }
    // Where runs of the fitted heaps failed, the EI is weighed by the chance that a run there
    // finishes.
    double neg_ei = 0;
    const Eigen::VectorXd x_ei = MinimiseOnCube(
        [&](const Eigen::VectorXd& x) {
          return -model.ExpectedImprovement(x, best_data) *
                 FeasibleProbability(x, ran_ok, ran_failed);
        },
        d, 300, &neg_ei);
    const bool fresh_optimum = last_verified.size() == 0 || (x_star - last_verified).norm() > 1e-3;
    const bool sure = sure_noise || -neg_ei < 1e-2;
    runner.Say(fmt::format(
        "fit: iteration {}: optimum {} chi2 {:.3f}, surrogate sd {:.3f} deg (noise sd {:.3f}){}, "
        "best expected improvement {:.4f}",
        it, p.ParamsJson(values).dump(), chi2, sd_star,
        std::sqrt(*std::max_element(noise_angle.begin(), noise_angle.end())),
        n_por ? fmt::format(", porosity sd {:.4f} (noise sd {:.4f})", sd_por_star,
                            std::sqrt(*std::max_element(noise_por.begin(), noise_por.end())))
              : "",
        -neg_ei));
    if (sure && fresh_optimum) {
      // Bracket the optimum before verifying it: DEM runs on both sides of x* along each axis,
      // within δ = 3u (at least 5 %, at most 25 % of the range), so the local slope of the
      // surrogate, which sets u, comes from runs rather than from an interpolation between
      // distant design points. (Without it the 5000-sphere benchmark had runs at μr 0.012 and
      // 0.279 only and fitted 0.292 ± 0.015 for a truth of 0.25; all verification runs sit at
      // x* and check the angle there, not the slope.)
      Eigen::VectorXd delta(d);
      for (int i = 0; i < d; ++i)
        delta[i] = std::clamp(3 * u[i] / (p.free[i].hi - p.free[i].lo), 0.05, 0.25);
      std::vector<Eigen::MatrixXd> run_points;
      for (const auto* h : fitted) run_points.push_back(DataOf(p, runner.sequence(), *h).X);
      const std::vector<Eigen::VectorXd> brackets = MissingBrackets(run_points, x_star, delta);
      const int bracket_runs = static_cast<int>(brackets.size() * fitted.size());
      if (!brackets.empty() &&
          runner.remaining() >= bracket_runs + o.verify_seeds * static_cast<int>(fitted.size())) {
        json half_width = json::object();
        for (int i = 0; i < d; ++i)
          half_width[p.free[i].name] = delta[i] * (p.free[i].hi - p.free[i].lo);
        runner.Say(fmt::format("fit: {} bracketing point(s) around the optimum (half-width {})",
                               brackets.size(), half_width.dump()));
        for (size_t b = 0; b < brackets.size(); ++b) {
          s.brackets.push_back(
              {{"params", p.ParamsJson(p.Values(brackets[b]))}, {"iteration", it}});
          for (const auto* h : fitted)
            runner.Run(*h, p.Values(brackets[b]), 4000 + 10 * it + b, "bracket");
        }
        continue;
      }
      if (!brackets.empty())
        runner.Say("fit: no budget left to bracket the optimum; verifying it as it stands");
      if (runner.remaining() < o.verify_seeds * static_cast<int>(fitted.size())) {
        s.status = "budget_spent";
        s.message = "the budget ended before the optimum could be verified in the DEM";
        break;
      }
      // The DEM's mean at x* against the target: the difference's σ² is the mean's se² plus
      // the target's own noise (its photos or beakers, each one heap of seed noise), so a fit
      // that balances an angle against a porosity is not failed for the target noise it
      // weighed. (The 500-cone aspect fit with a beaker error balances a 1.2° angle target
      // against the beakers and meets neither within the DEM's se alone.)
      bool all = true;
      for (size_t k = 0; k < fitted.size(); ++k) {
        const HeapExperiment* h = fitted[k];
        const json vr = verify(*h, values, 2000 + 100 * it, "verify", o.verify_seeds);
        s.verified[h->id] = vr;
        if (!vr.contains("angle_deg_mean")) {
          all = false;
          continue;
        }
        const double se = vr["angle_deg_se"].get<double>();
        const double tol = std::max(0.5, 2 * std::sqrt(se * se + noise[k]));
        s.verified[h->id]["tolerance_deg"] = tol;
        s.verified[h->id]["target_sd_deg"] = std::sqrt(noise[k]);
        all &= std::abs(vr["residual_deg"].get<double>()) <= tol;
        if (h->has_porosity) {
          if (!vr.contains("porosity_mean")) {
            all = false;
            continue;
          }
          const int j = n_angle + static_cast<int>(std::find(porous.begin(), porous.end(), h) -
                                                   porous.begin());
          const double pse = vr["porosity_se"].get<double>();
          const double ptol = std::max(o.porosity_tolerance, 2 * std::sqrt(pse * pse + noise[j]));
          s.verified[h->id]["porosity_tolerance"] = ptol;
          s.verified[h->id]["porosity_target_sd"] = std::sqrt(noise[j]);
          all &= std::abs(vr["porosity_residual"].get<double>()) <= ptol;
        }
      }
      last_verified = x_star;
      if (all) {
        verified_ok = true;  // one more pass reports the surrogate with these runs included
        continue;
      }
      runner.Say("fit: the verification missed the target; its runs join the surrogate");
      just_missed = true;
      continue;
    }
    if (runner.remaining() < static_cast<int>(fitted.size())) {
      s.status = "budget_spent";
      s.message = "the budget ended before the stop rule held";
      break;
    }
    for (const auto* h : fitted) runner.Run(*h, p.Values(x_ei), 3000 + it, "infill");
  }
  const Eigen::VectorXd values = p.Values(x_star);
  validate(values);
  finish(values);
  for (int i = 0; i < d; ++i) {
    const auto& f = p.free[i];
    std::string from;
    for (const auto* h : fitted) from += (from.empty() ? "" : ", ") + h->id;
    const json prov = {{"source", "fitted"},
                       {"from", from},
                       {"u", s.params[f.name]["u"]},
                       {"method",
                        "heap calibration: GP surrogate of our DEM heaps, NLopt + Ceres "
                        "(burdencal fit)"}};
    if (f.aspect)
      s.card["provenance"][fmt::format("materials.{}.shape.height_m", f.material)] = prov;
    else if (f.size_width)
      s.card["provenance"][fmt::format("materials.{}.shape.size_distribution", f.material)] = prov;
    else {
      std::string k = f.card_path.substr(1);  // "/pairs/A-B/field" -> "pairs.A-B.field"
      std::replace(k.begin(), k.end(), '/', '.');
      s.card["provenance"][k] = prov;
    }
  }
  return s;
}

}  // namespace burdencal::calib
