// The virtual camera: see camera.h.
#include "burdencal/datasets/camera.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace fs = std::filesystem;

namespace burdencal::datasets {

bool CameraOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return fail("camera width/height must be in [16, 8192]");
  if (!(mm_per_px > 0)) return fail("camera.mm_per_px must be > 0");
  if (!(fps > 0)) return fail("camera.fps must be > 0");
  if (!(exposure_s >= 0 && exposure_s <= 1.0 / fps))
    return fail("camera.exposure_s must be in [0, 1/fps]");
  if (supersample < 1 || supersample > 16) return fail("camera.supersample must be in [1, 16]");
  if (time_samples < 1 || time_samples > 64) return fail("camera.time_samples must be in [1, 64]");
  if (!(std::abs(rotation_deg) <= 10)) return fail("camera.rotation_deg must be within ±10");
  if (!(full_well > 0) || !(read_noise >= 0))
    return fail("camera noise parameters must be positive");
  if (codec != "mjpg" && codec != "ffv1" && codec != "h264" && codec != "png" && codec != "jpg" &&
      codec != "tiff16")
    return fail("camera.codec must be one of mjpg, ffv1, h264, png, jpg, tiff16 (got '" + codec +
                "')");
  if (jpeg_quality < 10 || jpeg_quality > 100)
    return fail("camera.jpeg_quality must be in [10, 100]");
  return true;
}

CameraOptions CameraOptions::FromJson(const nlohmann::json& j, const CameraOptions& d) {
  CameraOptions o = d;
  o.width = j.value("width", d.width);
  o.height = j.value("height", d.height);
  o.mm_per_px = j.value("mm_per_px", d.mm_per_px);
  o.origin_x_px = j.value("origin_x_px", d.origin_x_px);
  o.origin_y_px = j.value("origin_y_px", d.origin_y_px);
  o.rotation_deg = j.value("rotation_deg", d.rotation_deg);
  o.fps = j.value("fps", d.fps);
  o.exposure_s = j.value("exposure_s", d.exposure_s);
  o.supersample = j.value("supersample", d.supersample);
  o.time_samples = j.value("time_samples", d.time_samples);
  o.full_well = j.value("full_well", d.full_well);
  o.read_noise = j.value("read_noise", d.read_noise);
  o.vignetting = j.value("vignetting", d.vignetting);
  o.light_gradient = j.value("light_gradient", d.light_gradient);
  o.texture = j.value("texture", d.texture);
  o.codec = j.value("codec", d.codec);
  o.jpeg_quality = j.value("jpeg_quality", d.jpeg_quality);
  o.seed = j.value("seed", d.seed);
  return o;
}

nlohmann::json CameraOptions::ToJson() const {
  return {{"width", width},
          {"height", height},
          {"mm_per_px", mm_per_px},
          {"origin_x_px", origin_x_px},
          {"origin_y_px", origin_y_px},
          {"rotation_deg", rotation_deg},
          {"fps", fps},
          {"exposure_s", exposure_s},
          {"supersample", supersample},
          {"time_samples", time_samples},
          {"full_well", full_well},
          {"read_noise", read_noise},
          {"vignetting", vignetting},
          {"light_gradient", light_gradient},
          {"texture", texture},
          {"codec", codec},
          {"jpeg_quality", jpeg_quality},
          {"seed", seed}};
}

CameraModel::CameraModel(const CameraOptions& o) : o_(o) {
  c_ = std::cos(o.rotation_deg * M_PI / 180.0);
  s_ = std::sin(o.rotation_deg * M_PI / 180.0);
}

cv::Point2d CameraModel::ToImage(double x_m, double z_m) const {
  // Unrotated image coordinates, then a rotation about the image centre.
  const double u = o_.origin_x_px + x_m * PxPerM();
  const double v = o_.origin_y_px - z_m * PxPerM();
  const double cx = 0.5 * (o_.width - 1), cy = 0.5 * (o_.height - 1);
  const double du = u - cx, dv = v - cy;
  // Counter-clockwise on screen (y down): x' = c du + s dv, y' = -s du + c dv.
  return {cx + c_ * du + s_ * dv, cy - s_ * du + c_ * dv};
}

