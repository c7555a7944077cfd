// calib/: the GP surrogate, the run database, the session's calibration problem and the heap
// fit (issue #11). The CLI tests that run DEM heaps are tagged [calib], not [cli], so that the
// sanitizer build (which runs [unit] and [cli]) does not run tens of heaps ten times slower.
#include <signal.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <thread>
#include <tuple>

#include "burdencal/calib/calibration.h"
#include "burdencal/calib/design.h"
#include "burdencal/calib/gaussian_process.h"
#include "burdencal/calib/run_database.h"
#include "burdencal/calib/shape_kind.h"
#include "burdencal/datasets/side_view.h"
#include "burdencal/sim/liggghts.h"
#include "helpers.h"

using namespace burdencal;
using nlohmann::json;

TEST_CASE("GP: recovers a smooth function through noise, honest variance, leave-one-out",
          "[unit]") {
  // f(x) = 20 + 8 sin(3x) observed with noise sd 0.5 at 25 Latin-hypercube points.
  const Eigen::MatrixXd X = calib::LatinHypercube(25, 1, 3);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0, 0.5);
  Eigen::VectorXd y(25);
  auto f = [](double x) { return 20 + 8 * std::sin(3 * x); };
  for (int i = 0; i < 25; ++i) y[i] = f(X(i, 0)) + g(rng);
  calib::GaussianProcess gp;
  calib::GaussianProcessOptions o;
  o.noise_variance = 0.25;
  gp.Fit(X, y, o);
  double worst = 0, z2 = 0;
  for (int k = 0; k <= 20; ++k) {
    const double x = 0.05 + 0.045 * k;
    double m, v;
    gp.Predict(Eigen::VectorXd::Constant(1, x), &m, &v);
    worst = std::max(worst, std::abs(m - f(x)));
    z2 += (m - f(x)) * (m - f(x)) / v / 21;
  }
  INFO("largest error " << worst << ", mean z^2 " << z2);
  CHECK(worst < 0.6);  // the noise sd is 0.5: the mean must not chase it
  CHECK(z2 < 4);       // the predicted variance covers the errors
  CHECK(gp.noise_variance() >= 0.25);
  const calib::LeaveOneOut loo = gp.LeaveOneOutReport();
  CHECK(loo.rmse > 0.3);  // leave-one-out sees the noise ...
  CHECK(loo.rmse < 0.9);  // ... and little more
  CHECK(loo.q2 > 0.9);
}

TEST_CASE("Latin hypercube: one point per stratum of every axis", "[unit]") {
  const Eigen::MatrixXd X = calib::LatinHypercube(8, 3, 11);
  for (int j = 0; j < 3; ++j) {
    std::vector<int> seen(8, 0);
    for (int i = 0; i < 8; ++i) ++seen[static_cast<int>(X(i, j) * 8)];
    for (int c : seen) CHECK(c == 1);
  }
}

TEST_CASE("bracketing: the fit asks for runs on each side of its optimum that no run covers",
          "[unit]") {
  auto col = [](std::vector<double> v) {
    return Eigen::MatrixXd(Eigen::Map<Eigen::VectorXd>(v.data(), v.size()));
  };
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 0.3), delta = x.array() * 0 + 0.05;
  // Design points far away: both sides, at x -+ delta.
  auto b = calib::MissingBrackets({col({0.1, 0.5, 0.9})}, x, delta);
  REQUIRE(b.size() == 2);
  CHECK(b[0][0] == Approx(0.25));
  CHECK(b[1][0] == Approx(0.35));
  // A run 0.03 below covers the lower side; one 0.01 above (closer than delta / 4) does not.
  b = calib::MissingBrackets({col({0.1, 0.27, 0.31, 0.9})}, x, delta);
  REQUIRE(b.size() == 1);
  CHECK(b[0][0] == Approx(0.35));
  // Every fitted heap must have its bracket: the second heap has none.
  b = calib::MissingBrackets({col({0.27, 0.33}), col({0.1, 0.9})}, x, delta);
  CHECK(b.size() == 2);
  // At the face of the cube only the inner side is bracketed.
  b = calib::MissingBrackets({col({0.5})}, Eigen::VectorXd::Constant(1, 0.01), delta);
  REQUIRE(b.size() == 1);
  CHECK(b[0][0] == Approx(0.06));
  // Two axes: a run beside x along axis 0 but far along axis 1 covers nothing.
  Eigen::MatrixXd X(2, 2);
  X << 0.53, 0.9,  // far along axis 1
      0.5, 0.46;   // below along axis 1, beside x along axis 0
  b = calib::MissingBrackets({X}, Eigen::Vector2d(0.5, 0.5), Eigen::Vector2d(0.05, 0.05));
  REQUIRE(b.size() == 3);
  CHECK(b[0].isApprox(Eigen::Vector2d(0.45, 0.5)));
  CHECK(b[1].isApprox(Eigen::Vector2d(0.55, 0.5)));
  CHECK(b[2].isApprox(Eigen::Vector2d(0.5, 0.55)));
}

TEST_CASE("infill: a region where runs failed is weighed by the chance a run there finishes",
          "[unit]") {
  using V = Eigen::VectorXd;
  auto x = [](double a) { return V::Constant(1, a); };
  const std::vector<V> ok = {x(0.1), x(0.5), x(0.8)};
  // No failed run: every point is feasible, exactly (the fit's infill is then unchanged).
  CHECK(calib::FeasibleProbability(x(0.99), ok, {}) == 1.0);
  // A jammed funnel at the upper bound: there, only the prior of 0.05 runs speaks for a heap,
  // P = (0.05 + w(0.8)) / (0.05 + w(0.8) + 1) with w(0.8) = exp(-0.2^2 / (2 * 0.05^2)) = e^-8.
  const std::vector<V> failed = {x(1.0)};
  CHECK(calib::FeasibleProbability(x(1.0), ok, failed) ==
        Approx((0.05 + std::exp(-8.0)) / (1.05 + std::exp(-8.0))).epsilon(1e-9));
  // Halfway between the last finished run and the failed one: their weights are equal.
  const double w = std::exp(-0.01 / 0.005);
  CHECK(calib::FeasibleProbability(x(0.9), ok, failed) ==
        Approx((0.05 + w + std::exp(-0.16 / 0.005)) / (0.05 + 2 * w + std::exp(-0.16 / 0.005)))
            .epsilon(1e-9));
  // Far from the failure, a finished run's neighbourhood is feasible.
  CHECK(calib::FeasibleProbability(x(0.5), ok, failed) > 0.999);
  // Two dimensions: the distance is Euclidean.
  CHECK(calib::FeasibleProbability(V::Constant(2, 0.5), {}, {V::Constant(2, 0.55)}) ==
        Approx(0.05 / (0.05 + std::exp(-0.005 / 0.005))).epsilon(1e-9));
}

TEST_CASE("shape kind: the least BIC of the heap tests, ties ambiguous, a rejected best a mismatch",
          "[unit]") {
  // BIC = chi2 + k ln n; by hand: cone 0.66 + ln 3 = 1.7586, spheres 105.0 (k 0).
  auto score = [](const std::string& kind, double chi2, int n, int k) {
    calib::KindScore s;
    s.kind = kind, s.chi2 = chi2, s.n = n, s.k = k;
    return s;
  };
  {
    std::vector<calib::KindScore> v = {score("sphere", 105.0, 3, 0), score("cone", 0.66, 3, 1)};
    const auto d = calib::DecideShapeKind(&v, 1e-3);
    CHECK(d.decided);
    CHECK(d.best == 1);
    CHECK(d.tied.empty());
    CHECK_FALSE(d.mismatch);
    CHECK(v[1].bic == Approx(0.66 + std::log(3.0)).epsilon(1e-12));
    CHECK(v[0].delta_bic == Approx(105.0 - 0.66 - std::log(3.0)).epsilon(1e-12));
    CHECK(v[0].rejected);  // chi2 105 on 3 dof
    CHECK_FALSE(v[1].rejected);
    CHECK(v[0].p == Approx(calib::Chi2UpperTail(105.0, 3)).epsilon(1e-12));
  }
  {
    // Two angles, no beakers: the sphere's mu_r and the cone's aspect both meet them; the
    // cone's extra value costs ln 2 = 0.693, so the spheres win by 0.19: a tie.
    std::vector<calib::KindScore> v = {score("sphere", 1.0, 2, 1), score("cone", 0.5, 2, 2),
                                       score("cylinder", 6.0, 2, 2)};
    const auto d = calib::DecideShapeKind(&v, 1e-3);
    CHECK(d.best == 0);  // 1 + ln 2 = 1.693 against 0.5 + 2 ln 2 = 1.886 and 6 + 2 ln 2
    CHECK(d.tied == std::vector<std::string>{"cone"});
    CHECK(v[1].delta_bic == Approx(std::log(2.0) - 0.5).epsilon(1e-12));
    CHECK(v[2].delta_bic == Approx(5.0 + std::log(2.0)).epsilon(1e-12));
    CHECK_FALSE(d.mismatch);
    CHECK(v[1].p == 1);  // no dof left
  }
  {
    // Every kind misses: the best (the cone, 30 + ln 3) fails its test, p = e^-15 on 2 dof.
    std::vector<calib::KindScore> v = {score("sphere", 40.0, 3, 0), score("cone", 30.0, 3, 1)};
    const auto d = calib::DecideShapeKind(&v, 1e-3);
    CHECK(d.best == 1);
    CHECK(d.mismatch);
    CHECK(v[1].p == Approx(std::exp(-15.0)).epsilon(1e-6));
  }
  {
    // A kind whose test saw fewer photos (a fit that never verified one heap) is undecided,
    // however small its chi2; with no kind tested at all nothing is decided.
    std::vector<calib::KindScore> v = {score("sphere", 5.0, 3, 0), score("cone", 0.1, 2, 1)};
    const auto d = calib::DecideShapeKind(&v, 1e-3);
    CHECK(d.best == 0);
    CHECK(v[0].decided);
    CHECK_FALSE(v[1].decided);
    CHECK(d.tied.empty());
    std::vector<calib::KindScore> none = {score("sphere", 0, 0, 0), score("cone", 0, 0, 1)};
    const auto e = calib::DecideShapeKind(&none, 1e-3);
    CHECK_FALSE(e.decided);
    CHECK(e.best == 0);
    CHECK_FALSE(e.mismatch);
  }
}

TEST_CASE("fit options: defaults valid, each bad value named", "[unit]") {
  calib::FitOptions o;
  o.scratch = "/tmp/x";
  std::string err;
  CHECK(o.IsValid(&err));
  CHECK(o.seed_repeats_porosity == 6);      // a porosity's seed noise needs more than three repeats
  CHECK(o.validation_seeds_porosity == 6);  // and so does a validating heap's beaker σ
  auto refused = [&](auto&& set, const std::string& what) {
    calib::FitOptions b = o;
    set(b);
    std::string e;
    CHECK_FALSE(b.IsValid(&e));
    CHECK(e.find(what) != std::string::npos);
  };
  refused([](calib::FitOptions& b) { b.seed_repeats_porosity = 2; }, "seed_repeats_porosity");
  refused([](calib::FitOptions& b) { b.seed_repeats = 1; }, "seed_repeats");
  refused([](calib::FitOptions& b) { b.validation_seeds_porosity = 2; },
          "validation_seeds_porosity");
  refused([](calib::FitOptions& b) { b.verify_seeds = 2; }, "--seeds");
  refused([](calib::FitOptions& b) { b.mismatch_p = 1; }, "mismatch_p");
  refused([](calib::FitOptions& b) { b.scratch.clear(); }, "scratch");
}

