// Validation of an exported card in LIGGGHTS: see validate.h.
#include "burdencal/calib/validate.h"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/calib/problem.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/liggghts.h"

namespace burdencal::calib {

using json = nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

struct Stats {
  double mean = NAN, sd = NAN, se = NAN;
};
Stats StatsOf(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  if (v.size() < 2) return s;
  double ss = 0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.sd = std::sqrt(ss / (v.size() - 1));
  s.se = s.sd / std::sqrt(static_cast<double>(v.size()));
  return s;
}

json Number(double x) { return std::isfinite(x) ? json(x) : json(); }

// The first line of a LIGGGHTS log that reports an error (LIGGGHTS prints "ERROR: ..."; an MPI
// abort or a crash leaves other traces), else the log's last line.
std::string EngineErrorLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find("ERROR") != std::string::npos) return line;
    if (!line.empty()) last = line;
  }
  return last.empty() ? "no output" : last;
}

std::string Quote(const std::string& s) { return "'" + s + "'"; }

// The one-sided 95 % bound of |LIGGGHTS − measured|: |diff| + t₀.₉₅(ν) √(se² + u²), se the
// standard error of LIGGGHTS's mean of n seeds (n − 1 dof), u the measured angle's with dof_u
// degrees of freedom (0: a stated u, taken as exact); ν by Welch–Satterthwaite, rounded down.
struct Bound {
  double value = NAN;
  int dof = 0;
};
Bound OneSidedBound(double diff, double se, int n, double u, int dof_u) {
  Bound b;
  if (n < 2 || !std::isfinite(se) || !std::isfinite(diff)) return b;
  const double a = se * se, c = u * u;
  const double den = a * a / (n - 1) + (dof_u > 0 ? c * c / dof_u : 0.0);
  b.dof = den > 0 ? std::max(1, static_cast<int>(std::floor((a + c) * (a + c) / den))) : 1000;
  b.value = std::abs(diff) + imaging::StudentT95(b.dof) * std::sqrt(a + c);
  return b;
}

}  // namespace

double RunLiggghtsDeck(const std::string& dir, const std::string& deck, int np,
                       const std::string& liggghts, const std::string& mpirun,
                       const std::string& what) {
  std::string cmd = "cd " + Quote(dir) + " && ";
  if (np > 1)
    cmd += mpirun + (::geteuid() == 0 ? " --allow-run-as-root" : "") +
           fmt::format(" --oversubscribe -np {} ", np);
  cmd += liggghts + " -in " + deck + " > log.liggghts 2>&1";
  const auto t0 = Clock::now();
  const int status = std::system(cmd.c_str());
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const fs::path log = fs::path(dir) / "log.liggghts";
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !fs::exists(fs::path(dir) / "final.dump"))
    throw EngineError(fmt::format("LIGGGHTS failed on {}: {} (log: {})", what, EngineErrorLine(log),
                                  log.string()));
  return wall;
}

bool ValidateOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (np < 1 || np > 1024) return fail("--np must be in [1, 1024]");
  if (seeds < 1 || seeds > 100) return fail("--seeds must be in [1, 100]");
  if (threads < 1 || threads > 256) return fail("--threads must be in [1, 256]");
  if (work_dir.empty()) return fail("the work folder is required");
  if (export_dir.empty() || !fs::path(export_dir).is_absolute())
    return fail("the export folder must be given by its absolute path");
  return true;
}