cv::Mat SmoothNoise(int width, int height, double scale_px, std::mt19937_64& rng) {
  cv::Mat acc = cv::Mat::zeros(height, width, CV_32F);
  std::normal_distribution<float> n(0.f, 1.f);
  double amp = 1.0, total = 0.0;
  for (double s = scale_px; s >= 1.5; s /= 2.5, amp *= 0.6) {
    const int w = std::max(2, static_cast<int>(width / s) + 2);
    const int h = std::max(2, static_cast<int>(height / s) + 2);
    cv::Mat small(h, w, CV_32F);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) small.at<float>(r, c) = n(rng);
    cv::Mat big;
    cv::resize(small, big, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
    acc += amp * big;
    total += amp;
  }
  acc /= total * 2.0;
  cv::Mat clipped;
  cv::max(cv::min(acc, 1.0), -1.0, clipped);
  return clipped;
}

Sensor::Sensor(const CameraOptions& o, std::mt19937_64& rng) : o_(o), rng_(rng) {
  light_.create(o.height, o.width, CV_32F);
  const double cx = 0.5 * o.width, cy = 0.5 * o.height;
  const double rmax2 = cx * cx + cy * cy;
  for (int r = 0; r < o.height; ++r)
    for (int c = 0; c < o.width; ++c) {
      const double d2 = ((c - cx) * (c - cx) + (r - cy) * (r - cy)) / rmax2;
      light_.at<float>(r, c) = static_cast<float>((1.0 - o.vignetting * d2) *
                                                  (1.0 + o.light_gradient * (c - cx) / o.width));
    }
}

cv::Mat Sensor::Expose(const cv::Mat& radiance) const {
  cv::Mat lit = radiance.mul(light_);
  cv::max(lit, 0.0, lit);
  // Shot + read noise: σ² = I / full_well + read². cv::RNG seeded from the scene's engine.
  cv::Mat sigma;
  cv::sqrt(lit * (1.0 / o_.full_well) + o_.read_noise * o_.read_noise, sigma);
  cv::Mat n(lit.size(), CV_32F);
  cv::RNG cvrng(rng_());
  cvrng.fill(n, cv::RNG::NORMAL, 0.0, 1.0);
  lit += sigma.mul(n);
  cv::Mat out;
  if (o_.codec == "tiff16")
    lit.convertTo(out, CV_16U, 65535.0);  // saturates outside [0, 1]
  else
    lit.convertTo(out, CV_8U, 255.0);
  return out;
}

struct MediaWriter::Impl {
  cv::VideoWriter video;
};

MediaWriter::MediaWriter(const std::string& dir, const std::string& stem, const CameraOptions& o)
    : impl_(new Impl) {
  fs::create_directories(dir);
  sequence_ = o.codec == "png" || o.codec == "jpg" || o.codec == "tiff16";
  if (sequence_) {
    ext_ = o.codec == "tiff16" ? ".tif" : "." + o.codec;
    final_ = (fs::path(dir) / stem).string();
    tmp_ = io::TempPathFor(final_).string();
    fs::remove_all(tmp_);
    fs::create_directories(tmp_);
    return;
  }
  const std::string ext = o.codec == "ffv1" ? ".mkv" : o.codec == "h264" ? ".mp4" : ".avi";
  final_ = (fs::path(dir) / (stem + ext)).string();
  tmp_ = io::TempPathFor(final_).string();
  const int fourcc = o.codec == "ffv1"   ? cv::VideoWriter::fourcc('F', 'F', 'V', '1')
                     : o.codec == "h264" ? cv::VideoWriter::fourcc('a', 'v', 'c', '1')
                                         : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  // All through FFmpeg (OpenCV's own MJPEG encoder corrupts frames whose height is not a
  // multiple of 16); MJPG then uses FFmpeg's default quantiser, not jpeg_quality.
  const int api = cv::CAP_FFMPEG;
  impl_->video.open(tmp_, api, fourcc, o.fps, cv::Size(o.width, o.height));
  if (!impl_->video.isOpened()) throw InputError(final_, "cannot open video writer (FFmpeg)");
  quality_ = o.jpeg_quality;
}

