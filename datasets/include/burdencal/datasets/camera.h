// The virtual camera of the lab: world (metres, z up) to pixels, background, sensor and codec.
//
// A frame is rendered by painting objects over a precomputed background with supersampled
// coverage (`supersample`² samples per pixel) and motion blur (the exposure split into
// `time_samples` instants), then applying uneven lighting, shot noise (Poisson, approximated as
// Gaussian with variance I / full_well), read noise and finally the codec (MJPG in AVI with
// FFmpeg's default quantiser, JPEG stills at `jpeg_quality`, H.264 in MP4, or lossless
// FFV1/PNG/16-bit TIFF). The camera may be rotated by a fraction of a
// degree about the image centre, as a real tripod is. Everything is seeded.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <string>

namespace burdencal::datasets {

struct CameraOptions {
  int width = 256, height = 768;
  double mm_per_px = 0.5;
  double origin_x_px = 128, origin_y_px = 700;  // image position of world (0, 0) before rotation
  double rotation_deg = 0.0;  // camera roll; positive turns the image counter-clockwise
  double fps = 800.0;
  double exposure_s = 1.0 / 4000;
  int supersample = 4;
  int time_samples = 6;
  double full_well = 3000.0;    // electrons at intensity 1 (shot noise)
  double read_noise = 0.006;    // in intensity units
  double vignetting = 0.15;     // relative fall-off of light to the corners
  double light_gradient = 0.1;  // left-right lighting slope
  double texture = 0.06;        // amplitude of the background texture
  std::string codec = "mjpg";   // mjpg | ffv1 | h264 | png | jpg | tiff16
  int jpeg_quality = 90;
  uint64_t seed = 1;

  bool IsValid(std::string* error) const;
  static CameraOptions FromJson(const nlohmann::json& j, const CameraOptions& defaults);
  nlohmann::json ToJson() const;
};

// World (x right, z up, metres) <-> image (px, y down), including the camera roll.
class CameraModel {
 public:
  explicit CameraModel(const CameraOptions& o);
  cv::Point2d ToImage(double x_m, double z_m) const;
  double PxPerM() const { return 1000.0 / o_.mm_per_px; }
  const CameraOptions& options() const { return o_; }

 private:
  CameraOptions o_;
  double c_, s_;
};

// Smooth random texture in [-1, 1] (sum of blurred noise octaves).
cv::Mat SmoothNoise(int width, int height, double scale_px, std::mt19937_64& rng);

// Applies lighting, sensor noise and quantisation; returns 8-bit (or 16-bit for tiff16).
class Sensor {
 public:
  Sensor(const CameraOptions& o, std::mt19937_64& rng);
  cv::Mat Expose(const cv::Mat& radiance) const;  // CV_32F in [0, 1] -> CV_8U / CV_16U

 private:
  const CameraOptions& o_;
  std::mt19937_64& rng_;
  cv::Mat light_;  // lighting field
};

// Writes frames as a video file or a numbered image sequence, atomically: everything goes to a
// hidden temporary and is renamed into place by Close(). Returns the final media path.
class MediaWriter {
 public:
  MediaWriter(const std::string& dir, const std::string& stem, const CameraOptions& o);
  ~MediaWriter();
  void Write(const cv::Mat& frame);
  std::string Close();

 private:
  std::string final_, tmp_;
  bool sequence_;
  std::string ext_;
  int count_ = 0;
  int quality_ = 90;
  struct Impl;
  Impl* impl_;
};

// Draws a shaded sphere (disc with Lambertian shading) of radius r_px centred at `c` into the
// supersampled coverage accumulator over `roi` (image px). Returns nothing; adds
// weight * (intensity - base) where covered.
struct DiscSprite {
  cv::Point2d centre;
  double radius_px;
  double intensity;     // mean intensity of the ball
  double shading;       // relative shading amplitude
  double spin_rad = 0;  // rotation of the surface pattern (rolling)
  double pattern = 0;   // amplitude of the surface pattern
};

// Renders the average over `positions` (one per exposure instant) of discs over `frame`.
void PaintBlurredDisc(cv::Mat& frame, const std::vector<DiscSprite>& instants, int supersample);

}  // namespace burdencal::datasets
