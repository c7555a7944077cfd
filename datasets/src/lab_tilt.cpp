// Virtual tilting-plane test (thesis Fig. 32b and 34): see lab.h.
//
// The plane turns about its lower end at a constant rate; the particle plate sticks until
// tan θ = μs and then slides with kinetic friction μk: s̈ = −g (sin θ − μk cos θ). The inertial
// terms of the slowly rotating frame (ω² s ≈ 1e-4 m/s² at 2°/s) are neglected.
#include <cmath>
#include <filesystem>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/json_fields.h"
#include "lab_common.h"

namespace burdencal::datasets {

using detail::Field;
using detail::kG;

nlohmann::json SynthTilt(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& file) {
  const double mu_s = Field(spec, "mu_s", 0.6, 0.05, 1.5, file);
  const double mu_k = Field(spec, "mu_k", 0.85 * mu_s, 0.0, mu_s, file);
  const double rate = Field(spec, "tilt_rate_deg_s", 2.0, 0.05, 30.0, file);
  const double onset = std::atan(mu_s) * 180.0 / M_PI;
  const double start = Field(spec, "start_deg", std::max(1.0, onset - 3.0), 0.0, onset, file);
  const double plane_len = Field(spec, "plane_length_m", 0.35, 0.05, 2.0, file);
  const double s0 = Field(spec, "plate_start_m", 0.22, 0.05, 2.0, file);
  const double slide_max = Field(spec, "slide_m", 0.06, 0.005, 1.0, file);
  // The fixed base below the hinge: its top at z = base_z_m (a level edge across the frame, the
  // scene's own horizontal); absent unless given.
  const bool base = spec.contains("base_z_m");
  const double base_z = base ? Field(spec, "base_z_m", -0.015, -10.0, -0.013, file) : 0.0;
  // The scene's shades (0 black, 1 white): by default a light plane before a mid-grey backdrop;
  // a lab's plain scene is a dark plate before a light textured wall (plane_shade 0.22,
  // wall_shade 0.78). The slider is a plank of glued particles (`plate: particles`) or a solid
  // block of block_length_m × block_height_m (`plate: block`).
  const double plane_shade = Field(spec, "plane_shade", 0.86, 0.0, 1.0, file);
  const double wall_shade = Field(spec, "wall_shade", 0.5, 0.0, 1.0, file);
  const double base_shade = Field(spec, "base_shade", 0.25, 0.0, 1.0, file);
  const bool block =
      io::JsonChoice(spec, "plate", {"particles", "block"}, "particles", file, "") == "block";
  const double block_shade = Field(spec, "block_shade", 0.5, 0.0, 1.0, file);
  const double block_len = Field(spec, "block_length_m", 0.04, 0.005, 0.5, file);
  const double block_h = Field(spec, "block_height_m", 0.02, 0.002, 0.2, file);
  CameraOptions defaults;
  defaults.width = 640;
  defaults.height = 360;
  defaults.mm_per_px = 1.0;
  defaults.origin_x_px = 60;
  defaults.origin_y_px = 320;
  defaults.fps = 100;
  defaults.exposure_s = 1.0 / 500;
  defaults.supersample = 3;
  defaults.time_samples = 2;
  const CameraOptions cam = detail::Camera(spec, defaults, file);
  const double t_on = (onset - start) / rate;
  // Slide: integrate from the onset until the plate has moved slide_max.
  std::vector<std::pair<double, double>> slide;  // (t, s)
  {
    double t = t_on, s = s0, v = 0;
    const double h = 1e-4;
    slide.emplace_back(t, s);
    while (s0 - s < slide_max && t < t_on + 20) {
      const double th = (start + rate * t) * M_PI / 180.0;
      const double a = -kG * (std::sin(th) - mu_k * std::cos(th));
      v += a * h;
      s += v * h;
      t += h;
      slide.emplace_back(t, s);
    }
  }
  const double t_end = slide.back().first + 0.1;
  const int frames = static_cast<int>(std::ceil(t_end * cam.fps));
  auto plate_at = [&](double t) {
    if (t <= t_on) return s0;
    const size_t i = std::min(slide.size() - 1, static_cast<size_t>((t - t_on) / 1e-4));
    return slide[i].second;
  };
  std::mt19937_64 rng(cam.seed);
  const cv::Mat back = detail::Backdrop(cam, wall_shade, rng);
  const cv::Mat grain = SmoothNoise(cam.width, cam.height, 3.0, rng);
  Sensor sensor(cam, rng);
  MediaWriter writer(out_dir, "tilt", cam);
  const double thick = 0.012, rp = 0.005, plank = 0.005, plate_len = 0.06;
  for (int i = 0; i < frames; ++i) {
    cv::Mat acc = cv::Mat::zeros(back.size(), CV_32F);
    for (int k = 0; k < cam.time_samples; ++k) {
      const double tk = i / cam.fps + (k + 0.5) / cam.time_samples * cam.exposure_s;
      const double th = (start + rate * tk) * M_PI / 180.0;
      const double ux = std::cos(th), uz = std::sin(th);
      const double s = plate_at(tk);
      cv::Mat f = back.clone();
      detail::PaintWorld(f, cam, cam.supersample, [&](double x, double z, float bg) -> double {
        const double a = x * ux + z * uz, b = -x * uz + z * ux;
        if (a >= 0 && a <= plane_len && b <= 0 && b >= -thick) return plane_shade;
        if (block) {
          if (a >= s && a <= s + block_len && b >= 0 && b <= block_h) return block_shade;
        } else if (a >= s && a <= s + plate_len) {
          if (b >= 2 * rp && b <= 2 * rp + plank) return 0.28;
          // Glued particles in a row, touching the plane.
          const double q = std::fmod(a - s, 2 * rp) - rp;
          if (q * q + (b - rp) * (b - rp) <= rp * rp) return 0.2;
        }
        if (base && z < base_z) return base_shade;
        return bg;
      });
      acc += f;
    }
    acc /= cam.time_samples;
    acc += 0.02 * grain;
    writer.Write(sensor.Expose(acc));
  }
  const std::string media = writer.Close();
  nlohmann::json truth = spec;
  truth["experiment"] = "tilt";
  truth["mu_s"] = mu_s;
  truth["mu_k"] = mu_k;
  truth["tilt_rate_deg_s"] = rate;
  truth["start_deg"] = start;
  truth["onset_angle_deg"] = onset;
  truth["plate"] = block ? "block" : "particles";
  truth["onset_t_s"] = t_on;
  truth["frames"] = frames;
  truth["camera"] = cam.ToJson();
  truth["media"] = std::filesystem::path(media).filename().string();
  io::WriteJsonAtomic(std::filesystem::path(out_dir) / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::datasets
