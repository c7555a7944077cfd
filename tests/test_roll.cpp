// Rolling slope: μr from rendered videos (issue #2: |error| <= 0.02 for μr in [0.05, 0.4], 30°).
#include <catch2/catch.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/roll.h"
#include "helpers.h"

using namespace burdencal;

TEST_CASE("rolling friction within 0.02 on a 30 degree slope; Eq. 17 as printed reads high",
          "[accuracy]") {
  for (const double mu : {0.05, 0.24, 0.4}) {
    for (const int seed : {1, 2}) {
      const auto dir = test::ScratchDir("roll");
      const nlohmann::json spec = {{"mu_r", mu},
                                   {"slope_deg", 30},
                                   {"seed", seed + static_cast<int>(mu * 100)},
                                   {"frames", 250}};
      const auto truth = datasets::SynthRoll(spec, dir.string());
      const std::string media = (dir / truth["media"].get<std::string>()).string();
      const imaging::Track t = imaging::TrackParticle(media, 800);
      imaging::RollOptions o;
      o.mm_per_px = truth["camera"]["mm_per_px"];
      o.diameter_mm = 14;
      const imaging::RollSummary measured =
          imaging::MeasureRoll(t, o, media);  // slope from the track
      o.slope_deg = 30;
      const imaging::RollSummary given = imaging::MeasureRoll(t, o, media);
      INFO("mu_r " << mu << " seed " << seed << ": " << measured.mu_r << " (track slope "
                   << measured.slope_deg << "), " << given.mu_r << " (given slope)");
      CHECK(std::abs(measured.mu_r - mu) <= 0.02);
      CHECK(std::abs(given.mu_r - mu) <= 0.02);
      CHECK(measured.slope_source == "line");
      CHECK(measured.slope_deg == Approx(30).margin(0.2));
      CHECK(measured.slope_track_deg == Approx(30).margin(0.2));
      CHECK(given.mu_r_eq17 == Approx(truth["mu_r_eq17"].get<double>()).margin(0.02));
      if (mu == 0.24) CHECK(given.mu_r_eq17 == Approx(0.34).margin(0.01));  // DESIGN.md's figure
    }
  }
}

// Eq. 17's energy balance is exact for a body without rotational inertia: a generator body with
// k = I/(m r²) = 0 makes Eq. 17 read the generator's μr itself (an independent truth for the
// Eq. 17 implementation: the tracked velocities, the segment and the formula), while the
// sphere-corrected reading, which assumes k = 2/5, reads low.
TEST_CASE("Eq. 17 reads the generator's mu_r exactly for a body without rotational inertia",
          "[accuracy]") {
  for (const double mu : {0.1, 0.3}) {
    const auto dir = test::ScratchDir("roll-k0");
    const auto truth = datasets::SynthRoll(
        {{"mu_r", mu}, {"slope_deg", 30}, {"inertia_factor", 0.0}, {"seed", 7}, {"frames", 250}},
        dir.string());
    const imaging::Track t =
        imaging::TrackParticle((dir / truth["media"].get<std::string>()).string(), 800);
    imaging::RollOptions o;
    o.mm_per_px = 0.5, o.diameter_mm = 14, o.slope_deg = 30;
    const imaging::RollSummary s = imaging::MeasureRoll(t, o, "roll-k0");
    INFO("mu_r " << mu << ": Eq. 17 " << s.mu_r_eq17 << ", sphere-corrected " << s.mu_r);
    CHECK(s.mu_r_eq17 == Approx(mu).margin(0.02));
    // The sphere correction applied to a k = 0 body: tanθ − (1 + 2/5)(tanθ − μr).
    CHECK(s.mu_r < mu - 0.05);
  }
}

// Issue #10: a camera rolled by ±0.5° tilts the slope in the image by the roll. The slope reads
// against the scene's own level line — the bench the slope stands on — so the error limits of
// the level camera hold; without a bench the reading is off by the roll (and says so).
TEST_CASE("a rolled camera: the slope and mu_r against the bench's level line", "[accuracy]") {
  for (const auto& [roll, mu] : {std::pair{0.5, 0.05}, std::pair{-0.5, 0.3}}) {
    const auto dir = test::ScratchDir("roll-rolled");
    nlohmann::json spec = {
        {"mu_r", mu},    {"slope_deg", 30},    {"seed", 7 + static_cast<int>(mu * 100)},
        {"frames", 250}, {"bench_z_m", -0.19}, {"camera", {{"rotation_deg", roll}}}};
    auto measure = [&](const nlohmann::json& sp) {
      const auto truth = datasets::SynthRoll(sp, dir.string());
      const std::string media = (dir / truth["media"].get<std::string>()).string();
      imaging::RollOptions o;
      o.mm_per_px = truth["camera"]["mm_per_px"];
      o.diameter_mm = 14;
      return imaging::MeasureRoll(imaging::TrackParticle(media, 800), o, media);
    };
    const imaging::RollSummary s = measure(spec);
    INFO("roll " << roll << ", mu_r " << mu << ": " << s.mu_r << ", slope " << s.slope_deg << " ("
                 << s.slope_source << "), track " << s.slope_track_deg << ", level " << s.level_deg
                 << " (" << s.level_source << ")");
    CHECK(s.level_source == "scene");
    CHECK(s.level_deg == Approx(roll).margin(0.05));
    CHECK(s.slope_source == "line");
    CHECK(s.slope_deg == Approx(30).margin(0.2));
    CHECK(s.slope_track_deg == Approx(30).margin(0.2));
    CHECK(std::abs(s.mu_r - mu) <= 0.02);
    spec.erase("bench_z_m");
    const imaging::RollSummary plain = measure(spec);
    INFO("without the bench: slope " << plain.slope_deg << ", mu_r " << plain.mu_r);
    CHECK(plain.level_source == "image");
    CHECK(plain.slope_deg == Approx(30 - roll).margin(0.1));  // the roll, unnoticed
  }
}
