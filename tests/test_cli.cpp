// CLI contract: bad input exits non-zero with one line naming the file; no half-written output.
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/h5_table.h"
#include "helpers.h"

using namespace burdencal;

namespace {
void ExpectOneLineError(const test::RunResult& r, const std::string& must_contain) {
  INFO("stderr: " << r.err);
  CHECK(r.exit_code == 2);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK(r.err.find(must_contain) != std::string::npos);
}
std::string Seq(const std::string& name, int frames, const cv::Mat& img) {
  const auto dir = test::ScratchDir(name);
  for (int i = 0; i < frames; ++i) cv::imwrite((dir / fmt::format("f{:03d}.png", i)).string(), img);
  return dir.string();
}
}  // namespace

TEST_CASE("command-line syntax errors: one line naming the option, exit 1; --help exits 0",
          "[cli]") {
  for (const auto& [args, what] : std::vector<std::pair<std::string, std::string>>{
           {"fit /nowhere --out /tmp/x --budget abc", "--budget"},
           {"fit /nowhere", "--out is required"},
           {"no-such-command", "no-such-command"},
           {"diagnose /nowhere --out /tmp/x --shape-kinds sphere", "--shape-kinds"}}) {
    const auto r = test::RunCli(args);
    INFO(args << ": " << r.err);
    CHECK(r.exit_code == 1);
    CHECK(r.err.find(what) != std::string::npos);
    CHECK(r.err.rfind("burdencal: ", 0) == 0);
    CHECK(r.err.find('\n') == r.err.size() - 1);
  }
  const auto help = test::RunCli("fit --help");
  CHECK(help.exit_code == 0);
  CHECK(help.out.find("--budget") != std::string::npos);
}

TEST_CASE("missing, empty and undecodable files", "[cli]") {
  ExpectOneLineError(test::RunCli("measure drop /no/such/clip.avi --fps 800 --mm-per-px 0.5"),
                     "/no/such/clip.avi");
  const auto dir = test::ScratchDir("bad-files");
  std::ofstream(dir / "empty.avi").close();
  ExpectOneLineError(
      test::RunCli("measure drop " + (dir / "empty.avi").string() + " --fps 800 --mm-per-px 0.5"),
      "empty.avi: file is empty");
  std::ofstream(dir / "junk.avi") << "this is not a video at all, just text pretending";
  ExpectOneLineError(test::RunCli("track " + (dir / "junk.avi").string() + " --fps 800"),
                     "not a decodable video");
  std::filesystem::create_directories(dir / "nothing");
  ExpectOneLineError(test::RunCli("track " + (dir / "nothing").string() + " --fps 800"),
                     "no image frames");
  ExpectOneLineError(test::RunCli("measure heap " + (dir / "junk.avi").string()), "junk.avi");
}

TEST_CASE("blank frames and frames without a particle", "[cli]") {
  const std::string black = Seq("black", 12, cv::Mat::zeros(48, 64, CV_8U));
  ExpectOneLineError(test::RunCli("track " + black + " --fps 100"), "all frames are blank");
  cv::Mat tex(48, 64, CV_8U);
  cv::randu(tex, 80, 160);
  const std::string still = Seq("still", 12, tex);
  ExpectOneLineError(test::RunCli("measure drop " + still + " --fps 100 --mm-per-px 0.5"),
                     "no particle found");
}

TEST_CASE("a particle that never hits the plate", "[cli]") {
  const auto dir = test::ScratchDir("no-impact");
  // 60 frames end long before the ball reaches the plate.
  const auto truth = datasets::SynthDrop({{"cor", 0.5}, {"frames", 60}, {"seed", 3}}, dir.string());
  const auto r = test::RunCli("measure drop " + (dir / "drop.avi").string() +
                              " --fps 800 --mm-per-px 0.5 --json " + (dir / "out.json").string());
  ExpectOneLineError(r, "never hits the plate");
  CHECK_FALSE(std::filesystem::exists(dir / "out.json"));
}

