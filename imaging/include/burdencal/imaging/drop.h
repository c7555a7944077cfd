// Coefficient of restitution from a drop-bounce track (thesis §4.2.1 (1), Eq. 16 simplified).
//
// The track is split at the bounces into free-flight arcs; all arcs are fitted jointly (Ceres)
// with a shared acceleration a and, optionally, a shared quadratic drag k
// (ÿ = a − k |ẏ| ẏ, image y down), each arc with its own position and velocity. Frames within
// `exclude_frames` of a bounce are left out: their exposure may straddle the impact. Each
// impact is located where the incoming arc reaches the contact height, taken as the point
// where the incoming and outgoing arcs meet, and e = v_out / v_in there. Frame-difference
// velocities are never used: at 800 fps gravity biases them by g/(2 fps) ≈ 6 mm/s.
// Uncertainties propagate the fit covariance (scaled by the residual variance) through the
// impact location to e. The height ratio √(h_out/h_in) of observed apexes is a cross-check.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "burdencal/imaging/tracker.h"

namespace burdencal::imaging {

struct DropOptions {
  double mm_per_px = 0.0;  // required, > 0
  bool fit_drag = false;   // fit the shared quadratic drag term
  // The drag is bounded below by 0 (physics); a diagnosis that tests k = 0 as a hypothesis
  // unbounds it, so that under no drag the estimate scatters about 0 instead of piling on it.
  bool drag_may_be_negative = false;
  double exclude_frames = 1.5;  // frames this close to a bounce are not fitted
  int min_arc_frames = 6;       // shorter arcs end the analysis
  double drop_height_m = 0.0;   // optional, for the first impact's height ratio
  bool IsValid(std::string* error) const;
};

struct Impact {
  double t_s = 0.0;
  double v_in_mps = 0.0, v_out_mps = 0.0;
  double cor = 0.0, cor_u = 0.0;
  std::optional<double> cor_height_ratio;  // √(h_out/h_in) from observed apexes
  double contact_y_px = 0.0;
};

struct DropSummary {
  std::vector<Impact> impacts;
  double accel_mps2 = 0.0, accel_u_mps2 = 0.0;  // fitted shared acceleration
  double drag_per_m = 0.0;                      // k in 1/m (0 unless fitted)
  double drag_u_per_m = 0.0;                    // its standard uncertainty (0 unless fitted)
  double residual_rms_px = 0.0;
  int arcs = 0, frames_used = 0;
  std::string BriefReport() const;
};

// Throws InputError (naming `source`) when no bounce is found ("the particle never hits the
// plate") or the arcs are too short to fit.
DropSummary MeasureDrop(const Track& track, const DropOptions& options, const std::string& source);

}  // namespace burdencal::imaging