TEST_CASE("heap runs step as the sim's heaps do: 0.15 t_R for spheres, 0.5 for clumps", "[unit]") {
  json card = test::PelletSteelCard(0.42, 0.4, 0.2);
  CHECK(calib::HeapRunRayleighFraction(card, "pellet") == 0.15);
  CHECK(calib::HeapRunRayleighFraction(card, "steel") == 0.15);  // no shape: a sphere
  for (const char* kind : {"cylinder", "cone"}) {
    card["materials"]["pellet"]["shape"] = {{"kind", kind}, {"diameter_m", 0.014}};
    CHECK(calib::HeapRunRayleighFraction(card, "pellet") == sim::kClumpHeapRayleighFraction);
    const sim::MaterialCard mc = sim::MaterialCard::FromJson(card, "card");
    CHECK(sim::HeapRayleighFraction(mc, 0) == 0.5);
  }
}

TEST_CASE("run database: round trip through HDF5, failed runs kept, another problem refused",
          "[unit]") {
  const auto dir = test::ScratchDir("runs-db");
  const std::string path = (dir / "runs.h5").string();
  {
    calib::RunDatabase db(path, "problem-a");
    calib::RunRecord ok;
    ok.inputs = {{"params", {{"a-a.rolling_friction", 0.3}}}, {"experiment", {{"id", "h"}}}};
    ok.key = calib::RunKey(ok.inputs, calib::kHeapDemVersion);
    ok.observables = {{"angle_deg", 23.5}};
    ok.seed = 7, ok.wall_s = 1.5;
    db.Add(ok);
    calib::RunRecord bad = ok;
    bad.inputs["params"]["a-a.rolling_friction"] = 0.9;
    bad.key = calib::RunKey(bad.inputs, calib::kHeapDemVersion);
    bad.status = "failed", bad.reason = "did not come to rest", bad.observables = nullptr;
    db.Add(bad);
    CHECK(ok.key != bad.key);
  }
  for (const auto& f : std::filesystem::directory_iterator(dir))
    CHECK(f.path().filename().string().find(".tmp") == std::string::npos);
  const calib::RunDatabase db(path, "problem-a");
  REQUIRE(db.runs().size() == 2);
  CHECK(db.runs()[0].observables["angle_deg"] == 23.5);
  CHECK(db.runs()[0].seed == 7);
  CHECK(db.runs()[1].status == "failed");
  CHECK(db.runs()[1].reason == "did not come to rest");
  CHECK(db.runs()[1].observables.is_null());
  CHECK(db.Find(db.runs()[1].key) != nullptr);
  CHECK_THROWS_WITH(calib::RunDatabase(path, "problem-b"),
                    Catch::Contains("runs.h5") && Catch::Contains("another calibration problem"));
  // Forgetting the failed runs keeps the good one and the problem; the failed key runs again.
  const auto forgot = test::RunCli("runs " + path + " --forget-failed --json");
  REQUIRE(forgot.exit_code == 0);
  CHECK_THAT(forgot.err, Catch::Contains("forgot 1 failed run(s)"));
  CHECK(json::parse(forgot.out)["runs"].size() == 1);
  const calib::RunDatabase kept(path, "problem-a");
  REQUIRE(kept.runs().size() == 1);
  CHECK(kept.runs()[0].ok());
  CHECK(kept.Find(db.runs()[1].key) == nullptr);
  CHECK(calib::RunDatabase::Open(path).ForgetFailed() == 0);
  std::ofstream(dir / "junk.h5") << "not hdf5";
  CHECK_THROWS_WITH(calib::RunDatabase((dir / "junk.h5").string(), "p"),
                    Catch::Contains("junk.h5: not an HDF5 file"));
}

namespace {
// The fit of a test session on 2 threads, its database in the session folder.
calib::FitSummary FitSession(const std::filesystem::path& dir, int budget = 40) {
  const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  calib::RunDatabase db((dir / "runs.h5").string(), p.Fingerprint());
  calib::FitOptions o;
  o.threads = 2;
  o.budget = budget;
  o.scratch = (dir / "scratch").string();
  return calib::Calibrate(p, db, o);
}
// A session of `photos` heaps of `n` cones (14 mm across, height aspect × 14 mm; μs 0.3, μr 0.4
// with each other and with the steel table), each photographed as MakeHeapSession does, and —
// when `box` ≥ 0 — its bottom box `box` measured as the lab's beakers would be: that box's
// porosity in the DEM heap, u 0.005, plus (`beaker_error`) a seeded error of sd u (+0.003 on
// the two photos' mean). The cone's aspect is the free
// parameter, in [0.45, 1] (kAspect); or it and the pellet-pellet rolling friction, in [0.1, 0.8]
// (kAspectAndMuR); or the manifest says spheres of 14 mm, the thesis's proxy, and the rolling
// friction alone is free, in [0.05, 0.8] (kSphereProxy).
// kKind frees the kind too (pellet.shape.kind among sphere and cone, beside the aspect); its
// cone is then the kAspect problem exactly, run for run. kKindOnly frees the kind alone (the
// cone's height the manifest's 10 mm).
// kKindAll frees the kind among all three (the default choices) beside the aspect.
enum class ConeFit { kAspect, kAspectAndMuR, kSphereProxy, kKind, kKindOnly, kKindAll };
constexpr double kBeakerU = 0.005;
// `burdencal diagnose` of the session in `dir` into dir/diag with `args` (exit 0 required): its
// diagnosis.json.
json DiagnoseSession(const std::filesystem::path& dir, const std::string& args) {
  const auto r =
      test::RunCli("diagnose " + dir.string() + " --out " + (dir / "diag").string() + " " + args);
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  return json::parse(test::Slurp(dir / "diag" / "diagnosis.json"));
}
// The diagnosis's candidate of that name (null when it has none).
json CandidateNamed(const json& diagnosis, const std::string& name) {
  for (const auto& c : diagnosis["candidates"])
    if (c["name"] == name) return c;
  return nullptr;
}
// With `aspect` 0 the hidden heaps are of 14 mm spheres (the proxy's own physics: a control);
// `kind` "cylinder" hides cylinders of that aspect instead of cones.
std::filesystem::path MakeConeHeapSession(const std::string& name, double aspect, int photos, int n,
                                          int box, ConeFit fit = ConeFit::kAspect,
                                          bool beaker_error = false,
                                          const std::string& kind = "cone", int seed = 0) {
  const auto dir = test::ScratchDir(name);
  json card = test::PelletSteelCard(0.42, 0.3, 0.4);
  card["materials"]["pellet"]["shape"] =
      aspect > 0 ? json{{"kind", kind}, {"diameter_m", 0.014}, {"height_m", aspect * 0.014}}
                 : json{{"kind", "sphere"}, {"diameter_m", 0.014}};
  const sim::MaterialCard hidden = sim::MaterialCard::FromJson(card, "hidden");
  json exps = json::array();
  for (int k = 0; k < photos; ++k) {
    sim::ScenarioOptions o = test::HeapScenario();
    o.surface = 1;
    o.sim.rayleigh_fraction = sim::HeapRayleighFraction(hidden, 0);
    sim::HeapOptions h = test::HeapRun(n);
    h.seed = 500 + 10 * seed + k;  // seed 0: the fillings every earlier measurement used
    const sim::HeapResult& hr = test::SimulateHeapOnce(card, hidden, o, h);
    REQUIRE(hr.at_rest);
    const std::string media = test::PhotographHeap(hr, dir, k);
    json e = {{"id", fmt::format("heap/cone-{}", k)},
              {"type", "heap"},
              {"media", media},
              {"mm_per_px", test::kHeapPhotoMmPerPx},
              {"material", "pellet"},
              {"surface", "steel"},
              {"n_particles", n}};
    if (box >= 0) {
      // With `beaker_error` the beakers read the box with a drainage error of sd u (seeded per
      // photo), as a lab's do; else exactly.
      const double porosity = calib::HeapBulkJson(hr, 0.014)["bpd"][box];
      std::mt19937_64 rng(7100 + 10 * seed + k);
      const double read =
          porosity + (beaker_error ? kBeakerU * std::normal_distribution<double>(0, 1)(rng) : 0.0);
      UNSCOPED_INFO("hidden heap " << k << ": box " << box << " porosity " << porosity
                                   << ", beakers read " << read);
      e["porosity"] = {{"value", read}, {"u", kBeakerU}, {"box", box}};
    }
    exps.push_back(e);
  }
  json materials = card["materials"];
  materials["pellet"]["shape"]["height_m"] = 0.010;  // the fit sets it
  if (fit == ConeFit::kSphereProxy)
    materials["pellet"]["shape"] = {{"kind", "sphere"}, {"diameter_m", 0.014}};
  const json pair = {{"static_friction", 0.3}, {"rolling_friction", 0.4}, {"restitution", 0.42}};
  const json manifest = {
      {"format", "burdencal.session/1"},
      {"name", name},
      {"materials", materials},
      {"known", {{"pellet-pellet", pair}, {"pellet-steel", pair}}},
      {"fit",
       fit == ConeFit::kAspect     ? json{{"free", {"pellet.shape.aspect"}},
                                      {"bounds", {{"pellet.shape.aspect", {0.45, 1.0}}}}}
       : fit == ConeFit::kKindOnly ? json{{"free", {"pellet.shape.kind"}},
                                          {"choices", {{"pellet.shape.kind", {"sphere", "cone"}}}}}
       : fit == ConeFit::kKind     ? json{{"free", {"pellet.shape.kind", "pellet.shape.aspect"}},
                                      {"choices", {{"pellet.shape.kind", {"sphere", "cone"}}}},
                                      {"bounds", {{"pellet.shape.aspect", {0.45, 1.0}}}}}
       : fit == ConeFit::kKindAll  ? json{{"free", {"pellet.shape.kind", "pellet.shape.aspect"}},
                                         {"bounds", {{"pellet.shape.aspect", {0.45, 1.0}}}}}
       : fit == ConeFit::kAspectAndMuR
           ? json{{"free", {"pellet.shape.aspect", "pellet-pellet.rolling_friction"}},
                  {"bounds",
                   {{"pellet.shape.aspect", {0.45, 1.0}},
                    {"pellet-pellet.rolling_friction", {0.1, 0.8}}}}}
           : json{{"free", {"pellet-pellet.rolling_friction"}},
                  {"bounds", {{"pellet-pellet.rolling_friction", {0.05, 0.8}}}}}},
      {"experiments", exps}};
  std::ofstream(dir / "manifest.json") << manifest.dump(1);
  return dir;
}
}  // namespace