TEST_CASE("a heap that touches the image border", "[cli]") {
  const auto dir = test::ScratchDir("heap-border");
  datasets::SynthHeap({{"angle_deg", 9}, {"seed", 2}}, dir.string());
  ExpectOneLineError(
      test::RunCli("measure heap " + (dir / "heap.jpg").string() + " --mm-per-px 0.5"),
      "touches the image border");
}

TEST_CASE("measure heap --roi --flank --polarity: a half-heap; bad values refused", "[cli]") {
  const auto dir = test::ScratchDir("heap-half-cli");
  datasets::SynthHeap({{"angle_deg", 31}, {"seed", 4}, {"wall", "left"}, {"polarity", "light"}},
                      dir.string());
  const std::string photo = (dir / "heap.jpg").string();
  const auto out = dir / "half.json";
  const auto r = test::RunCli("measure heap " + photo +
                              " --mm-per-px 0.5 --roi 906,80,880,720 --flank right --polarity "
                              "light --json " +
                              out.string());
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(test::Slurp(out));
  CHECK(std::abs(j["angle_deg"].get<double>() - 31) < 0.5);
  CHECK(j["flank"] == "right");
  CHECK(j["polarity"] == "light");
  CHECK(j["angle_left_deg"].is_null());
  for (const char* k : {"angle_u_fit_deg", "angle_u_sides_deg", "angle_u_band_deg"})
    CHECK(j.contains(k));
  ExpectOneLineError(test::RunCli("measure heap " + photo + " --flank middle"),
                     "--flank must be left, right or both");
  ExpectOneLineError(test::RunCli("measure heap " + photo + " --polarity grey"),
                     "--polarity must be dark, light or auto");
  ExpectOneLineError(test::RunCli("measure heap " + photo + " --roi 0,0,5000,100"),
                     "--roi 0,0,5000,100 extends beyond the 1800x800 photo");
  ExpectOneLineError(test::RunCli("measure heap " + photo + " --roi 1,2,3"),
                     "--roi takes x,y,width,height");
  ExpectOneLineError(test::RunCli("measure heap " + photo + " --camera-elevation-deg -2"),
                     "--camera-elevation-deg must be in [0, 30)");
}

TEST_CASE("a photo without a straight table line says so", "[cli]") {
  // Textured noise: edges in every column, but no line that both halves support.
  const auto dir = test::ScratchDir("heap-no-table");
  cv::Mat noise(400, 600, CV_8U);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, {0, 0}, 3.0);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  const std::string path = (dir / "noise.png").string();
  REQUIRE(cv::imwrite(path, noise));
  ExpectOneLineError(test::RunCli("measure heap " + path + " --mm-per-px 0.5"),
                     "no straight table line found");
}

TEST_CASE("bad numbers: fps, scale, slope", "[cli]") {
  const auto dir = test::ScratchDir("bad-numbers");
  const std::string clip = Seq("any", 3, cv::Mat(32, 32, CV_8U, cv::Scalar(100)));
  ExpectOneLineError(test::RunCli("track " + clip + " --fps 0"), "--fps must be a positive number");
  ExpectOneLineError(test::RunCli("measure drop " + clip + " --fps -800 --mm-per-px 0.5"), "--fps");
  ExpectOneLineError(test::RunCli("measure drop " + clip + " --fps 800 --mm-per-px nan"),
                     "--mm-per-px");
  ExpectOneLineError(test::RunCli("measure drop " + clip + " --fps 800 --mm-per-px -0.5"),
                     "--mm-per-px");
  ExpectOneLineError(test::RunCli("measure roll " + clip +
                                  " --fps 800 --mm-per-px 0.5 --diameter-mm 14 --slope-deg 95"),
                     "--slope-deg must be in (0, 90)");
  ExpectOneLineError(test::RunCli("measure roll " + clip +
                                  " --fps 800 --mm-per-px 0.5 --diameter-mm 14 --slope-deg 0"),
                     "--slope-deg");
  ExpectOneLineError(test::RunCli("measure tilt " + clip + " --fps nan"), "--fps");
  std::ofstream(dir / "spec.json") << "{\"cor\": 1.5}";
  ExpectOneLineError(test::RunCli("synth drop --truth " + (dir / "spec.json").string() + " --out " +
                                  (dir / "o").string()),
                     "spec.json: field 'cor' = 1.5 is outside (0, 1)");
}