json HeapValidation::ToJson() const {
  const Stats l = StatsOf(angle_liggghts_deg), o = StatsOf(angle_ours_deg),
              p = StatsOf(profile_rms_mm);
  std::vector<double> diff;
  for (size_t k = 0; k < std::min(angle_liggghts_deg.size(), angle_ours_deg.size()); ++k)
    diff.push_back(angle_liggghts_deg[k] - angle_ours_deg[k]);
  const Stats d = StatsOf(diff);
  // The 1° target as a demonstrated claim: |LIGGGHTS − measured| plus the one-sided 95 % bound
  // of that difference (the seeds' standard error and the photo's own uncertainty).
  const int n = static_cast<int>(angle_liggghts_deg.size());
  const Bound bound = OneSidedBound(l.mean - angle_measured_deg, l.se, n, angle_measured_u_deg, 0);
  return {{"id", id},
          {"condition", condition},
          {"n_particles", n_particles},
          {"np", np},
          {"seeds", angle_liggghts_deg.size()},
          {"angle_measured_deg", angle_measured_deg},
          {"angle_measured_u_deg", angle_measured_u_deg},
          {"angle_liggghts_deg", Number(l.mean)},
          {"angle_liggghts_sd_deg", Number(l.sd)},
          {"angle_liggghts_se_deg", Number(l.se)},
          {"angle_liggghts_seeds_deg", angle_liggghts_deg},
          {"angle_ours_deg", Number(o.mean)},
          {"angle_ours_sd_deg", Number(o.sd)},
          {"angle_ours_seeds_deg", angle_ours_deg},
          {"residual_liggghts_deg", Number(l.mean - angle_measured_deg)},
          {"residual_ours_deg", Number(o.mean - angle_measured_deg)},
          {"liggghts_minus_ours_deg", Number(d.mean)},
          {"liggghts_minus_ours_se_deg", Number(d.se)},
          {"residual_liggghts_bound_deg", Number(bound.value)},
          {"bound_dof", bound.dof},
          {"within_1deg", std::isfinite(bound.value) && bound.value <= 1},
          {"profile_rms_mm", Number(p.mean)},
          {"profile_rms_seeds_mm", profile_rms_mm},
          {"n_lost_liggghts", n_lost_liggghts},
          {"wall_s", wall_s},
          {"wall_ours_s", wall_ours_s}};
}

json ConditionValidationJson(const std::vector<const HeapValidation*>& photos) {
  if (photos.empty()) return json();
  const HeapValidation& first = *photos.front();  // the condition's seeds are shared
  std::vector<double> measured;
  json ids = json::array();
  double u2 = 0;
  for (const auto* v : photos) {
    measured.push_back(v->angle_measured_deg);
    ids.push_back(v->id);
    u2 += v->angle_measured_u_deg * v->angle_measured_u_deg;
  }
  const auto n = static_cast<double>(photos.size());
  const Stats m = StatsOf(measured), l = StatsOf(first.angle_liggghts_deg);
  const double u_stated = std::sqrt(u2) / n;
  const bool scatter = std::isfinite(m.se) && m.se > u_stated;
  const double u_m = scatter ? m.se : u_stated;
  const int n_l = static_cast<int>(first.angle_liggghts_deg.size());
  const Bound bound =
      OneSidedBound(l.mean - m.mean, l.se, n_l, u_m, scatter ? static_cast<int>(n) - 1 : 0);
  return {{"condition", first.condition},
          {"photos", ids},
          {"n_photos", photos.size()},
          {"seeds", n_l},
          {"np", first.np},
          {"n_particles", first.n_particles},
          {"angle_measured_deg", m.mean},
          {"angle_measured_u_deg", u_m},
          {"angle_measured_scatter_se_deg", Number(m.se)},
          {"angle_measured_stated_u_deg", u_stated},
          {"angle_measured_u_from", scatter ? "photo scatter" : "photos' u"},
          {"angle_liggghts_deg", Number(l.mean)},
          {"angle_liggghts_se_deg", Number(l.se)},
          {"residual_liggghts_deg", Number(l.mean - m.mean)},
          {"bound_dof", bound.dof},
          {"residual_liggghts_bound_deg", Number(bound.value)},
          {"within_1deg", std::isfinite(bound.value) && bound.value <= 1}};
}

json ValidateSummary::ToJson() const {
  json h = json::array();
  for (const auto& v : heaps) h.push_back(v.ToJson());
  json c = json::array();
  for (const auto& group : Conditions()) c.push_back(ConditionValidationJson(group));
  return {{"format", "burdencal.validate/1"},
          {"heaps", h},
          {"conditions", c},
          {"skipped", skipped},
          {"wall_s", wall_s}};
}

