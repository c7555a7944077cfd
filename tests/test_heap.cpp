// Heap photo: angle of repose (issue #2: |error| <= 0.5° for 20°..45°, roughness, 0.5° camera
// roll).
#include <catch2/catch.hpp>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "burdencal/constants.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/datasets/side_view.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/imaging/session.h"
#include "burdencal/io/error.h"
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
  if (!extra.is_null()) spec.merge_patch(extra);  // camera fields join the roll
  const auto truth = datasets::SynthHeap(spec, dir.string());
  imaging::HeapOptions o;
  o.mm_per_px = 0.5;
  return {truth, imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), o)};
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

// Issue #10: heap photos as labs take them. Each scene is rendered by the virtual lab and the
// mean flank angle must stay within 0.5 degree of the generator's cone, as for the plain renders.
namespace {
void ExpectWithinHalfDegree(const nlohmann::json& extra, const char* what) {
  for (const double angle : {27.0, 34.0}) {
    for (const int seed : {1, 2, 3}) {
      const auto [spec, s] = RolledHeap(angle, seed, extra);
      INFO(what << ", angle " << angle << " seed " << seed << ": " << s.angle_deg << " ± "
                << s.angle_u_deg << " (L " << s.angle_left_deg << ", R " << s.angle_right_deg
                << "), polarity " << s.polarity);
      CHECK(std::abs(s.angle_deg - angle) <= 0.5);
      CHECK(s.table_angle_deg == Approx(spec["camera"]["rotation_deg"].get<double>()).margin(0.1));
      CHECK(s.polarity == spec.value("polarity", "dark"));  // auto found the heap's class
      // A neck only where a funnel rests on the apex, and there in the band where the
      // generator's silhouette is the heap's tip, narrower than the outlet: from r_out tan(angle)
      // below the outlet (where the cone is as wide as the outlet) up to the outlet, within
      // 2 px (1 mm, the anti-aliased edge).
      const bool on_apex = spec.contains("funnel") && spec["funnel"].value("gap_m", 0.01) == 0;
      CHECK((s.funnel_neck_px > 0) == on_apex);
      if (on_apex) {
        const double outlet_mm = 1000 * spec["funnel_outlet_height_m"].get<double>();
        const double r_out_mm = 500 * spec["funnel"].value("outlet_diameter_m", 0.03);
        const double band_mm = r_out_mm * std::tan(angle * kPi / 180);
        const double neck_mm = s.funnel_neck_px * 0.5;
        INFO("neck at " << neck_mm << " mm, outlet at " << outlet_mm << " mm, band " << band_mm
                        << " mm");
        CHECK(neck_mm >= outlet_mm - band_mm - 1.0);
        CHECK(neck_mm <= outlet_mm + 1.0);
      }
    }
  }
}
}  // namespace

TEST_CASE("a light heap on a dark backdrop: polarity found, angle within 0.5 degree",
          "[accuracy]") {
  ExpectWithinHalfDegree({{"polarity", "light"}}, "light heap");
  ExpectWithinHalfDegree({{"polarity", "dark"}}, "dark heap");
  // Told the wrong polarity, the measurement reads the backdrop: it must not pass silently.
  const auto dir = test::ScratchDir("heap-wrong-polarity");
  const auto truth = datasets::SynthHeap({{"angle_deg", 30}, {"polarity", "light"}}, dir.string());
  imaging::HeapOptions o;
  o.polarity = "dark";
  bool refused = false;
  double angle = 0;
  try {
    angle = imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), o).angle_deg;
  } catch (const InputError&) {
    refused = true;
  }
  CHECK((refused || std::abs(angle - 30) > 2));
}

TEST_CASE("uneven backlight: a hot centre and a strong left-right gradient", "[accuracy]") {
  ExpectWithinHalfDegree({{"camera", {{"vignetting", 0.45}, {"light_gradient", 0.35}}}},
                         "uneven light");
}

TEST_CASE("a coarse heap: particles of H/12, as pellets on a lab heap", "[accuracy]") {
  ExpectWithinHalfDegree({{"particle_diameter_m", 0.01}}, "coarse");
}

TEST_CASE("the funnel and its stand in view above the apex", "[accuracy]") {
  ExpectWithinHalfDegree({{"funnel", {{"gap_m", 0.012}}}}, "funnel");
}

