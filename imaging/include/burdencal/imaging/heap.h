// Angle of repose and surface profile from a heap photo (thesis §4.1, Fig. 26 and 36).
//
// 1. Table line: per column the strongest vertical edges (sub-pixel) are candidates; the line
//    through them that the most columns support is the table — its edge runs across the whole
//    width, behind the heap as the heap's foot line — so stray particles resting on the table,
//    the flanks or wall texture do not move it; a robust fit through its candidates gives the
//    camera roll. Without enough support on both halves the photo has no straight table line.
// 2. The image is rotated so the table is horizontal; above the table the heap is one Otsu class
//    (the dark one, the light one, or — `auto` — the one the backdrop's top rows are not),
//    closed over the gaps between particles; of the components standing on the table the heap
//    is the one with the widest footing, so stray particles and a funnel's stand are not heap.
//    A funnel resting on the apex joins the heap; the heap is cut at the neck where the
//    silhouette, narrowing upward, starts to widen again into the outlet and funnel.
//    A heap touching the left, right or top border is an error (the flanks or the apex would be
//    cut) — except on the wall's side of a half-heap measured on its one free flank.
// 3. The profile h(x) is the height of the top edge above the table in each column, refined to
//    sub-pixel by interpolating the threshold crossing.
// 4. Each flank is fitted by least squares on its straight part only: heights between
//    `foot_fraction` and `apex_fraction` of the heap height H (defaults 0.2 and 0.8) — the top
//    20 % is excluded because the apex is rounded where the pouring stream lands, the bottom
//    20 % because the toe is concave (particles that rolled out) and meets the table edge. The
//    angles are atan of the flank slopes. The angle's uncertainty `angle_u_deg` combines in
//    quadrature the regression covariance (inflated for the correlation of neighbouring
//    residuals: particle-scale roughness spans several columns), the left/right scatter (the
//    standard error of the mean of two flanks, |L − R| / 2) and the straight-part choice (the
//    SD of the angle over the foot and apex fractions ± 0.05). Calibration reads the
//    regression part alone (`angle_u_fit_deg`): the heap's own asymmetry is seed noise, which it
//    estimates from the DEM, and the same straight part reads the simulated heaps.
// 5. A camera a few degrees above table level (`camera_elevation_deg` ε > 0) sees the table top
//    as a band between its front edge (the table line found in 1) and its back edge (the
//    parallel edge above it), and the heap stands inside the band: its base circle is an
//    ellipse whose lowest point lies R sin ε below the row of the heap's axis. Heights are
//    measured from that row, the apex stands at H cos ε, and each flank's silhouette slope is
//    cos ε √(tan²α − tan²ε) for a cone of angle α (the silhouette generator of an orthographic
//    view at elevation ε touches the cone where sin φ = tan ε / tan α): the flanks are
//    corrected by tan α = √(tan²α' / cos²ε + tan²ε), −0.35° on a 32° cone at ε = 5° and
//    −1.4° at ε = 10° if left uncorrected. The profile is the silhouette, heights / cos ε.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::imaging {

struct HeapOptions {
  double mm_per_px = 0;                    // 0: from the checkerboard, or px only
  double checker_square_mm = 0;            // > 0: find a checkerboard and take the scale from it
  int checker_cols = 7, checker_rows = 5;  // inner corners
  double foot_fraction = 0.2;
  double apex_fraction = 0.8;
  // Region of interest (px of the photo: x, y, width, height); width 0: the whole photo.
  int roi_x = 0, roi_y = 0, roi_w = 0, roi_h = 0;
  std::string polarity = "auto";  // "dark" heap on a light backdrop, "light" on dark, "auto"
  // "both" flanks of a free heap, or the one free flank of a half-heap against a wall
  // ("right": the wall is on the left, where the heap may touch the border).
  std::string flank = "both";
  // The camera's elevation above table level (degrees, 0 ≤ ε < 30): 0 is the thesis's camera
  // "at the level of the table"; > 0 looks down on the table top (see 5 above).
  double camera_elevation_deg = 0;
  bool IsValid(std::string* error) const;
};

struct HeapSummary {
  double angle_deg = 0, angle_u_deg = 0;
  double angle_u_fit_deg = 0, angle_u_sides_deg = 0, angle_u_band_deg = 0;  // parts of angle_u
  std::string polarity, flank;                                              // as measured
  double angle_left_deg = 0, angle_left_u_deg = 0;  // NaN for a half-heap's wall side
  double angle_right_deg = 0, angle_right_u_deg = 0;
  double table_angle_deg = 0;       // camera roll seen through the table line
  double camera_elevation_deg = 0;  // as given; > 0: the flanks and height are corrected for it
  double table_band_px = 0;         // > 0: the table top's band (front to back edge) in px
  // > 0: a funnel rested on the apex; the heap was cut at its neck, this height above the base
  double funnel_neck_px = 0;
  double height_px = 0, base_px = 0;
  // atan(2H/B) of the silhouette: a cone's angle, cruder than the flanks (the toe and strays
  // widen B) but defined for heaps too flat for the flank rule (thesis Fig. 27 at μs 0.01).
  double angle_height_base_deg = 0;
  double mm_per_px = 0;                               // 0 when no scale
  std::string scale_source;                           // "given" | "checkerboard" | "none"
  std::vector<std::pair<double, double>> profile_px;  // (x from apex, h), px
  nlohmann::json ToJson() const;
};

HeapSummary MeasureHeap(const std::string& image_path, const HeapOptions& options);

}  // namespace burdencal::imaging
