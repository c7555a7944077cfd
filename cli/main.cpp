// burdencal: the command-line front end. Thin: parses options, calls the libraries, writes
// JSON/CSV/HDF5 atomically, and turns every InputError into one line on stderr and exit 2.
// The commands and JSON keys are a contract (README.md, docs/cli.md): add, never rename.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "bench_dem.h"
#include "burdencal/calib/heap_session.h"
#include "burdencal/calib/validate.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/drop.h"
#include "burdencal/imaging/drum.h"
#include "burdencal/imaging/fit.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/imaging/roll.h"
#include "burdencal/imaging/session.h"
#include "burdencal/imaging/tilt.h"
#include "burdencal/imaging/tracker.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/h5_table.h"
#include "campaign_command.h"
#include "diagnose_command.h"
#include "export_commands.h"
#include "fit_commands.h"
#include "furnace_command.h"
#include "sim_commands.h"

using nlohmann::json;
namespace im = burdencal::imaging;
namespace io = burdencal::io;
using burdencal::InputError;

namespace {

struct Common {
  std::string media;
  double fps = 0;
  double mm_per_px = 0;
  std::string json_out, csv_out, h5_out;
  std::string segment = "auto";
  std::vector<int> roi;
  double max_area_px = 0, min_area_px = 10;
};

void RequirePositive(double v, const char* flag, const std::string& file) {
  if (!(v > 0) || !std::isfinite(v))
    throw InputError(file, fmt::format("{} must be a positive number (got {})", flag, v));
}

im::TrackOptions TrackOptionsFrom(const Common& c) {
  im::TrackOptions o;
  if (c.segment == "background")
    o.segmentation = im::TrackOptions::Segmentation::kBackground;
  else if (c.segment == "threshold")
    o.segmentation = im::TrackOptions::Segmentation::kThreshold;
  else if (c.segment != "auto")
    throw InputError(c.media, "--segment must be auto, background or threshold");
  if (!c.roi.empty()) {
    if (c.roi.size() != 4) throw InputError(c.media, "--roi takes x,y,width,height");
    o.roi_x = c.roi[0], o.roi_y = c.roi[1], o.roi_w = c.roi[2], o.roi_h = c.roi[3];
  }
  o.max_area_px = c.max_area_px;
  o.min_area_px = c.min_area_px;
  return o;
}

void AddTrackOptions(CLI::App* cmd, Common& c) {
  cmd->add_option("--segment", c.segment, "auto | background | threshold")->capture_default_str();
  cmd->add_option("--roi", c.roi, "region of interest x,y,width,height (px)")->delimiter(',');
  cmd->add_option("--min-area-px", c.min_area_px, "smallest particle blob (px)")
      ->capture_default_str();
  cmd->add_option("--max-area-px", c.max_area_px, "largest particle blob (px), 0 = none")
      ->capture_default_str();
  cmd->add_option("--h5", c.h5_out, "also write the tracked centres to this HDF5 file");
}

void Emit(const json& j, const std::string& out) {
  if (out.empty() || out == "-")
    std::cout << j.dump(2) << "\n";
  else
    io::WriteJsonAtomic(out, j);
}

void WriteTrackH5(const im::Track& t, const std::string& path, const std::string& source,
                  double mm_per_px) {
  io::H5Table tab;
  tab.group = "track";
  tab.attributes = {{"source", source}, {"segmentation", t.segmentation}};
  std::vector<double> f, ts, found, x, y, r;
  for (const auto& p : t.points) {
    f.push_back(p.frame), ts.push_back(p.t_s), found.push_back(p.found);
    x.push_back(p.found ? p.x_px : NAN), y.push_back(p.found ? p.y_px : NAN);
    r.push_back(p.found ? p.radius_px : NAN);
  }
  tab.columns = {{"frame", "1", f}, {"t_s", "s", ts},  {"found", "1", found},
                 {"x_px", "px", x}, {"y_px", "px", y}, {"radius_px", "px", r}};
  if (mm_per_px > 0) tab.attributes["mm_per_px"] = fmt::format("{}", mm_per_px);
  io::WriteH5Tables(path, {tab});
}

json TrackJson(const im::Track& t, const Common& c) {
  json frames = json::array();
  for (const auto& p : t.points) {
    json f = {{"frame", p.frame}, {"t_s", p.t_s}, {"found", p.found}};
    if (p.found) {
      f["x_px"] = p.x_px, f["y_px"] = p.y_px, f["radius_px"] = p.radius_px;
      f["touches_border"] = p.touches_border;
      if (c.mm_per_px > 0) f["x_mm"] = p.x_px * c.mm_per_px, f["y_mm"] = p.y_px * c.mm_per_px;
    }
    frames.push_back(f);
  }
  json j = {{"source", c.media},
            {"fps", c.fps},
            {"segmentation", t.segmentation},
            {"frames_total", t.points.size()},
            {"frames_found", t.found_count()},
            {"frames", frames}};
  if (c.mm_per_px > 0) j["mm_per_px"] = c.mm_per_px;
  if (t.found_count() >= 4) {
    const im::PathSummary s = im::SummarizePath(t);
    json path = {{"n_used", s.n_used},
                 {"direction_deg", s.direction_deg},
                 {"perpendicular_rms_px", s.perpendicular_rms_px},
                 {"speed_px_s", s.speed_px_s},
                 {"speed_px_s_u", s.speed_u_px_s},
                 {"linear_rms_px", s.linear_rms_px},
                 {"accel_px_s2", s.accel_px_s2},
                 {"accel_px_s2_u", s.accel_u_px_s2}};
    if (c.mm_per_px > 0) {
      const double k = c.mm_per_px / 1000.0;
      path["speed_mps"] = s.speed_px_s * k;
      path["speed_mps_u"] = s.speed_u_px_s * k;
      path["accel_mps2"] = s.accel_px_s2 * k;
      path["accel_mps2_u"] = s.accel_u_px_s2 * k;
    }
    j["path"] = path;
  }
  return j;
}

std::string TrackCsv(const im::Track& t, const Common& c) {
  std::ostringstream os;
  os << "frame,t_s,found,x_px,y_px,radius_px" << (c.mm_per_px > 0 ? ",x_mm,y_mm" : "") << "\n";
  for (const auto& p : t.points) {
    os << fmt::format("{},{:.9g},{},", p.frame, p.t_s, p.found ? 1 : 0);
    if (p.found) {
      os << fmt::format("{:.6f},{:.6f},{:.4f}", p.x_px, p.y_px, p.radius_px);
      if (c.mm_per_px > 0)
        os << fmt::format(",{:.6f},{:.6f}", p.x_px * c.mm_per_px, p.y_px * c.mm_per_px);
    } else {
      os << ",," << (c.mm_per_px > 0 ? ",," : "");
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "burdencal: lab media -> measured DEM parameters (restitution, friction, angle of repose)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "burdencal 0.1.0");

  // --- track ---
  Common tr;
  auto* track = app.add_subcommand("track", "track the particle centre in every frame");
  track->add_option("MEDIA", tr.media, "video file, frame directory or Photron .cihx")->required();
  track->add_option("--fps", tr.fps, "frame rate (overrides the container's)")->required();
  track->add_option("--mm-per-px", tr.mm_per_px, "image scale");
  track->add_option("--json", tr.json_out, "write JSON here (default stdout)");
  track->add_option("--csv", tr.csv_out, "write CSV here instead of JSON");
  AddTrackOptions(track, tr);

  // --- measure ---
  auto* measure =
      app.add_subcommand("measure", "measure COR, rolling/static friction or angle of repose");
  measure->require_subcommand(1);
  Common dr;
  double drop_diam_mm = 0, drop_height_m = 0;
  bool drop_drag = false;
  auto* mdrop =
      measure->add_subcommand("drop", "coefficient of restitution from a drop-bounce video");
  mdrop->add_option("MEDIA", dr.media)->required();
  mdrop->add_option("--fps", dr.fps)->required();
  mdrop->add_option("--mm-per-px", dr.mm_per_px)->required();
  mdrop->add_option("--diameter-mm", drop_diam_mm,
                    "particle diameter (reported, checks the track)");
  mdrop->add_option("--height-m", drop_height_m,
                    "drop height, for the first impact's height ratio");
  mdrop->add_flag("--drag", drop_drag, "fit a quadratic air-drag term");
  mdrop->add_option("--json", dr.json_out);
  AddTrackOptions(mdrop, dr);

  Common ro;
  double roll_diam_mm = 0, roll_slope = 0, roll_inertia = 0.4;
  auto* mroll = measure->add_subcommand("roll", "rolling friction from a rolling-slope video");
  mroll->add_option("MEDIA", ro.media)->required();
  mroll->add_option("--fps", ro.fps)->required();
  mroll->add_option("--mm-per-px", ro.mm_per_px)->required();
  mroll->add_option("--diameter-mm", roll_diam_mm)->required();
  mroll->add_option("--slope-deg", roll_slope, "slope angle (default: measured from the video)");
  mroll->add_option("--inertia-factor", roll_inertia, "I/(m r^2): 0.4 solid sphere")
      ->capture_default_str();
  mroll->add_option("--json", ro.json_out);
  AddTrackOptions(mroll, ro);

  Common ti;
  auto* mtilt = measure->add_subcommand("tilt", "static friction from a tilting-plane video");
  mtilt->add_option("MEDIA", ti.media)->required();
  mtilt->add_option("--fps", ti.fps)->required();
  mtilt->add_option("--json", ti.json_out);

  Common he;
  double square_mm = 0;
  auto* mheap = measure->add_subcommand("heap", "angle of repose and profile from a heap photo");
  mheap->add_option("IMAGE", he.media)->required();
  mheap->add_option("--mm-per-px", he.mm_per_px, "image scale (or use a checkerboard)");
  mheap->add_option("--checker-square-mm", square_mm,
                    "scale from a checkerboard of this square size");
  std::string heap_polarity = "auto", heap_flank = "both";
  mheap->add_option("--roi", he.roi, "region of interest x,y,width,height (px)")->delimiter(',');
  mheap
      ->add_option("--polarity", heap_polarity,
                   "dark heap on a light backdrop, light on dark, or auto")
      ->capture_default_str();
  mheap
      ->add_option("--flank", heap_flank,
                   "both flanks, or the one free flank of a half-heap against a wall")
      ->capture_default_str();
  double heap_elevation_deg = 0;
  mheap
      ->add_option("--camera-elevation-deg", heap_elevation_deg,
                   "camera elevation above table level (the table top seen as a band)")
      ->capture_default_str();
  mheap->add_option("--json", he.json_out);

  Common dm;
  std::string drum_polarity = "dark";
  std::vector<double> drum_circle;
  auto* mdrum = measure->add_subcommand(
      "drum", "dynamic angle of repose and free-surface profile from a rotating-drum photo");
  mdrum->add_option("IMAGE", dm.media)->required();
  mdrum->add_option("--mm-per-px", dm.mm_per_px, "image scale (profile in mm)");
  mdrum->add_option("--polarity", drum_polarity, "powder dark (backlit drum) or light")
      ->capture_default_str();
  mdrum->add_option("--drum", drum_circle, "the drum's window cx,cy,r (px; default: found)")
      ->delimiter(',');
  mdrum->add_option("--json", dm.json_out);

  // --- synth ---
  auto* synth = app.add_subcommand("synth", "render an experiment with known truth (virtual lab)");
  std::string synth_exp, synth_truth, synth_out, synth_cache;
  synth
      ->add_option("EXPERIMENT", synth_exp,
                   "drop | roll | tilt | heap | drum | session | heap-session (DEM heaps)")
      ->required()
      ->check(CLI::IsMember({"drop", "roll", "tilt", "heap", "drum", "session", "heap-session"}));
  synth->add_option("--truth", synth_truth, "truth specification (JSON)")->required();
  synth->add_option("--out", synth_out, "output directory")->required();
  synth->add_option("--cache", synth_cache,
                    "session: keep rendered clips here and reuse them (by specification)");

  // --- run ---
  auto* run =
      app.add_subcommand("run", "measure every experiment of a lab session (manifest.json)");
  std::string run_session, run_out, run_db;
  int run_budget = 40, run_threads = 2, run_seeds = 3, run_validate_seeds = 3, run_np = 2;
  run->add_option("SESSION", run_session, "session folder with manifest.json")->required();
  run->add_option("--out", run_out, "output folder (results.json, card.json, fit.json)")
      ->required();
  run->add_option("--budget", run_budget, "fit stage: DEM heap runs it may use")
      ->capture_default_str();
  run->add_option("--threads", run_threads, "fit stage: OpenMP threads per DEM run")
      ->capture_default_str();
  run->add_option("--seeds", run_seeds, "fit stage: seeds of the DEM verification")
      ->capture_default_str();
  run->add_option("--db", run_db, "fit stage: run database (default OUT/runs.h5)");
  run->add_option("--validate-seeds", run_validate_seeds,
                  "validate stage: fillings per heap in LIGGGHTS and our DEM (0: no validation)");
  run->add_option("--np", run_np, "validate stage: LIGGGHTS ranks (mpirun -np N)");
  // The diagnosis stage's heap candidates, as `diagnose` takes them.
  burdencal::cli::DiagnoseArgs run_candidates;
  burdencal::cli::AddHeapCandidateOptions(run, run_candidates);

  burdencal::cli::SimArgs sim_args;
  auto* simcmd = burdencal::cli::AddSimCommand(app, sim_args);
  burdencal::cli::FitArgs fit_args;
  auto* fitcmd = burdencal::cli::AddFitCommand(app, fit_args);
  burdencal::cli::CampaignArgs campaign_args;
  auto* campaigncmd = burdencal::cli::AddCampaignCommand(app, campaign_args);
  burdencal::cli::ExportArgs export_args;
  auto* exportcmd = burdencal::cli::AddExportCommand(app, export_args);
  burdencal::cli::ValidateArgs validate_args;
  auto* validatecmd = burdencal::cli::AddValidateCommand(app, validate_args);
  burdencal::cli::FurnaceArgs furnace_args;
  auto* furnacecmd = burdencal::cli::AddFurnaceCommand(app, furnace_args);
  burdencal::cli::DiagnoseArgs diagnose_args;
  auto* diagnosecmd = burdencal::cli::AddDiagnoseCommand(app, diagnose_args);
  burdencal::cli::RunsArgs runs_args;
  auto* runscmd = burdencal::cli::AddRunsCommand(app, runs_args);
  burdencal::cli::BenchArgs bench_args;
  auto* benchdem = burdencal::cli::AddBenchCommand(app, bench_args);
  burdencal::cli::BenchDiagnoseArgs bench_diagnose_args;
  auto* benchdiagnose = burdencal::cli::AddBenchDiagnoseCommand(app, bench_diagnose_args);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and exits 0; a bad option or value is one line naming the option and what
    // is wrong, exit 1 (docs/cli.md: command-line syntax), not CLI11's own codes (105, 106…).
    if (e.get_exit_code() == 0) return app.exit(e);
    const std::string first = argc > 1 ? argv[1] : "";
    const auto named = app.get_subcommands(
        [&](const CLI::App* c) { return !first.empty() && c->check_name(first); });
    if (!first.empty() && first[0] != '-' && named.empty())
      std::cerr << "burdencal: unknown command '" << argv[1] << "' (see --help)\n";
    else
      std::cerr << "burdencal: " << e.what() << " (see --help)\n";
    return 1;
  }

  try {
    if (*track) {
      RequirePositive(tr.fps, "--fps", tr.media);
      if (track->count("--mm-per-px")) RequirePositive(tr.mm_per_px, "--mm-per-px", tr.media);
      const im::Track t = im::TrackParticle(tr.media, tr.fps, TrackOptionsFrom(tr));
      if (!tr.h5_out.empty()) WriteTrackH5(t, tr.h5_out, tr.media, tr.mm_per_px);
      if (tr.csv_out == "-")
        std::cout << TrackCsv(t, tr);
      else if (!tr.csv_out.empty())
        io::WriteFileAtomic(tr.csv_out, TrackCsv(t, tr));
      if (!tr.json_out.empty() || tr.csv_out.empty()) Emit(TrackJson(t, tr), tr.json_out);
    } else if (*mdrop) {
      RequirePositive(dr.fps, "--fps", dr.media);
      RequirePositive(dr.mm_per_px, "--mm-per-px", dr.media);
      const im::Track t = im::TrackParticle(dr.media, dr.fps, TrackOptionsFrom(dr));
      if (!dr.h5_out.empty()) WriteTrackH5(t, dr.h5_out, dr.media, dr.mm_per_px);
      im::DropOptions o;
      o.mm_per_px = dr.mm_per_px;
      o.fit_drag = drop_drag;
      o.drop_height_m = drop_height_m;
      const im::DropSummary s = im::MeasureDrop(t, o, dr.media);
      json impacts = json::array();
      for (const auto& i : s.impacts) {
        json ji = {{"t_s", i.t_s},
                   {"v_in_mps", i.v_in_mps},
                   {"v_out_mps", i.v_out_mps},
                   {"cor", i.cor},
                   {"cor_u", i.cor_u}};
        ji["cor_height_ratio"] = i.cor_height_ratio ? json(*i.cor_height_ratio) : json(nullptr);
        impacts.push_back(ji);
      }
      double d_px = 0;
      int n = 0;
      for (const auto& p : t.points)
        if (p.found) d_px += 2 * p.radius_px, ++n;
      json j = {{"source", dr.media},
                {"fps", dr.fps},
                {"mm_per_px", dr.mm_per_px},
                {"cor", s.impacts[0].cor},
                {"cor_u", s.impacts[0].cor_u},
                {"impacts", impacts},
                {"accel_mps2", s.accel_mps2},
                {"accel_mps2_u", s.accel_u_mps2},
                {"drag_per_m", s.drag_per_m},
                {"drag_u_per_m", s.drag_u_per_m},
                {"residual_rms_px", s.residual_rms_px},
                {"arcs", s.arcs},
                {"frames_used", s.frames_used},
                {"diameter_tracked_mm", d_px / n * dr.mm_per_px},
                {"segmentation", t.segmentation}};
      if (drop_diam_mm > 0) j["diameter_mm"] = drop_diam_mm;
      Emit(j, dr.json_out);
    } else if (*mroll) {
      RequirePositive(ro.fps, "--fps", ro.media);
      RequirePositive(ro.mm_per_px, "--mm-per-px", ro.media);
      RequirePositive(roll_diam_mm, "--diameter-mm", ro.media);
      im::RollOptions o;
      o.mm_per_px = ro.mm_per_px;
      o.diameter_mm = roll_diam_mm;
      o.inertia_factor = roll_inertia;
      if (mroll->count("--slope-deg")) {
        if (!(roll_slope > 0 && roll_slope < 90))
          throw InputError(ro.media,
                           fmt::format("--slope-deg must be in (0, 90) (got {})", roll_slope));
        o.slope_deg = roll_slope;
      }
      const im::Track t = im::TrackParticle(ro.media, ro.fps, TrackOptionsFrom(ro));
      if (!ro.h5_out.empty()) WriteTrackH5(t, ro.h5_out, ro.media, ro.mm_per_px);
      const im::RollSummary s = im::MeasureRoll(t, o, ro.media);
      Emit(s.ToJson(), ro.json_out);
    } else if (*mtilt) {
      RequirePositive(ti.fps, "--fps", ti.media);
      const im::TiltSummary s = im::MeasureTilt(ti.media, ti.fps, {});
      Emit(s.ToJson(), ti.json_out);
    } else if (*mheap) {
      im::HeapOptions o;
      if (mheap->count("--mm-per-px")) {
        RequirePositive(he.mm_per_px, "--mm-per-px", he.media);
        o.mm_per_px = he.mm_per_px;
      }
      if (mheap->count("--checker-square-mm")) {
        RequirePositive(square_mm, "--checker-square-mm", he.media);
        o.checker_square_mm = square_mm;
      }
      if (!he.roi.empty()) {
        if (he.roi.size() != 4) throw InputError(he.media, "--roi takes x,y,width,height");
        o.roi_x = he.roi[0], o.roi_y = he.roi[1], o.roi_w = he.roi[2], o.roi_h = he.roi[3];
      }
      o.polarity = heap_polarity, o.flank = heap_flank;
      o.camera_elevation_deg = heap_elevation_deg;
      const im::HeapSummary s = im::MeasureHeap(he.media, o);
      Emit(s.ToJson(), he.json_out);
    } else if (*mdrum) {
      im::DrumOptions o;
      if (mdrum->count("--mm-per-px")) {
        RequirePositive(dm.mm_per_px, "--mm-per-px", dm.media);
        o.mm_per_px = dm.mm_per_px;
      }
      if (!drum_circle.empty()) {
        if (drum_circle.size() != 3 || !(drum_circle[2] > 0))
          throw InputError(dm.media, "--drum takes cx,cy,r (px, r > 0)");
        o.drum_cx_px = drum_circle[0], o.drum_cy_px = drum_circle[1];
        o.drum_radius_px = drum_circle[2];
      }
      o.polarity = drum_polarity;
      Emit(im::MeasureDrum(dm.media, o).ToJson(), dm.json_out);
    } else if (*benchdiagnose) {
      burdencal::cli::RunBenchDiagnose(bench_diagnose_args);
    } else if (*benchdem) {
      burdencal::cli::RunBenchDem(bench_args);
    } else if (*fitcmd) {
      return burdencal::cli::RunFit(fit_args);
    } else if (*campaigncmd) {
      return burdencal::cli::RunCampaign(campaign_args);
    } else if (*exportcmd) {
      burdencal::cli::RunExport(export_args);
    } else if (*validatecmd) {
      return burdencal::cli::RunValidate(validate_args);
    } else if (furnacecmd->parsed()) {
      burdencal::cli::RunFurnace(furnace_args);
    } else if (*diagnosecmd) {
      burdencal::cli::RunDiagnose(diagnose_args);
    } else if (*runscmd) {
      burdencal::cli::RunRuns(runs_args);
    } else if (*simcmd) {
      burdencal::cli::RunSim(sim_args);
    } else if (*run) {
      burdencal::cli::CheckHeapCandidateOptions(run_candidates);
      json results = im::RunSession(run_session);
      std::filesystem::create_directories(run_out);
      // The fit stage, when the manifest describes the materials a DEM heap needs: heaps of a
      // material without a measured rolling friction are fitted, the others validate the card.
      const json manifest = io::ReadJsonFile(std::filesystem::path(run_session) / "manifest.json");
      std::optional<burdencal::cli::FitStageResult> fit;
      if (manifest.contains("materials")) {
        fit = burdencal::cli::FitStage(run_session, results, run_out, run_db, run_budget,
                                       run_threads, run_seeds);
        results["fit"] = fit->fit;
      } else {
        io::WriteJsonAtomic(std::filesystem::path(run_out) / "card.json", results["card"]);
      }
      io::WriteJsonAtomic(std::filesystem::path(run_out) / "results.json", results);
      int failed = 0;
      for (const auto& e : results["experiments"]) {
        if (e["ok"]) {
          std::cout << fmt::format("{:<20} ok\n", e["id"].get<std::string>());
        } else {
          ++failed;
          std::cout << fmt::format("{:<20} FAILED: {}\n", e["id"].get<std::string>(),
                                   e["error"].get<std::string>());
        }
      }
      for (const auto& [pair, v] : results["pairs"].items())
        for (const auto& [field, c] : v.items())
          std::cout << fmt::format("{:<16} {:<17} {:.4f} ± {:.4f} (n = {})\n", pair, field,
                                   c["value"].get<double>(), c["u"].get<double>(),
                                   c["n"].get<int>());
      for (const auto& [mat, c] : results["angle_of_repose_deg"].items())
        std::cout << fmt::format("{:<16} {:<17} {:.2f} ± {:.2f} deg (n = {})\n", mat,
                                 "angle_of_repose", c["value"].get<double>(), c["u"].get<double>(),
                                 c["n"].get<int>());
      if (fit) {
        std::cout << fit->summary.BriefReport() << burdencal::cli::KindReport(fit->fit);
        for (const auto& [id, v] : fit->summary.validation.items())
          if (v.contains("angle_deg_mean"))
            std::cout << fmt::format(
                "  validation {:<23} DEM {:.2f} ± {:.2f} deg (n = {}) vs "
                "measured {:.2f} deg\n",
                id, v["angle_deg_mean"].get<double>(), v["angle_deg_sd"].get<double>(),
                v["n_seeds"].get<int>(), v["angle_measured_deg"].get<double>());
      }
      // The diagnosis stage: what the base model gets wrong in the session's clips. A session
      // too thin for it is recorded (with what it would need), not an error of the run.
      try {
        const json candidates = fit ? burdencal::cli::HeapCandidatesStage(
                                          *fit, run_out, run_budget, run_threads, run_seeds, true,
                                          run_candidates.heap_candidates,
                                          run_candidates.shape_kinds, run_candidates.size_width_max)
                                    : json();
        results["diagnosis"] = burdencal::cli::RunDiagnoseStage(
            run_session, run_out, run_threads, fit ? fit->fit : json(), candidates,
            {fit ? &*fit : nullptr, run_budget, run_seeds});
      } catch (const InputError& e) {
        results["diagnosis"] = {{"skipped", e.what()}};
        std::cout << "diagnosis: skipped (" << e.what() << ")\n";
      }
      io::WriteJsonAtomic(std::filesystem::path(run_out) / "results.json", results);
      // The export and validate stages: the fitted card for LIGGGHTS, then in LIGGGHTS.
      if (fit && fit->summary.ExitCode() == 0) {
        try {
          results.update(burdencal::cli::RunExportStages(
              (std::filesystem::path(run_out) / "card.json").string(), run_session, run_out, run_np,
              run_validate_seeds, run_threads,
              results["diagnosis"].contains("verdict")
                  ? (std::filesystem::path(run_out) / "diagnosis").string()
                  : std::string()));
        } catch (const burdencal::calib::EngineError& e) {
          io::WriteJsonAtomic(std::filesystem::path(run_out) / "results.json", results);
          std::cerr << "burdencal: " << e.what() << "\n";
          return 4;
        }
        io::WriteJsonAtomic(std::filesystem::path(run_out) / "results.json", results);
      }
      std::cout << "wrote " << (std::filesystem::path(run_out) / "results.json").string()
                << (fit ? ", card.json (fitted), fit.json and runs.h5" : " and card.json")
                << (results.contains("validate") ? ", export/ and validate.json" : "")
                << (results["diagnosis"].contains("verdict") ? ", diagnosis/\n" : "\n");
      if (failed) return 4;
      if (fit && fit->summary.ExitCode() != 0) return fit->summary.ExitCode();
    } else if (*synth) {
      const json spec = io::ReadJsonFile(synth_truth);
      const json truth = synth_exp == "session" ? burdencal::datasets::SynthSession(
                                                      spec, synth_out, synth_truth, synth_cache)
                         : synth_exp == "heap-session"
                             ? burdencal::calib::SynthHeapSession(spec, synth_out, synth_truth)
                             : burdencal::datasets::Synth(synth_exp, spec, synth_out, synth_truth);
      std::cout << (std::filesystem::path(synth_out) / truth.value("media", std::string())).string()
                << "\n";
    }
  } catch (const InputError& e) {
    std::cerr << "burdencal: " << e.what() << "\n";
    return 2;
  } catch (const burdencal::calib::EngineError& e) {
    // LIGGGHTS failed where a command runs it (synth heap-session --engine liggghts).
    std::cerr << "burdencal: " << e.what() << "\n";
    return 4;
  } catch (const std::exception& e) {
    std::string msg = e.what();
    for (auto& ch : msg)
      if (ch == '\n') ch = ' ';
    std::cerr << "burdencal: internal error: " << msg << "\n";
    return 3;
  }
  return 0;
}
