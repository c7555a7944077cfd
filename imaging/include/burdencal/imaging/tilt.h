// Static friction from a tilting-plane video (thesis §4.2.1 (2), Fig. 34: μs = tan θ at onset).
//
// In each frame the plane (the bright bar) is segmented and its angle taken from the second
// moments of its mask; the particle plate (the dark body on it) is segmented and its position
// along the plane measured relative to the plane's centroid, so the rotation itself does not
// move it. The onset of sliding is back-extrapolated: s(t) = s₀ before t₀ and
// s₀ + c₂ (t − t₀)² + c₃ (t − t₀)³ after it (quadratic when kinetic friction drops at once, cubic
// when it equals μs and the drive grows with the angle), with t₀ found by NLopt on the profile
// of the residual sum of squares — not the first frame past a threshold. θ(t) is a line fit of
// the per-frame angles; μs = tan θ(t₀). The uncertainty combines the angle fit and the
// curvature of the residual profile in t₀.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::imaging {

struct TiltOptions {
  double max_slide_px = 40.0;  // only the start of the slide is modelled
  bool IsValid(std::string* error) const;
};

struct TiltSummary {
  double mu_s = 0, mu_s_u = 0;
  double onset_angle_deg = 0, onset_angle_u_deg = 0;
  double onset_t_s = 0, onset_t_u_s = 0;
  double tilt_rate_deg_s = 0;
  // The slide's acceleration at the onset, 2 c₂ of the hinge fit (px/s², with its u from the
  // fit covariance): 0 when sliding friction equals μs (the drive grows from zero with the
  // angle), g (μs − μk) cos θ₀ when it drops to μk at once. The diagnosis reads it.
  double onset_accel_px_s2 = 0, onset_accel_u_px_s2 = 0;
  // The slide's scatter before the onset: 1.4826 MAD over the first tenth of the frames (px).
  double slide_noise_px = 0;
  double plane_angle_rms_deg = 0;  // scatter of per-frame angles about the line fit
  // The scene's level line (the fixed base's edge across the frame), degrees
  // counter-clockwise: the camera's roll. Plane angles are read against it ("scene"), or
  // against the image's rows when the scene has none ("image"). It is the first frame's line
  // when the last frame shows the same one (within 0.3 deg and 3 px); otherwise the last
  // frame's (a plane that starts near level passes for a level line only while it is level).
  double level_deg = 0;
  double level_row_px = 0;  // its row at the image's centre column
  std::string level_source = "image";
  int frames = 0, frames_used = 0;
  std::vector<double> t_s, angle_deg, slide_px;  // per frame (NaN where not measured)
  nlohmann::json ToJson() const;
};

TiltSummary MeasureTilt(const std::string& media, double fps, const TiltOptions& options);

// The fits of MeasureTilt on a series already read: `summary`'s t_s, angle_deg (against the
// level) and slide_px (along the plane, up the slope positive; NaN where not measured), at
// `fps`, fill the rest. A simulated tilt is read this way, by the same onset and hinge fits as
// a clip. InputError naming `media` as MeasureTilt's.
void AnalyzeTiltSeries(TiltSummary* summary, double fps, const TiltOptions& options,
                       const std::string& media);

}  // namespace burdencal::imaging
