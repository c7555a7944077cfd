// Rolling friction from a rolling-slope track (thesis §4.2.1 (2), Fig. 35, Eq. 17 corrected).
//
// The slope angle is --slope-deg when given, else the slope surface detected in the background
// image (the straight edge parallel to the centre path one radius below it), else the direction
// of the centre path itself (parallel to the surface); all three are reported. The detected
// angles are read against the scene's level line (a bench or table edge across the frame) when
// there is one, so a rolled camera does not tilt them; else against the image's rows. s(t) along
// the path is fitted with a parabola (covariance from the residuals), v₁ and v₂ are the fitted
// speeds at the first and last used frames and L the distance between them. The energy balance
// of DESIGN.md, with the rotational energy of the rolling body,
//   m g L sinθ − μr m g L cosθ = ½ m (1 + I/(m r²)) (v₂² − v₁²),
// gives the dimensionless μr of LIGGGHTS's EPSD2 model. Eq. 17 as printed (no rotational energy,
// a factor r) is reported beside it: `mu_r_eq17` divided by r (dimensionless), `mu_r_eq17_m` as
// printed (a lever arm in metres).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "burdencal/imaging/tracker.h"

namespace burdencal::imaging {

struct RollOptions {
  double mm_per_px = 0;         // required
  double diameter_mm = 0;       // required
  double slope_deg = 0;         // 0: measure from the track
  double inertia_factor = 0.4;  // I / (m r²): 2/5 for a solid sphere
  double gravity_mps2 = 9.80665;
  bool IsValid(std::string* error) const;
};

struct RollSummary {
  double mu_r = 0, mu_r_u = 0;
  double mu_r_eq17 = 0, mu_r_eq17_m = 0;
  double slope_deg = 0, slope_u_deg = 0;
  std::string slope_source;    // "given" | "line" (surface edge) | "track" (centre path)
  double slope_track_deg = 0;  // direction of the centre path
  double slope_line_deg = 0;   // surface edge found in the background (0: none)
  // The scene's level line (a bench or table edge across the frame) in the image, degrees
  // counter-clockwise: the camera's roll. Slopes are read against it ("scene"), or against the
  // image's rows when the scene has none ("image").
  double level_deg = 0;
  std::string level_source = "image";
  double v1_mps = 0, v2_mps = 0, segment_m = 0;
  double accel_mps2 = 0, accel_u_mps2 = 0;
  double residual_rms_px = 0;
  // A cubic fit of s(t) about the clip's mid time t_m: the rate λ = −s⃛ / s̈(t_m) at which the
  // acceleration falls with speed (ṡ̈ = −λ s̈ for a viscous rolling torque, v̇ = A − λ v); 0
  // within its u for a constant rolling resistance (EPSD2). The diagnosis reads it.
  double decel_rate_per_s = 0, decel_rate_u_per_s = 0;
  int frames_used = 0;
  RollOptions options;
  nlohmann::json ToJson() const;
};

RollSummary MeasureRoll(const Track& track, const RollOptions& options, const std::string& source);

}  // namespace burdencal::imaging