TEST_CASE("heap fit identity: hidden mu_r recovered from our own DEM's heap photos", "[physics]") {
  // Eight photos (seeds 500-507) of 1000-sphere heaps at mu_r = 0.25. Their mean angle carries
  // the heaps' own seed noise (about 0.9 deg per heap here), which limits what any fit can
  // recover: the fit reports it in u. The claim: the fit is within 0.15 of the truth with its
  // one-sided 95 % bound, |fit − truth| + 1.645 u <= 0.15 (four photos gave 0.270 ± 0.090, a
  // bound of 0.17, so the test takes eight; the 0.03 needs 5000-sphere heaps), at most
  // 40 DEM runs, and the DEM rerun at the fitted point is within max(0.5 deg, 2 se) of the
  // photos (status converged).
  const auto dir = test::MakeHeapSession("fit-identity", 0.25, 8, 1000, nullptr);
  const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  REQUIRE(p.free.size() == 1);
  CHECK(p.free[0].name == "pellet-pellet.rolling_friction");  // the default free parameter
  REQUIRE(p.heaps.size() == 1);                               // eight repeats, one condition
  CHECK(p.heaps[0].repeat_ids.size() == 8);
  calib::RunDatabase db((dir / "runs.h5").string(), p.Fingerprint());
  calib::FitOptions o;
  o.threads = 2;
  o.scratch = (dir / "scratch").string();
  const calib::FitSummary s = calib::Calibrate(p, db, o);
  INFO(s.ToJson().dump(1));
  CHECK(s.status == "converged");
  const double mu = s.params["pellet-pellet.rolling_friction"]["value"];
  const double u = s.params["pellet-pellet.rolling_friction"]["u"];
  UNSCOPED_INFO("identity at mu_r 0.25: " << mu << " +- " << u);
  CHECK(std::abs(mu - 0.25) + 1.645 * u <= 0.15);
  CHECK(s.n_dem_runs <= 40);
  CHECK(s.card["pairs"]["pellet-pellet"]["rolling_friction"] == mu);
  CHECK(s.card["provenance"]["pairs.pellet-pellet.rolling_friction"]["source"] == "fitted");
  CHECK(s.card["provenance"]["pairs.pellet-pellet.static_friction"]["source"] == "known");
  // The card is a complete burdencal.card/1 that sim accepts.
  CHECK_NOTHROW(sim::MaterialCard::FromJson(s.card, "fitted card"));
  // A second fit on the same database reuses every run and runs none.
  calib::RunDatabase again((dir / "runs.h5").string(), p.Fingerprint());
  const calib::FitSummary s2 = calib::Calibrate(p, again, o);
  CHECK(s2.n_dem_runs == 0);
  CHECK(s2.n_dem_runs_reused == s.n_dem_runs + s.n_dem_runs_reused);
  CHECK(s2.params["pellet-pellet.rolling_friction"]["value"] == mu);
}

TEST_CASE("cross-engine: heaps built by LIGGGHTS at a hidden mu_r, fitted with our DEM",
          "[physics][liggghts]") {
  // Four photos of LIGGGHTS heaps (1000 spheres, mu_r 0.3, from our deck and filling). The
  // fit runs only our engine. The claim, as for the identity fit: |fit − truth| + 1.645 u <=
  // 0.15, and our DEM at the fitted point reproduces the LIGGGHTS photos (converged). (The
  // issue's 0.05 is not shown yet: the engines' heaps are equivalent within 1.5°, not 0.5°,
  // issue #10; three photos left u at 0.073 and the bound at 0.163.)
  const auto dir = test::MakeHeapSession("fit-liggghts", 0.3, 4, 1000, nullptr, true);
  const calib::FitSummary s = FitSession(dir);
  INFO(s.ToJson().dump(1));
  CHECK(s.status == "converged");
  const double mu = s.params["pellet-pellet.rolling_friction"]["value"];
  const double u = s.params["pellet-pellet.rolling_friction"]["u"];
  UNSCOPED_INFO("LIGGGHTS heaps at mu_r 0.3 fitted by our DEM: " << mu << " +- " << u);
  CHECK(std::abs(mu - 0.3) + 1.645 * u <= 0.15);
  CHECK(s.n_dem_runs <= 40);
}

TEST_CASE(
    "shape fit identity: a free kind chooses the cone over spheres and recovers its hidden "
    "aspect from the heaps' angle and bottom porosity",
    "[physics]") {
  // Two photos and beaker porosities (the axis box) of 300-cone heaps at aspect 0.6, the
  // beakers read with a lab's error (sd 0.005), fitted by `burdencal fit` with the kind free
  // among sphere and cone and the aspect free in [0.45, 1] (mu_r known). Each kind is fitted
  // apart: the spheres have nothing free and are validated, the cone's fit is the aspect
  // identity. The angle hardly moves with the aspect (docs/heap-trends.md, "Cone aspect"), the
  // porosity does: the fit must take the aspect from the porosity. The claims: the cone chosen
  // by a BIC lead of 2 or more, the spheres rejected by their heap test; the aspect
  // |fit − 0.6| + 1.645 u <= 0.15, the verification's porosity within its tolerance, at most
  // 30 DEM runs for the cone. Fitted on the angle alone, the 500-cone photos this test used
  // before gave 0.64 ± 0.43 (docs/cli.md, "A shape from the porosity"). (Before the fit measured
  // the porosity's seed noise on six repeats and took the GPs' own noise when larger, their
  // beakers ended budget_spent at 0.469 ± 0.010: issue #11.) Measured at 300 cones: 0.633 ± 0.030
  // in 18 cone runs (0.082 of the 0.15), spheres chi2 508 on 3, 199 s; at 500, before CI's time
  // asked for less: 0.553 ± 0.035 in 17 runs (0.104), 360 s.
  const int n = 300;
  const auto dir = MakeConeHeapSession("fit-cone-kind", 0.6, 2, n, 0, ConeFit::kKind, true);
  const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  REQUIRE(p.heaps.size() == 1);
  REQUIRE(p.heaps[0].has_porosity);
  REQUIRE(p.kind_choice.has_value());
  CHECK(p.kind_choice->kinds == std::vector<std::string>{"sphere", "cone"});
  // The cone is the aspect-only problem exactly; the spheres have nothing free.
  REQUIRE(p.WithShapeKind("cone").free.size() == 1);
  CHECK(p.WithShapeKind("cone").free[0].name == "pellet.shape.aspect");
  CHECK(p.WithShapeKind("cone").card["materials"]["pellet"]["shape"]["kind"] == "cone");
  CHECK(p.WithShapeKind("sphere").free.empty());
  CHECK(p.WithShapeKind("sphere").heaps[0].fitted == false);
  const auto r = test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string() +
                              " --budget 30 --threads 2");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json f = json::parse(test::Slurp(dir / "out" / "fit.json"));
  const json card = json::parse(test::Slurp(dir / "out" / "card.json"));
  INFO(f.dump(1));
  const json& k = f["shape_kind"];
  CHECK(k["value"] == "cone");
  CHECK(k["ambiguous"] == false);
  CHECK(k["kinds"]["sphere"]["rejected"] == true);
  CHECK(k["kinds"]["sphere"]["k"] == 0);
  CHECK(k["kinds"]["cone"]["k"] == 1);
  CHECK(k["kinds"]["cone"]["n"] == 3);  // two photos and one condition's beakers
  CHECK(k["kinds"]["sphere"]["delta_bic"].get<double>() >= 2);
  CHECK(k["kinds"]["cone"]["delta_bic"] == 0);
  UNSCOPED_INFO("kind free: spheres chi2 " << k["kinds"]["sphere"]["chi2"] << " (p "
                                           << k["kinds"]["sphere"]["p"] << "), cone chi2 "
                                           << k["kinds"]["cone"]["chi2"] << ", delta BIC "
                                           << k["kinds"]["sphere"]["delta_bic"]);
  CHECK(r.out.find("pellet.shape.kind") != std::string::npos);
  CHECK(f["status"] == "converged");
  const double a = f["params"]["pellet.shape.aspect"]["value"];
  const double u = f["params"]["pellet.shape.aspect"]["u"];
  const int cone_runs = k["kinds"]["cone"]["n_dem_runs"];
  UNSCOPED_INFO("cone aspect identity at 0.6: " << a << " +- " << u << " in " << cone_runs
                                                << " DEM runs");
  CHECK(std::abs(a - 0.6) + 1.645 * u <= 0.15);
  CHECK(cone_runs <= 30);
  CHECK(f["n_dem_runs"].get<int>() == cone_runs + k["kinds"]["sphere"]["n_dem_runs"].get<int>());
  const json& v = f["verified"]["heap/cone-0"];
  REQUIRE(v.contains("porosity_mean"));
  CHECK(std::abs(v["porosity_residual"].get<double>()) <= v["porosity_tolerance"].get<double>());
  // The verification's tolerances count the targets' own noise (the two photos' angle u and
  // the beakers' u, each with at least a heap's seed noise), not the DEM's se alone.
  const json& t = f["targets"]["heap/cone-0"];
  const double se = v["angle_deg_se"], tsd = v["target_sd_deg"];
  CHECK(tsd >= t["angle_u_deg"].get<double>() / std::sqrt(2.0));
  CHECK(v["tolerance_deg"].get<double>() ==
        Approx(std::max(0.5, 2 * std::sqrt(se * se + tsd * tsd))).epsilon(1e-12));
  const double pse = v["porosity_se"], psd = v["porosity_target_sd"];
  CHECK(psd >= kBeakerU / std::sqrt(2.0));
  CHECK(v["porosity_tolerance"].get<double>() ==
        Approx(std::max(0.01, 2 * std::sqrt(pse * pse + psd * psd))).epsilon(1e-12));
  // The porosity's seed noise from six repeats at the centre (5 dof), not three (2, and 2 more
  // per verification).
  CHECK(f["surrogate"]["heaps"]["heap/cone-0"]["porosity"]["n_runs"].get<int>() >= 11);
  CHECK(f["seed_noise_porosity_dof"].get<int>() >= 5);
  CHECK(card["materials"]["pellet"]["shape"]["kind"] == "cone");
  CHECK(card["materials"]["pellet"]["shape"]["height_m"].get<double>() ==
        Approx(a * 0.014).epsilon(1e-12));
  CHECK(card["provenance"]["materials.pellet.shape.height_m"]["source"] == "fitted");
  CHECK(card["provenance"]["materials.pellet.shape.kind"]["source"] == "fitted");
  // Both kinds' runs in the one database, the second call reusing every one of them.
  const auto again = test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string() +
                                  " --budget 30 --threads 2 --json");
  REQUIRE(again.exit_code == 0);
  const json g = json::parse(again.out);
  CHECK(g["n_dem_runs"] == 0);
  CHECK(g["n_dem_runs_reused"] == f["n_dem_runs"]);
  CHECK(g["shape_kind"]["value"] == "cone");
}

