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
