// Virtual heap photo (thesis Fig. 26 and 36): see lab.h.
//
// The free surface is a cone section with flank angles α_left, α_right; the apex is rounded by a
// morphological opening with a disc (radius chosen so the rounding spans `apex_round_fraction`
// of the height) and the toe made concave by a closing with the table (`foot_round_fraction`).
// Particles of diameter d pave the surface (their centres between d/2·0.2 and d/2 inside it) and
// texture the body. Optional, as labs take them: `polarity` "light" (the scene in negative: a
// light heap on a dark backdrop), a `funnel` with its stand above the apex, a `wall` (a
// half-heap against a box side, the apex at the wall, one free flank), `clutter` (glare streaks
// on the backdrop and a timer overlay in the top-left corner). The scene is drawn at
// `supersample`× resolution, rotated by the camera roll, averaged down, lit and noised, and
// written as one still (JPEG by default).
#include <fmt/format.h>

#include <algorithm>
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

// Morphological opening (sign = +1) or closing (sign = −1) of the hypograph of f by a disc of
// radius R (all in samples of one unit).
std::vector<double> OpenClose(const std::vector<double>& f, double R, int sign) {
  const int n = static_cast<int>(f.size()), w = static_cast<int>(std::ceil(R));
  std::vector<double> k(2 * w + 1);
  for (int u = -w; u <= w; ++u) k[u + w] = std::sqrt(std::max(0.0, R * R - u * u));
  auto erode = [&](const std::vector<double>& g) {
    std::vector<double> out(n);
    for (int x = 0; x < n; ++x) {
      double m = 1e300;
      for (int u = -w; u <= w; ++u) {
        const int j = std::clamp(x + u, 0, n - 1);
        m = std::min(m, g[j] - k[u + w]);
      }
      out[x] = m + R;
    }
    return out;
  };
  auto dilate = [&](const std::vector<double>& g) {
    std::vector<double> out(n);
    for (int x = 0; x < n; ++x) {
      double m = -1e300;
      for (int u = -w; u <= w; ++u) {
        const int j = std::clamp(x + u, 0, n - 1);
        m = std::max(m, g[j] + k[u + w]);
      }
      out[x] = m - R;
    }
    return out;
  };
  return sign > 0 ? dilate(erode(f)) : erode(dilate(f));
}

}  // namespace