TEST_CASE("shape kind free on sphere heaps: the spheres chosen, the cone rejected (control)",
          "[physics]") {
  // The control of the kind fit above: the hidden heaps are of 14 mm spheres (two 500-sphere
  // photos, their axis-box beakers read with the lab's error), the kind free among sphere and
  // cone with nothing else free (mu_r known; the cone 14 mm by 10 mm). Each kind is then
  // validated by six DEM heaps (beside beakers). Truth: spheres; the fit must say sphere, not
  // ambiguous, and the cone's heap test must fail.
  const auto dir = MakeConeHeapSession("fit-kind-ctl", 0.0, 2, 500, 0, ConeFit::kKindOnly, true);
  const auto r = test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string() +
                              " --threads 2 --json");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json f = json::parse(r.out);
  const json& k = f["shape_kind"];
  UNSCOPED_INFO("kind control: spheres chi2 " << k["kinds"]["sphere"]["chi2"] << ", cone chi2 "
                                              << k["kinds"]["cone"]["chi2"] << " (p "
                                              << k["kinds"]["cone"]["p"] << ")");
  CHECK(k["value"] == "sphere");
  CHECK(k["ambiguous"] == false);
  CHECK(k["kinds"]["sphere"]["rejected"] == false);
  CHECK(k["kinds"]["cone"]["rejected"] == true);
  CHECK(k["kinds"]["cone"]["delta_bic"].get<double>() >= 2);
  CHECK(f["status"] == "converged");
  // Validated beside its beakers: validation_seeds_porosity fillings, not verify_seeds.
  CHECK(f["validation"]["heap/cone-0"]["n_seeds"] == 6);
  CHECK(f["validation"]["heap/cone-0"]["porosities"].size() == 6);
  const json card = json::parse(test::Slurp(dir / "out" / "card.json"));
  CHECK(card["materials"]["pellet"]["shape"]["kind"] == "sphere");
  CHECK_FALSE(card["materials"]["pellet"]["shape"].contains("height_m"));
}

TEST_CASE(
    "shape kind free among sphere, cylinder and cone on cylinder heaps: the cylinder chosen, "
    "the cone rejected by its beakers",
    "[physics][slow]") {
  // Two photos and axis-box beakers (read with sd 0.005) of 500-cylinder heaps at aspect 0.6,
  // the kind free among all three beside the aspect in [0.45, 1] (mu_r known). Can the heaps
  // tell a cylinder from a cone? Measured (435 s, 44 DEM runs: 26 cylinder, 15 cone, 3
  // spheres): the cylinder converged at aspect 0.59 ± 0.30, heap test chi2 0.18 on 3; the cone
  // ran to its bound (aspect 1.0) and still left the beakers at z −7.2, chi2 53.9 (p 2e-12,
  // mismatch); the spheres, validated, chi2 16.3 (beakers z +3.3, angles −1.5 and −1.8 σ),
  // delta BIC 15.0. The claims, with room: the cylinder chosen, not tied; the cone rejected;
  // the spheres 2 or more above in BIC. The aspect is not claimed: one axis box fixes a
  // cylinder's aspect far less than a cone's (u 0.30 against 0.035 for 500-cone heaps).
  const auto dir =
      MakeConeHeapSession("fit-cyl-kind", 0.6, 2, 500, 0, ConeFit::kKindAll, true, "cylinder");
  const auto r = test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string() +
                              " --budget 30 --threads 2 --json");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json f = json::parse(r.out);
  const json& k = f["shape_kind"];
  for (const auto& [kind, v] : k["kinds"].items())
    UNSCOPED_INFO(kind << ": " << v["status"] << ", chi2 " << v["chi2"] << " on " << v["n"]
                       << " (k " << v["k"] << "), delta BIC " << v["delta_bic"] << ", "
                       << v["n_dem_runs"] << " runs");
  CHECK(k["value"] == "cylinder");
  CHECK(k["ambiguous"] == false);
  CHECK(k["kinds"]["cylinder"]["status"] == "converged");
  CHECK(k["kinds"]["cylinder"]["rejected"] == false);
  CHECK(k["kinds"]["cone"]["rejected"] == true);
  CHECK(k["kinds"]["sphere"]["delta_bic"].get<double>() >= 2);
  CHECK(f["status"] == "converged");
}

TEST_CASE(
    "the sphere proxy of a cone heap: the fit meets the angle, misses the beakers and says "
    "mismatch",
    "[physics]") {
  // Two 500-cone heaps at aspect 0.6 with beakers (the aspect identity's session above at 500
  // cones, the size it had before CI's time asked for 300), fitted as the thesis's proxy does:
  // spheres of the cone's diameter, mu_r free. A rolling friction can raise or lower a sphere
  // heap's angle but not its packing, so once the DEM has verified the best point the fit must
  // stop with `mismatch` (exit 5) rather than spend its budget, and its verification must show
  // the porosity missed beyond its tolerance.
  const auto dir = MakeConeHeapSession("fit-cone-proxy", 0.6, 2, 500, 0, ConeFit::kSphereProxy);
  const calib::FitSummary s = FitSession(dir, 30);
  INFO(s.ToJson().dump(1));
  UNSCOPED_INFO("sphere proxy: " << s.status << " after " << s.n_dem_runs
                                 << " runs: " << s.message);
  CHECK(s.status == "mismatch");
  CHECK(s.ExitCode() == 5);
  CHECK(s.n_dem_runs < 30);
  const json& v = s.verified["heap/cone-0"];
  REQUIRE(v.contains("porosity_mean"));
  const double miss = std::abs(v["porosity_residual"].get<double>());
  UNSCOPED_INFO("DEM porosity " << v["porosity_mean"] << " +- " << v["porosity_se"]
                                << " vs beakers " << s.targets["heap/cone-0"]["porosity"]);
  CHECK(miss - 1.645 * v["porosity_se"].get<double>() > v["porosity_tolerance"].get<double>());
  // The diagnosis of the same session (its fit from the same runs), the shape candidate left
  // out (its clump fits are the [slow] test below): the fitted heaps fail on their beakers, no
  // candidate tried explains them, and the shape candidate says what it saw.
  const json d = DiagnoseSession(
      dir, "--threads 2 --budget 30 --heap-candidates cohesion --db " + (dir / "runs.h5").string());
  INFO(d.dump(1));
  CHECK(d["verdict"] == "discrepancy");
  CHECK(d["cause"] == "unexplained");
  json group;
  for (const auto& q : d["evidence"]["base_chi2"])
    if (q["group"] == "fitted") group = q;
  const json shape = CandidateNamed(d, "shape");
  REQUIRE(group.is_object());
  CHECK(group["quantity"] == "heap_angle_porosity");
  CHECK(group["fails"] == true);
  REQUIRE(d["evidence"]["heap_porosities"].size() == 1);
  CHECK(d["evidence"]["heap_porosities"][0]["z"].get<double>() > 3);  // beakers looser
  REQUIRE(shape.is_object());
  CHECK(shape["reason"].get<std::string>().find("beakers") != std::string::npos);
}

TEST_CASE(
    "diagnose: sphere heaps fitted as spheres meet their beakers; the shape is not tried "
    "(control)",
    "[physics]") {
  // The control of the shape tests: the proxy session's set-up, but the hidden heaps are of
  // the proxy's own 14 mm spheres (mu_r 0.4), their axis-box beakers read with the lab's error.
  // Fitted as spheres with mu_r free, the DEM must meet both angle and beakers (converged),
  // the diagnosis must say adequate, and the shape candidate must not be tried (no clump DEM
  // runs, no shape database) and say why.
  const auto dir =
      MakeConeHeapSession("diag-sphere-ctl", 0.0, 2, 500, 0, ConeFit::kSphereProxy, true);
  const json d = DiagnoseSession(dir, "--threads 2 --budget 30 --quiet");
  const json f = json::parse(test::Slurp(dir / "diag" / "fit" / "fit.json"));
  INFO(f["verified"].dump(1));
  CHECK(f["status"] == "converged");
  const double mu = f["params"]["pellet-pellet.rolling_friction"]["value"];
  const double u = f["params"]["pellet-pellet.rolling_friction"]["u"];
  UNSCOPED_INFO("sphere control: mu_r " << mu << " +- " << u << ", beakers "
                                        << f["targets"]["heap/cone-0"]["porosity"]["value"]
                                        << " vs DEM "
                                        << f["verified"]["heap/cone-0"]["porosity_mean"]);
  INFO(d.dump(1));
  CHECK(d["verdict"] == "adequate");
  CHECK(d["cause"].is_null());
  for (const auto& p : d["evidence"]["heap_porosities"]) CHECK(std::abs(p["z"].get<double>()) < 3);
  const json shape = CandidateNamed(d, "shape");
  REQUIRE(shape.is_object());
  CHECK(shape["informed"] == false);
  CHECK(shape["reason"].get<std::string>().find("not tried") != std::string::npos);
  CHECK_FALSE(std::filesystem::exists(dir / "diag" / "fit" / "runs-shape-pellet-sphere.h5"));
}