// The fixed-funnel method pours until the heap reaches the outlet: funnel, arm and stand join
// the heap's silhouette, and the heap is cut at the neck below the outlet.
TEST_CASE("a funnel resting on the apex: the heap cut at its neck", "[accuracy]") {
  ExpectWithinHalfDegree({{"funnel", {{"gap_m", 0.0}}}}, "funnel on the apex");
  ExpectWithinHalfDegree({{"funnel", {{"gap_m", 0.0}}}, {"polarity", "light"}},
                         "light heap, funnel on the apex");
}

// A half-heap against a box side (lifted-gate test): light beads on a dark, cluttered box with
// glare and a timer overlay, measured on its one free flank inside a region of interest that
// leaves out the timer and the wall.
TEST_CASE("a half-heap against a wall, measured on its free flank in a region of interest",
          "[accuracy]") {
  for (const double angle : {27.0, 34.0}) {
    for (const int seed : {1, 2, 3}) {
      const auto dir = test::ScratchDir("half-heap");
      const nlohmann::json spec = {
          {"angle_deg", angle}, {"seed", seed},
          {"wall", "left"},     {"polarity", "light"},
          {"clutter", true},    {"camera", {{"rotation_deg", seed == 2 ? -0.5 : 0.5}}}};
      const auto truth = datasets::SynthHeap(spec, dir.string());
      const std::string photo = (dir / truth["media"].get<std::string>()).string();
      imaging::HeapOptions o;
      o.mm_per_px = 0.5;
      // The whole photo: the wall joins the heap and reaches the top of the frame.
      CHECK_THROWS_WITH(imaging::MeasureHeap(photo, o),
                        Catch::Contains("touches the image border"));
      o.roi_x = 906, o.roi_y = 80, o.roi_w = 880,
      o.roi_h = 720;  // right of the wall, below the timer
      o.flank = "right";
      const auto s = imaging::MeasureHeap(photo, o);
      INFO("angle " << angle << " seed " << seed << ": " << s.angle_deg << " ± " << s.angle_u_deg
                    << ", polarity " << s.polarity << ", table " << s.table_angle_deg);
      CHECK(std::abs(s.angle_deg - angle) <= 0.5);
      CHECK(s.polarity == "light");
      CHECK(s.flank == "right");
      CHECK(std::isnan(s.angle_left_deg));
      CHECK(s.angle_u_sides_deg == 0);
      // The foot lies H / tan(angle) from the wall: the footprint doubled is a cone's base.
      CHECK(s.base_px * 0.5 == Approx(2 * 120 / std::tan(angle * M_PI / 180)).epsilon(0.1));
    }
  }
}

// angle_u_deg is the whole uncertainty of the photo's angle: the regression part, the left/right
// scatter of the mean of two flanks and the straight-part choice, in quadrature.
TEST_CASE("angle_u includes the left/right scatter and the straight-part choice", "[accuracy]") {
  const auto dir = test::ScratchDir("heap-u");
  const auto truth = datasets::SynthHeap(
      {{"angle_left_deg", 28}, {"angle_right_deg", 36}, {"seed", 9}}, dir.string());
  const auto s = imaging::MeasureHeap((dir / truth["media"].get<std::string>()).string(), {});
  CHECK(s.angle_u_sides_deg == Approx(0.5 * std::abs(s.angle_left_deg - s.angle_right_deg)));
  CHECK(s.angle_u_sides_deg == Approx(4).margin(0.7));  // the generator's (36 − 28) / 2
  CHECK(s.angle_u_band_deg > 0);
  CHECK(s.angle_u_fit_deg > 0);
  CHECK(s.angle_u_deg ==
        Approx(std::sqrt(std::pow(s.angle_u_fit_deg, 2) + std::pow(s.angle_u_sides_deg, 2) +
                         std::pow(s.angle_u_band_deg, 2))));
  // A symmetric cone: the sides agree within the measurement's own half-degree.
  const auto [spec, sym] = RolledHeap(30, 1);
  CHECK(sym.angle_u_sides_deg < 0.5);
  CHECK(sym.angle_u_deg < 1.0);
}