std::vector<std::vector<const HeapValidation*>> ValidateSummary::Conditions() const {
  std::vector<std::vector<const HeapValidation*>> out;
  for (const auto& v : heaps) {
    auto it = std::find_if(out.begin(), out.end(),
                           [&](const auto& g) { return g.front()->condition == v.condition; });
    if (it == out.end())
      out.push_back({&v});
    else
      it->push_back(&v);
  }
  return out;
}

std::string ValidateSummary::BriefReport() const {
  std::string s = fmt::format("validate: {} heap photo(s) in LIGGGHTS and our DEM ({:.0f} s)\n",
                              heaps.size(), wall_s);
  for (const auto& v : heaps) {
    const json j = v.ToJson();
    auto num = [&](const char* k) {
      return j[k].is_number() ? fmt::format("{:.2f}", j[k].get<double>()) : std::string("-");
    };
    s += fmt::format(
        "  {:<20} measured {:.2f}  LIGGGHTS {} ± {} (np {}, n = {})  ours {} ± {}  profile "
        "rms {} mm  |LIGGGHTS − measured| + 95 % bound {} deg ({})\n",
        v.id, v.angle_measured_deg, num("angle_liggghts_deg"), num("angle_liggghts_sd_deg"), v.np,
        v.angle_liggghts_deg.size(), num("angle_ours_deg"), num("angle_ours_sd_deg"),
        num("profile_rms_mm"), num("residual_liggghts_bound_deg"),
        j["within_1deg"].get<bool>() ? "within 1 deg" : "1 deg not shown");
  }
  for (const auto& group : Conditions()) {
    if (group.size() < 2) continue;  // its one photo's line says it
    const json c = ConditionValidationJson(group);
    const auto num = [&](const char* k) {
      return c[k].is_number() ? fmt::format("{:.2f}", c[k].get<double>()) : std::string("-");
    };
    s += fmt::format(
        "  condition {} ({} photos): measured {} ± {} ({}), LIGGGHTS {} ± {}  |LIGGGHTS − "
        "measured| + 95 % bound {} deg ({})\n",
        c["condition"].get<std::string>(), group.size(), num("angle_measured_deg"),
        num("angle_measured_u_deg"), c["angle_measured_u_from"].get<std::string>(),
        num("angle_liggghts_deg"), num("angle_liggghts_se_deg"), num("residual_liggghts_bound_deg"),
        c["within_1deg"].get<bool>() ? "within 1 deg" : "1 deg not shown");
  }
  return s;
}