TEST_CASE(
    "diagnose: the sphere proxy's missed beakers are a cone's shape, each repeat held out in "
    "turn",
    "[physics][slow]") {
  // The session of the proxy test above (two 500-cone heaps at aspect 0.6 photographed with
  // their axis-box beakers, fitted as 14 mm spheres with mu_r free), diagnosed with the shape
  // candidate, the beakers read with a seeded error of sd u (0.005; they read 0.8425 where the
  // boxes hold 0.8395): spheres and cones (aspect in [0.45, 1.0] beside mu_r) are each fitted on
  // one repeat and compared on the other's angle and beakers, then fitted on both. The cone must
  // win on the held-out repeats by the diagnosis's rule, and its DEM heaps fitted on both must
  // meet the beakers the spheres miss. Its aspect must hold the truth within 0.4
  // (|a - 0.6| + 1.645 u <= 0.4) with u <= 0.15: mu_r is free beside it and undecided (a
  // 500-cone angle hardly answers it), which leaves the aspect's u at ~0.13 where the fit of
  // the aspect alone, above, reads 0.035 and is held to 0.15. Measured (1005 s, 103 new DEM
  // runs): held-out chi2 406.5 -> 1.5 (gain 99.6 %, 69 sigma), delta BIC -83.7; aspect
  // 0.454 +- 0.132 (its interval 0.451-0.652; bound 0.364), mu_r 0.28 +- 0.34; the beakers
  // 0.8425 against spheres 0.756 (z 9.2) and cones 0.848 (z -0.9). (Before the fit's noise came
  // from six repeats and the GPs' own noise: aspect 0.557 +- 0.084, too sure; issue #11.)
  // Seed 1 is a second session of the same design (other fillings and beaker errors); each
  // seed is a section (`-c "seed 1"` runs one). Measured (2026-12-24, 765 s, 76 new DEM runs):
  // held-out chi2 42.0 -> 2.9 (gain 93 %, 3.9 sigma), delta BIC -134.9; aspect 0.701 +- 0.042
  // (bound 0.17; its interval 0.685-0.768 misses the truth: u too small there); the beakers
  // 0.821 against spheres 0.755 (z 11.5) and cones 0.830 (z -2.3); DEM rerun chi2 141 -> 5.4.
  auto diagnose_cones = [](int seed) {
    const auto dir = MakeConeHeapSession(fmt::format("diag-cone-shape-{}", seed), 0.6, 2, 500, 0,
                                         ConeFit::kSphereProxy, true, "cone", seed);
    const json d = DiagnoseSession(dir, "--threads 2 --budget 30 --shape-kinds cone");
    const json shape = CandidateNamed(d, "shape");
    INFO(shape.dump(1) << "\n" << d["verification"].dump(1));
    REQUIRE(shape.is_object());
    REQUIRE(shape["informed"] == true);
    const double a = shape["params"]["aspect"]["value"], u = shape["params"]["aspect"]["u"];
    UNSCOPED_INFO("shape: held-out chi2 " << shape["base_heldout_error"] << " -> "
                                          << shape["heldout_error"] << ", gain " << shape["gain"]
                                          << " (" << shape["gain_sigma"] << " sigma), aspect " << a
                                          << " +- " << u);
    CHECK(d["verdict"] == "discrepancy");
    CHECK(d["cause"] == "shape");
    CHECK(shape["significant"] == true);
    CHECK(std::abs(a - 0.6) + 1.645 * u <= 0.4);
    CHECK(u <= 0.15);
    const json card = json::parse(test::Slurp(dir / "diag" / "card.json"));
    CHECK(card["materials"]["pellet"]["shape"]["kind"] == "cone");
    CHECK(card["materials"]["pellet"]["shape"]["height_m"].get<double>() ==
          Approx(a * 0.014).epsilon(1e-9));
    CHECK(card["provenance"]["materials.pellet.shape.height_m"]["source"] == "diagnosed");
    const json& v = d["verification"];
    REQUIRE(v.contains("runs"));
    CHECK(v["chi2_extended"].get<double>() < v["chi2_base"].get<double>());
    bool beakers = false;
    for (const auto& run : v["runs"])
      if (run["quantity"] == "heap_porosity") {
        beakers = true;
        const double zb = (run["measured"].get<double>() - run["dem_base"].get<double>()) /
                          run["sigma_base"].get<double>();
        const double zx = (run["measured"].get<double>() - run["dem_extended"].get<double>()) /
                          run["sigma_extended"].get<double>();
        UNSCOPED_INFO("beakers " << run["measured"] << ": spheres " << run["dem_base"] << " (z "
                                 << zb << "), cones " << run["dem_extended"] << " (z " << zx
                                 << ")");
        CHECK(std::abs(zb) > 3);
        CHECK(std::abs(zx) <= 3);
      }
    CHECK(beakers);
  };
  for (const int seed : {0, 1}) {
    DYNAMIC_SECTION("seed " << seed) { diagnose_cones(seed); }
  }
}

TEST_CASE(
    "diagnose: cylinders that pack as the sphere proxy does are adequate; no shape is invented",
    "[physics]") {
  // As the cone test above, but the hidden heaps are of 500 cylinders of the thesis's 10 x 14 mm
  // (aspect 0.714), cones and cylinders both allowed. Written to name the cylinder; measured,
  // the cylinders pack as the 14 mm spheres do: their axis boxes hold 0.689 and 0.717 (beakers
  // 0.698, 0.713), and the sphere proxy fitted at mu_r 0.338 (converged) holds 0.718 +- 0.010
  // there (z -0.8) and meets the angle (12.66 against 13.72 deg, the photos' u 1.6). With
  // nothing the spheres miss, the diagnosis must say adequate and not try the shape: a shape
  // these heaps cannot show is not named. (36 s; a cylinder heap the
  // spheres miss, to measure the kinds' comparison in the DEM, is open: issue #12.)
  const auto dir = MakeConeHeapSession("diag-cyl-shape", 10.0 / 14.0, 2, 500, 0,
                                       ConeFit::kSphereProxy, true, "cylinder");
  const json d = DiagnoseSession(dir, "--threads 2 --budget 30");
  const json f = json::parse(test::Slurp(dir / "diag" / "fit" / "fit.json"));
  CHECK(f["status"] == "converged");
  INFO(d.dump(1));
  CHECK(d["verdict"] == "adequate");
  REQUIRE(d["evidence"]["heap_porosities"].size() == 1);
  CHECK(std::abs(d["evidence"]["heap_porosities"][0]["z"].get<double>()) < 3);
  const json shape = CandidateNamed(d, "shape");
  REQUIRE(shape.is_object());
  CHECK(shape["informed"] == false);
  CHECK(shape["reason"].get<std::string>().find("not tried") != std::string::npos);
}

TEST_CASE(
    "shape and mu_r free together: a cone's hidden aspect recovered from the porosity, mu_r's "
    "interval honest where the angle cannot decide",
    "[physics][slow]") {
  // The thesis's procedure with both unknowns free (§4.1.3, §4.2.1): the porosity decides the
  // shape, the angle the rolling friction. The same photos as the aspect identity above, now
  // with pellet-pellet mu_r in [0.1, 0.8] free beside the aspect. A 500-cone heap's angle hardly
  // answers mu_r at mu_s 0.3 (10.3-12.7 deg over the design, against a seed sd of 1.1 deg), so
  // the claim for mu_r is honesty, not a value: its interval must hold the truth and the fit
  // may say `ambiguous`. The aspect must still come from the porosity, to what two 500-cone
  // photos fix beside an undecided mu_r (as in the shape diagnosis's test):
  // |fit - 0.6| + 1.645 u <= 0.4 and u <= 0.15. Measured: converged after 25 runs, aspect
  // 0.553 +- 0.107 (bound 0.223), mu_r 0.478 +- 0.534 with the interval [0.100, 0.737]
  // (docs/cli.md, "A shape from the porosity"). (Before the fit's noise came from six repeats
  // and the GPs' own noise: ambiguous after 18 runs, aspect 0.557 +- 0.063, held to 0.15: too
  // sure; issue #11.)
  const auto dir =
      MakeConeHeapSession("fit-cone-aspect-mur", 0.6, 2, 500, 0, ConeFit::kAspectAndMuR);
  const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  REQUIRE(p.free.size() == 2);
  const calib::FitSummary s = FitSession(dir, 40);
  INFO(s.ToJson().dump(1));
  const json& pa = s.params["pellet.shape.aspect"];
  const json& pm = s.params["pellet-pellet.rolling_friction"];
  UNSCOPED_INFO("cone aspect and mu_r identity at (0.6, 0.4): "
                << pa["value"] << " +- " << pa["u"] << ", " << pm["value"] << " +- " << pm["u"]
                << " [" << pm["lo"] << ", " << pm["hi"] << "] in " << s.n_dem_runs
                << " DEM runs, status " << s.status);
  CHECK((s.status == "converged" || s.status == "ambiguous"));
  CHECK(std::abs(pa["value"].get<double>() - 0.6) + 1.645 * pa["u"].get<double>() <= 0.4);
  CHECK(pa["u"].get<double>() <= 0.15);
  CHECK(pm["lo"].get<double>() <= 0.4);
  CHECK(pm["hi"].get<double>() >= 0.4);
  CHECK(s.n_dem_runs <= 40);
}

TEST_CASE("fit: a steeper hidden heap gives a larger mu_r (the fit follows the data)",
          "[physics]") {
  // Guards the identity test against a fit that returns its prior: photos at mu_r 0.6 of
  // 500-sphere heaps (half the identity's, which is all this claim needs: measured 0.520,
  // converged in 20 runs; 1000-sphere heaps stand 3-5 deg steeper there than at 0.25).
  const auto dir = test::MakeHeapSession("fit-steep", 0.6, 2, 500, nullptr);
  const calib::FitSummary s = FitSession(dir, 25);
  INFO(s.ToJson().dump(1));
  CHECK(s.params["pellet-pellet.rolling_friction"]["value"].get<double>() > 0.4);
}

TEST_CASE("heap porosity in the manifest: read per photo, averaged over a condition's repeats",
          "[calib]") {
  const auto dir = test::MakeHeapSession("fit-porosity-read", 0.3, 3, 300, nullptr);
  json m = json::parse(test::Slurp(dir / "manifest.json"));
  // Two of three repeats give a porosity of box 0; the condition's target is their mean, its
  // u their root mean square, and the photo without one changes neither.
  m["experiments"][0]["porosity"] = {{"value", 0.40}, {"u", 0.01}, {"box", 0}};
  m["experiments"][2]["porosity"] = {{"value", 0.44}, {"u", 0.02}, {"box", 0}};
  std::ofstream(dir / "manifest.json") << m.dump();
  const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  REQUIRE(p.heaps.size() == 1);
  const calib::HeapExperiment& h = p.heaps[0];
  CHECK(h.repeat_ids.size() == 3);
  CHECK(h.has_porosity);
  CHECK(h.porosity_repeats == 2);
  CHECK(h.porosity_boxes == std::vector<int>{0});
  CHECK(h.PorosityBoxJson() == 0);
  CHECK(h.porosity == Approx(0.42).margin(1e-12));
  CHECK(h.porosity_u == Approx(std::sqrt((0.01 * 0.01 + 0.02 * 0.02) / 2)).margin(1e-12));
  // One repeat held out (the diagnosis's folds): its own beakers, or none.
  const calib::HeapExperiment third = calib::RepeatOf(h, 2), second = calib::RepeatOf(h, 1);
  CHECK(third.has_porosity);
  CHECK(third.porosity_repeats == 1);
  CHECK(third.porosity == Approx(0.44).margin(1e-12));
  CHECK(third.porosity_u == Approx(0.02).margin(1e-12));
  CHECK_FALSE(second.has_porosity);
  CHECK(second.porosity_repeats == 0);
  // Its runs are the condition's: the same heaps, keyed by the condition's first id.
  CHECK(third.id == h.repeat_ids[2]);
  CHECK(third.ExperimentJson() == h.ExperimentJson());
  // The rest of the condition, the fold's fitted side: the other two photos' mean angle, the
  // first one's beakers (the second gave none), the same runs.
  const calib::HeapExperiment rest = calib::RepeatsBut(h, 2);
  CHECK(rest.id == h.repeat_ids[0]);
  CHECK(rest.repeat_ids == std::vector<std::string>{h.repeat_ids[0], h.repeat_ids[1]});
  CHECK(rest.angle_deg ==
        Approx((h.repeat_angle_deg[0] + h.repeat_angle_deg[1]) / 2).epsilon(1e-12));
  CHECK(rest.porosity_repeats == 1);
  CHECK(rest.porosity == Approx(0.40).margin(1e-12));
  CHECK(rest.ExperimentJson() == h.ExperimentJson());
  // Targets are not inputs of a run: the problem (and its database) is the one without them.
  json plain = m;
  for (auto& e : plain["experiments"]) e.erase("porosity");
  std::ofstream(dir / "manifest.json") << plain.dump();
  CHECK(calib::LoadProblem(dir.string(), json::object()).Fingerprint() == p.Fingerprint());
  CHECK_FALSE(calib::LoadProblem(dir.string(), json::object()).heaps[0].has_porosity);
  // Beakers at several places of the bottom line, given as their mean: the run's value is the
  // mean of those boxes; without a box, the mean of all five (porosity_mean). Which boxes is a
  // target, not an input: the same problem and runs.
  const json run = {{"bpd", {0.40, 0.44, 0.50, 0.70, 0.90}}, {"porosity_mean", 0.588}};
  CHECK(h.PorosityOfRun(run) == Approx(0.40).margin(1e-12));
  json two = m;
  two["experiments"][0]["porosity"] = {{"value", 0.41}, {"u", 0.004}, {"box", {0, 1}}};
  two["experiments"][2]["porosity"] = {{"value", 0.43}, {"u", 0.004}, {"box", {0, 1}}};
  std::ofstream(dir / "manifest.json") << two.dump();
  const calib::CalibrationProblem p2 = calib::LoadProblem(dir.string(), json::object());
  const calib::HeapExperiment& h2 = p2.heaps[0];
  CHECK(h2.porosity_boxes == std::vector<int>{0, 1});
  CHECK(h2.PorosityBoxJson() == json({0, 1}));
  CHECK(h2.PorosityOfRun(run) == Approx(0.42).margin(1e-12));
  CHECK(h2.porosity == Approx(0.42).margin(1e-12));
  CHECK(p2.Fingerprint() == p.Fingerprint());
  CHECK(calib::RepeatOf(h2, 2).porosity_boxes == h2.porosity_boxes);
  two["experiments"][0]["porosity"].erase("box");
  two["experiments"][2]["porosity"].erase("box");
  std::ofstream(dir / "manifest.json") << two.dump();
  const calib::HeapExperiment h5 = calib::LoadProblem(dir.string(), json::object()).heaps[0];
  CHECK(h5.porosity_boxes.empty());
  CHECK(h5.PorosityBoxJson() == "mean");
  CHECK(h5.PorosityOfRun(run) == Approx(0.588).margin(1e-12));
  // A run without the boxes (a failed reading) has no value, never a partial mean.
  CHECK(std::isnan(h2.PorosityOfRun({{"bpd", {0.40}}})));
  CHECK(std::isnan(h5.PorosityOfRun({{"bpd", {0.40}}})));
}

