// Tilting plane: μs from rendered videos (issue #2: |error| <= 0.02 for μs in [0.3, 0.9]).
#include <catch2/catch.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/tilt.h"
#include "helpers.h"

using namespace burdencal;

TEST_CASE("static friction within 0.02, with and without a kinetic drop", "[accuracy]") {
  for (const double mu : {0.3, 0.6, 0.9}) {
    for (const double kinetic : {1.0, 0.8}) {
      const auto dir = test::ScratchDir("tilt");
      const nlohmann::json spec = {
          {"mu_s", mu}, {"mu_k", kinetic * mu}, {"seed", static_cast<int>(mu * 10 + kinetic * 3)}};
      const auto truth = datasets::SynthTilt(spec, dir.string());
      const std::string media = (dir / truth["media"].get<std::string>()).string();
      const imaging::TiltSummary s = imaging::MeasureTilt(media, truth["camera"]["fps"], {});
      INFO("mu_s " << mu << " mu_k/mu_s " << kinetic << ": " << s.mu_s << " ± " << s.mu_s_u
                   << ", onset " << s.onset_t_s << " s (truth " << truth["onset_t_s"] << ")");
      CHECK(std::abs(s.mu_s - mu) <= 0.02);
      CHECK(s.onset_angle_deg == Approx(truth["onset_angle_deg"].get<double>()).margin(0.5));
      CHECK(s.tilt_rate_deg_s == Approx(2.0).epsilon(0.02));
    }
  }
}

// Issue #10: a camera rolled by ±0.5° adds its roll to every plane angle (μs 0.6 reads 0.612 at
// +0.5°). The plane angle reads against the scene's own level line — the fixed base below the
// hinge — so the level camera's limit holds; without a base the roll goes unnoticed.
TEST_CASE("a rolled camera: the plane angle against the base's level line", "[accuracy]") {
  for (const auto& [roll, mu] : {std::pair{0.5, 0.6}, std::pair{-0.5, 0.3}}) {
    const auto dir = test::ScratchDir("tilt-rolled");
    nlohmann::json spec = {
        {"mu_s", mu},      {"seed", 11},         {"start_deg", std::atan(mu) * 180 / M_PI - 1.5},
        {"slide_m", 0.03}, {"base_z_m", -0.015}, {"camera", {{"rotation_deg", roll}}}};
    auto measure = [&](const nlohmann::json& sp) {
      const auto truth = datasets::SynthTilt(sp, dir.string());
      return std::pair{truth,
                       imaging::MeasureTilt((dir / truth["media"].get<std::string>()).string(),
                                            truth["camera"]["fps"], {})};
    };
    const auto [truth, s] = measure(spec);
    INFO("roll " << roll << ", mu_s " << mu << ": " << s.mu_s << ", onset " << s.onset_angle_deg
                 << " deg, level " << s.level_deg << " (" << s.level_source << ")");
    CHECK(s.level_source == "scene");
    CHECK(s.level_deg == Approx(roll).margin(0.05));
    CHECK(std::abs(s.mu_s - mu) <= 0.02);
    CHECK(s.onset_angle_deg == Approx(truth["onset_angle_deg"].get<double>()).margin(0.5));
    spec.erase("base_z_m");
    const auto [truth_plain, plain] = measure(spec);
    INFO("without the base: onset " << plain.onset_angle_deg << " deg");
    CHECK(plain.level_source == "image");
    CHECK(plain.onset_angle_deg - s.onset_angle_deg == Approx(roll).margin(0.15));
  }
}

