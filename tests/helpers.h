// Test helpers: scratch directories, running the CLI, a synthetic disc frame.
#pragma once

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/datasets/side_view.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/sim/liggghts.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::test {

inline std::filesystem::path ScratchDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("burdencal-test-" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

inline std::string Slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs the burdencal binary with `args` (already shell-quoted where needed).
inline RunResult RunCli(const std::string& args) {
  const auto dir = ScratchDir("cli-run");
  const auto out = dir / "out.txt", err = dir / "err.txt";
  const std::string cmd =
      std::string(BURDENCAL_CLI) + " " + args + " >" + out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = Slurp(out);
  r.err = Slurp(err);
  return r;
}

// The mean of a sample and its standard error (sample SD / √n).
struct MeanAndError {
  double mean = 0, se = 0;
};
inline MeanAndError MeanOf(const std::vector<double>& v) {
  const double n = static_cast<double>(v.size());
  double mean = 0, var = 0;
  for (double x : v) mean += x / n;
  for (double x : v) var += (x - mean) * (x - mean) / (n - 1);
  return {mean, std::sqrt(var / n)};
}

inline std::string RealData() { return BURDENCAL_REAL_DATA; }

// The card of the sim tests: 14 mm pellets (Y reduced to 5e7 Pa) and a steel plate, one set of
// pair values for pellet-pellet and pellet-steel.
inline nlohmann::json PelletSteelCard(double e, double mu_s, double mu_r) {
  const nlohmann::json pair = {
      {"restitution", e}, {"static_friction", mu_s}, {"rolling_friction", mu_r}};
  return {
      {"format", "burdencal.card/1"},
      {"materials",
       {{"pellet",
         {{"density_kgm3", 3990},
          {"youngs_modulus_pa", 5e7},
          {"poisson_ratio", 0.24},
          {"shape", {{"kind", "sphere"}, {"diameter_m", 0.014}}}}},
        {"steel", {{"density_kgm3", 7850}, {"youngs_modulus_pa", 2e11}, {"poisson_ratio", 0.3}}}}},
      {"pairs", {{"pellet-pellet", pair}, {"steel-pellet", pair}}}};
}

// The same card with the pellets as the thesis's 14 × 10 mm cylinders (18-sphere clumps).
inline nlohmann::json PelletCylinderSteelCard(double e, double mu_s, double mu_r) {
  nlohmann::json j = PelletSteelCard(e, mu_s, mu_r);
  j["materials"]["pellet"]["shape"] = {{"kind", "cylinder"}, {"diameter_m", 0.014}};
  return j;
}

// Heap runs of the tests: the heap time step (0.15 t_R; ScenarioOptions defaults to the fine
// single-particle step) and two threads.
inline sim::ScenarioOptions HeapScenario() {
  sim::ScenarioOptions o;
  o.sim.rayleigh_fraction = 0.15;
  return o;
}
inline sim::HeapOptions HeapRun(int n) {
  sim::HeapOptions h;
  h.n_particles = n;
  h.threads = 2;
  return h;
}

// A simulated heap through the lab operator, as the calibration reads it
// (calib::MeasureSimulatedHeap: side views from four azimuths, eight flanks, a 14 mm sphere
// spanning 12 px, each view measured by the imaging module's heap code). Every view must be
// measurable: a test that loses a view would average fewer flanks than it says.
inline calib::HeapObservables SimulatedHeapOf(const std::vector<sim::Vec3>& x,
                                              const std::vector<double>& r,
                                              const std::string& name) {
  calib::HeapViewOptions vo;
  vo.dir = ScratchDir(name).string();
  const calib::HeapObservables h = calib::MeasureSimulatedHeap(x, r, 0.014, vo);
  REQUIRE(h.views.size() == 4);
  return h;
}
inline double HeapAngleOf(const std::vector<sim::Vec3>& x, const std::vector<double>& r,
                          const std::string& name) {
  return SimulatedHeapOf(x, r, name).angle_deg;
}

// The test sessions' heap photos: a 14 mm sphere spans 12 px.
constexpr double kHeapPhotoMmPerPx = 14.0 / 12;

// Photographs heap hr (the particles below the outlet, as a camera beside the table sees them)
// as DIR/heap-K/heap.png; returns that path relative to dir (the manifest's `media`).
inline std::string PhotographHeap(const sim::HeapResult& hr, const std::filesystem::path& dir,
                                  int k) {
  datasets::SideViewOptions vo;
  vo.mm_per_px = kHeapPhotoMmPerPx;
  const auto media = fmt::format("heap-{}/heap.png", k);
  std::filesystem::create_directories(dir / fmt::format("heap-{}", k));
  std::vector<sim::Vec3> x;
  std::vector<double> r;
  for (size_t i = 0; i < hr.x.size(); ++i)
    if (hr.x[i].z() < hr.orifice_height_m) x.push_back(hr.x[i]), r.push_back(hr.radius[i]);
  datasets::RenderHeapSideView(x, r, vo, (dir / media).string());
  return media;
}

// SimulateHeap, remembered for the test process: several tests photograph the same hidden heaps,
// and a heap is deterministic for a fixed seed and thread count ("a heap repeats bit for bit"),
// so each is simulated once. The key holds every input the session helpers vary (they use the
// default funnel).
inline const sim::HeapResult& SimulateHeapOnce(const nlohmann::json& card_json,
                                               const sim::MaterialCard& card,
                                               const sim::ScenarioOptions& o,
                                               const sim::HeapOptions& h) {
  static std::map<std::string, sim::HeapResult> heaps;
  REQUIRE_FALSE(h.funnel.has_value());
  const std::string key = fmt::format("{}|{}|{}|{}|{}|{}|{}|{}|{}", card_json.dump(), o.surface,
                                      o.sim.rayleigh_fraction, o.sim.youngs_scale, h.n_particles,
                                      h.seed, h.threads, h.rest_speed_mps, h.max_time_s);
  auto it = heaps.find(key);
  if (it == heaps.end()) it = heaps.emplace(key, sim::SimulateHeap(card, o, h)).first;
  return it->second;
}

// A heap session whose photos are side views of our DEM's heaps at a hidden pellet-pellet μr
// (1000 spheres of 14 mm, μs 0.4, e 0.42, steel table and funnel), one photo per seed.
// `hidden_pairs` (pair → values) is merged into the hidden card's pairs, `known` into the
// manifest's known values; `sizes`, when given, is each photo's particle count instead of n.
inline std::filesystem::path MakeHeapSession(const std::string& name, double mu_r, int photos,
                                             int n, const nlohmann::json& fit_block,
                                             bool liggghts = false,
                                             const nlohmann::json& hidden_pairs = nullptr,
                                             const nlohmann::json& known = nullptr,
                                             const std::vector<int>& sizes = {}) {
  const auto dir = ScratchDir(name);
  nlohmann::json card = PelletSteelCard(0.42, 0.4, 0.2);
  card["pairs"]["pellet-pellet"]["rolling_friction"] = mu_r;
  if (!hidden_pairs.is_null())
    for (const auto& [pair, v] : hidden_pairs.items()) card["pairs"][pair].update(v);
  const sim::MaterialCard hidden = sim::MaterialCard::FromJson(card, "hidden");
  nlohmann::json exps = nlohmann::json::array();
  for (int k = 0; k < photos; ++k) {
    sim::ScenarioOptions o = HeapScenario();
    o.surface = 1;
    const int count = sizes.empty() ? n : sizes.at(k);
    sim::HeapOptions h = HeapRun(count);
    h.seed = 500 + k;
    sim::HeapResult hr = SimulateHeapOnce(card, hidden, o, h);
    REQUIRE(hr.at_rest);
    if (liggghts) {
      // The same filling, time step and step counts run by LIGGGHTS (our --emit-liggghts deck
      // on 2 MPI ranks); its heap is the one photographed.
      const auto lig = dir / fmt::format("liggghts-{}", k);
      sim::WriteLiggghtsHeapDeck(hidden, o, hr, lig.string());
      const std::string cmd = "cd " + lig.string() +
                              " && mpirun --allow-run-as-root --oversubscribe -np 2 liggghts -in "
                              "in.heap > log.txt 2>&1";
      REQUIRE(std::system(cmd.c_str()) == 0);
      const sim::HeapResult l = sim::ReadLiggghtsHeap(lig.string());
      REQUIRE(l.x.size() == hr.x.size());
      hr.x = l.x, hr.radius = l.radius;
    }
    const std::string media = PhotographHeap(hr, dir, k);
    exps.push_back({{"id", fmt::format("heap/p-{}", k)},
                    {"type", "heap"},
                    {"media", media},
                    {"mm_per_px", kHeapPhotoMmPerPx},
                    {"material", "pellet"},
                    {"surface", "steel"},
                    {"n_particles", count}});
  }
  nlohmann::json manifest = {
      {"format", "burdencal.session/1"},
      {"name", name},
      {"materials", card["materials"]},
      {"known",
       {{"pellet-pellet", {{"static_friction", 0.4}, {"restitution", 0.42}}},
        {"pellet-steel",
         {{"static_friction", 0.4}, {"rolling_friction", 0.2}, {"restitution", 0.42}}}}},
      {"experiments", exps}};
  if (!fit_block.is_null()) manifest["fit"] = fit_block;
  if (!known.is_null())
    for (const auto& [pair, v] : known.items()) manifest["known"][pair].update(v);
  std::ofstream(dir / "manifest.json") << manifest.dump(1);
  return dir;
}

}  // namespace burdencal::test
