// Real clips from public projects (../shared/data/real), read in place through the CLI.
#include <catch2/catch.hpp>

#include "helpers.h"

using namespace burdencal;
using nlohmann::json;

namespace {
json TrackJson(const std::string& args, const std::string& name) {
  const auto out = test::ScratchDir(name) / "track.json";
  const auto r = test::RunCli("track " + args + " --json " + out.string());
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  return json::parse(test::Slurp(out));
}
}  // namespace

// The ball moves 37 px in 15 frames, less than its 126 px diameter, so no frame median shows the
// background: the clip is tracked with per-frame thresholding.
TEST_CASE("Photron MRAW: the falling ball's straight path leaves <= 0.05 px", "[real]") {
  const json j =
      TrackJson(test::RealData() +
                    "/pyMRAW/ball_12bit.cihx --fps 30000 --roi 0,0,384,300 --segment threshold",
                "mraw");
  CHECK(j["frames_found"] == 15);
  INFO("perpendicular rms " << j["path"]["perpendicular_rms_px"]);
  CHECK(j["path"]["perpendicular_rms_px"].get<double>() <= 0.05);
  // NOTE.txt: radius ≈ 63 px (ellipse fit), falling at ≈ 2.65 px/frame.
  CHECK(j["frames"][7]["radius_px"].get<double>() == Approx(63).epsilon(0.06));
  CHECK(j["path"]["speed_px_s"].get<double>() / 30000 == Approx(2.647).epsilon(0.01));
}

TEST_CASE("real MP4s: the rolling ball's speed within 2 % at the stated scale; --fps wins",
          "[real]") {
  struct Clip {
    const char* name;
    double px_per_m, speed_mps;
  };
  for (const Clip c : {Clip{"slow", 262.05, 0.3168}, Clip{"fast", 262.47, 0.5245}}) {
    const std::string media =
        test::RealData() + "/OpenSourcePhysics-tracker/uniform-motion-ball-" + c.name + ".mp4";
    const std::string common =
        fmt::format(" --mm-per-px {} --roi 60,278,560,18 --max-area-px 80", 1000 / c.px_per_m);
    // Frames are 333.67 ms apart (every 10th frame of a 29.97 fps camera).
    const json j = TrackJson(media + " --fps 2.997003" + common, std::string("mp4-") + c.name);
    const double v = j["path"]["speed_mps"];
    INFO(c.name << ": " << v << " m/s vs " << c.speed_mps);
    CHECK(std::abs(v / c.speed_mps - 1) <= 0.02);
    const json j10 = TrackJson(media + " --fps 29.97003" + common, std::string("mp4x-") + c.name);
    CHECK(j10["path"]["speed_mps"].get<double>() == Approx(10 * v).epsilon(1e-6));
  }
}