TEST_CASE("measure writes the contract keys, atomically", "[cli]") {
  const auto dir = test::ScratchDir("contract");
  datasets::SynthHeap({{"angle_deg", 33}, {"seed", 1}}, dir.string());
  const auto out = dir / "heap.json";
  const auto r = test::RunCli("measure heap " + (dir / "heap.jpg").string() +
                              " --mm-per-px 0.5 --json " + out.string());
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(test::Slurp(out));
  for (const char* k : {"angle_deg", "angle_u_deg", "angle_left_deg", "angle_right_deg",
                        "height_mm", "base_mm", "profile_mm"})
    CHECK(j.contains(k));
  CHECK(j["profile_mm"].size() > 100);
  CHECK(std::abs(j["angle_deg"].get<double>() - 33) < 0.5);
}

TEST_CASE("sim: summary.json keys, HDF5 trajectory, and card errors naming the field", "[cli]") {
  const auto dir = test::ScratchDir("sim-cli");
  std::ofstream(dir / "card.json") << R"({"format": "burdencal.card/1",
    "materials": {"pellet": {"density_kgm3": 3990, "youngs_modulus_pa": 5e7, "poisson_ratio": 0.24,
                             "shape": {"kind": "sphere", "diameter_m": 0.014}}},
    "pairs": {"pellet-pellet": {"restitution": 0.42, "static_friction": 0.65, "rolling_friction": 0.24}}})";
  const auto r = test::RunCli("sim drop --params " + (dir / "card.json").string() + " --out " +
                              (dir / "d").string() + " --height-m 0.3");
  REQUIRE(r.exit_code == 0);
  const auto s = nlohmann::json::parse(test::Slurp(dir / "d" / "summary.json"));
  CHECK(std::abs(s["cor"].get<double>() - 0.42) <= 0.01);
  CHECK(std::abs(s["cor_measured"].get<double>() - s["cor"].get<double>()) <= 0.01);
  CHECK(s["impacts"][0].contains("v_in_mps"));
  CHECK(std::filesystem::exists(dir / "d" / "trajectory.h5"));
  // The VTK polyline: a legacy POLYDATA file with one point per trajectory sample.
  {
    std::ifstream vtk(dir / "d" / "trajectory.vtk");
    std::string l1, l2, l3, l4, points;
    std::getline(vtk, l1), std::getline(vtk, l2), std::getline(vtk, l3), std::getline(vtk, l4);
    size_t n = 0;
    vtk >> points >> n;
    CHECK(l1 == "# vtk DataFile Version 3.0");
    CHECK(l4 == "DATASET POLYDATA");
    CHECK(points == "POINTS");
    CHECK(n > 100);
    double x, y, z;
    std::string type;
    vtk >> type >> x >> y >> z;
    CHECK(z == Approx(0.3 + 0.007).margin(1e-3));  // the first sample: released at 0.3 m
  }
  const auto roll = test::RunCli("sim roll --params " + (dir / "card.json").string() + " --out " +
                                 (dir / "r").string());
  REQUIRE(roll.exit_code == 0);
  const auto rs = nlohmann::json::parse(test::Slurp(dir / "r" / "summary.json"));
  CHECK(std::abs(rs["mu_r_measured"].get<double>() - 0.24) <= 0.02);
  CHECK(rs.contains("accel_mps2"));
  ExpectOneLineError(test::RunCli("sim drop --params " + (dir / "card.json").string() + " --out " +
                                  (dir / "x").string() + " --surface steel"),
                     "unknown material 'steel'");
  std::ofstream(dir / "bad.json")
      << R"({"format": "burdencal.card/1", "materials": {"p": {"density_kgm3": -1,
    "youngs_modulus_pa": 5e7, "poisson_ratio": 0.24}}})";
  ExpectOneLineError(test::RunCli("sim drop --params " + (dir / "bad.json").string() + " --out " +
                                  (dir / "y").string()),
                     "bad.json: materials.p.density_kgm3 = -1");
}

