// measure drum: the free surface of a rotating drum, on rendered drums of known surface and on
// the real GranuDrum photos (issue #10).
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/drum.h"
#include "burdencal/io/error.h"
#include "helpers.h"

using namespace burdencal;

// Truth from the virtual lab's drum (synth drum): the surface an S-curve
// y = y₀ − tan θ x + k x³ (units of R) whose slope at the centre is θ, at a known fill fraction.
// Straight surfaces (k 0) and S-shapes up to k 0.6 (0.6 R off the tangent at the wall: the
// 45-rpm GranuDrum photo's), rising left and right, dark powder and light, the window off the
// photo's centre. A line through the surface within ±0.3 R (the rule before) is biased by
// 0.054 k in slope: −0.52 deg at 40 deg and k 0.3, −1.0 deg at k 0.6, beyond the 0.1 deg here.
// Seed 3 draws the S as (tan θ / a) tanh(a x), a family the fit does not contain: a cubic
// through ±0.4 R (the rule before) read it 0.14 deg low at k 0.6 and 25 deg (0.08 at 40), the
// quintic within 0.07 deg everywhere. The window is found to sub-pixel (Hough's circle took the
// rim's outer edge on the powder side: +0.9 px in radius, 1 px in centre).
TEST_CASE("measure drum: the surface's slope at the centre within 0.1 deg on synth drums",
          "[accuracy]") {
  const auto dir = test::ScratchDir("drum");
  for (const double angle : {25.0, 40.0, 55.0})
    for (const double k : {0.0, 0.3, 0.6})
      for (const int seed : {1, 2, 3}) {
        if (seed == 3 && k == 0) continue;  // a tanh S of k 0 is the straight surface
        const nlohmann::json spec = {{"angle_deg", angle},
                                     {"s_shape", k},
                                     {"surface", seed == 3 ? "tanh" : "cubic"},
                                     {"fill_fraction", seed == 1 ? 0.5 : 0.42},
                                     {"rises_to", seed == 1 ? "left" : "right"},
                                     {"polarity", seed == 1 ? "dark" : "light"},
                                     {"centre_x_px", seed == 1 ? 205.5 : 198.5},
                                     {"centre_y_px", seed == 1 ? 200.5 : 207.5},
                                     {"seed", seed}};
        const auto out = dir / fmt::format("{}-{}-{}", angle, k, seed);
        const nlohmann::json truth = datasets::SynthDrum(spec, out.string());
        imaging::DrumOptions o;
        o.polarity = truth["polarity"];
        const imaging::DrumSummary s =
            imaging::MeasureDrum((out / truth["media"].get<std::string>()).string(), o);
        INFO(out << ": " << s.angle_deg << " ± " << s.angle_u_deg << ", fill " << s.fill_fraction
                 << ", drum (" << s.cx_px << ", " << s.cy_px << ") r " << s.radius_px
                 << ", truth r " << truth["drum_radius_px"]);
        CHECK(std::abs(s.angle_deg - angle) <= 0.1);
        CHECK(s.surface_rises_to == truth["rises_to"]);
        CHECK(std::hypot(s.cx_px - truth["drum_cx_px"].get<double>(),
                         s.cy_px - truth["drum_cy_px"].get<double>()) <= 0.5);
        CHECK(std::abs(s.radius_px - truth["drum_radius_px"].get<double>()) <= 0.5);
        CHECK(std::abs(s.fill_fraction - truth["fill_fraction"].get<double>()) <= 0.01);
      }
}