MediaWriter::~MediaWriter() {
  if (!tmp_.empty()) {
    std::error_code ec;
    impl_->video.release();
    fs::remove_all(tmp_, ec);
  }
  delete impl_;
}

void MediaWriter::Write(const cv::Mat& frame) {
  if (sequence_) {
    const std::string name =
        (fs::path(tmp_) / fmt::format("frame_{:05d}{}", count_, ext_)).string();
    std::vector<int> params;
    if (ext_ == ".jpg") params = {cv::IMWRITE_JPEG_QUALITY, quality_};
    if (!cv::imwrite(name, frame, params)) throw InputError(name, "cannot write frame");
  } else {
    cv::Mat bgr;
    cv::Mat f8;
    if (frame.depth() != CV_8U)
      frame.convertTo(f8, CV_8U, 1.0 / 257.0);
    else
      f8 = frame;
    cv::cvtColor(f8, bgr, cv::COLOR_GRAY2BGR);
    impl_->video.write(bgr);
  }
  ++count_;
}

std::string MediaWriter::Close() {
  if (!sequence_) {
    impl_->video.release();
    io::CommitTemp(tmp_, final_);
  } else {
    // Directories cannot be renamed over a non-empty one: move the old aside first.
    std::error_code ec;
    const std::string old = final_ + ".old";
    fs::remove_all(old, ec);
    if (fs::exists(final_)) fs::rename(final_, old);
    io::CommitTemp(tmp_, final_);
    fs::remove_all(old, ec);
  }
  tmp_.clear();
  return final_;
}

void PaintBlurredDisc(cv::Mat& frame, const std::vector<DiscSprite>& instants, int ss) {
  if (instants.empty()) return;
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& d : instants) {
    x0 = std::min(x0, d.centre.x - d.radius_px), x1 = std::max(x1, d.centre.x + d.radius_px);
    y0 = std::min(y0, d.centre.y - d.radius_px), y1 = std::max(y1, d.centre.y + d.radius_px);
  }
  const int c0 = std::max(0, static_cast<int>(std::floor(x0)) - 1);
  const int c1 = std::min(frame.cols - 1, static_cast<int>(std::ceil(x1)) + 1);
  const int r0 = std::max(0, static_cast<int>(std::floor(y0)) - 1);
  const int r1 = std::min(frame.rows - 1, static_cast<int>(std::ceil(y1)) + 1);
  const double inv = 1.0 / (ss * ss * instants.size());
  // Light from the upper left, slightly towards the camera.
  const double lx = -0.45, ly = -0.55, lz = 0.70;
  for (int r = r0; r <= r1; ++r) {
    float* row = frame.ptr<float>(r);
    for (int c = c0; c <= c1; ++c) {
      const double bg = row[c];
      double acc = 0;
      for (const auto& d : instants) {
        const double rr = d.radius_px, r2 = rr * rr;
        for (int sy = 0; sy < ss; ++sy) {
          const double py = r + (sy + 0.5) / ss - 0.5 - d.centre.y;
          for (int sx = 0; sx < ss; ++sx) {
            const double px = c + (sx + 0.5) / ss - 0.5 - d.centre.x;
            const double q2 = px * px + py * py;
            if (q2 > r2) continue;
            const double nx = px / rr, ny = py / rr, nz = std::sqrt(std::max(0.0, 1 - q2 / r2));
            const double lambert = std::max(0.0, nx * lx + ny * ly + nz * lz);
            double v = d.intensity * (1.0 + d.shading * (lambert - 0.6));
            if (d.pattern > 0) {
              const double phi = std::atan2(ny, nx) + d.spin_rad;
              v *= 1.0 + d.pattern * std::cos(3 * phi) * std::sqrt(q2 / r2);
            }
            acc += v - bg;
          }
        }
      }
      row[c] = static_cast<float>(bg + acc * inv);
    }
  }
}

}  // namespace burdencal::datasets
