// Dynamic angle of repose and free-surface profile from a rotating-drum photo (GranuDrum-style:
// the drum's circular window, powder in one grey class, air in the other).
//
// 1. Drum: the circle of the window, by the Hough gradient method on the blurred photo (the
//    largest circle of radius 0.3–0.5 of the photo's shorter side) refined to sub-pixel by a
//    least-squares circle through the innermost radial intensity step on 360 rays (a dark rim
//    has two edges; Hough's circle may take the outer one), or given (`drum_*_px`).
// 2. Inside 0.97 of the radius (the rim left out) the photo is split by Otsu's threshold into
//    powder (`polarity` dark: the darker class, as in GranuDrum's backlit images) and air.
// 3. Free surface: in each column the first crossing from air into powder going down, refined
//    to sub-pixel by interpolating the threshold crossing; columns whose crossing lies within
//    0.05 R of the window's edge (where the surface meets the wall) are not surface.
// 4. The angle: the slope at the centre of a least-squares quintic through the surface points
//    within ±0.4 R (horizontally) of the drum centre — the tangent of the S-shaped surface
//    through the centre, the dynamic angle GranuDrum users calibrate on. A line there would
//    flatten an S (its slope is off by 0.054 k for a surface −tan θ x + k x³); a cubic is exact
//    for that S but not for one with higher odd powers: on (tan θ / a) tanh(a x) it read 0.14°
//    low at 25° and k 0.6 (synth drum), the quintic within 0.07° on every synth photo. Its uncertainty
//    combines the regression's standard error and the SD over windows of ±0.3 R and ±0.5 R.
// 5. The profile: every surface point relative to the centre in units of R (x right, y up),
//    the observable of a profile calibration; the fill fraction is the powder's share of the
//    window (inside 0.97 R).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace burdencal::imaging {

struct DrumOptions {
  double mm_per_px = 0;           // 0: profile in units of R and px only
  std::string polarity = "dark";  // powder "dark" (backlit, GranuDrum) or "light"
  // The drum's window, px; radius 0: found by the Hough transform.
  double drum_cx_px = 0, drum_cy_px = 0, drum_radius_px = 0;
  bool IsValid(std::string* error) const;
};

struct DrumSummary {
  double angle_deg = 0, angle_u_deg = 0;  // |slope| of the surface through the centre
  double angle_u_fit_deg = 0, angle_u_window_deg = 0;
  std::string surface_rises_to;  // "left" | "right": the side the rotation lifts the powder
  double cx_px = 0, cy_px = 0, radius_px = 0;
  std::string drum_source;  // "hough" | "given"
  double fill_fraction = 0;
  double max_profile_radius = 0;  // largest |point| / R of the profile (< 1: inside the drum)
  double mm_per_px = 0;
  std::vector<std::pair<double, double>> profile;  // (x, y) / R from the centre, y up
  nlohmann::json ToJson() const;
};

DrumSummary MeasureDrum(const std::string& image_path, const DrumOptions& options);

}  // namespace burdencal::imaging
