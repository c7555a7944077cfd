// measure drum: the free surface of a rotating drum, on rendered drums of known surface and on
// the real GranuDrum photos (issue #10).
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "burdencal/imaging/drum.h"
#include "burdencal/io/error.h"
#include "helpers.h"

using namespace burdencal;

namespace {
// A backlit drum window (radius 230 px in a 500 x 500 photo, centre offset by (dx, dy)): light
// air, dark powder below the surface y = −tan(angle) x + a x³ / R² (x right, y up, from the
// centre; a = 0: a straight surface, a > 0: an S), a dark rim, blurred and noisy. The surface's
// tangent through the centre is at `angle_deg` (rising to the left).
std::string RenderDrum(const std::filesystem::path& dir, double angle_deg, double a, double dx,
                       double dy, unsigned seed) {
  const int N = 500;
  const double R = 230, cx = 250 + dx, cy = 250 + dy, t = std::tan(angle_deg * M_PI / 180);
  cv::Mat img(N, N, CV_32F, cv::Scalar(0.96));
  for (int r = 0; r < N; ++r)
    for (int c = 0; c < N; ++c) {
      const double x = c + 0.5 - cx, y = cy - (r + 0.5);
      if (std::hypot(x, y) < R && y < -t * x + a * x * x * x / (R * R)) img.at<float>(r, c) = 0.1f;
    }
  cv::circle(img, cv::Point(static_cast<int>(cx), static_cast<int>(cy)), static_cast<int>(R), 0.3,
             2, cv::LINE_AA);
  cv::GaussianBlur(img, img, {0, 0}, 2.0);
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0, 0.02f);
  for (int r = 0; r < N; ++r)
    for (int c = 0; c < N; ++c)
      img.at<float>(r, c) = std::clamp(img.at<float>(r, c) + noise(rng), 0.0f, 1.0f);
  cv::Mat out;
  img.convertTo(out, CV_8U, 255);
  const std::string path = (dir / fmt::format("drum-{}-{}-{}.png", angle_deg, a, seed)).string();
  cv::imwrite(path, out);
  return path;
}
}  // namespace

TEST_CASE("measure drum: the surface's angle through the centre within 0.5 deg on rendered drums",
          "[accuracy]") {
  // Straight surfaces and S-shaped ones (a = 0.1: 0.1 R off the straight line at the walls;
  // a line over ±0.3 R of an S is biased by 0.6 a (0.3)² in slope, 0.2 deg at 40 deg).
  const auto dir = test::ScratchDir("drum");
  for (const double angle : {25.0, 40.0, 55.0})
    for (const double a : {0.0, 0.1})
      for (const unsigned seed : {1u, 2u}) {
        const std::string png =
            RenderDrum(dir, angle, a, seed == 1 ? 3 : -4, seed == 1 ? -2 : 5, seed);
        const imaging::DrumSummary s = imaging::MeasureDrum(png, {});
        INFO(png << ": " << s.angle_deg << " ± " << s.angle_u_deg << ", drum (" << s.cx_px << ", "
                 << s.cy_px << ") r " << s.radius_px);
        CHECK(std::abs(s.angle_deg - angle) <= 0.5);
        CHECK(s.surface_rises_to == "left");
        CHECK(std::hypot(s.cx_px - (250 + (seed == 1 ? 3 : -4)),
                         s.cy_px - (250 + (seed == 1 ? -2 : 5))) <= 3);
        CHECK(std::abs(s.radius_px - 230) <= 3);
        CHECK(std::abs(s.fill_fraction - 0.5) <= 0.03);  // the surfaces pass through the centre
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
  const std::string png = RenderDrum(dir, 35, 0, 0, 0, 1);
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
  // The JSON keys.
  r = test::RunCli("measure drum " + png + " --mm-per-px 0.5");
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"angle_deg", "angle_u_deg", "surface_rises_to", "drum", "fill_fraction",
                        "profile_r", "radius_mm"})
    CHECK(j.contains(k));
  CHECK(j["radius_mm"].get<double>() == Approx(115).margin(2));
}