TEST_CASE("sim tilt: onset at atan(mu_s), trajectory, LIGGGHTS deck", "[cli]") {
  const auto dir = test::ScratchDir("sim-tilt-cli");
  std::ofstream(dir / "card.json") << test::PelletSteelCard(0.5, 0.65, 0.0).dump();
  const auto r = test::RunCli("sim tilt --params " + (dir / "card.json").string() + " --out " +
                              (dir / "t").string() + " --surface steel --emit-liggghts " +
                              (dir / "lig").string());
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto s = nlohmann::json::parse(test::Slurp(dir / "t" / "summary.json"));
  CHECK(std::abs(s["onset_angle_deg"].get<double>() - std::atan(0.65) * 180 / M_PI) < 0.5);
  CHECK(std::filesystem::exists(dir / "t" / "trajectory.h5"));
  const std::string deck = test::Slurp(dir / "lig" / "in.tilt");
  CHECK(deck.find("gravity 9.80665 chute v_tilt") != std::string::npos);
  CHECK(deck.find("fix integr all nve\n") != std::string::npos);
}

TEST_CASE("sim --emit-liggghts: what LIGGGHTS 3.8 cannot express is said, not dropped", "[cli]") {
  // mu_k < mu_s and e(v) on the pellet-steel pair, air drag on the pellet: the deck keeps mu_s
  // and the constant e and has no drag, and says so in comments, in summary.json and on stderr;
  // the same card without them gives an empty list and no warning.
  const auto dir = test::ScratchDir("sim-emit-lost");
  for (const bool extended : {true, false}) {
    nlohmann::json card = test::PelletSteelCard(0.5, 0.65, 0.1);
    if (extended) {
      card["pairs"]["steel-pellet"]["kinetic_friction"] = 0.5;
      card["pairs"]["steel-pellet"]["restitution_velocity_exponent"] = 0.1;
      card["materials"]["pellet"]["air_drag_per_m"] = 0.02;
    }
    const auto name = extended ? std::string("ext") : std::string("plain");
    std::ofstream(dir / (name + ".json")) << card.dump();
    const auto r =
        test::RunCli("sim drop --params " + (dir / (name + ".json")).string() + " --out " +
                     (dir / name).string() + " --surface steel --height-m 0.2 --emit-liggghts " +
                     (dir / (name + "-lig")).string());
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const auto s = nlohmann::json::parse(test::Slurp(dir / name / "summary.json"));
    const std::string deck = test::Slurp(dir / (name + "-lig") / "in.drop");
    if (extended) {
      REQUIRE(s["liggghts_not_expressed"].size() == 3);
      CHECK(s["liggghts_not_expressed"][0].get<std::string>().find("kinetic_friction 0.5") !=
            std::string::npos);
      CHECK(deck.find("# not in LIGGGHTS 3.8: pellet-steel restitution_velocity_exponent 0.1") !=
            std::string::npos);
      CHECK(deck.find("# not in LIGGGHTS 3.8: pellet air_drag_per_m 0.02") != std::string::npos);
      CHECK(r.err.find("warning: not in LIGGGHTS 3.8: pellet-steel kinetic_friction") !=
            std::string::npos);
    } else {
      CHECK(s["liggghts_not_expressed"].empty());
      CHECK(deck.find("not in LIGGGHTS") == std::string::npos);
      CHECK(r.err.find("warning") == std::string::npos);
    }
  }
}

