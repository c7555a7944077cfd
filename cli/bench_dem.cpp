// `burdencal bench dem`: see bench_dem.h. The bed: n spheres of 8 mm (ρ 3990 kg/m³, Y 5e7 Pa,
// ν 0.24, e 0.5, μs 0.5, μr 0.1) poured on a lattice into a 0.2 m square box and settled by our
// engine; both engines then start from those positions at rest (no contact history) and run
// the same number of steps with the same time step, walls and contact model.
#include "bench_dem.h"

#include <fmt/format.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/liggghts.h"
#include "burdencal/sim/world.h"

namespace burdencal::cli {

using nlohmann::json;
using sim::Vec3;

CLI::App* AddBenchCommand(CLI::App& app, BenchArgs& a) {
  auto* bench = app.add_subcommand("bench", "benchmarks (throughput, never asserted)");
  bench->require_subcommand(1);
  auto* dem = bench->add_subcommand("dem", "our DEM vs LIGGGHTS on the same settled bed");
  dem->add_option("--json", a.json_out, "write the figures here too");
  dem->add_option("--n", a.n, "spheres")->capture_default_str();
  dem->add_option("--steps", a.steps, "timed steps")->capture_default_str();
  dem->add_option("--settle-s", a.settle_s, "settling time before timing (s)")
      ->capture_default_str();
  dem->add_flag("--skip-liggghts", a.skip_liggghts,
                "time our engine only; the LIGGGHTS figures and ratios are null");
  dem->add_option("--work", a.work_dir, "folder for the LIGGGHTS run (default: a temporary one)");
  return dem;
}

namespace {
sim::MaterialCard BenchCard(double rolling_friction) {
  return sim::MaterialCard::FromJson(
      {{"format", "burdencal.card/1"},
       {"materials",
        {{"bead", {{"density_kgm3", 3990}, {"youngs_modulus_pa", 5e7}, {"poisson_ratio", 0.24}}}}},
       {"pairs",
        {{"bead-bead",
          {{"restitution", 0.5},
           {"static_friction", 0.5},
           {"rolling_friction", rolling_friction}}}}}},
      "bench card");
}

void AddBox(sim::World& w, double half) {
  sim::PlaneWall floor;
  w.AddPlane(floor);
  for (int axis = 0; axis < 2; ++axis)
    for (int sgn : {-1, 1}) {
      sim::PlaneWall p;
      p.normal = Vec3::Zero();
      p.normal[axis] = -sgn;
      p.point = Vec3::Zero();
      p.point[axis] = sgn * half;
      p.axis_u = axis == 0 ? Vec3::UnitY() : Vec3::UnitX();
      w.AddPlane(p);
    }
}

struct OursTiming {
  double seconds = 0;
  double pairs_per_sphere = 0, contacts_per_sphere = 0;  // at the end of the run
};

OursTiming TimeOurs(const sim::MaterialCard& card, const std::vector<Vec3>& x, double r,
                    double half, double dt, long steps, int threads) {
  sim::SimOptions so;
  so.dt_s = dt;
  sim::World w(card, so);
  w.SetThreads(threads);
  AddBox(w, half);
  for (const auto& p : x) w.AddSphere({p, Vec3::Zero(), Vec3::Zero(), r, 0});
  w.Step();  // neighbour lists and buffers outside the timing
  const auto t0 = std::chrono::steady_clock::now();
  for (long s = 0; s < steps; ++s) w.Step();
  OursTiming t;
  t.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  t.pairs_per_sphere = static_cast<double>(w.neighbour_pair_count()) / w.size();
  t.contacts_per_sphere = static_cast<double>(w.pair_contact_count()) / w.size();
  return t;
}
}  // namespace

void RunBenchDem(const BenchArgs& a) {
  if (a.n < 10 || a.steps < 1) throw InputError("bench", "--n must be >= 10 and --steps >= 1");
  const sim::MaterialCard card = BenchCard(0.1);
  const double d = 0.008, r = 0.5 * d, half = 0.1;
  // Pour on a lattice and settle (2 threads; not timed).
  sim::SimOptions so;
  sim::World settle(card, so);
  settle.SetThreads(2);
  AddBox(settle, half);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> jit(-0.02 * d, 0.02 * d);
  const double pitch = 1.05 * d;
  int placed = 0;
  for (double z = r * 1.1; placed < a.n; z += pitch)
    for (double y = -half + pitch / 2; y < half - r && placed < a.n; y += pitch)
      for (double x = -half + pitch / 2; x < half - r && placed < a.n; x += pitch, ++placed)
        settle.AddSphere({Vec3(x + jit(rng), y + jit(rng), z), Vec3::Zero(), Vec3::Zero(), r, 0});
  settle.Advance(a.settle_s);
  std::vector<Vec3> bed;
  for (int i = 0; i < settle.size(); ++i) bed.push_back(settle.x(i));
  const double dt = settle.dt();
  std::cerr << fmt::format("bed: {} spheres settled for {} s (dt {:.3g} s); timing {} steps\n", a.n,
                           a.settle_s, dt, a.steps);

  const OursTiming t1 = TimeOurs(card, bed, r, half, dt, a.steps, 1);
  const OursTiming t2 = TimeOurs(card, bed, r, half, dt, a.steps, 2);
  const double ours1 = t1.seconds, ours2 = t2.seconds;
  const std::string work =
      a.work_dir.empty() ? (std::filesystem::temp_directory_path() / "burdencal-bench-dem").string()
                         : a.work_dir;
  auto run = [&](const std::string& dir, const std::string& launcher,
                 const std::string& log) -> double {
    if (a.skip_liggghts) return -1;
    const std::string cmd =
        "cd " + dir + " && " + launcher + "liggghts -in in.bed -log " + log + " > /dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) return -1;
    return sim::LiggghtsLoopTime((std::filesystem::path(dir) / log).string());
  };
  if (!a.skip_liggghts) sim::WriteLiggghtsBedDeck(card, bed, r, half, dt, a.steps, work);
  const double lig1 = run(work, "", "log.serial");
  const double lig2 =
      std::system("command -v mpirun > /dev/null 2>&1") == 0
          ? run(work, "mpirun --allow-run-as-root --oversubscribe -np 2 ", "log.mpi2")
          : -1;
  // The same bed with μr = 0 (Hertz–Mindlin alone), one thread: LIGGGHTS's build runs EPSD2
  // unoptimised (it warns that the model is in no whitelist), this pair it optimises.
  const sim::MaterialCard card_hm = BenchCard(0.0);
  const double ours_hm = TimeOurs(card_hm, bed, r, half, dt, a.steps, 1).seconds;
  const std::string work_hm = (std::filesystem::path(work) / "no-rolling").string();
  if (!a.skip_liggghts) sim::WriteLiggghtsBedDeck(card_hm, bed, r, half, dt, a.steps, work_hm);
  const double lig_hm = run(work_hm, "", "log.serial");
  const double ps = static_cast<double>(a.n) * a.steps;
  json j = {{"n", a.n},
            {"steps", a.steps},
            {"dt_s", dt},
            {"threads", 1},
            {"ours_psteps_per_s", ps / ours1},
            {"ours_2threads_psteps_per_s", ps / ours2},
            {"ours_no_rolling_psteps_per_s", ps / ours_hm},
            {"neighbour_pairs_per_sphere", t1.pairs_per_sphere},
            {"contacts_per_sphere", t1.contacts_per_sphere}};
  // LIGGGHTS figures are null when its run failed (or mpirun is missing).
  auto put = [&](const char* rate_key, const char* ratio_key, double lig_s, double ours_s) {
    j[rate_key] = lig_s > 0 ? json(ps / lig_s) : json(nullptr);
    j[ratio_key] = lig_s > 0 ? json(lig_s / ours_s) : json(nullptr);
  };
  put("liggghts_psteps_per_s", "ratio", lig1, ours1);
  put("liggghts_2procs_psteps_per_s", "ratio_2", lig2, ours2);
  put("liggghts_no_rolling_psteps_per_s", "ratio_no_rolling", lig_hm, ours_hm);
  if (!a.json_out.empty()) io::WriteJsonAtomic(a.json_out, j);
  std::cout << j.dump(2) << "\n";
}

}  // namespace burdencal::cli
