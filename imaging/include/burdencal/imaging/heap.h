// Angle of repose and surface profile from a heap photo (thesis §4.1, Fig. 26 and 36).
//
// 1. Table line: per column the strongest vertical edges (sub-pixel) are candidates; the line
//    through them that the most columns support is the table — its edge runs across the whole
//    width, behind the heap as the heap's foot line — so stray particles resting on the table,
//    the flanks or wall texture do not move it; a robust fit through its candidates gives the
//    camera roll. Without enough support on both halves the photo has no straight table line.
// 2. The image is rotated so the table is horizontal; above the table the heap is the dark Otsu
//    class, closed over the gaps between particles; its largest component standing on the table
//    is the heap; stray particles are other components and not heap. A heap touching the left,
//    right or top border is an error (the flanks or the apex would be cut).
// 3. The profile h(x) is the height of the top edge above the table in each column, refined to
//    sub-pixel by interpolating the threshold crossing.
// 4. Each flank is fitted by least squares on its straight part only: heights between
//    `foot_fraction` and `apex_fraction` of the heap height H (defaults 0.2 and 0.8) — the top
//    20 % is excluded because the apex is rounded where the pouring stream lands, the bottom
//    20 % because the toe is concave (particles that rolled out) and meets the table edge. The
//    angles are atan of the flank slopes; their uncertainty is the regression covariance
//    inflated for the correlation of neighbouring residuals (particle-scale roughness spans
//    several columns).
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
  bool IsValid(std::string* error) const;
};

struct HeapSummary {
  double angle_deg = 0, angle_u_deg = 0;
  double angle_left_deg = 0, angle_left_u_deg = 0;
  double angle_right_deg = 0, angle_right_u_deg = 0;
  double table_angle_deg = 0;  // camera roll seen through the table line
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