// The session manifest carries the same photo options (roi, polarity, flank) per heap, and a bad
// one is an error naming manifest.json, the experiment and the field.
TEST_CASE("a session's half-heap photo is measured with its manifest's roi, polarity and flank",
          "[accuracy]") {
  const auto dir = test::ScratchDir("heap-session-roi");
  datasets::SynthHeap({{"angle_deg", 29}, {"seed", 5}, {"wall", "left"}, {"polarity", "light"}},
                      dir.string());
  nlohmann::json heap = {{"id", "heap/half-01"}, {"type", "heap"},
                         {"media", "heap.jpg"},  {"mm_per_px", 0.5},
                         {"material", "pellet"}, {"flank", "right"},
                         {"polarity", "auto"},   {"roi", {906, 80, 880, 720}}};
  auto write = [&](const nlohmann::json& e) {
    std::ofstream(dir / "manifest.json")
        << nlohmann::json{{"format", "burdencal.session/1"}, {"experiments", {e}}}.dump();
  };
  write(heap);
  const auto r = imaging::RunSession(dir.string());
  const auto& e = r["experiments"][0];
  INFO(e.dump());
  REQUIRE(e["ok"] == true);
  CHECK(std::abs(e["angle_deg"].get<double>() - 29) <= 0.5);
  CHECK(e["flank"] == "right");
  CHECK(e["polarity"] == "light");
  heap["roi"] = {906, 80, 880};
  write(heap);
  CHECK_THROWS_WITH(imaging::RunSession(dir.string()),
                    Catch::Contains("manifest.json") && Catch::Contains("heap/half-01") &&
                        Catch::Contains("'roi' must be [x, y, width, height]"));
  heap["roi"] = {906, 80, 880, 720};
  heap["flank"] = "top";
  write(heap);
  CHECK_THROWS_WITH(imaging::RunSession(dir.string()),
                    Catch::Contains("heap/half-01") &&
                        Catch::Contains("field 'flank' must be one of both, left, right"));
  heap["flank"] = "right";
  heap["camera_elevation_deg"] = "low";
  write(heap);
  CHECK_THROWS_WITH(imaging::RunSession(dir.string()),
                    Catch::Contains("heap/half-01") &&
                        Catch::Contains("field 'camera_elevation_deg' must be a number"));
  heap["camera_elevation_deg"] = 45;
  write(heap);
  CHECK_THROWS_WITH(imaging::RunSession(dir.string()),
                    Catch::Contains("heap/half-01") &&
                        Catch::Contains("--camera-elevation-deg must be in [0, 30)"));
}

namespace {
// Spheres of 8 mm, centres uniform in a cone of flank angle `angle_deg` and base radius 0.2 m
// (on the table, z >= r), three times as many as would fill it: the generator's own geometry,
// whose silhouette from any elevation is the cone offset by r, at the same angle.
void SphereCone(double angle_deg, unsigned seed, std::vector<Eigen::Vector3d>* x,
                std::vector<double>* r) {
  const double rs = 0.004, R = 0.2, t = std::tan(angle_deg * M_PI / 180);
  const int n = static_cast<int>(3 * (M_PI * R * R * R * t / 3) / (4.0 / 3 * M_PI * rs * rs * rs));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-R, R), w(rs, R * t);
  while (static_cast<int>(x->size()) < n) {
    const Eigen::Vector3d p(u(rng), u(rng), w(rng));
    if (p.z() <= (R - std::hypot(p.x(), p.y())) * t) x->push_back(p), r->push_back(rs);
  }
}
}  // namespace

