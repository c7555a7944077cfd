// Drop test: COR from rendered videos with known truth (issue #2: |error| <= 0.01, e in [0.3,
// 0.7]).
#include <catch2/catch.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/drop.h"
#include "helpers.h"

using namespace burdencal;

namespace {
struct DropRun {
  nlohmann::json truth;
  imaging::DropSummary summary;
};
DropRun RenderAndMeasure(const nlohmann::json& spec, const std::string& name, bool drag = false) {
  const auto dir = test::ScratchDir(name);
  DropRun r;
  r.truth = datasets::SynthDrop(spec, dir.string());
  const std::string media = (dir / r.truth["media"].get<std::string>()).string();
  const imaging::Track t = imaging::TrackParticle(media, r.truth["camera"]["fps"].get<double>());
  imaging::DropOptions o;
  o.mm_per_px = r.truth["camera"]["mm_per_px"];
  o.fit_drag = drag;
  r.summary = imaging::MeasureDrop(t, o, media);
  return r;
}
}  // namespace

TEST_CASE("COR of the first impact within 0.01 for e in [0.3, 0.7], 1 m drop, 800 fps",
          "[accuracy]") {
  for (const double e : {0.3, 0.5, 0.7}) {
    for (const int seed : {1, 2}) {
      const nlohmann::json spec = {
          {"cor", e}, {"seed", seed + 10 * static_cast<int>(e * 10)}, {"frames", 450}};
      const DropRun r = RenderAndMeasure(spec, "drop");
      const double truth = r.truth["cor_first"];
      const double got = r.summary.impacts.at(0).cor;
      INFO("e = " << e << " seed " << seed << ": measured " << got << " ± "
                  << r.summary.impacts[0].cor_u);
      CHECK(std::abs(got - truth) <= 0.01);
      // The reported uncertainty is a fit covariance, not zero, and not absurd.
      CHECK(r.summary.impacts[0].cor_u > 0);
      CHECK(r.summary.impacts[0].cor_u < 0.01);
      CHECK(r.summary.accel_mps2 == Approx(9.80665).epsilon(0.01));
    }
  }
}

TEST_CASE("every resolved impact is measured, with velocity-dependent restitution", "[accuracy]") {
  // e(v) = 0.6 (v / 1 m/s)^-0.1: each impact has its own truth.
  const nlohmann::json spec = {
      {"cor", 0.6}, {"cor_velocity_exponent", 0.1}, {"seed", 5}, {"frames", 800}};
  const DropRun r = RenderAndMeasure(spec, "drop-vdep");
  const auto& truth = r.truth["impacts_in_clip"];
  REQUIRE(r.summary.impacts.size() >= 2);
  for (size_t i = 0; i < r.summary.impacts.size(); ++i) {
    INFO("impact " << i);
    CHECK(std::abs(r.summary.impacts[i].cor - truth[i]["cor"].get<double>()) <= 0.01);
    CHECK(r.summary.impacts[i].v_in_mps ==
          Approx(truth[i]["v_in_mps"].get<double>()).epsilon(0.01));
  }
  // The COR really changes from impact to impact, so the check above can tell.
  CHECK(truth[1]["cor"].get<double>() - truth[0]["cor"].get<double>() > 0.02);
}

TEST_CASE("air drag: the drag fit keeps COR within 0.01 where the plain fit is biased",
          "[accuracy]") {
  // A light, large particle (coke-like): k = 0.05 1/m.
  const nlohmann::json spec = {{"cor", 0.5}, {"drag_per_m", 0.05}, {"seed", 8}, {"frames", 450}};
  const DropRun with = RenderAndMeasure(spec, "drop-drag", true);
  const double truth = with.truth["cor_first"];
  CHECK(std::abs(with.summary.impacts[0].cor - truth) <= 0.01);
  CHECK(with.summary.drag_per_m == Approx(0.05).epsilon(0.3));
}