TEST_CASE("a free size width spreads the spheres' diameters by it; a weighed sample keeps its mass",
          "[calib]") {
  // Three classes d (1 -+ sqrt(3) w) and d at mass fractions 1/6, 2/3, 1/6: mass-mean d and
  // relative sd w by mass (a normal distribution's three-point Gauss-Hermite rule).
  const json dist = calib::SizeDistributionOfWidth(0.014, 0.25);
  REQUIRE(dist.size() == 3);
  double mean = 0, var = 0, sum = 0;
  for (const auto& c : dist) {
    const double d = c["diameter_m"], f = c["mass_fraction"];
    sum += f, mean += f * d;
  }
  for (const auto& c : dist)
    var += c["mass_fraction"].get<double>() * std::pow(c["diameter_m"].get<double>() - mean, 2);
  CHECK(sum == Approx(1).epsilon(1e-12));
  CHECK(mean == Approx(0.014).epsilon(1e-12));
  CHECK(std::sqrt(var) / mean == Approx(0.25).epsilon(1e-12));
  CHECK(dist[0]["diameter_m"].get<double>() == Approx(0.014 * (1 - 0.25 * std::sqrt(3.0))));
  CHECK(calib::SizeDistributionOfWidth(0.014, 0).is_null());
  // A session weighed rather than counted: 2.867 kg is 500 pellets of 14 mm at 3990 kg/m^3.
  const auto dir = test::MakeHeapSession("fit-size-width", 0.3, 1, 300, nullptr);
  json m = json::parse(test::Slurp(dir / "manifest.json"));
  const double pellet_kg = 3990 * M_PI / 6 * std::pow(0.014, 3);
  m["experiments"][0].erase("n_particles");
  m["experiments"][0]["mass_kg"] = 500 * pellet_kg;
  m["fit"] = {
      {"free", {"pellet.shape.size_width", "pellet-pellet.rolling_friction"}},
      {"bounds",
       {{"pellet.shape.size_width", {0, 0.3}}, {"pellet-pellet.rolling_friction", {0, 0.8}}}}};
  std::ofstream(dir / "manifest.json") << m.dump();
  calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
  REQUIRE(p.free.size() == 2);
  CHECK(p.free[0].size_width);
  CHECK(p.heaps[0].fitted);
  CHECK(p.heaps[0].n_particles == 500);
  // At w 0.25 the card holds the three classes; the count is the mass over the mean pellet's:
  // by number the classes are f/d^3 (0.915, 0.667, 0.057 of d0^-3 per unit mass), so the mean
  // pellet is 0.6106 of a 14 mm one, and 500 pellets' mass holds 819 of them.
  const Eigen::Vector2d at(0.25, 0.3);
  const json card = p.CardAt(at);
  CHECK(card["materials"]["pellet"]["shape"]["size_distribution"] == dist);
  CHECK(calib::HeapRunInputs(p, p.heaps[0], at, 1)["experiment"]["n_particles"] == 819);
  const json mono = p.CardAt(Eigen::Vector2d(0, 0.3));
  CHECK_FALSE(mono["materials"]["pellet"]["shape"].contains("size_distribution"));
  CHECK(calib::HeapRunInputs(p, p.heaps[0], Eigen::Vector2d(0, 0.3),
                             1)["experiment"]["n_particles"] == 500);
  // The width is a free value: the runs' database key does not hold it.
  calib::CalibrationProblem q = p;
  q.card = card;
  CHECK(q.Fingerprint() == p.Fingerprint());
}

TEST_CASE("fit CLI: bad manifests are one-line errors naming the field, exit 2", "[cli]") {
  const auto dir = test::MakeHeapSession("fit-bad", 0.3, 1, 300, nullptr);
  const json good = json::parse(test::Slurp(dir / "manifest.json"));
  auto try_manifest = [&](const json& m) {
    std::ofstream(dir / "manifest.json") << m.dump();
    return test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string());
  };
  struct Case {
    std::function<void(json&)> edit;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](json& m) {
         m["fit"] = {{"free", {"pellet-pellet.rolling_friction"}}};
       },
       "fit.bounds.pellet-pellet.rolling_friction is missing"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet-pellet.rolling_friction"}},
                     {"bounds", {{"pellet-pellet.rolling_friction", {-0.1, 0.5}}}}};
       },
       "is outside physics"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet-pellet.stickiness"}},
                     {"bounds", {{"pellet-pellet.stickiness", {0, 1}}}}};
       },
       "unknown parameter 'stickiness'"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.aspect"}},
                     {"bounds", {{"pellet.shape.aspect", {0, 1}}}}};
       },
       "an aspect needs a cylinder or cone"},
      // A size width: of spheres of one size, within [0, 0.5].
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.size_width"}},
                     {"bounds", {{"pellet.shape.size_width", {0, 0.6}}}}};
       },
       "fit.bounds.pellet.shape.size_width = [0, 0.6] is outside physics (0 <= lo < hi <= 0.5"},
      {[](json& m) {
         m["materials"]["pellet"]["shape"] = {
             {"kind", "cone"}, {"diameter_m", 0.014}, {"height_m", 0.01}};
         m["fit"] = {{"free", {"pellet.shape.size_width"}},
                     {"bounds", {{"pellet.shape.size_width", {0, 0.3}}}}};
       },
       "a size width needs materials.pellet of spheres of one size"},
      {[](json& m) { m["experiments"][0].erase("n_particles"); }, "'n_particles' (or 'mass_kg')"},
      {[](json& m) { m.erase("materials"); }, "field 'materials' is missing"},
      {[](json& m) { m["known"].erase("pellet-steel"); }, "known.pellet-steel"},
      {[](json& m) {
         m["experiments"][0]["funnel"] = {{"outlet_diameter_mm", 20},
                                          {"outlet_height_mm", 300},
                                          {"half_angle_deg", 30},
                                          {"top_diameter_mm", 300}};
       },
       "below 3 particle diameters"},
      {[](json& m) {
         m["experiments"][0]["funnel"] = {{"outlet_diameter_mm", 100},
                                          {"outlet_height_mm", 20},
                                          {"half_angle_deg", 30},
                                          {"top_diameter_mm", 300}};
       },
       "taller than the given funnel's outlet"},
      {[](json& m) { m["experiments"][0]["porosity"] = 0.4; }, "porosity must be an object"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 1.2}, {"u", 0.01}};
       },
       "porosity.value must be in (0, 1)"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 0.4}};
       },
       "porosity.u missing or not a number"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 0.4}, {"u", 0.01}, {"box", 5}};
       },
       "porosity.box must be a whole number 0 to 4"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 0.4}, {"u", 0.01}, {"box", {0, 5}}};
       },
       "porosity.box must be a whole number 0 to 4 (the bottom box, 0 at the axis) or a list"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 0.4}, {"u", 0.01}, {"box", {1, 1}}};
       },
       "porosity.box lists box 1 twice"},
      {[](json& m) {
         m["experiments"][0]["porosity"] = {{"value", 0.4}, {"u", 0.01}, {"box", json::array()}};
       },
       "porosity.box must not be an empty list"},
      {[](json& m) {
         // A repeat of the same condition comparing another box.
         json twin = m["experiments"][0];
         twin["id"] = "heap/p-twin";
         m["experiments"][0]["porosity"] = {{"value", 0.4}, {"u", 0.01}, {"box", 0}};
         twin["porosity"] = {{"value", 0.4}, {"u", 0.01}};
         m["experiments"].push_back(twin);
       },
       "porosity.box differs from that of its repeat 'heap/p-0'"},
      // A free shape kind: choices, not bounds; known kinds; two or more; one per session;
      // decided by a heap of its material.
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.kind"}}, {"bounds", {{"pellet.shape.kind", {0, 1}}}}};
       },
       "fit.bounds.pellet.shape.kind: a shape kind has choices"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.kind"}},
                     {"choices", {{"pellet.shape.kind", {"sphere", "pyramid"}}}}};
       },
       "fit.choices.pellet.shape.kind: 'pyramid' is not sphere, cylinder or cone"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.kind"}},
                     {"choices", {{"pellet.shape.kind", {"cone"}}}}};
       },
       "fit.choices.pellet.shape.kind must list two or more"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.kind"}},
                     {"choices", {{"pellet.shape.kind", {"cone", "cone"}}}}};
       },
       "'cone' is listed twice"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet-pellet.rolling_friction"}},
                     {"bounds", {{"pellet-pellet.rolling_friction", {0, 0.8}}}},
                     {"choices", {{"pellet.shape.kind", {"sphere", "cone"}}}}};
       },
       "fit.choices.pellet.shape.kind: only a free MATERIAL.shape.kind"},
      {[](json& m) {
         m["fit"] = {{"free", {"pellet.shape.kind", "steel.shape.kind"}}};
       },
       "one free shape kind per session ('pellet.shape.kind' is free already)"},
      {[](json& m) {
         m["fit"] = {{"free", {"steel.shape.kind"}}};
       },
       "no measured heap of steel to decide its kind"},
  };
  for (const auto& c : cases) {
    json m = good;
    c.edit(m);
    const auto r = try_manifest(m);
    INFO(m.dump());
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("manifest.json") != std::string::npos);
    CHECK(r.err.find(c.message) != std::string::npos);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK_FALSE(std::filesystem::exists(dir / "out" / "fit.json"));
  }
  // A free kind: its own problem (every kind's runs in one database, whatever kind the
  // manifest names). (The campaign's refusal of it is in the campaign test: the campaign
  // command starts MPI, whose own allocations the sanitizer run's leak check would report.)
  {
    json m = good;
    m["fit"] = {{"free", {"pellet.shape.kind", "pellet-pellet.rolling_friction"}},
                {"bounds", {{"pellet-pellet.rolling_friction", {0, 0.8}}}}};
    std::ofstream(dir / "manifest.json") << m.dump();
    const calib::CalibrationProblem kp = calib::LoadProblem(dir.string(), json::object());
    REQUIRE(kp.kind_choice.has_value());
    CHECK(kp.kind_choice->kinds == std::vector<std::string>{"sphere", "cylinder", "cone"});
    CHECK(kp.heaps[0].fitted);
    m["materials"]["pellet"]["shape"]["kind"] = "cone";
    std::ofstream(dir / "manifest.json") << m.dump();
    const calib::CalibrationProblem kc = calib::LoadProblem(dir.string(), json::object());
    CHECK(kc.Fingerprint() == kp.Fingerprint());
    CHECK(kp.WithShapeKind("cone").card == kc.WithShapeKind("cone").card);
    CHECK(kp.WithShapeKind("sphere").Fingerprint() ==
          calib::LoadProblem(dir.string(), json::object()).WithShapeKind("sphere").Fingerprint());
    m["fit"]["free"] = {"pellet-pellet.rolling_friction"};
    std::ofstream(dir / "manifest.json") << m.dump();
    CHECK(calib::LoadProblem(dir.string(), json::object()).Fingerprint() != kp.Fingerprint());
    CHECK_THROWS_WITH(kp.WithShapeKind("clump"),
                      Catch::Contains("'clump' is not one of its kinds (sphere, cylinder, cone)"));
  }
  // A database of another problem: refused, nothing overwritten.
  std::ofstream(dir / "manifest.json") << good.dump();
  {
    calib::RunDatabase other((dir / "other.h5").string(), "another-problem");
    calib::RunRecord r;
    r.inputs = {{"x", 1}};
    r.key = "k";
    other.Add(r);
  }
  const auto size = std::filesystem::file_size(dir / "other.h5");
  const auto r = test::RunCli("fit " + dir.string() + " --out " + (dir / "out").string() +
                              " --db " + (dir / "other.h5").string());
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("another calibration problem") != std::string::npos);
  CHECK(std::filesystem::file_size(dir / "other.h5") == size);
  CHECK_FALSE(std::filesystem::exists(dir / "out" / "fit.json"));
}