TEST_CASE(
    "a camera a few degrees above the table: the table top is a band, the flanks are "
    "corrected for the elevation",
    "[accuracy]") {
  // An orthographic camera at elevation ε sees a cone's flank at slope cos ε √(tan²α − tan²ε):
  // on a 32° cone −0.35° at 5°, −1.4° at 10° uncorrected. Claims: given ε, every view reads
  // the generator's cone within 0.5° (as at camera level), and its height within 3 % of the
  // camera-level reading; at 10° the uncorrected reading (ε given as 0.01°, the band still
  // found) is more than 1° low — so this test fails without the correction.
  const auto dir = test::ScratchDir("heap-elevation");
  for (const double angle : {27.0, 34.0}) {
    std::vector<Eigen::Vector3d> x;
    std::vector<double> r;
    SphereCone(angle, 7, &x, &r);
    double level_height = 0;
    for (const double eps : {0.0, 3.0, 5.0, 10.0}) {
      datasets::SideViewOptions vo;
      vo.mm_per_px = 14.0 / 12;
      vo.camera_elevation_deg = eps;
      const std::string png = (dir / fmt::format("cone-{}-{}.png", angle, eps)).string();
      datasets::RenderHeapSideView(x, r, vo, png);
      imaging::HeapOptions o;
      o.mm_per_px = vo.mm_per_px;
      o.camera_elevation_deg = eps;
      const imaging::HeapSummary s = imaging::MeasureHeap(png, o);
      INFO("cone " << angle << " deg seen from " << eps << " deg: " << s.angle_deg << " (L "
                   << s.angle_left_deg << ", R " << s.angle_right_deg << "), height " << s.height_px
                   << " px, band " << s.table_band_px << " px");
      CHECK(std::abs(s.angle_deg - angle) <= 0.5);
      if (eps == 0) {
        level_height = s.height_px;
        CHECK(s.table_band_px == 0);
      } else {
        CHECK(s.height_px == Approx(level_height).epsilon(0.03));
        CHECK(s.table_band_px > 0);
      }
      if (eps >= 5) {
        // The same view from a rolled camera (as the virtual lab rolls its photos): the band
        // is found tilted, the table line gives the roll, the angle holds.
        const double roll = eps == 5 ? 0.7 : -0.7;
        const cv::Mat img = cv::imread(png, cv::IMREAD_GRAYSCALE);
        cv::Mat rolled;
        cv::warpAffine(img, rolled,
                       cv::getRotationMatrix2D(
                           cv::Point2f(0.5f * (img.cols - 1), 0.5f * (img.rows - 1)), roll, 1.0),
                       img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
        const std::string rolled_png =
            (dir / fmt::format("cone-{}-{}-rolled.png", angle, eps)).string();
        cv::imwrite(rolled_png, rolled);
        const imaging::HeapSummary sr = imaging::MeasureHeap(rolled_png, o);
        INFO("rolled " << roll << " deg: " << sr.angle_deg << ", table " << sr.table_angle_deg
                       << " deg, band " << sr.table_band_px << " px");
        CHECK(std::abs(sr.angle_deg - angle) <= 0.5);
        CHECK(sr.table_angle_deg == Approx(roll).margin(0.1));
        CHECK(sr.table_band_px == Approx(s.table_band_px).margin(2));
      }
      if (eps == 10.0) {
        o.camera_elevation_deg = 0.01;
        const imaging::HeapSummary raw = imaging::MeasureHeap(png, o);
        INFO("uncorrected: " << raw.angle_deg);
        CHECK(raw.angle_deg < angle - 1.0);
        // Told the camera is at table level, the photo of a heap standing on the band is
        // refused with a hint, never read against the table's front edge.
        o.camera_elevation_deg = 0;
        CHECK_THROWS_WITH(imaging::MeasureHeap(png, o),
                          Catch::Contains("give --camera-elevation-deg"));
      }
    }
    // An elevation given for a level photo: no band, an error rather than a guess.
    imaging::HeapOptions o;
    o.mm_per_px = 14.0 / 12;
    o.camera_elevation_deg = 5;
    CHECK_THROWS_WITH(imaging::MeasureHeap((dir / fmt::format("cone-{}-0.png", angle)).string(), o),
                      Catch::Contains("no table band is seen"));
  }
}

TEST_CASE("virtual-lab heap specs: a bad choice names the field and the allowed values", "[unit]") {
  const auto dir = test::ScratchDir("heap-spec-choice");
  CHECK_THROWS_WITH(datasets::SynthHeap({{"angle_deg", 30}, {"polarity", "grey"}}, dir.string()),
                    Catch::Contains("field 'polarity' must be one of dark, light"));
  CHECK_THROWS_WITH(datasets::SynthHeap({{"angle_deg", 30}, {"wall", 3}}, dir.string()),
                    Catch::Contains("field 'wall' must be one of none, left, right"));
}