TEST_CASE("sim heap: summary keys, HDF5 and VTK particles, LIGGGHTS deck, progress", "[cli]") {
  const auto dir = test::ScratchDir("sim-heap-cli");
  std::ofstream(dir / "card.json") << test::PelletSteelCard(0.42, 0.4, 0.2).dump();
  const auto r = test::RunCli("sim heap --params " + (dir / "card.json").string() + " --out " +
                              (dir / "h").string() + " --surface steel --n 400 --threads 2" +
                              " --emit-liggghts " + (dir / "lig").string() + " --progress");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  // --progress: settle and flow lines on stderr, about every 0.1 s simulated.
  CHECK(r.err.find("burdencal: heap settle t 0.10 s, largest speed ") != std::string::npos);
  CHECK(r.err.find("burdencal: heap flow t ") != std::string::npos);
  const auto s = nlohmann::json::parse(test::Slurp(dir / "h" / "summary.json"));
  for (const char* k :
       {"angle_deg", "angle_left_deg", "angle_right_deg", "height_mm", "porosity_mean", "bpd",
        "coordination_mean", "n_particles", "wall_s", "gate_to_rest_wall_s"})
    CHECK(s.contains(k));
  CHECK(s["n_particles"] == 400);
  CHECK(s["rayleigh_fraction"] == 0.15);  // a heap of spheres: the sphere heaps' step
  CHECK(s["bpd"].size() == 5);
  CHECK(s["angle_deg"].get<double>() > 5);
  // The angle is the mean of four views, each kept, with its standard error.
  REQUIRE(s["views"].size() == 4);
  double mean = 0;
  for (const auto& v : s["views"]) mean += v["angle_deg"].get<double>() / 4;
  CHECK(s["angle_deg"].get<double>() == Approx(mean).margin(1e-9));
  CHECK(s["angle_se_deg"].get<double>() > 0);
  CHECK(s["profile"]["r_mm"].size() == s["profile"]["h_mm"].size());
  CHECK(s["profile"]["r_mm"][0].get<double>() == Approx(7.0));  // bins of one 14 mm diameter
  CHECK(s["n_in_funnel"] == 0);
  for (const char* f : {"side_view.png", "side_view_000.png", "side_view_045.png",
                        "side_view_090.png", "side_view_135.png"})
    CHECK(std::filesystem::exists(dir / "h" / f));
  const auto h5 = dir / "h" / "particles.h5";
  CHECK(io::ReadH5Column(h5, "profile", "r_mm").size() == s["profile"]["r_mm"].size());
  CHECK(io::ReadH5Column(h5, "boxes", "porosity").size() == 5);
  CHECK(io::ReadH5Column(h5, "boxes", "porosity")[0] == Approx(s["bpd"][0].get<double>()));
  std::ifstream vtk(dir / "h" / "particles.vtk");
  std::string line;
  size_t points = 0;
  while (std::getline(vtk, line))
    if (line.rfind("POINTS ", 0) == 0) points = std::stoul(line.substr(7));
  CHECK(points == 400);
  for (const char* f : {"in.heap", "heap.data", "funnel.stl"})
    CHECK(std::filesystem::exists(dir / "lig" / f));
}

TEST_CASE("sim heap of cones: the clump heaps' step (0.5 t_R) unless --rayleigh-fraction is given",
          "[cli]") {
  const auto dir = test::ScratchDir("sim-heap-cone-step");
  nlohmann::json card = test::PelletSteelCard(0.42, 0.4, 0.2);
  card["materials"]["pellet"]["shape"] = {{"kind", "cone"}, {"diameter_m", 0.014}};
  std::ofstream(dir / "card.json") << card.dump();
  const std::string cmd = "sim heap --params " + (dir / "card.json").string() +
                          " --surface steel --n 10 --threads 2 --out ";
  const auto a = test::RunCli(cmd + (dir / "default").string());
  const auto b = test::RunCli(cmd + (dir / "fine").string() + " --rayleigh-fraction 0.15");
  INFO(a.err << b.err);
  REQUIRE(a.exit_code == 0);
  REQUIRE(b.exit_code == 0);
  const auto sa = nlohmann::json::parse(test::Slurp(dir / "default" / "summary.json"));
  const auto sb = nlohmann::json::parse(test::Slurp(dir / "fine" / "summary.json"));
  CHECK(sa["rayleigh_fraction"] == sim::kClumpHeapRayleighFraction);
  CHECK(sa["rayleigh_fraction"] == 0.5);
  CHECK(sb["rayleigh_fraction"] == 0.15);
  CHECK(sa["dt_s"].get<double>() == Approx(sb["dt_s"].get<double>() * 0.5 / 0.15).epsilon(1e-12));
  CHECK(sa["at_rest"] == true);
}