TEST_CASE(
    "fit CLI: kill -9 mid-fit, then fit again: finished runs reused, same result as an "
    "uninterrupted fit; runs lists the database",
    "[calib]") {
  const auto dir = test::MakeHeapSession("fit-kill", 0.3, 1, 300, nullptr);
  const std::string cli = BURDENCAL_CLI;
  const auto db = dir / "a" / "runs.h5";
  const std::string cmd =
      cli + " fit " + dir.string() + " --out " + (dir / "a").string() + " --threads 2";
  const pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", ("exec " + cmd + " >/dev/null 2>&1").c_str(), nullptr);
    _exit(127);
  }
  // Kill it once the database holds 4 runs (of the 8 the start design needs).
  for (int i = 0; i < 600; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (std::filesystem::exists(db) && calib::RunDatabase::Open(db.string()).runs().size() >= 4)
      break;
  }
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  const size_t done = calib::RunDatabase::Open(db.string()).runs().size();
  INFO("runs finished before the kill: " << done);
  CHECK(done >= 4);
  CHECK_FALSE(std::filesystem::exists(dir / "a" / "fit.json"));
  const auto resumed = test::RunCli("fit " + dir.string() + " --out " + (dir / "a").string() +
                                    " --threads 2 --json");
  const auto fresh = test::RunCli("fit " + dir.string() + " --out " + (dir / "b").string() +
                                  " --threads 2 --json");
  INFO(resumed.err);
  REQUIRE(resumed.exit_code == 0);
  REQUIRE(fresh.exit_code == 0);
  const json a = json::parse(resumed.out), b = json::parse(fresh.out);
  CHECK(a["n_dem_runs_reused"] == done);
  CHECK(a["n_dem_runs"].get<int>() + a["n_dem_runs_reused"].get<int>() == b["n_dem_runs"]);
  CHECK(a["params"] == b["params"]);
  CHECK(a["verified"] == b["verified"]);
  // No key twice in the database.
  const calib::RunDatabase dba = calib::RunDatabase::Open(db.string());
  std::set<std::string> keys;
  for (const auto& r : dba.runs()) keys.insert(r.key);
  CHECK(keys.size() == dba.runs().size());
  const auto runs = test::RunCli("runs " + db.string() + " --json");
  REQUIRE(runs.exit_code == 0);
  const json list = json::parse(runs.out);
  CHECK(list["runs"].size() == dba.runs().size());
  CHECK(list["runs"][0].contains("params"));
  CHECK(list["runs"][0]["observables"].contains("angle_deg"));
}

