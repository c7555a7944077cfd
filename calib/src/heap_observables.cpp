// Multi-view heap observables: see heap_observables.h.
#include "burdencal/calib/heap_observables.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "burdencal/datasets/side_view.h"
#include "burdencal/io/error.h"

namespace burdencal::calib {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

nlohmann::json OrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
}  // namespace

bool HeapViewOptions::IsValid(std::string* error) const {
  if (views < 1 || views > 36) return *error = "views must be in [1, 36]", false;
  if (!(px_per_particle >= 4 && px_per_particle <= 64))
    return *error = "px_per_particle must be in [4, 64]", false;
  if (!(profile_bin_m >= 0)) return *error = "profile_bin_m must be >= 0", false;
  if (dir.empty()) return *error = "a folder for the side views is needed", false;
  return true;
}

nlohmann::json RadialProfile::ToJson() const {
  nlohmann::json h = nlohmann::json::array();
  for (double v : h_mm) h.push_back(OrNull(v));
  return {{"r_mm", r_mm}, {"h_mm", h}};
}

RadialProfile BinProfile(const std::vector<std::pair<double, double>>& profile_mm, double bin_mm,
                         double r_max_mm) {
  RadialProfile p;
  const int n = std::max(1, static_cast<int>(std::ceil(r_max_mm / bin_mm)));
  std::vector<double> sum(n, 0.0);
  std::vector<int> count(n, 0);
  for (const auto& [x, h] : profile_mm) {
    const int b = static_cast<int>(std::abs(x) / bin_mm);
    if (b < n) sum[b] += h, ++count[b];
  }
  for (int b = 0; b < n; ++b) {
    p.r_mm.push_back((b + 0.5) * bin_mm);
    p.h_mm.push_back(count[b] ? sum[b] / count[b] : kNaN);
  }
  return p;
}

double ProfileRmsMm(const RadialProfile& a, const RadialProfile& b) {
  const size_t n = std::min(a.h_mm.size(), b.h_mm.size());
  double s = 0;
  int k = 0;
  for (size_t i = 0; i < n; ++i)
    if (std::isfinite(a.h_mm[i]) && std::isfinite(b.h_mm[i]))
      s += (a.h_mm[i] - b.h_mm[i]) * (a.h_mm[i] - b.h_mm[i]), ++k;
  return k ? std::sqrt(s / k) : kNaN;
}

nlohmann::json HeapObservables::ToJson() const {
  nlohmann::json v = nlohmann::json::array();
  for (const auto& w : views)
    v.push_back({{"azimuth_deg", w.azimuth_deg},
                 {"angle_deg", w.angle_deg},
                 {"angle_u_deg", w.angle_u_deg},
                 {"angle_left_deg", w.angle_left_deg},
                 {"angle_right_deg", w.angle_right_deg},
                 {"height_mm", w.height_mm},
                 {"base_mm", w.base_mm},
                 {"image", w.image}});
  return {{"angle_deg", angle_deg},
          {"angle_se_deg", angle_se_deg},
          {"angle_left_deg", angle_left_deg},
          {"angle_right_deg", angle_right_deg},
          {"height_mm", height_mm},
          {"base_mm", base_mm},
          {"views", v},
          {"profile", profile.ToJson()},
          {"profile_particles", profile_particles.ToJson()}};
}

