// Virtual drop-bounce test (thesis Fig. 32a, §4.2.1 (1)): see lab.h.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <vector>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "lab_common.h"

namespace burdencal::datasets {

using detail::Field;
using detail::kG;

namespace {

struct Sample {
  double t, z, v;  // bottom height above the plate (m), vertical velocity (m/s, up)
};

// Vertical flight under gravity and quadratic drag: z'' = −g − k|v|v. Written apart from the
// imaging fit's integrator on purpose: the virtual lab is the truth the fit is tested against,
// and a shared kernel would hide its own bug in every identity test.
void Rk4(double& z, double& v, double k, double h) {
  auto acc = [&](double vv) { return -kG - k * std::abs(vv) * vv; };
  const double k1z = v, k1v = acc(v);
  const double k2z = v + 0.5 * h * k1v, k2v = acc(v + 0.5 * h * k1v);
  const double k3z = v + 0.5 * h * k2v, k3v = acc(v + 0.5 * h * k2v);
  const double k4z = v + h * k3v, k4v = acc(v + h * k3v);
  z += h / 6 * (k1z + 2 * k2z + 2 * k3z + k4z);
  v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
}

class Trajectory {
 public:
  // Cubic Hermite interpolation of the stored samples (exact impact instants are samples).
  double ZAt(double t) const {
    if (t <= s_.front().t) return s_.front().z;
    if (t >= s_.back().t) return s_.back().z;
    auto it = std::upper_bound(s_.begin(), s_.end(), t,
                               [](double tt, const Sample& a) { return tt < a.t; });
    const Sample& b = *it;
    const Sample& a = *(it - 1);
    const double h = b.t - a.t;
    if (h <= 0) return a.z;
    const double u = (t - a.t) / h;
    const double h00 = 2 * u * u * u - 3 * u * u + 1, h10 = u * u * u - 2 * u * u + u;
    const double h01 = -2 * u * u * u + 3 * u * u, h11 = u * u * u - u * u;
    return std::max(0.0, h00 * a.z + h10 * h * a.v + h01 * b.z + h11 * h * b.v);
  }
  std::vector<Sample> s_;
};

}  // namespace

nlohmann::json SynthDrop(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& file) {
  const double height = Field(spec, "height_m", 1.0, 0.01, 20.0, file);
  const double diameter = Field(spec, "diameter_m", 0.014, 0.001, 0.2, file);
  const double drag = Field(spec, "drag_per_m", 0.0, 0.0, 1.0, file);
  const double vx = Field(spec, "vx_mps", 0.01, -1.0, 1.0, file);
  const double e_exp = Field(spec, "cor_velocity_exponent", 0.0, 0.0, 1.0, file);
  const int frames = static_cast<int>(Field(spec, "frames", 800, 10, 100000, file));
  std::vector<double> cor;
  if (spec.contains("cor")) {
    const auto& c = spec.at("cor");
    if (c.is_number())
      cor.push_back(c.get<double>());
    else if (c.is_array())
      for (const auto& x : c) cor.push_back(x.get<double>());
    else
      throw InputError(file, "field 'cor' must be a number or a list of numbers");
  } else {
    cor.push_back(0.5);
  }
  for (double e : cor)
    if (!(e > 0 && e < 1))
      throw InputError(file, fmt::format("field 'cor' = {} is outside (0, 1)", e));
  CameraOptions defaults;  // 256×768 at 0.5 mm/px, 800 fps: a 0.38 m tall view above the plate
  defaults.origin_y_px = 720;
  const CameraOptions cam = detail::Camera(spec, defaults, file);
  const double r = 0.5 * diameter;

  // Physics: integrate with exact impact instants; e(v) = e0 (v / 1 m/s)^−p when p > 0.
  Trajectory traj;
  nlohmann::json impacts = nlohmann::json::array();
  double z = height, v = 0, t = 0;
  const double h = 1e-5;
  const double t_end_needed = 5.0 + frames / cam.fps;
  traj.s_.push_back({t, z, v});
  int n_imp = 0;
  while (t < t_end_needed) {
    double z1 = z, v1 = v;
    Rk4(z1, v1, drag, h);
    if (z1 < 0) {
      // Bisect the crossing inside the step.
      double lo = 0, hi = h;
      for (int i = 0; i < 60; ++i) {
        const double m = 0.5 * (lo + hi);
        double zm = z, vm = v;
        Rk4(zm, vm, drag, m);
        (zm > 0 ? lo : hi) = m;
      }
      double zc = z, vc = v;
      Rk4(zc, vc, drag, hi);
      t += hi;
      const double v_in = std::abs(vc);
      const double e0 = cor[std::min<size_t>(n_imp, cor.size() - 1)];
      const double e = e_exp > 0 ? std::min(0.99, e0 * std::pow(v_in, -e_exp)) : e0;
      const double v_out = e * v_in;
      traj.s_.push_back({t, 0.0, -v_in});
      impacts.push_back({{"t_s", t}, {"v_in_mps", v_in}, {"v_out_mps", v_out}, {"cor", e}});
      ++n_imp;
      if (v_out < 0.05) {  // at rest on the plate
        traj.s_.push_back({t + 1e-9, 0.0, 0.0});
        traj.s_.push_back({t_end_needed + 1, 0.0, 0.0});
        break;
      }
      z = 0;
      v = v_out;
      traj.s_.push_back({t + 1e-12, z, v});
      continue;
    }
    z = z1, v = v1, t += h;
    traj.s_.push_back({t, z, v});
  }

  // Camera start: the ball's centre one diameter above the top of the view.
  const double top_z = detail::ToWorld(cam, cam.width / 2.0, 0).y;
  double t_start = 0;
  for (const auto& s : traj.s_)
    if (s.z + r < top_z + 2 * r) {
      t_start = s.t;
      break;
    }
  t_start = Field(spec, "t_start_s", t_start, 0.0, 100.0, file);

  std::mt19937_64 rng(cam.seed);
  // Static scene: textured wall, particle plate below z = 0 (top surface is the contact plane).
  cv::Mat scene = detail::Backdrop(cam, 0.72, rng);
  cv::Mat plate_tex = SmoothNoise(cam.width, cam.height, 6.0, rng);
  {
    cv::Mat bg = scene.clone();
    detail::PaintWorld(scene, cam, 2,
                       [&](double, double zw, float) { return zw < 0 ? -1.0 : 0.0; });
    for (int rr = 0; rr < scene.rows; ++rr)
      for (int cc = 0; cc < scene.cols; ++cc) {
        const float cov = -scene.at<float>(rr, cc);  // plate coverage in [0, 1]
        const float plate = 0.38f + 0.08f * plate_tex.at<float>(rr, cc);
        scene.at<float>(rr, cc) = bg.at<float>(rr, cc) * (1 - cov) + plate * cov;
      }
  }
  CameraModel model(cam);
  Sensor sensor(cam, rng);
  MediaWriter writer(out_dir, "drop", cam);
  const double r_px = r * model.PxPerM();
  for (int i = 0; i < frames; ++i) {
    const double t0 = t_start + i / cam.fps;
    std::vector<DiscSprite> inst;
    for (int k = 0; k < cam.time_samples; ++k) {
      const double tk = t0 + (k + 0.5) / cam.time_samples * cam.exposure_s;
      const double zc = traj.ZAt(tk) + r;
      inst.push_back({model.ToImage(vx * tk, zc), r_px, 0.2, 0.6});
    }
    cv::Mat f = scene.clone();
    PaintBlurredDisc(f, inst, cam.supersample);
    writer.Write(sensor.Expose(f));
  }
  const std::string media = writer.Close();

  nlohmann::json truth = spec;
  truth["experiment"] = "drop";
  truth["height_m"] = height;
  truth["diameter_m"] = diameter;
  truth["drag_per_m"] = drag;
  truth["vx_mps"] = vx;
  truth["cor_velocity_exponent"] = e_exp;
  truth["frames"] = frames;
  truth["t_start_s"] = t_start;
  truth["camera"] = cam.ToJson();
  truth["impacts"] = impacts;
  // Impacts inside the clip (what a measurement can see).
  nlohmann::json visible = nlohmann::json::array();
  for (const auto& im : impacts) {
    const double ti = im["t_s"].get<double>() - t_start;
    if (ti > 0 && ti < frames / cam.fps) visible.push_back(im);
  }
  truth["impacts_in_clip"] = visible;
  if (!visible.empty()) truth["cor_first"] = visible[0]["cor"];
  truth["media"] = std::filesystem::path(media).filename().string();
  io::WriteJsonAtomic(std::filesystem::path(out_dir) / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::datasets
