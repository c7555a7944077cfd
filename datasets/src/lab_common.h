// Helpers shared by the virtual-lab scenes (private to datasets/).
#pragma once

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>

#include "burdencal/constants.h"
#include "burdencal/datasets/camera.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/json_fields.h"

namespace burdencal::datasets::detail {

constexpr double kG = kStandardGravity;

// Reads a number field with a default and checks it lies in [lo, hi].
inline double Field(const nlohmann::json& spec, const char* key, double def, double lo, double hi,
                    const std::string& file) {
  return io::JsonNumber(spec, key, def, lo, hi, file);
}

inline CameraOptions Camera(const nlohmann::json& spec, const CameraOptions& defaults,
                            const std::string& file) {
  CameraOptions o;
  try {
    o = CameraOptions::FromJson(spec.value("camera", nlohmann::json::object()), defaults);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file, fmt::format("field 'camera': {}", e.what()));
  }
  if (spec.contains("seed")) o.seed = spec.at("seed").get<uint64_t>();
  std::string err;
  if (!o.IsValid(&err)) throw InputError(file, err);
  return o;
}

// Textured backdrop of mean `level`, as seen through the camera (no lighting or noise yet).
inline cv::Mat Backdrop(const CameraOptions& o, double level, std::mt19937_64& rng) {
  cv::Mat n = SmoothNoise(o.width, o.height, 40.0, rng);
  cv::Mat out = level + o.texture * n;
  return out;
}

// Inverse camera mapping: world (x, z) of an image point (px) under the camera roll. The roll's
// sine and cosine are taken once per mapping (a frame's painting asks millions of points).
struct WorldMapping {
  explicit WorldMapping(const CameraOptions& o)
      : o_(o),
        c_(std::cos(o.rotation_deg * M_PI / 180.0)),
        s_(std::sin(o.rotation_deg * M_PI / 180.0)),
        cx_(0.5 * (o.width - 1)),
        cy_(0.5 * (o.height - 1)) {}
  cv::Point2d operator()(double u, double v) const {
    const double du = u - cx_, dv = v - cy_;
    const double u0 = cx_ + c_ * du - s_ * dv, v0 = cy_ + s_ * du + c_ * dv;
    return {(u0 - o_.origin_x_px) * o_.mm_per_px / 1000.0,
            (o_.origin_y_px - v0) * o_.mm_per_px / 1000.0};
  }

 private:
  const CameraOptions& o_;
  double c_, s_, cx_, cy_;
};
inline cv::Point2d ToWorld(const CameraOptions& o, double u, double v) {
  return WorldMapping(o)(u, v);
}

// Paints every pixel by a world-space classifier `shade(x, z, bg) -> value`, averaging
// ss×ss samples per pixel (anti-aliased edges of static or moving rigid shapes). Rows are
// painted in parallel: `shade` must only read, and each pixel's value is the same whatever the
// thread count.
template <typename Shade>
void PaintWorld(cv::Mat& img, const CameraOptions& o, int ss, Shade&& shade) {
  const WorldMapping to_world(o);
#pragma omp parallel for schedule(static)
  for (int r = 0; r < img.rows; ++r) {
    float* row = img.ptr<float>(r);
    for (int c = 0; c < img.cols; ++c) {
      double acc = 0;
      for (int sy = 0; sy < ss; ++sy)
        for (int sx = 0; sx < ss; ++sx) {
          const cv::Point2d w = to_world(c + (sx + 0.5) / ss - 0.5, r + (sy + 0.5) / ss - 0.5);
          acc += shade(w.x, w.y, row[c]);
        }
      row[c] = static_cast<float>(acc / (ss * ss));
    }
  }
}

// Writes a still photo (`cam.codec` jpg, png or tiff16) as OUT_DIR/STEM.EXT through a temporary
// name; returns the final path.
inline std::filesystem::path WriteStill(const std::string& out_dir, const std::string& stem,
                                        const CameraOptions& cam, const cv::Mat& image) {
  std::filesystem::create_directories(out_dir);
  const std::string ext = cam.codec == "tiff16" ? ".tif" : "." + cam.codec;
  const auto path = std::filesystem::path(out_dir) / (stem + ext);
  const auto tmp = io::TempPathFor(path);
  std::vector<int> params;
  if (cam.codec == "jpg") params = {cv::IMWRITE_JPEG_QUALITY, cam.jpeg_quality};
  if (!cv::imwrite(tmp.string(), image, params))
    throw InputError(path.string(), "cannot write image");
  io::CommitTemp(tmp, path);
  return path;
}

}  // namespace burdencal::datasets::detail
