// Virtual rotating drum (a GranuDrum-style averaged photo): see lab.h.
//
// The drum's window is a circle of radius R; the powder's free surface, averaged over the
// exposures, is the S-curve y(x) = y₀ − σ tan θ x + σ k x³ (x, y in units of R from the centre,
// y up; σ = +1 when the rotation lifts the powder on the left, −1 on the right). Its slope at
// the centre is the dynamic angle θ; k > 0 flattens it towards the wall, as the cascading
// regime does. `surface: tanh` draws the S as y₀ − σ (tan θ / a) tanh(a x) instead, a = √(3k / tan
// θ) (the same slope at the centre and the same x³ term, but every odd power beyond: an S that is
// not the cubic measure drum fits). y₀ is set so the powder fills `fill_fraction` of the window
// inside 0.97 R (the share measure drum reports). The averaging blurs the surface: across it the
// powder's share follows a normal CDF of width `surface_blur` (units of R).
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/json_fields.h"
#include "lab_common.h"

namespace burdencal::datasets {

using detail::Field;

namespace {

// The surface's height at x (units of R, x along the rising side): the cubic S, or the tanh S
// with the same slope t at the centre and the same x³ coefficient k.
// (Called for every sample of every pixel: the tanh's a is taken once.)
struct SurfaceCurve {
  SurfaceCurve(double t, double k, bool tanh_form)
      : t(t), k(k), a(tanh_form && k > 0 ? std::sqrt(3 * k / t) : 0) {}
  double operator()(double x) const {
    return a > 0 ? -t * std::tanh(a * x) / a : -t * x + k * x * x * x;
  }
  double t, k, a;  // a = 0: the cubic
};

// Powder share of the disk of radius `r` under y₀ + curve(x) (the surface sharp).
double FillFraction(double r, double y0, const SurfaceCurve& curve) {
  const int n = 4000;
  double powder = 0;
  for (int i = 0; i < n; ++i) {
    const double x = -r + (i + 0.5) * 2 * r / n;
    const double h = std::sqrt(r * r - x * x);
    const double ys = y0 + curve(x);
    powder += std::clamp(ys + h, 0.0, 2 * h);
  }
  return powder * (2 * r / n) / (M_PI * r * r);
}

}  // namespace

nlohmann::json SynthDrum(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& file) {
  const double angle = Field(spec, "angle_deg", 40.0, 5.0, 70.0, file);
  const double k = Field(spec, "s_shape", 0.2, 0.0, 1.0, file);
  const double fill = Field(spec, "fill_fraction", 0.5, 0.2, 0.8, file);
  const double blur = Field(spec, "surface_blur", 0.02, 0.0, 0.2, file);
  const double radius_frac = Field(spec, "radius_fraction", 0.47, 0.32, 0.49, file);
  const std::string rises = io::JsonChoice(spec, "rises_to", {"left", "right"}, "left", file, "");
  const std::string polarity = io::JsonChoice(spec, "polarity", {"dark", "light"}, "dark", file);
  const std::string form = io::JsonChoice(spec, "surface", {"cubic", "tanh"}, "cubic", file);
  CameraOptions defaults;
  defaults.width = 406;
  defaults.height = 406;
  defaults.supersample = 3;
  defaults.texture = 0;
  defaults.vignetting = 0.05;
  defaults.light_gradient = 0.03;
  defaults.codec = "png";
  const CameraOptions cam = detail::Camera(spec, defaults, file);
  if (cam.codec != "jpg" && cam.codec != "png" && cam.codec != "tiff16")
    throw InputError(file, "field 'camera.codec' for a drum photo must be jpg, png or tiff16");
  const double sigma = rises == "left" ? 1.0 : -1.0;
  const SurfaceCurve curve{std::tan(angle * M_PI / 180), k, form == "tanh"};
  // y₀ by bisection: the share grows with y₀.
  double lo = -1.5, hi = 1.5;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (FillFraction(0.97, mid, curve) < fill ? lo : hi) = mid;
  }
  const double y0 = 0.5 * (lo + hi);
  const double R = radius_frac * std::min(cam.width, cam.height);
  // The window's centre (px, pixel centres at integers): the photo's centre unless given.
  const double cx = Field(spec, "centre_x_px", 0.5 * (cam.width - 1), R, cam.width - 1 - R, file);
  const double cy = Field(spec, "centre_y_px", 0.5 * (cam.height - 1), R, cam.height - 1 - R, file);
  // Shades: powder dark before a light backlight (GranuDrum), the rim a thin dark ring, the
  // frame around the window light; `polarity: light` renders the scene in negative.
  const double powder = 0.12, air = 0.92, rim = 0.35, outside = 0.96, rim_width = 0.012;
  const int ss = cam.supersample;
  cv::Mat frame(cam.height, cam.width, CV_32F);
  for (int r = 0; r < cam.height; ++r)
    for (int c = 0; c < cam.width; ++c) {
      double acc = 0;
      for (int sy = 0; sy < ss; ++sy)
        for (int sx = 0; sx < ss; ++sx) {
          const double u = c - 0.5 + (sx + 0.5) / ss, v = r - 0.5 + (sy + 0.5) / ss;
          const double x = (u - cx) / R, y = -(v - cy) / R;
          const double q = std::hypot(x, y);
          double val;
          if (q > 1 + rim_width) {
            val = outside;
          } else if (q > 1) {
            val = rim;
          } else {
            const double ys = y0 + curve(sigma * x);
            const double share =
                blur > 0 ? 0.5 * std::erfc(-(ys - y) / (blur * M_SQRT2)) : (y < ys ? 1.0 : 0.0);
            val = air + (powder - air) * share;
          }
          acc += val;
        }
      frame.at<float>(r, c) = static_cast<float>(acc / (ss * ss));
    }
  if (polarity == "light") frame = 1.0 - frame;
  std::mt19937_64 rng(cam.seed);
  Sensor sensor(cam, rng);
  const cv::Mat out = sensor.Expose(frame);
  const auto path = detail::WriteStill(out_dir, "drum", cam, out);

  nlohmann::json truth = spec;
  truth["experiment"] = "drum";
  truth["angle_deg"] = angle;
  truth["s_shape"] = k;
  truth["surface"] = form;
  truth["fill_fraction"] = fill;
  truth["surface_blur"] = blur;
  truth["surface_offset"] = y0;
  truth["rises_to"] = rises;
  truth["polarity"] = polarity;
  truth["drum_cx_px"] = cx;
  truth["drum_cy_px"] = cy;
  truth["drum_radius_px"] = R;
  truth["camera"] = cam.ToJson();
  truth["media"] = path.filename().string();
  io::WriteJsonAtomic(std::filesystem::path(out_dir) / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::datasets
