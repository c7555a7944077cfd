// `burdencal sim`: see sim_commands.h. Writes DIR/summary.json (contract keys of issue #3) and
// DIR/trajectory.h5; the simulated trajectory also goes through the imaging module's trajectory
// analysis (the same operator as for lab video), reported beside the engine's own numbers.
#include "sim_commands.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/calib/problem.h"
#include "burdencal/imaging/drop.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/imaging/roll.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/h5_table.h"
#include "burdencal/sim/liggghts.h"
#include "burdencal/sim/scenarios.h"
#include "burdencal/sim/vtk.h"

namespace burdencal::cli {

using nlohmann::json;

CLI::App* AddSimCommand(CLI::App& app, SimArgs& a) {
  auto* cmd = app.add_subcommand(
      "sim", "run a lab experiment in the embedded DEM (drop, roll, tilt, heap)");
  cmd->add_option("EXPERIMENT", a.experiment, "drop | roll | tilt | heap")
      ->required()
      ->check(CLI::IsMember({"drop", "roll", "tilt", "heap"}));
  cmd->add_option("--params", a.params, "material card (burdencal.card/1)")->required();
  cmd->add_option("--out", a.out, "output folder (summary.json, trajectory.h5)")->required();
  cmd->add_option("--material", a.material, "particle material (default: the card's first)");
  cmd->add_option("--surface", a.surface, "plate/slope/plane material (default: the particle's)");
  cmd->add_option("--height-m", a.height_m, "drop height")->capture_default_str();
  cmd->add_option("--slope-deg", a.slope_deg, "slope angle (roll)")->capture_default_str();
  cmd->add_option("--tilt-start-deg", a.tilt_start_deg,
                  "initial plane angle (default: onset − 3°)");
  cmd->add_option("--tilt-rate-deg-s", a.tilt_rate_deg_s, "tilting rate")->capture_default_str();
  cmd->add_option("--youngs-scale", a.youngs_scale, "factor on every Young's modulus")
      ->capture_default_str();
  cmd->add_option("--rayleigh-fraction", a.rayleigh_fraction,
                  "time step / Rayleigh time (default 0.01; heap 0.15, a heap of clumps 0.5)")
      ->capture_default_str();
  cmd->add_option("--n", a.n, "heap: number of spheres")->capture_default_str();
  cmd->add_option("--threads", a.threads, "heap: OpenMP threads")->capture_default_str();
  cmd->add_option("--seed", a.seed, "heap: filling seed")->capture_default_str();
  cmd->add_option("--max-time-s", a.max_time_s, "heap: longest run after the gate opens")
      ->capture_default_str();
  cmd->add_option("--emit-liggghts", a.emit_liggghts,
                  "also write the equivalent LIGGGHTS deck here (drop, roll, tilt, heap)");
  cmd->add_option("--checkpoint", a.checkpoint,
                  "heap: write the run's state to FILE as it goes; a run that finds FILE "
                  "continues from it (to the same bits)");
  cmd->add_option("--checkpoint-every-s", a.checkpoint_every_s,
                  "heap: simulated seconds between checkpoints")
      ->capture_default_str();
  cmd->add_option("--stop-at-s", a.stop_at_s,
                  "heap: stop at this simulated time with a checkpoint (needs --checkpoint)");
  cmd->add_option("--session", a.session,
                  "heap: a session folder; with --experiment, its funnel, count, material and "
                  "surface");
  cmd->add_option("--experiment", a.experiment_id, "heap: the experiment id in --session");
  cmd->add_flag("--progress", a.progress,
                "heap: a line on stderr every 0.1 s simulated (phase, time, largest speed)");
  return cmd;
}

namespace {
imaging::Track ToTrack(const std::vector<sim::Sample>& traj, double r, double mm_per_px) {
  imaging::Track t;
  t.segmentation = "simulation";
  const double k = 1000.0 / mm_per_px;
  for (size_t i = 0; i < traj.size(); ++i) {
    imaging::TrackPoint p;
    p.frame = static_cast<int>(i);
    p.t_s = traj[i].t_s;
    p.found = true;
    p.x_px = traj[i].x.x() * k;
    p.y_px = -traj[i].x.z() * k;  // image y down
    p.radius_px = r * k;
    t.points.push_back(p);
  }
  return t;
}

void WriteTrajectory(const std::string& path, const std::vector<sim::Sample>& traj) {
  io::H5Table tab;
  tab.group = "trajectory";
  std::vector<double> t, x, y, z, vx, vz;
  for (const auto& s : traj) {
    t.push_back(s.t_s), x.push_back(s.x.x()), y.push_back(s.x.y()), z.push_back(s.x.z());
    vx.push_back(s.v.x()), vz.push_back(s.v.z());
  }
  tab.columns = {{"t_s", "s", t}, {"x_m", "m", x},       {"y_m", "m", y},
                 {"z_m", "m", z}, {"vx_mps", "m/s", vx}, {"vz_mps", "m/s", vz}};
  io::WriteH5Tables(path, {tab});
}
}  // namespace

void RunSim(const SimArgs& a) {
  const sim::MaterialCard card = sim::MaterialCard::Load(a.params);
  sim::ScenarioOptions o;
  o.material = a.material.empty() ? 0 : card.MaterialIndex(a.material, "--material");
  o.surface = a.surface.empty() ? o.material : card.MaterialIndex(a.surface, "--surface");
  o.sim.youngs_scale = a.youngs_scale;
  // Single-particle scenarios step finely (FineSimOptions); heaps at their own step (below).
  if (a.rayleigh_fraction < 0) throw InputError(a.params, "--rayleigh-fraction must be > 0");
  if (a.rayleigh_fraction > 0) o.sim.rayleigh_fraction = a.rayleigh_fraction;
  o.sample_fps = a.sample_fps;
  std::string err;
  if (!o.sim.IsValid(&err)) throw InputError(a.params, err);
  // A missing pair is an error before any work (a session heap checks its own pair).
  if (a.session.empty()) card.Pair(o.material, o.surface);
  double r = 0.5 * sim::DiameterOf(card, o);  // a session heap may change the material
  std::filesystem::create_directories(a.out);
  const auto t0 = std::chrono::steady_clock::now();
  json summary = {{"experiment", a.experiment},
                  {"params", a.params},
                  {"material", card.material(o.material).name},
                  {"surface", card.material(o.surface).name},
                  {"diameter_m", 2 * r},
                  {"youngs_scale", a.youngs_scale}};
  std::vector<sim::Sample> traj;
  if (a.experiment == "drop") {
    if (!(a.height_m > 0) || !std::isfinite(a.height_m))
      throw InputError(a.params, "--height-m must be > 0");
    const sim::DropResult d = sim::SimulateDrop(card, o, a.height_m, 3);
    if (d.impacts.empty()) throw InputError(a.params, "the particle never reached the plate");
    json impacts = json::array();
    for (const auto& i : d.impacts)
      impacts.push_back(
          {{"t_s", i.t_s}, {"v_in_mps", i.v_in_mps}, {"v_out_mps", i.v_out_mps}, {"cor", i.cor}});
    summary["cor"] = d.impacts[0].cor;
    summary["impacts"] = impacts;
    summary["dt_s"] = d.dt_s;
    summary["steps"] = d.steps;
    try {
      imaging::DropOptions dopt;
      dopt.mm_per_px = 0.5;
      const auto m = imaging::MeasureDrop(ToTrack(d.trajectory, r, 0.5), dopt, a.params);
      summary["cor_measured"] = m.impacts[0].cor;  // the lab operator on the 800 fps trajectory
    } catch (const InputError&) {
      summary["cor_measured"] = nullptr;
    }
    traj = d.trajectory;
    if (!a.emit_liggghts.empty())
      summary["liggghts_deck"] = sim::WriteLiggghtsDropDeck(
          card, o, a.height_m, d.dt_s, d.impacts[0].t_s + 0.05, a.emit_liggghts);
  } else if (a.experiment == "roll") {
    const sim::RollResult rr = sim::SimulateRoll(card, o, a.slope_deg, 0.4);
    if (!a.emit_liggghts.empty())
      summary["liggghts_deck"] =
          sim::WriteLiggghtsRollDeck(card, o, a.slope_deg, rr.dt_s, 0.4, a.emit_liggghts);
    summary["accel_mps2"] = rr.accel_mps2;
    summary["rolls"] = rr.rolls;
    summary["slope_deg"] = a.slope_deg;
    summary["mu_r_input"] = card.Pair(o.material, o.surface).rolling_friction;
    summary["dt_s"] = rr.dt_s;
    summary["steps"] = rr.steps;
    summary["mu_r_measured"] = nullptr;
    if (rr.rolls) {
      imaging::RollOptions ropt;
      ropt.mm_per_px = 0.5;
      ropt.diameter_mm = 2000 * r;
      ropt.slope_deg = a.slope_deg;
      // Skip the first quarter: the contact settles from its initial overlap.
      std::vector<sim::Sample> later(rr.trajectory.begin() + rr.trajectory.size() / 4,
                                     rr.trajectory.end());
      summary["mu_r_measured"] = imaging::MeasureRoll(ToTrack(later, r, 0.5), ropt, a.params).mu_r;
    }
    traj = rr.trajectory;
  } else if (a.experiment == "heap") {
    sim::HeapOptions ho;
    ho.n_particles = a.n;
    if (a.session.empty() != a.experiment_id.empty())
      throw InputError(a.params, "--session and --experiment go together");
    if (!a.session.empty()) {
      const auto mf = (std::filesystem::path(a.session) / "manifest.json").string();
      const json manifest = io::ReadJsonFile(mf);
      json found;
      for (const auto& e : manifest.value("experiments", json::array()))
        if (e.is_object() && e.value("id", "") == a.experiment_id) found = e;
      if (!found.is_object() || found.value("type", "") != "heap")
        throw InputError(mf, fmt::format("no heap experiment '{}'", a.experiment_id));
      const calib::HeapExperiment h = calib::ParseHeapExperiment(found, card, mf, a.session);
      o.material = card.MaterialIndex(h.material, "experiment material");
      o.surface = card.MaterialIndex(h.surface, "experiment surface");
      card.Pair(o.material, o.surface);
      if (h.n_particles == 0)
        throw InputError(mf, fmt::format("experiment '{}': field 'n_particles' (or 'mass_kg') is "
                                         "needed to simulate the heap",
                                         h.id));
      ho.n_particles = h.n_particles;
      ho.funnel = h.funnel;
      summary["material"] = h.material;
      summary["surface"] = h.surface;
      summary["session"] = a.session;
      summary["experiment_id"] = h.id;
      r = 0.5 * sim::DiameterOf(card, o);
      summary["diameter_m"] = 2 * r;
    }
    ho.threads = a.threads;
    ho.seed = a.seed;
    ho.max_time_s = a.max_time_s;
    if (a.progress)
      ho.progress = [](const char* phase, double t, double v) {
        std::cerr << fmt::format("burdencal: heap {} t {:.2f} s, largest speed {:.3f} m/s\n", phase,
                                 t, v);
      };
    ho.checkpoint = a.checkpoint;
    ho.checkpoint_every_s = a.checkpoint_every_s;
    ho.stop_at_s = a.stop_at_s;
    // The heap's own step unless one was given (the session may have changed the material).
    if (a.rayleigh_fraction == 0)
      o.sim.rayleigh_fraction = sim::HeapRayleighFraction(card, o.material);
    summary["rayleigh_fraction"] = o.sim.rayleigh_fraction;
    const sim::HeapResult hr = sim::SimulateHeap(card, o, ho);
    if (hr.stopped) {
      // Nothing else is written: the outputs of a finished heap only.
      std::cerr << fmt::format(
          "burdencal: heap stopped at t {:.3f} s; state in {} (run the same command without "
          "--stop-at-s, or with a later one, to continue)\n",
          hr.end_s, a.checkpoint);
      return;
    }
    if (!a.emit_liggghts.empty())
      summary["liggghts_deck"] = sim::WriteLiggghtsHeapDeck(card, o, hr, a.emit_liggghts);
    // The heap through the lab's operator, as the calibration reads it: side views from four
    // azimuths (side_view_000.png ... ), each measured by `measure heap`; angle_deg is their
    // mean and angle_se_deg its standard error. side_view.png is the 0° view. A heap no view
    // can read (too flat for the 20–80 % flank rule, say) keeps every other result: the angles
    // are null and the reason is in angle_error.
    calib::HeapViewOptions vo;
    vo.dir = a.out;
    vo.max_height_m = hr.orifice_height_m;
    summary.update(calib::HeapBulkJson(hr, 2 * r));
    summary["height_mm"] = summary["height_particles_mm"];
    if (summary["funnel_jammed"])
      std::cerr << fmt::format(
          "burdencal: warning: the funnel jammed: {} of {} particles stayed "
          "above the outlet\n",
          summary["n_in_funnel"].get<int>(), hr.n_particles);
    try {
      const calib::HeapObservables hs = calib::MeasureSimulatedHeap(hr.x, hr.radius, 2 * r, vo);
      const json hj = hs.ToJson();
      for (const char* k : {"angle_deg", "angle_se_deg", "angle_left_deg", "angle_right_deg",
                            "views", "profile", "profile_particles", "height_mm", "base_mm"})
        summary[k] = hj[k];
      // angle_u_deg: the standard error over the views (the spread of the eight flanks), not
      // a single view's line-fit covariance.
      summary["angle_u_deg"] = hs.angle_se_deg;
      std::filesystem::copy_file(std::filesystem::path(a.out) / hs.views[0].image,
                                 std::filesystem::path(a.out) / "side_view.png",
                                 std::filesystem::copy_options::overwrite_existing);
    } catch (const InputError& e) {
      summary["angle_error"] = e.what();
      for (const char* k : {"angle_deg", "angle_u_deg", "angle_left_deg", "angle_right_deg"})
        summary[k] = nullptr;
      std::cerr << "burdencal: warning: no angle of repose: " << e.what() << "\n";
    }
    summary["gate_to_rest_wall_s"] = hr.gate_to_rest_wall_s;
    summary["at_rest"] = hr.at_rest;
    summary["gate_open_s"] = hr.gate_open_s;
    summary["end_s"] = hr.end_s;
    summary["dt_s"] = hr.dt_s;
    summary["steps"] = hr.steps;
    summary["threads"] = a.threads;
    summary["side_view"] = "side_view.png";
    io::H5Table tab;
    tab.group = "particles";
    std::vector<double> px, py, pz, pr, pc, pp;
    for (size_t i = 0; i < hr.x.size(); ++i)
      px.push_back(hr.x[i].x()), py.push_back(hr.x[i].y()), pz.push_back(hr.x[i].z()),
          pr.push_back(hr.radius[i]), pc.push_back(hr.coordination[hr.particle[i]]),
          pp.push_back(hr.particle[i]);
    tab.columns = {{"x_m", "m", px},      {"y_m", "m", py},      {"z_m", "m", pz},
                   {"radius_m", "m", pr}, {"contacts", "1", pc}, {"particle", "1", pp}};
    // Beside the particles, what calibration and diagnosis compare: the surface profile
    // (/profile: from the views and from the particles, NaN where a bin is empty) and the
    // bottom porosity boxes (/boxes: centre x of each box, its porosity).
    std::vector<io::H5Table> tables = {tab};
    auto numbers = [](const json& a) {
      std::vector<double> v;
      for (const auto& x : a) v.push_back(x.is_number() ? x.get<double>() : NAN);
      return v;
    };
    if (summary.contains("profile") && summary["profile"].is_object()) {
      io::H5Table prof;
      prof.group = "profile";
      prof.columns = {{"r_mm", "mm", numbers(summary["profile"]["r_mm"])},
                      {"h_view_mm", "mm", numbers(summary["profile"]["h_mm"])},
                      {"h_particles_mm", "mm", numbers(summary["profile_particles"]["h_mm"])}};
      tables.push_back(prof);
    }
    {
      io::H5Table boxes;
      boxes.group = "boxes";
      const std::vector<double> bpd = numbers(summary["bpd"]);
      std::vector<double> xc;
      const double w = 0.05 * (2 * r) / 0.014;  // the thesis's 5 cm boxes, scaled with d
      for (size_t b = 0; b < bpd.size(); ++b) xc.push_back((b + 0.5) * w);
      boxes.columns = {{"x_centre_m", "m", xc}, {"porosity", "1", bpd}};
      tables.push_back(boxes);
    }
    io::WriteH5Tables((std::filesystem::path(a.out) / "particles.h5").string(), tables);
    sim::WriteVtkSpheres((std::filesystem::path(a.out) / "particles.vtk").string(), hr.x, hr.radius,
                         {{"particle", pp}, {"contacts", pc}});
    summary["vtk"] = "particles.vtk";
  } else {
    const double mu = card.Pair(o.material, o.surface).static_friction;
    const double onset = std::atan(mu) * 180 / M_PI;
    const double start = a.tilt_start_deg >= 0 ? a.tilt_start_deg : std::max(0.0, onset - 3);
    const sim::TiltResult tr = sim::SimulateTilt(card, o, start, a.tilt_rate_deg_s);
    if (!a.emit_liggghts.empty())
      summary["liggghts_deck"] = sim::WriteLiggghtsTiltDeck(
          card, o, start, a.tilt_rate_deg_s, tr.dt_s, tr.steps * tr.dt_s + 0.3, a.emit_liggghts);
    summary["onset_angle_deg"] = tr.onset_angle_deg >= 0 ? json(tr.onset_angle_deg) : json(nullptr);
    summary["mu_s_input"] = mu;
    summary["dt_s"] = tr.dt_s;
    summary["steps"] = tr.steps;
    traj = tr.trajectory;
  }
  summary["wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!traj.empty()) {
    WriteTrajectory((std::filesystem::path(a.out) / "trajectory.h5").string(), traj);
    std::vector<sim::Vec3> pts;
    std::vector<double> t, speed;
    for (const auto& q : traj) pts.push_back(q.x), t.push_back(q.t_s), speed.push_back(q.v.norm());
    sim::WriteVtkPolyline((std::filesystem::path(a.out) / "trajectory.vtk").string(), pts,
                          {{"t_s", t}, {"speed_mps", speed}});
    summary["vtk"] = "trajectory.vtk";
  }
  if (summary.contains("liggghts_deck")) {
    // What the deck could not carry is said, not dropped in silence.
    const std::vector<std::string> lost = sim::LiggghtsCannotExpress(card, o);
    summary["liggghts_not_expressed"] = lost;
    for (const auto& l : lost)
      std::cerr << "burdencal: warning: not in LIGGGHTS 3.8: " << l << "\n";
  }
  io::WriteJsonAtomic(std::filesystem::path(a.out) / "summary.json", summary);
  std::cout << summary.dump(2) << "\n";
}

}  // namespace burdencal::cli