HeapObservables MeasureSimulatedHeap(const std::vector<Eigen::Vector3d>& x,
                                     const std::vector<double>& r, double d,
                                     const HeapViewOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError(o.dir, err);
  std::vector<Eigen::Vector3d> heap_x;
  std::vector<double> heap_r;
  for (size_t i = 0; i < x.size(); ++i)
    if (x[i].z() >= 0 && (o.max_height_m <= 0 || x[i].z() < o.max_height_m))
      heap_x.push_back(x[i]), heap_r.push_back(r[i]);
  if (heap_x.empty()) throw InputError(o.dir, "no sphere on the table");
  std::filesystem::create_directories(o.dir);
  const double bin_mm = 1000 * (o.profile_bin_m > 0 ? o.profile_bin_m : d);
  double r_max = 0;
  for (size_t i = 0; i < heap_x.size(); ++i)
    r_max = std::max(r_max, std::hypot(heap_x[i].x(), heap_x[i].y()) + heap_r[i]);
  const double r_max_mm = 1000 * r_max;

  HeapObservables out;
  std::vector<std::pair<double, double>> folded;  // every view's profile, mm
  std::string first_error;
  for (int k = 0; k < o.views; ++k) {
    const double az = 180.0 * k / o.views;
    const Eigen::Matrix3d rot =
        Eigen::AngleAxisd(az * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    std::vector<Eigen::Vector3d> xr;
    xr.reserve(heap_x.size());
    for (const auto& p : heap_x) xr.push_back(rot * p);
    datasets::SideViewOptions vo;
    vo.mm_per_px = 1000 * d / o.px_per_particle;
    vo.seed = 1 + k;
    HeapView view;
    view.azimuth_deg = az;
    view.image = fmt::format("side_view_{:03.0f}.png", az);
    const std::string path = (std::filesystem::path(o.dir) / view.image).string();
    datasets::RenderHeapSideView(xr, heap_r, vo, path);
    imaging::HeapOptions ho;
    ho.mm_per_px = vo.mm_per_px;
    try {
      const imaging::HeapSummary s = imaging::MeasureHeap(path, ho);
      view.angle_deg = s.angle_deg, view.angle_u_deg = s.angle_u_deg;
      view.angle_left_deg = s.angle_left_deg, view.angle_right_deg = s.angle_right_deg;
      view.height_mm = s.height_px * vo.mm_per_px, view.base_mm = s.base_px * vo.mm_per_px;
      for (const auto& [px, ph] : s.profile_px)
        folded.emplace_back(px * vo.mm_per_px, ph * vo.mm_per_px);
      out.views.push_back(view);
    } catch (const InputError& e) {
      if (first_error.empty()) first_error = e.what();
    }
  }
  if (out.views.empty())
    throw InputError(o.dir, "no side view of the heap could be measured: " + first_error);
  const double n = static_cast<double>(out.views.size());
  for (const auto& v : out.views) {
    out.angle_deg += v.angle_deg / n;
    out.angle_left_deg += v.angle_left_deg / n;
    out.angle_right_deg += v.angle_right_deg / n;
    out.height_mm += v.height_mm / n;
    out.base_mm += v.base_mm / n;
  }
  if (out.views.size() > 1) {
    double s2 = 0;
    for (const auto& v : out.views)
      s2 += (v.angle_deg - out.angle_deg) * (v.angle_deg - out.angle_deg);
    out.angle_se_deg = std::sqrt(s2 / (n - 1) / n);
  } else {
    out.angle_se_deg = out.views[0].angle_u_deg;
  }
  out.profile = BinProfile(folded, bin_mm, r_max_mm);
  // From the particles: the highest sphere top in each radial bin.
  const int nb = static_cast<int>(out.profile.r_mm.size());
  std::vector<double> top(nb, kNaN);
  for (size_t i = 0; i < heap_x.size(); ++i) {
    const int b = static_cast<int>(1000 * std::hypot(heap_x[i].x(), heap_x[i].y()) / bin_mm);
    if (b >= nb) continue;
    const double z = 1000 * (heap_x[i].z() + heap_r[i]);
    if (!(top[b] >= z)) top[b] = z;
  }
  out.profile_particles.r_mm = out.profile.r_mm;
  out.profile_particles.h_mm = top;
  return out;
}

}  // namespace burdencal::calib

namespace burdencal::calib {

nlohmann::json HeapBulkJson(const sim::HeapResult& hr, double d) {
  const double r = 0.5 * d;
  // Mean coordination of the particles on the table (below the orifice), each particle
  // counted once by its first sphere.
  double cn = 0;
  int on_table = 0;
  std::vector<uint8_t> seen(hr.n_particles, 0);
  for (size_t i = 0; i < hr.x.size(); ++i) {
    const int p = hr.particle[i];
    if (seen[p]) continue;
    seen[p] = 1;
    if (hr.x[i].z() > 0 && hr.x[i].z() < hr.orifice_height_m) cn += hr.coordination[p], ++on_table;
  }
  const std::vector<double> bpd =
      sim::BottomPorosity(hr.x, hr.radius, d, hr.shape == "cone" ? 0.5 : 1.0);
  double pm = 0;
  for (double p : bpd) pm += p / bpd.size();
  nlohmann::json j = {{"bpd", bpd},
                      {"porosity_mean", pm},
                      {"coordination_mean", on_table ? cn / on_table : 0.0},
                      {"n_particles", hr.n_particles},
                      {"n_spheres", hr.x.size()},
                      {"shape", hr.shape}};
  // Particles left above the outlet: a funnel that arched and jammed (high friction, narrow
  // outlet) leaves a pile of a few dozen that no heap photo shows.
  int in_funnel = 0;
  std::vector<uint8_t> counted(hr.n_particles, 0);
  for (size_t i = 0; i < hr.x.size(); ++i)
    if (!counted[hr.particle[i]] && hr.x[i].z() > hr.orifice_height_m)
      counted[hr.particle[i]] = 1, ++in_funnel;
  j["n_in_funnel"] = in_funnel;
  j["funnel_jammed"] = in_funnel > std::max(2, hr.n_particles / 100);
  double h_axis = 0, top = 0;
  std::vector<double> rho;
  for (size_t i = 0; i < hr.x.size(); ++i) {
    if (hr.x[i].z() < 0 || hr.x[i].z() > hr.orifice_height_m) continue;
    top = std::max(top, hr.x[i].z() + hr.radius[i]);
    const double q = std::hypot(hr.x[i].x(), hr.x[i].y());
    rho.push_back(q + hr.radius[i]);
    if (q < 3 * r) h_axis = std::max(h_axis, hr.x[i].z() + hr.radius[i]);
  }
  j["height_particles_mm"] = 1000 * top;
  if (!rho.empty()) {
    const size_t k = static_cast<size_t>(0.95 * (rho.size() - 1));
    std::nth_element(rho.begin(), rho.begin() + k, rho.end());
    j["angle_height_base_deg"] = std::atan2(h_axis, rho[k]) * 180 / kPi;
  }
  return j;
}

}  // namespace burdencal::calib