TEST_CASE(
    "run: the shipped session is measured, its sinter heaps fitted from the shipped run "
    "database (no new DEM run), its pellet heap validated",
    "[calib]") {
  const auto out = test::ScratchDir("run-example");
  const std::string session = std::string(BURDENCAL_SOURCE_DIR) + "/datasets/example-session";
  // Two fillings per heap in the validate stage (the main job uses 3; the LIGGGHTS-vs-ours claim
  // itself is the 5-seed test of test_export.cpp): the stage is what is checked here.
  const auto r = test::RunCli("run " + session + " --out " + out.string() + " --validate-seeds 2");
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const json fit = json::parse(test::Slurp(out / "fit.json"));
  CHECK(fit["status"] == "converged");
  CHECK(fit["n_dem_runs"] == 0);  // every run is in the shipped database
  CHECK(fit["n_dem_runs_reused"].get<int>() >= 11);
  // The progress lines count to the budget (40) plus the pellet heap's three validating
  // fillings, which run outside it (the old count read "/40"). Every run here is reused, so the
  // ETA reads 0 whatever its formula: the negative-ETA check guards the text, not the formula.
  {
    int n_validation = 0;
    std::istringstream lines(r.err);
    for (std::string line; std::getline(lines, line);) {
      if (line.rfind("burdencal: fit: run ", 0) != 0) continue;
      INFO(line);
      CHECK(line.find("/43 (") != std::string::npos);
      CHECK(line.find("ETA ≤ -") == std::string::npos);
      n_validation += line.find("(validation) heap/pellet-01 seed 500") != std::string::npos;
    }
    CHECK(n_validation == 3);
  }
  // The sinter photos are our DEM's heaps at mu_r = 0.38 (specs/dem). At mu_s 0.76 the angle
  // of spheres rises slowly with mu_r (thesis Fig. 27c), so three photos of 2000 spheres pin it
  // only coarsely: the claim is |fit − truth| + its one-sided 95 % bound (1.645 u) ≤ 0.2,
  // against the prior's spread of 0.8.
  const double mu = fit["params"]["sinter-sinter.rolling_friction"]["value"];
  const double u = fit["params"]["sinter-sinter.rolling_friction"]["u"];
  INFO("fitted " << mu << " ± " << u << " (truth 0.38)");
  CHECK(std::abs(mu - 0.38) + 1.645 * u <= 0.2);
  // The reported value is the verified point.
  CHECK(fit["verified"]["heap/sinter-01"]["params"]["sinter-sinter.rolling_friction"] == mu);
  // The sinter beakers (the mean of each heap's five bottom boxes, read with sd 0.005): a
  // second target beside the angle, pooled over the three photos and met by the DEM there.
  REQUIRE(fit["targets"]["heap/sinter-01"].contains("porosity"));
  CHECK(fit["targets"]["heap/sinter-01"]["porosity"]["n_heaps"] == 3);
  CHECK(fit["targets"]["heap/sinter-01"]["porosity"]["box"] == "mean");
  const json& vs = fit["verified"]["heap/sinter-01"];
  REQUIRE(vs.contains("porosity_residual"));
  CHECK(std::abs(vs["porosity_residual"].get<double>()) <= vs["porosity_tolerance"].get<double>());
  CHECK(fit["seed_noise_porosity_dof"].get<int>() >= 5);
  CHECK(fit["validation"].contains("heap/pellet-01"));
  const json card = json::parse(test::Slurp(out / "card.json"));
  CHECK(card["pairs"]["sinter-sinter"]["rolling_friction"] == mu);
  CHECK(card["provenance"]["pairs.sinter-sinter.rolling_friction"]["source"] == "fitted");
  CHECK(card["provenance"]["pairs.pellet-pellet.rolling_friction"]["source"] == "measured");
  CHECK_NOTHROW(sim::MaterialCard::FromJson(card, "card.json"));
  const json results = json::parse(test::Slurp(out / "results.json"));
  CHECK(results.contains("fit"));
  CHECK(std::filesystem::exists(out / "runs.h5"));
  CHECK(r.out.find("sinter-sinter.rolling_friction") != std::string::npos);
  // Five particles per pair, each with its own value (specs/*.json, drawn from thesis Tables
  // 4–5): the combined value is their mean and its u the standard error of their spread. Each
  // clip reads its particle to ~1e-3 or better, so mean and u must agree with the truths' mean
  // and SD/√5 to within 0.003 (u: 10 % of it); a u from the clips' own fits (~1e-4) fails.
  const auto session_truth = [&](const std::string& prefix, const char* key) {
    std::vector<double> v;
    for (int i = 1; i <= 5; ++i)
      v.push_back(json::parse(test::Slurp(fmt::format("{}/specs/{}-0{}.json", session, prefix, i)))
                      .at(key)
                      .get<double>());
    double m = 0, s2 = 0;
    for (double x : v) m += x / v.size();
    for (double x : v) s2 += (x - m) * (x - m) / (v.size() - 1);
    return std::pair{m, std::sqrt(s2 / v.size())};
  };
  for (const auto& [pair, quantity, prefix, key] :
       {std::tuple{"pellet-steel", "restitution", "drop-p-steel", "cor"},
        std::tuple{"pellet-pellet", "static_friction", "tilt-p-p", "mu_s"},
        std::tuple{"pellet-pellet", "rolling_friction", "roll-p-p", "mu_r"}}) {
    const auto [truth_mean, truth_se] = session_truth(prefix, key);
    const json& prov = card["provenance"][fmt::format("pairs.{}.{}", pair, quantity)];
    const double value = card["pairs"][pair][quantity];
    INFO(pair << " " << quantity << ": " << value << " ± " << prov["u"] << ", truth " << truth_mean
              << " ± " << truth_se);
    CHECK(prov["from"].size() == 5);
    CHECK(std::abs(value - truth_mean) <= 0.003);
    CHECK(std::abs(prov["u"].get<double>() - truth_se) <= std::max(0.003, 0.1 * truth_se));
  }
  // The diagnosis stage. Hidden in the tilts: each plate slides at mu_k = mu_s − 0.1
  // (specs/tilt-*.json), which the base model (mu_k = mu_s) lacks; it must be named and measured,
  // its 95 % bound included, within 0.02 of the generator's 0.1. The particles' spread is the
  // repeats' scatter: no clip candidate but the kinetic friction may be significant.
  CHECK(results["diagnosis"]["verdict"] == "discrepancy");
  CHECK(results["diagnosis"]["cause"] == "kinetic_friction");
  {
    const json dg = json::parse(test::Slurp(out / "diagnosis" / "diagnosis.json"));
    for (const auto& c : dg["candidates"]) {
      INFO(c.dump());
      CHECK(c["significant"] == (c["name"] == "kinetic_friction"));
      if (c["name"] != "kinetic_friction") continue;
      const double dmu = c["params"]["static_minus_kinetic"]["value"];
      const double dmu_u = c["params"]["static_minus_kinetic"]["u"];
      CHECK(c["n_data"] == 5);
      CHECK(std::abs(dmu - 0.1) + 1.96 * dmu_u <= 0.02);
    }
  }
  CHECK(std::filesystem::exists(out / "diagnosis" / "diagnosis.json"));
  // The heap candidates are diagnose's defaults: each considered for the validating pellet heap
  // (which agrees with the DEM, so none is fitted).
  {
    std::set<std::string> names;
    for (const auto& c : json::parse(test::Slurp(out / "heap_candidates.json")))
      names.insert(c["name"].get<std::string>());
    CHECK(names.count("cohesion") == 1);
    CHECK(names.count("wall_friction") == 1);
  }
  // The extension on the heaps: mu_k acts in the pellet heap (our DEM, 3 new heaps beside the
  // fit's database), and sliding friction below sticking lowers it (by about 2.7 deg; the one
  // photo, made with mu_k = mu_s, cannot reject either card at its sigma of ~1.6 deg).
  {
    const json dg = json::parse(test::Slurp(out / "diagnosis" / "diagnosis.json"));
    const json& eh = dg["verification"]["heaps"];
    INFO(eh.dump());
    REQUIRE(eh.contains("changed"));
    CHECK(eh["changed"].contains("pellet-pellet.kinetic_friction"));
    CHECK(eh["conditions"] == json::array({"heap/pellet-01"}));
    CHECK(eh["n_dem_runs"].get<int>() + eh["n_dem_runs_reused"].get<int>() == 3);
    REQUIRE(eh["photos"].size() == 1);
    CHECK(eh["photos"][0]["dem_extended_deg"].get<double>() <
          eh["photos"][0]["dem_base_deg"].get<double>());
    CHECK(r.out.find("heaps with the extension") != std::string::npos);
  }
  // Its heap side: every heap photo against our DEM at the fitted card (the sinter fit's
  // verification, the pellet heap's validation), none beyond its noise.
  const json dg = json::parse(test::Slurp(out / "diagnosis" / "diagnosis.json"));
  REQUIRE(dg["evidence"]["heaps"].size() == 4);
  for (const auto& h : dg["evidence"]["heaps"]) {
    INFO(h.dump());
    CHECK(std::abs(h["z"].get<double>()) < 3);
  }
  CHECK(r.out.find("diagnosis: discrepancy — cause kinetic_friction") != std::string::npos);
  // The export and validate stages: the fitted card for LIGGGHTS, then run in it on 2 ranks
  // with the same 2 fillings as our DEM, every heap photo read by the same operator.
  for (const char* f : {"materials.in", "templates.in", "types.json", "card.json", "card.h5"})
    CHECK(std::filesystem::exists(out / "export" / f));
  const json v = json::parse(test::Slurp(out / "validate.json"));
  REQUIRE(v["heaps"].size() == 4);
  for (const auto& h : v["heaps"]) {
    INFO(h.dump());
    CHECK(h["np"] == 2);
    CHECK(h["seeds"] == 2);
    CHECK(h["angle_liggghts_deg"].is_number());
    CHECK(h["angle_ours_deg"].is_number());
    // Strays only (bouncers that left LIGGGHTS's box, reported): under 1 % of the spheres.
    CHECK(h["n_lost_liggghts"].get<int>() <= 0.01 * 2 * h["n_particles"].get<int>());
  }
  CHECK(results["validate"]["heaps"].size() == 4);
  CHECK(results["export"]["completed_pairs"].size() == 2);  // pellet-sinter, steel-steel
  // The export lists what the diagnosis measured beyond the card: μk, against the mean of the
  // generator's μk of the five tilts (specs), within 0.02 with its 95 % bound; the exported
  // static friction stays the card's.
  {
    const json& diag = results["export"]["diagnosis"];
    REQUIRE(diag["beyond_card"].size() == 1);
    const json& b = diag["beyond_card"][0];
    CHECK(b["key"] == "pairs.pellet-pellet.kinetic_friction");
    const double muk_truth = session_truth("tilt-p-p", "mu_k").first;
    INFO("diagnosed mu_k " << b["value"] << " ± " << b["u"] << ", truth " << muk_truth);
    CHECK(std::abs(b["value"].get<double>() - muk_truth) + 1.96 * b["u"].get<double>() <= 0.02);
    CHECK(test::Slurp(out / "export" / "README.txt")
              .find("pairs.pellet-pellet.kinetic_friction = ") != std::string::npos);
    const json ex = json::parse(test::Slurp(out / "export" / "card.json"));
    CHECK(ex["pairs"]["pellet-pellet"]["static_friction"] ==
          card["pairs"]["pellet-pellet"]["static_friction"]);
  }
}

TEST_CASE(
    "campaign under mpirun -np 3: each design point run exactly once, the database "
    "complete, a second campaign runs nothing, fit uses the runs",
    "[calib][mpi]") {
  REQUIRE(std::system("command -v mpirun > /dev/null 2>&1") == 0);
  const auto dir = test::MakeHeapSession("campaign", 0.3, 1, 300, nullptr);
  const auto db = dir / "campaign.h5";
  const std::string args =
      " campaign " + dir.string() + " --design 5 --db " + db.string() + " --threads 1";
  const auto dir_log = dir / "log.txt";
  const int status =
      std::system(("mpirun --allow-run-as-root --oversubscribe -np 3 " +
                   std::string(BURDENCAL_CLI) + args + " > " + dir_log.string() + " 2>&1")
                      .c_str());
  INFO(test::Slurp(dir_log));
  REQUIRE(status == 0);
  const calib::RunDatabase runs = calib::RunDatabase::Open(db.string());
  REQUIRE(runs.runs().size() == 5);
  std::set<std::string> keys;
  std::set<int64_t> seeds;
  for (const auto& r : runs.runs()) {
    keys.insert(r.key), seeds.insert(r.seed);
    CHECK(r.ok());
    CHECK(r.inputs["origin"] == "campaign");
  }
  CHECK(keys.size() == 5);
  CHECK(seeds == std::set<int64_t>{10000, 10001, 10002, 10003, 10004});
  // The log names the two workers' runs; the campaign again (no mpirun) runs nothing.
  const auto again = test::RunCli(args);
  CHECK(again.exit_code == 0);
  CHECK(again.err.find("5 already in") != std::string::npos);
  CHECK(calib::RunDatabase::Open(db.string()).runs().size() == 5);
  const auto fit = test::RunCli("fit " + dir.string() + " --out " + (dir / "fit").string() +
                                " --db " + db.string() + " --threads 2 --json");
  INFO(fit.err);
  REQUIRE(fit.exit_code == 0);
  CHECK(json::parse(fit.out)["n_campaign_runs"] == 5);
  // A free shape kind: no campaign (its design is one kind's), exit 2, no database made.
  json m = json::parse(test::Slurp(dir / "manifest.json"));
  m["fit"] = {{"free", {"pellet.shape.kind", "pellet-pellet.rolling_friction"}},
              {"bounds", {{"pellet-pellet.rolling_friction", {0, 0.8}}}}};
  std::ofstream(dir / "manifest.json") << m.dump();
  const auto kind =
      test::RunCli("campaign " + dir.string() + " --design 3 --db " + (dir / "kind.h5").string());
  INFO(kind.err);
  CHECK(kind.exit_code == 2);
  CHECK(kind.err.find("a campaign runs one kind's design") != std::string::npos);
  CHECK_FALSE(std::filesystem::exists(dir / "kind.h5"));
}

TEST_CASE(
    "identifiability: one angle cannot separate mu_s from mu_r (ambiguous, with its "
    "valley); a measured mu_s as a prior makes the fit decide",
    "[physics]") {
  const json fit = {{"free", {"pellet-pellet.static_friction", "pellet-pellet.rolling_friction"}},
                    {"bounds",
                     {{"pellet-pellet.static_friction", {0.2, 0.6}},
                      {"pellet-pellet.rolling_friction", {0.0, 0.6}}}}};
  const auto dir = test::MakeHeapSession("fit-two", 0.3, 2, 600, fit);
  calib::FitOptions o;
  o.threads = 2;
  o.budget = 30;
  o.scratch = (dir / "scratch").string();
  {
    const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), json::object());
    calib::RunDatabase db((dir / "a.h5").string(), p.Fingerprint());
    const calib::FitSummary s = calib::Calibrate(p, db, o);
    INFO(s.ToJson().dump(1));
    CHECK(s.status == "ambiguous");
    CHECK(s.ExitCode() == 0);
    CHECK(s.identifiability["ambiguous"] == true);
    // The valley holds points far apart in mu_s that fit equally well.
    double lo = 1, hi = 0;
    for (const auto& v : s.identifiability["valley"]) {
      const double mu_s = v["params"]["pellet-pellet.static_friction"];
      lo = std::min(lo, mu_s), hi = std::max(hi, mu_s);
    }
    CHECK(hi - lo > 0.1);
  }
  {
    // The same heaps with mu_s = 0.40 +- 0.02 measured (as a tilt would give it).
    const json measured = {{"pairs", {{"pellet-pellet", {{"static_friction", 0.40}}}}},
                           {"provenance",
                            {{"pairs.pellet-pellet.static_friction",
                              {{"source", "measured"}, {"from", {"tilt/p-p-01"}}, {"u", 0.02}}}}}};
    const calib::CalibrationProblem p = calib::LoadProblem(dir.string(), measured);
    REQUIRE(p.free[0].has_prior);
    calib::RunDatabase db((dir / "b.h5").string(), p.Fingerprint());
    const calib::FitSummary s = calib::Calibrate(p, db, o);
    INFO(s.ToJson().dump(1));
    CHECK(s.identifiability["ambiguous"] == false);
    const double mu_s = s.params["pellet-pellet.static_friction"]["value"];
    CHECK(std::abs(mu_s - 0.40) <= 0.05);
    CHECK(s.params["pellet-pellet.static_friction"]["prior"]["u"] == 0.02);
  }
}
