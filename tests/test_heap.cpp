// Heap photo: angle of repose (issue #2: |error| <= 0.5° for 20°..45°, roughness, 0.5° camera
// roll).
#include <catch2/catch.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/heap.h"
#include "helpers.h"

using namespace burdencal;

namespace {
// A virtual heap photo of the given flank angle (camera rolled by +0.5°, −0.5° for seed 2;
// `extra` adds spec fields), measured at its 0.5 mm/px scale. Returns the spec and the summary.
std::pair<nlohmann::json, imaging::HeapSummary> RolledHeap(double angle, int seed,
                                                           const nlohmann::json& extra = {}) {
  const auto dir = test::ScratchDir("heap");
  nlohmann::json spec = {{"angle_deg", angle},
                         {"seed", seed * 100 + static_cast<int>(angle)},
                         {"camera", {{"rotation_deg", seed == 2 ? -0.5 : 0.5}}}};
  for (const auto& [k, v] : extra.items()) spec[k] = v;
  const auto truth = datasets::SynthHeap(spec, dir.string());
  imaging::HeapOptions o;
  o.mm_per_px = 0.5;
  return {spec, imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), o)};
}
}  // namespace

TEST_CASE("angle of repose within 0.5 degree on rough heaps seen by a rotated camera",
          "[accuracy]") {
  for (const double angle : {20.0, 27.0, 34.0, 45.0}) {
    for (const int seed : {1, 2, 3}) {
      const auto [spec, s] = RolledHeap(angle, seed);
      INFO("angle " << angle << " seed " << seed << ": " << s.angle_deg << " ± " << s.angle_u_deg
                    << " (L " << s.angle_left_deg << ", R " << s.angle_right_deg << ")");
      CHECK(std::abs(s.angle_deg - angle) <= 0.5);
      CHECK(s.table_angle_deg == Approx(spec["camera"]["rotation_deg"].get<double>()).margin(0.1));
      CHECK(s.angle_u_deg > 0);
      CHECK(s.height_px * 0.5 == Approx(120).margin(12));  // rounding lowers the apex
    }
  }
}

// Issue #10: every real heap throws bouncers that come to rest on the table far from the foot.
// A dozen pellet-sized strays (H/12) lie between the foot and both image edges, the outermost
// cut by the border: the table line must still come from the table and the strays must not
// count as heap (the flank-only measurement refused these photos: "heap touches the image
// border (no straight table line on both sides)").
TEST_CASE(
    "strays on the table near both edges: the table is found and the angle holds within "
    "0.5 degree",
    "[accuracy]") {
  for (const double angle : {27.0, 34.0}) {
    for (const int seed : {1, 2, 3}) {
      const auto [spec, s] = RolledHeap(angle, seed, {{"strays", 12}, {"strays_diameter_m", 0.01}});
      INFO("angle " << angle << " seed " << seed << ": " << s.angle_deg << " ± " << s.angle_u_deg
                    << ", table " << s.table_angle_deg << " deg");
      CHECK(std::abs(s.angle_deg - angle) <= 0.5);
      CHECK(s.table_angle_deg == Approx(spec["camera"]["rotation_deg"].get<double>()).margin(0.1));
      CHECK(s.base_px * 0.5 < 2 * 120 / std::tan(angle * M_PI / 180) + 20);  // strays not heap
    }
  }
}

TEST_CASE("left and right flanks are measured separately on an asymmetric heap", "[accuracy]") {
  const auto dir = test::ScratchDir("heap-asym");
  const nlohmann::json spec = {{"angle_left_deg", 28}, {"angle_right_deg", 36}, {"seed", 9}};
  const auto truth = datasets::SynthHeap(spec, dir.string());
  const auto s = imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), {});
  CHECK(std::abs(s.angle_left_deg - 28) <= 0.7);
  CHECK(std::abs(s.angle_right_deg - 36) <= 0.7);
  CHECK(s.scale_source == "none");
}

TEST_CASE("scale from a checkerboard in the frame", "[accuracy]") {
  const auto dir = test::ScratchDir("heap-checker");
  const nlohmann::json spec = {
      {"angle_deg", 30},
      {"seed", 4},
      {"camera", {{"codec", "png"}}},
      {"checkerboard",
       {{"square_m", 0.008}, {"cols", 7}, {"rows", 5}, {"x_px", 700}, {"y_px", 20}}}};
  const auto truth = datasets::SynthHeap(spec, dir.string());
  imaging::HeapOptions o;
  o.checker_square_mm = 8;
  const auto s = imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), o);
  CHECK(s.scale_source == "checkerboard");
  // The board lies in the (slightly rotated) image plane: scale within 1 %.
  CHECK(s.mm_per_px == Approx(0.5).epsilon(0.01));
}