nlohmann::json SynthHeap(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& file) {
  const double angle = Field(spec, "angle_deg", 32.0, 5.0, 60.0, file);
  const double al = Field(spec, "angle_left_deg", angle, 5.0, 60.0, file);
  const double ar = Field(spec, "angle_right_deg", angle, 5.0, 60.0, file);
  const double H = Field(spec, "height_m", 0.12, 0.01, 2.0, file);
  const double d = Field(spec, "particle_diameter_m", H / 40, 0.0, 0.5, file);
  const double apex_frac = Field(spec, "apex_round_fraction", 0.12, 0.0, 0.5, file);
  const double foot_frac = Field(spec, "foot_round_fraction", 0.10, 0.0, 0.5, file);
  const double xc = Field(spec, "centre_x_m", 0.0, -10, 10, file);
  const std::string polarity = io::JsonChoice(spec, "polarity", {"dark", "light"}, "dark", file);
  const std::string wall = io::JsonChoice(spec, "wall", {"none", "left", "right"}, "none", file);
  const bool clutter = spec.value("clutter", false);
  CameraOptions defaults;
  defaults.width = 1800;
  defaults.height = 800;
  defaults.mm_per_px = 0.5;
  defaults.origin_x_px = 900;
  defaults.origin_y_px = 560;
  defaults.rotation_deg = 0.5;
  defaults.supersample = 3;
  defaults.codec = "jpg";
  const CameraOptions cam = detail::Camera(spec, defaults, file);
  if (cam.codec != "jpg" && cam.codec != "png" && cam.codec != "tiff16")
    throw InputError(file, "field 'camera.codec' for a heap still must be jpg, png or tiff16");
  std::mt19937_64 rng(cam.seed);
  const int ss = cam.supersample;
  const int W = cam.width * ss, Hc = cam.height * ss;
  const double px_per_m = 1000.0 / cam.mm_per_px * ss;
  const double x0 = cam.origin_x_px * ss, y_table = cam.origin_y_px * ss;  // canvas px
  // Profile z(x) in canvas px above the table, per canvas column.
  std::vector<double> z(W);
  const double tl = std::tan(al * M_PI / 180), tr = std::tan(ar * M_PI / 180);
  for (int c = 0; c < W; ++c) {
    const double x = (c + 0.5) / px_per_m - (x0 / px_per_m + xc);
    // A half-heap stands against the wall at x = 0: full height on the wall's side (hidden
    // behind the wall plate drawn later), one free flank on the other.
    const double run = wall == "left" ? std::max(0.0, x) : wall == "right" ? std::min(0.0, x) : x;
    z[c] = std::max(0.0, H - (run < 0 ? -run * tl : run * tr)) * px_per_m;
  }
  const double amin = std::min(al, ar) * M_PI / 180, amax = std::max(al, ar) * M_PI / 180;
  const double Hpx = H * px_per_m;
  if (apex_frac > 0) z = OpenClose(z, apex_frac * Hpx / (std::tan(amax) * std::sin(amax)), +1);
  if (foot_frac > 0) z = OpenClose(z, foot_frac * Hpx / (std::tan(amin / 2) * std::sin(amin)), -1);
  const double wall_t = 0.006 * px_per_m;    // the box side, 6 mm
  const double wall_c = x0 + xc * px_per_m;  // canvas column of x = 0
  if (wall != "none")
    for (int c = 0; c < W; ++c)
      if (wall == "left" ? c < wall_c - wall_t : c > wall_c + wall_t) z[c] = 0;

  // Canvas: wall, table, heap body, surface particles.
  cv::Mat canvas(Hc, W, CV_32F);
  {
    cv::Mat wall = SmoothNoise(cam.width, cam.height, 60.0, rng), big;
    cv::resize(wall, big, canvas.size(), 0, 0, cv::INTER_LINEAR);
    canvas = 0.8 + cam.texture * big;
    cv::Mat wood = SmoothNoise(cam.width, cam.height, 25.0, rng), wbig;
    cv::resize(wood, wbig, canvas.size(), 0, 0, cv::INTER_LINEAR);
    const int yt = static_cast<int>(std::round(y_table));
    cv::Mat table = canvas.rowRange(yt, Hc);
    table = 0.52 + 0.05 * wbig.rowRange(yt, Hc);
  }
  if (spec.contains("checkerboard")) {
    const auto& cb = spec.at("checkerboard");
    const double sq = cb.value("square_m", 0.02) * px_per_m;
    const int cols = cb.value("cols", 7) + 1, rows = cb.value("rows", 5) + 1;
    const double cx = cb.value("x_px", 60.0) * ss, cy = cb.value("y_px", 40.0) * ss;
    cv::rectangle(canvas, cv::Rect2d(cx - sq / 2, cy - sq / 2, sq * (cols + 1), sq * (rows + 1)),
                  0.95, cv::FILLED);
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c)
        if ((r + c) % 2 == 0)
          cv::rectangle(canvas, cv::Rect2d(cx + c * sq, cy + r * sq, sq, sq), 0.08, cv::FILLED);
  }
  const double rp = 0.5 * d * px_per_m;
  std::uniform_real_distribution<double> U(0.0, 1.0);
  {
    // Body below the surface lowered by one particle radius.
    std::vector<cv::Point> poly;
    for (int c = 0; c < W; c += 2)
      if (z[c] > 0) poly.emplace_back(c, static_cast<int>(y_table - std::max(0.0, z[c] - rp)));
    if (poly.size() > 2) {
      poly.emplace_back(poly.back().x, static_cast<int>(y_table));
      poly.emplace_back(poly.front().x, static_cast<int>(y_table));
      cv::fillPoly(canvas, std::vector<std::vector<cv::Point>>{poly}, 0.22, cv::LINE_AA);
    }
    // Texture of the body: random particles inside it.
    double area = 0;
    for (double v : z) area += std::max(0.0, v - rp);
    const int n_in = rp > 0.5 ? static_cast<int>(area / (4 * rp * rp)) : 0;
    std::uniform_int_distribution<int> col(0, W - 1);
    for (int i = 0; i < n_in; ++i) {
      const int c = col(rng);
      if (z[c] <= 2 * rp) continue;
      const double y = y_table - U(rng) * (z[c] - 2 * rp) - rp;
      cv::circle(canvas, cv::Point(c, static_cast<int>(y)),
                 static_cast<int>(rp * (0.7 + 0.5 * U(rng))), 0.12 + 0.22 * U(rng), cv::FILLED,
                 cv::LINE_AA);
    }
    // Surface particles along the profile, by arc length.
    if (rp > 0.5) {
      double acc = 0;
      for (int c = 1; c < W; ++c) {
        if (z[c] <= 0 && z[c - 1] <= 0) continue;
        acc += std::hypot(1.0, z[c] - z[c - 1]);
        if (acc < 1.6 * rp * (0.8 + 0.4 * U(rng))) continue;
        acc = 0;
        const double slope = (z[std::min(W - 1, c + 1)] - z[c - 1]) / 2;
        const double nx = -slope / std::hypot(1.0, slope), nz = 1 / std::hypot(1.0, slope);
        const double depth = rp * (0.2 + 0.8 * U(rng));
        const double px = c - nx * depth, pz = z[c] - nz * depth;
        if (pz < rp * 0.5) continue;
        cv::circle(canvas, cv::Point(static_cast<int>(px), static_cast<int>(y_table - pz)),
                   static_cast<int>(rp * (0.85 + 0.3 * U(rng))), 0.12 + 0.22 * U(rng), cv::FILLED,
                   cv::LINE_AA);
      }
    }
  }
  // Strays: particles that bounced off the heap and came to rest on the table between its foot
  // and the image edges (every real heap throws some), half on each side, of diameter
  // `strays_diameter_m` (default the heap's particles), in seeded positions; the outermost may
  // be cut by the image border, as a camera frames them.
  const int n_strays = static_cast<int>(Field(spec, "strays", 0, 0, 200, file));
  const double ds = Field(spec, "strays_diameter_m", d > 0 ? d : H / 12, 1e-4, 0.5, file);
  {
    int foot_l = W, foot_r = -1;
    for (int c = 0; c < W; ++c)
      if (z[c] > 0) foot_l = std::min(foot_l, c), foot_r = std::max(foot_r, c);
    const double rs = 0.5 * ds * px_per_m;
    for (int i = 0; i < n_strays; ++i) {
      const bool left = i % 2 == 0;
      const double lo = left ? 0.0 : foot_r + 2 * rs, hi = left ? foot_l - 2 * rs : W - 1.0;
      if (hi <= lo) continue;
      const double c = lo + U(rng) * (hi - lo);
      cv::circle(canvas, cv::Point(static_cast<int>(c), static_cast<int>(y_table - rs)),
                 static_cast<int>(rs), 0.12 + 0.22 * U(rng), cv::FILLED, cv::LINE_AA);
    }
  }
  // The box side of a half-heap: a plate from the table to the top of the frame.
  if (wall != "none") {
    const double a = wall == "left" ? wall_c - wall_t : wall_c, b = a + wall_t;
    cv::rectangle(canvas, cv::Rect2d(a, 0, b - a, y_table), 0.3, cv::FILLED, cv::LINE_AA);
  }
  // The funnel, lifted `gap_m` above the apex, and its stand (a rod on a foot plate beside the
  // heap, an arm to the funnel), of dark steel.
  double funnel_outlet_px = -1;  // the outlet's height above the table (truth)
  if (spec.contains("funnel")) {
    const auto& f = spec.at("funnel");
    if (!f.is_object()) throw InputError(file, "field 'funnel' must be an object");
    const std::string ff = file;
    const double gap = Field(f, "gap_m", 0.01, 0.0, 1.0, ff) * px_per_m;
    const double r_out = 0.5 * Field(f, "outlet_diameter_m", 0.03, 0.001, 1.0, ff) * px_per_m;
    const double r_top = 0.5 * Field(f, "top_diameter_m", 0.12, 0.001, 2.0, ff) * px_per_m;
    const double fh = Field(f, "height_m", 0.06, 0.001, 2.0, ff) * px_per_m;
    const double stand_x = Field(f, "stand_x_m", 1.3 * H / std::tan(amin), -10, 10, ff) * px_per_m;
    double top_z = 0;
    int apex_c = 0;
    for (int c = 0; c < W; ++c)
      if (z[c] > top_z) top_z = z[c], apex_c = c;
    const double y_out = y_table - top_z - gap, y_top = y_out - fh;
    funnel_outlet_px = top_z + gap;
    const std::vector<cv::Point> cone = {
        {static_cast<int>(apex_c - r_out), static_cast<int>(y_out)},
        {static_cast<int>(apex_c + r_out), static_cast<int>(y_out)},
        {static_cast<int>(apex_c + r_top), static_cast<int>(y_top)},
        {static_cast<int>(apex_c - r_top), static_cast<int>(y_top)}};
    cv::fillPoly(canvas, std::vector<std::vector<cv::Point>>{cone}, 0.18, cv::LINE_AA);
    const double rod_c = x0 + (xc * px_per_m) + stand_x, rod_w = 0.008 * px_per_m;
    cv::rectangle(canvas,
                  cv::Rect2d(rod_c - rod_w / 2, y_top - 0.02 * px_per_m, rod_w,
                             y_table - y_top + 0.02 * px_per_m),
                  0.18, cv::FILLED, cv::LINE_AA);
    cv::rectangle(canvas, cv::Rect2d(rod_c - 2.5 * rod_w, y_table - rod_w, 5 * rod_w, rod_w), 0.18,
                  cv::FILLED, cv::LINE_AA);
    const double arm_a = std::min(rod_c, apex_c + 0.0), arm_b = std::max(rod_c, apex_c + 0.0);
    cv::rectangle(canvas, cv::Rect2d(arm_a, y_top + 0.3 * fh, arm_b - arm_a, 0.5 * rod_w), 0.18,
                  cv::FILLED, cv::LINE_AA);
  }
  // A cluttered box: labels and bolt heads in mid grey, and glare (thin slanted bright streaks)
  // on the backdrop's upper third.
  if (clutter) {
    std::uniform_real_distribution<double> Xr(0.0, W), Yr(0.02 * Hc, 0.25 * Hc);
    for (int i = 0; i < 5; ++i)
      cv::rectangle(canvas, cv::Rect2d(Xr(rng), Yr(rng), 0.03 * W * (1 + U(rng)), 0.02 * Hc),
                    0.45 + 0.1 * U(rng), cv::FILLED, cv::LINE_AA);
    std::uniform_real_distribution<double> Yg(0.05 * Hc, 0.3 * Hc);
    for (int i = 0; i < 6; ++i) {
      const cv::Point2d p(Xr(rng), Yg(rng));
      cv::line(canvas, p, p + cv::Point2d(0.08 * W, -0.06 * Hc), polarity == "light" ? 0.05 : 0.97,
               std::max(2, ss * 3), cv::LINE_AA);
    }
  }
  // A light heap on a dark backdrop: the same scene in negative.
  if (polarity == "light") canvas = 1.0 - canvas;
  // Camera roll about the image centre, then down to sensor resolution.
  if (cam.rotation_deg != 0) {
    const cv::Mat rot = cv::getRotationMatrix2D(cv::Point2f(0.5f * (W - 1), 0.5f * (Hc - 1)),
                                                cam.rotation_deg, 1.0);
    cv::Mat r;
    cv::warpAffine(canvas, r, rot, canvas.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    canvas = r;
  }
  cv::Mat frame;
  cv::resize(canvas, frame, cv::Size(cam.width, cam.height), 0, 0, cv::INTER_AREA);
  Sensor sensor(cam, rng);
  cv::Mat out = sensor.Expose(frame);
  // The recorder's timer, burnt into the top-left corner (white digits on black).
  if (clutter) {
    const double scale = cam.height / 400.0;
    cv::rectangle(out, cv::Rect(0, 0, static_cast<int>(190 * scale), static_cast<int>(34 * scale)),
                  cv::Scalar::all(0), cv::FILLED);
    cv::putText(
        out, "00:12.48", cv::Point(static_cast<int>(6 * scale), static_cast<int>(27 * scale)),
        cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar::all(cam.codec == "tiff16" ? 65535 : 255),
        std::max(1, static_cast<int>(2 * scale)), cv::LINE_AA);
  }
  const auto path = detail::WriteStill(out_dir, "heap", cam, out);

  nlohmann::json truth = spec;
  truth["experiment"] = "heap";
  truth["angle_left_deg"] = al;
  truth["angle_right_deg"] = ar;
  truth["angle_deg"] = wall == "left" ? ar : wall == "right" ? al : 0.5 * (al + ar);
  truth["polarity"] = polarity;
  truth["wall"] = wall;
  truth["height_m"] = H;
  truth["particle_diameter_m"] = d;
  truth["apex_round_fraction"] = apex_frac;
  if (funnel_outlet_px >= 0) truth["funnel_outlet_height_m"] = funnel_outlet_px / px_per_m;
  truth["foot_round_fraction"] = foot_frac;
  truth["strays"] = n_strays;
  truth["strays_diameter_m"] = ds;
  truth["camera"] = cam.ToJson();
  truth["media"] = path.filename().string();
  io::WriteJsonAtomic(std::filesystem::path(out_dir) / "truth.json", truth);
  return truth;
}

nlohmann::json Synth(const std::string& experiment, const nlohmann::json& spec,
                     const std::string& out_dir, const std::string& spec_file) {
  if (!spec.is_object()) throw InputError(spec_file, "truth specification must be a JSON object");
  if (experiment == "drop") return SynthDrop(spec, out_dir, spec_file);
  if (experiment == "roll") return SynthRoll(spec, out_dir, spec_file);
  if (experiment == "tilt") return SynthTilt(spec, out_dir, spec_file);
  if (experiment == "heap") return SynthHeap(spec, out_dir, spec_file);
  if (experiment == "drum") return SynthDrum(spec, out_dir, spec_file);
  if (experiment == "session") return SynthSession(spec, out_dir, spec_file);
  throw InputError(
      spec_file, "unknown experiment '" + experiment + "' (drop, roll, tilt, heap, drum, session)");
}

}  // namespace burdencal::datasets
