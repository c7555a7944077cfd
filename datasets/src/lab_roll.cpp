// Virtual rolling-slope test (thesis Fig. 32c and 35): see lab.h.
#include <cmath>
#include <filesystem>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "lab_common.h"

namespace burdencal::datasets {

using detail::Field;
using detail::kG;

nlohmann::json SynthRoll(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& file) {
  const double slope_deg = Field(spec, "slope_deg", 30.0, 1.0, 80.0, file);
  const double mu_r = Field(spec, "mu_r", 0.2, 0.0, 1.0, file);
  const double diameter = Field(spec, "diameter_m", 0.014, 0.002, 0.1, file);
  const double inertia = Field(spec, "inertia_factor", 0.4, 0.0, 1.0, file);
  const double s0 = Field(spec, "start_m", 0.0, -1.0, 1.0, file);
  const double v0 = Field(spec, "v0_mps", 0.0, 0.0, 10.0, file);
  // A viscous rolling torque beside the constant one (the form of LIGGGHTS epsd3's damping):
  // M = −c m r² ω, so a rolling sphere (ω = v / r) decelerates by an extra c v / (1 + I/(m r²)).
  const double damping = Field(spec, "rolling_damping_per_s", 0.0, 0.0, 100.0, file);
  const int frames = static_cast<int>(Field(spec, "frames", 300, 10, 100000, file));
  const double th = slope_deg * M_PI / 180.0;
  const double accel = kG * (std::sin(th) - mu_r * std::cos(th)) / (1 + inertia);
  const double lambda = damping / (1 + inertia);
  // v̇ = a − λ v from v0: s = s0 + v0 E(t) + a (t − E(t)) / λ with E = (1 − e^(−λt)) / λ
  // (the series near λt = 0, where the closed form cancels).
  auto distance = [&](double t) {
    const double x = lambda * t;
    if (x < 1e-4) return s0 + v0 * t * (1 - x / 2) + accel * t * t * (0.5 - x / 6);
    const double e = -std::expm1(-x) / lambda;
    return s0 + v0 * e + accel * (t - e) / lambda;
  };
  if (!(accel > 0))
    throw InputError(file, "field 'mu_r' is above tan(slope): the sphere would not roll");
  CameraOptions defaults;
  defaults.width = 768;
  defaults.height = 480;
  defaults.mm_per_px = 0.5;
  defaults.origin_x_px = 40;
  defaults.origin_y_px = 60;
  const CameraOptions cam = detail::Camera(spec, defaults, file);
  const double r = 0.5 * diameter;
  std::mt19937_64 rng(cam.seed);
  // The bench the slope stands on: its top at z = bench_z_m (a level edge across the frame, the
  // scene's own horizontal); absent unless given.
  const bool bench = spec.contains("bench_z_m");
  const double bench_z = bench ? Field(spec, "bench_z_m", -0.19, -10.0, 0.0, file) : 0.0;
  // Scene: wall and a wooden slope board below the line z = −x tanθ through the origin.
  cv::Mat scene = detail::Backdrop(cam, 0.75, rng);
  cv::Mat wood = SmoothNoise(cam.width, cam.height, 12.0, rng);
  const double tn = std::tan(th);
  {
    cv::Mat cover = cv::Mat::zeros(scene.size(), CV_32F);
    detail::PaintWorld(cover, cam, 2,
                       [&](double x, double z, float) { return z < -x * tn ? 1.0 : 0.0; });
    for (int rr = 0; rr < scene.rows; ++rr)
      for (int cc = 0; cc < scene.cols; ++cc) {
        const float cv_ = cover.at<float>(rr, cc);
        const float board = 0.42f + 0.06f * wood.at<float>(rr, cc);
        scene.at<float>(rr, cc) = scene.at<float>(rr, cc) * (1 - cv_) + board * cv_;
      }
  }
  if (bench) {
    cv::Mat cover = cv::Mat::zeros(scene.size(), CV_32F);
    detail::PaintWorld(cover, cam, 2,
                       [&](double, double z, float) { return z < bench_z ? 1.0 : 0.0; });
    for (int rr = 0; rr < scene.rows; ++rr)
      for (int cc = 0; cc < scene.cols; ++cc) {
        const float cv_ = cover.at<float>(rr, cc);
        scene.at<float>(rr, cc) = scene.at<float>(rr, cc) * (1 - cv_) + 0.25f * cv_;
      }
  }
  CameraModel model(cam);
  Sensor sensor(cam, rng);
  MediaWriter writer(out_dir, "roll", cam);
  const double r_px = r * model.PxPerM();
  const double ux = std::cos(th), uz = -std::sin(th);  // down the slope
  const double nx = std::sin(th), nz = std::cos(th);   // outward normal
  for (int i = 0; i < frames; ++i) {
    const double t0 = i / cam.fps;
    std::vector<DiscSprite> inst;
    for (int k = 0; k < cam.time_samples; ++k) {
      const double tk = t0 + (k + 0.5) / cam.time_samples * cam.exposure_s;
      const double s = distance(tk);
      DiscSprite d{model.ToImage(s * ux + r * nx, s * uz + r * nz), r_px, 0.22, 0.6};
      d.spin_rad = s / r;
      d.pattern = 0.15;
      inst.push_back(d);
    }
    cv::Mat f = scene.clone();
    PaintBlurredDisc(f, inst, cam.supersample);
    writer.Write(sensor.Expose(f));
  }
  const std::string media = writer.Close();
  nlohmann::json truth = spec;
  truth["experiment"] = "roll";
  truth["slope_deg"] = slope_deg;
  truth["mu_r"] = mu_r;
  truth["diameter_m"] = diameter;
  truth["inertia_factor"] = inertia;
  truth["start_m"] = s0;
  truth["v0_mps"] = v0;
  truth["rolling_damping_per_s"] = damping;
  truth["frames"] = frames;
  truth["accel_mps2"] = accel;
  // What Eq. 17 as printed (divided by r) reads on this motion, from the generator's dynamics
  // (not from the measurement's energy formula): Eq. 17 balances the potential energy against
  // the translational kinetic energy only, so with k = I/(m r²) of the rolling body it reads
  // (μr + k tanθ) / (1 + k) — μr itself for k = 0 — while the rolling friction is μr. Without
  // rolling damping only: with it the reading depends on the segment.
  truth["mu_r_eq17"] =
      damping > 0 ? nlohmann::json(nullptr) : nlohmann::json((mu_r + inertia * tn) / (1 + inertia));
  truth["camera"] = cam.ToJson();
  truth["media"] = std::filesystem::path(media).filename().string();
  io::WriteJsonAtomic(std::filesystem::path(out_dir) / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::datasets