// Issue #10: the level line is the fixed base's only if the last frame shows it too. A long
// plane (0.55 m of the 0.64 m frame) starting 2° from level passes for a level line in the
// first frame; taken for it, μs 0.3 read 0.265 (onset 14.85° for 16.70°) with a camera rolled
// by 0.5°, and from 0.5° the base mask hid the plate ("never slides"). The plane has turned
// away by the last frame, so the line is refused there.
TEST_CASE("a long plane that starts near level is not taken for the level line", "[accuracy]") {
  const double roll = 0.5, mu = 0.3;
  for (const bool base : {false, true}) {
    const auto dir = test::ScratchDir("tilt-near-level");
    nlohmann::json spec = {{"mu_s", mu},
                           {"seed", 11},
                           {"start_deg", 2.0},
                           {"tilt_rate_deg_s", 4.0},
                           {"slide_m", 0.03},
                           {"plane_length_m", 0.55},
                           {"camera", {{"rotation_deg", roll}, {"fps", 50}, {"supersample", 2}}}};
    if (base) spec["base_z_m"] = -0.015;
    const auto truth = datasets::SynthTilt(spec, dir.string());
    const imaging::TiltSummary s = imaging::MeasureTilt(
        (dir / truth["media"].get<std::string>()).string(), truth["camera"]["fps"], {});
    INFO((base ? "with" : "without")
         << " the base: mu_s " << s.mu_s << ", onset " << s.onset_angle_deg << " deg (truth "
         << truth["onset_angle_deg"] << "), level " << s.level_deg << " (" << s.level_source
         << ")");
    const double onset = truth["onset_angle_deg"].get<double>();
    if (base) {
      // The base's line is in both frames: the roll is read and removed.
      CHECK(s.level_source == "scene");
      CHECK(s.level_deg == Approx(roll).margin(0.05));
      CHECK(std::abs(s.mu_s - mu) <= 0.02);
      CHECK(s.onset_angle_deg == Approx(onset).margin(0.5));
    } else {
      // No level line: the image's rows, so the roll stays in the angle, within the onset's
      // usual 0.5°.
      CHECK(s.level_source == "image");
      CHECK(s.onset_angle_deg - onset == Approx(roll).margin(0.5));
      CHECK(std::abs(s.mu_s - mu) <= 0.02);
    }
  }
}

// Issue #10: a tilting plane as labs build it — a dark plane before a light textured wall, a
// block (or a plate of glued particles) on it, a fixed base below, 30 fps, 2°/s — was refused
// ("no tilting plane with a particle plate found": the plane was sought as the light class).
// The plane is now the bar of either class; a dark block merged into a dark plane does not
// tilt it (its pose comes from the lower face), and a textured wall's blotches are not taken
// for the plate. Truth: the generator's slide physics (onset at tan θ = μs).
TEST_CASE("a lab's plain tilting plane: dark plane, light textured wall, block or particles",
          "[accuracy]") {
  struct Scene {
    double mu_s;
    const char* plate;
    double block_shade, roll;
  };
  for (const Scene& sc : {Scene{0.3, "block", 0.5, 0.0}, Scene{0.6, "particles", 0.0, 0.0},
                          Scene{0.9, "block", 0.3, 0.5}, Scene{0.45, "block", 0.5, -0.5}}) {
    const auto dir = test::ScratchDir("tilt-lab");
    nlohmann::json spec = {{"mu_s", sc.mu_s},
                           {"mu_k", 0.85 * sc.mu_s},
                           {"seed", static_cast<int>(sc.mu_s * 20)},
                           {"plane_shade", 0.22},
                           {"wall_shade", 0.78},
                           {"plate", sc.plate},
                           {"base_z_m", -0.015},
                           {"camera", {{"fps", 30}, {"texture", 0.1}, {"rotation_deg", sc.roll}}}};
    if (sc.block_shade > 0) spec["block_shade"] = sc.block_shade;
    const auto truth = datasets::SynthTilt(spec, dir.string());
    const imaging::TiltSummary s = imaging::MeasureTilt(
        (dir / truth["media"].get<std::string>()).string(), truth["camera"]["fps"], {});
    INFO("mu_s " << sc.mu_s << ", " << sc.plate << ", roll " << sc.roll << ": " << s.mu_s
                 << ", onset " << s.onset_angle_deg << " deg (truth " << truth["onset_angle_deg"]
                 << "), level " << s.level_deg << " (" << s.level_source << ")");
    CHECK(s.level_source == "scene");
    CHECK(s.level_deg == Approx(sc.roll).margin(0.05));
    CHECK(std::abs(s.mu_s - sc.mu_s) <= 0.02);
    CHECK(s.onset_angle_deg == Approx(truth["onset_angle_deg"].get<double>()).margin(0.5));
    CHECK(s.tilt_rate_deg_s == Approx(2.0).epsilon(0.02));
  }
}