ValidateSummary ValidateCard(const ExportCard& card, const std::string& session,
                             const ValidateOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("burdencal validate", err);
  const auto t0 = Clock::now();
  const std::string mf = (fs::path(session) / "manifest.json").string();
  const json manifest = io::ReadJsonFile(mf);
  const sim::MaterialCard materials = card.Card();

  // The heap photos, measured, grouped by condition (geometry, count, materials).
  struct Condition {
    HeapExperiment h;
    std::vector<std::pair<size_t, RadialProfile>> photos;  // summary.heaps index, photo profile
  };
  std::vector<Condition> conditions;
  ValidateSummary summary;
  for (const auto& e : manifest.value("experiments", json::array())) {
    if (!e.is_object() || e.value("type", "") != "heap") continue;
    HeapExperiment h = ParseHeapExperiment(e, materials, mf, session);
    if (h.n_particles == 0 && o.skip_uncounted) {
      summary.skipped.push_back(h.id);
      continue;
    }
    if (h.n_particles == 0)
      throw InputError(mf, fmt::format("experiment '{}': field 'n_particles' (or 'mass_kg') is "
                                       "needed to validate the heap",
                                       h.id));
    materials.Pair(materials.MaterialIndex(h.material, "material"),
                   materials.MaterialIndex(h.surface, "surface"));
    MeasureHeapPhoto(&h);  // a photo that cannot be read is a bad session: InputError
    HeapValidation v;
    v.id = h.id;
    v.angle_measured_deg = h.angle_deg;
    v.angle_measured_u_deg = h.angle_u_deg;
    v.n_particles = h.n_particles;
    v.np = o.np;
    Condition* same = nullptr;
    for (auto& c : conditions) {
      json a = c.h.ExperimentJson(), b = h.ExperimentJson();
      a.erase("id"), b.erase("id");
      if (a == b) same = &c;
    }
    if (!same) {
      conditions.push_back({h, {}});
      same = &conditions.back();
    }
    v.condition = same->h.id;
    same->photos.emplace_back(summary.heaps.size(), h.profile);
    summary.heaps.push_back(v);
  }
  if (summary.heaps.empty() && !o.skip_uncounted)
    throw InputError(mf, "the session has no heap experiment to validate");

  // The session is read: the export the decks include is written now, not before.
  WriteLiggghtsExport(card, o.export_dir);
  const int total = static_cast<int>(conditions.size()) * o.seeds;
  int done = 0;
  for (const auto& c : conditions) {
    const HeapExperiment& h = c.h;
    const json run_card = HeapRunCard(card.card, h.material, h.surface);  // as the fit runs it
    std::string slug = h.id;
    for (char& ch : slug)
      if (ch == '/' || ch == ' ') ch = '-';
    for (int k = 1; k <= o.seeds; ++k) {
      const fs::path dir = fs::path(o.work_dir) / slug / fmt::format("seed-{}", k);
      const json inputs = {{"card", run_card},
                           {"experiment", h.ExperimentJson()},
                           {"params", json::object()},
                           {"seed", k},
                           {"rayleigh_fraction", HeapRunRayleighFraction(run_card, h.material)},
                           {"views", 4},
                           {"px_per_particle", 12}};
      const auto t_ours = Clock::now();
      const HeapDemRun run = SimulateHeapDem(inputs, o.threads);
      fs::create_directories(dir / "ours");
      const json ours = MeasureHeapDem(run, inputs, o.threads, (dir / "ours").string());
      const double wall_ours = std::chrono::duration<double>(Clock::now() - t_ours).count();

      const fs::path lig = dir / "liggghts";
      sim::LiggghtsMaterials lm;
      lm.include_path = (fs::path(o.export_dir) / "materials.in").string();
      lm.n_types = static_cast<int>(card.types.size());
      lm.particle_type = card.TypeOf(h.material);
      lm.surface_type = card.TypeOf(h.surface);
      sim::WriteLiggghtsHeapDeck(run.card, run.options, run.heap, lig.string(), lm);
      const double wall_lig = RunLiggghtsDeck(lig.string(), "in.heap", o.np, o.liggghts, o.mpirun,
                                              fmt::format("heap '{}' seed {}", h.id, k));
      const sim::HeapResult lr = sim::ReadLiggghtsHeap(lig.string());
      const int expected = static_cast<int>(run.heap.x.size());
      HeapViewOptions vo;
      vo.dir = (lig / "views").string();
      fs::create_directories(vo.dir);
      vo.max_height_m = run.heap.orifice_height_m;
      const double d = sim::DiameterOf(run.card, run.options);
      const HeapObservables lo = MeasureSimulatedHeap(lr.x, lr.radius, d, vo);
      for (const auto& [i, photo_profile] : c.photos) {
        HeapValidation& v = summary.heaps[i];
        v.angle_liggghts_deg.push_back(lo.angle_deg);
        v.angle_ours_deg.push_back(ours["angle_deg"].get<double>());
        v.profile_rms_mm.push_back(ProfileRmsMm(lo.profile, photo_profile));
        v.n_lost_liggghts += std::max(0, expected - static_cast<int>(lr.x.size()));
        v.wall_s += wall_lig;
        v.wall_ours_s += wall_ours;
      }
      ++done;
      if (o.progress) {
        const double el = std::chrono::duration<double>(Clock::now() - t0).count();
        o.progress(fmt::format(
            "validate run {}/{}: {} seed {}: LIGGGHTS {:.2f} deg (np {}, {:.0f} s), ours {:.2f} "
            "deg ({:.0f} s), measured {:.2f} deg; ETA {:.0f} s",
            done, total, h.id, k, lo.angle_deg, o.np, wall_lig, ours["angle_deg"].get<double>(),
            wall_ours, h.angle_deg, el / done * (total - done)));
      }
    }
  }
  summary.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  return summary;
}

}  // namespace burdencal::calib
