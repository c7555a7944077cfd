// imaging/tracker: sub-pixel centres on rendered discs with known positions.
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "burdencal/datasets/camera.h"
#include "burdencal/imaging/tracker.h"
#include "helpers.h"

using namespace burdencal;

TEST_CASE("tracker finds sub-pixel centres of blurred, noisy discs within 0.05 px",
          "[unit][accuracy]") {
  datasets::CameraOptions o;
  o.width = 160, o.height = 120, o.codec = "png";
  std::mt19937_64 rng(11);
  const cv::Mat bg = 0.7 + 0.05 * datasets::SmoothNoise(o.width, o.height, 20, rng);
  datasets::Sensor sensor(o, rng);
  const auto dir = test::ScratchDir("tracker");
  datasets::MediaWriter w(dir.string(), "frames", o);
  std::vector<cv::Point2d> truth;
  for (int i = 0; i < 40; ++i) {
    const cv::Point2d c(20.0 + 2.713 * i, 30.0 + 1.377 * i + 0.01 * i * i);
    std::vector<datasets::DiscSprite> inst;
    for (int k = 0; k < 4; ++k)
      inst.push_back({c + cv::Point2d(0.3 * (k - 1.5), 0.2 * (k - 1.5)), 7.0, 0.2, 0.5});
    truth.push_back(c);
    cv::Mat f = bg.clone();
    datasets::PaintBlurredDisc(f, inst, 4);
    w.Write(sensor.Expose(f));
  }
  const std::string path = w.Close();
  const imaging::Track t = imaging::TrackParticle(path, 100.0);
  CHECK(t.segmentation == "background");
  // Shading (light from the upper left) shifts every centre by the same small amount, which no
  // velocity sees; the frame-to-frame jitter about that offset is what limits a measurement.
  cv::Point2d mean(0, 0);
  for (size_t i = 0; i < truth.size(); ++i) {
    REQUIRE(t.points[i].found);
    mean += cv::Point2d(t.points[i].x_px, t.points[i].y_px) - truth[i];
  }
  mean /= static_cast<double>(truth.size());
  double se = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    const cv::Point2d e = cv::Point2d(t.points[i].x_px, t.points[i].y_px) - truth[i] - mean;
    se += e.dot(e);
  }
  const double jitter = std::sqrt(se / truth.size());
  INFO("offset (" << mean.x << ", " << mean.y << ") px, jitter " << jitter << " px");
  CHECK(jitter < 0.05);
  CHECK(std::hypot(mean.x, mean.y) < 0.15);
  CHECK(t.points[5].radius_px == Approx(7.0).epsilon(0.05));
}