TEST_CASE("measure drum: the real GranuDrum photos (10-45 rpm)", "[real]") {
  // Averaged photos of one powder charge at 10, 15, 30, 45 rpm (ACCES-GranuDrum-Calibration).
  // Drum physics: the dynamic angle rises with the rotation speed; the charge is the same, so
  // the powder's share of the window is too; the surface crosses the drum from wall to wall,
  // rising to the side the wall lifts it.
  std::vector<double> angles, fills;
  for (const int rpm : {10, 15, 30, 45}) {
    const std::string photo =
        test::RealData() +
        fmt::format("/ACCES-GranuDrum-Calibration/gd_nature_{}rpm_averaged.bmp", rpm);
    const imaging::DrumSummary s = imaging::MeasureDrum(photo, {});
    INFO(rpm << " rpm: " << s.angle_deg << " ± " << s.angle_u_deg << ", fill " << s.fill_fraction
             << ", drum (" << s.cx_px << ", " << s.cy_px << ") r " << s.radius_px);
    // The window fills the 406 x 406 photo.
    CHECK(std::hypot(s.cx_px - 203, s.cy_px - 203) <= 4);
    CHECK(std::abs(s.radius_px - 202) <= 4);
    CHECK(s.surface_rises_to == "left");
    // The surface runs from wall to wall: its leftmost and rightmost points meet the window's
    // edge (within 0.15 R of it; at 45 rpm the powder reaches the wall high on the left).
    REQUIRE(s.profile.size() > 20);
    const auto [left, right] =
        std::minmax_element(s.profile.begin(), s.profile.end(),
                            [](const auto& p, const auto& q) { return p.first < q.first; });
    CHECK(std::hypot(left->first, left->second) >= 0.85);
    CHECK(std::hypot(right->first, right->second) >= 0.85);
    CHECK(s.max_profile_radius < 1);
    angles.push_back(s.angle_deg), fills.push_back(s.fill_fraction);
  }
  for (size_t i = 1; i < angles.size(); ++i) {
    INFO("angle at step " << i << ": " << angles[i - 1] << " -> " << angles[i]);
    CHECK(angles[i] > angles[i - 1]);
  }
  CHECK(*std::max_element(fills.begin(), fills.end()) -
            *std::min_element(fills.begin(), fills.end()) <=
        0.02);
}

TEST_CASE("measure drum CLI: errors name the file and what is wrong, exit 2", "[cli]") {
  const auto dir = test::ScratchDir("drum-cli");
  const nlohmann::json truth =
      datasets::SynthDrum({{"angle_deg", 35},
                           {"s_shape", 0},
                           {"radius_fraction", 0.46},
                           {"camera", {{"width", 500}, {"height", 500}}}},
                          dir.string());  // a window of 230 px in a 500 x 500 photo
  const std::string png = (dir / truth["media"].get<std::string>()).string();
  CHECK(test::RunCli("measure drum " + (dir / "nothing.png").string()).exit_code == 2);
  auto r = test::RunCli("measure drum " + png + " --drum 250,250");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--drum takes cx,cy,r"));
  r = test::RunCli("measure drum " + png + " --drum 250,250,400");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("extends beyond the 500x500 photo"));
  r = test::RunCli("measure drum " + png + " --polarity grey");
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--polarity must be one of dark, light"));
  // A blank photo, and a photo of no drum (a plain gradient).
  cv::Mat blank(200, 200, CV_8U, cv::Scalar(128)), ramp(300, 300, CV_8U);
  for (int r2 = 0; r2 < 300; ++r2) ramp.row(r2).setTo(r2 * 255 / 300);
  cv::imwrite((dir / "blank.png").string(), blank);
  cv::imwrite((dir / "ramp.png").string(), ramp);
  r = test::RunCli("measure drum " + (dir / "blank.png").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("blank.png") && Catch::Contains("image is blank"));
  r = test::RunCli("measure drum " + (dir / "ramp.png").string());
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("ramp.png") && Catch::Contains("no drum window found"));
  // synth drum: a field outside its range names the spec and the field.
  {
    std::ofstream(dir / "bad-spec.json") << R"({"angle_deg": 80})";
    r = test::RunCli("synth drum --truth " + (dir / "bad-spec.json").string() + " --out " +
                     (dir / "bad").string());
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.err, Catch::Contains("bad-spec.json") && Catch::Contains("'angle_deg' = 80"));
    CHECK(!std::filesystem::exists(dir / "bad" / "drum.png"));
  }
  // The JSON keys.
  r = test::RunCli("measure drum " + png + " --mm-per-px 0.5");
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"angle_deg", "angle_u_deg", "surface_rises_to", "drum", "fill_fraction",
                        "profile_r", "radius_mm"})
    CHECK(j.contains(k));
  CHECK(j["radius_mm"].get<double>() == Approx(115).margin(2));
}