TEST_CASE("bench dem: both engines on the same bed, rates and ratios, the no-rolling pair",
          "[cli][liggghts]") {
  // A throughput benchmark asserts no speed: this checks that every figure is measured (both
  // engines ran) and that the ratios are the rates' quotients.
  const auto dir = test::ScratchDir("bench-dem-cli");
  const auto r = test::RunCli("bench dem --n 1500 --steps 100 --settle-s 0.2 --json " +
                              (dir / "b.json").string() + " --work " + (dir / "w").string());
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(test::Slurp(dir / "b.json"));
  for (const char* k : {"ours_psteps_per_s", "liggghts_psteps_per_s", "ours_2threads_psteps_per_s",
                        "ours_no_rolling_psteps_per_s", "liggghts_no_rolling_psteps_per_s"})
    CHECK(j.at(k).get<double>() > 0);
  CHECK(j["ratio"].get<double>() ==
        Approx(j["ours_psteps_per_s"].get<double>() / j["liggghts_psteps_per_s"].get<double>()));
  CHECK(j["ratio_no_rolling"].get<double>() ==
        Approx(j["ours_no_rolling_psteps_per_s"].get<double>() /
               j["liggghts_no_rolling_psteps_per_s"].get<double>()));
  CHECK(j["contacts_per_sphere"].get<double>() > 0.5);  // a bed of 2.4 layers
  CHECK(test::Slurp(dir / "w" / "in.bed").find("rolling_friction epsd2") != std::string::npos);
  CHECK(test::Slurp(dir / "w" / "no-rolling" / "in.bed").find("rolling") == std::string::npos);
}

TEST_CASE("sim heap --checkpoint: stop, continue, the same heap; bad uses refused", "[cli]") {
  const auto dir = test::ScratchDir("sim-heap-checkpoint");
  std::ofstream(dir / "card.json") << test::PelletSteelCard(0.42, 0.4, 0.2).dump();
  const std::string base =
      "sim heap --params " + (dir / "card.json").string() + " --surface steel --n 100 --threads 2";
  const std::string ck = " --checkpoint " + (dir / "heap.ckpt").string();
  std::filesystem::remove(dir / "heap.ckpt");
  const auto stop = test::RunCli(base + " --out " + (dir / "a").string() + ck + " --stop-at-s 0.4");
  INFO(stop.err);
  REQUIRE(stop.exit_code == 0);
  CHECK(stop.err.find("burdencal: heap stopped at t 0.4") != std::string::npos);
  CHECK(!std::filesystem::exists(dir / "a" / "summary.json"));
  REQUIRE(test::RunCli(base + " --out " + (dir / "a").string() + ck).exit_code == 0);
  REQUIRE(test::RunCli(base + " --out " + (dir / "b").string()).exit_code == 0);
  const auto a = nlohmann::json::parse(test::Slurp(dir / "a" / "summary.json"));
  const auto b = nlohmann::json::parse(test::Slurp(dir / "b" / "summary.json"));
  CHECK(a["steps"] == b["steps"]);
  CHECK(a["angle_height_base_deg"].get<double>() == b["angle_height_base_deg"].get<double>());
  CHECK(a["porosity_mean"].get<double>() == b["porosity_mean"].get<double>());
  const auto other = test::RunCli("sim heap --params " + (dir / "card.json").string() +
                                  " --surface steel --n 101 --out " + (dir / "c").string() + ck);
  CHECK(other.exit_code != 0);
  CHECK(other.err.find("checkpoint is not of this heap") != std::string::npos);
  const auto lone = test::RunCli(base + " --out " + (dir / "c").string() + " --stop-at-s 0.4");
  CHECK(lone.exit_code != 0);
  CHECK(lone.err.find("--stop-at-s needs --checkpoint") != std::string::npos);
}
