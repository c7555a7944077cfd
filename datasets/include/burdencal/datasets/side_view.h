// The virtual camera's side view of a simulated heap: an orthographic projection of every sphere
// onto the x–z plane (dark particles with shading noise, light wall, table below z = 0), drawn
// at 3× and averaged down; from a camera `camera_elevation_deg` above table level the view
// direction tilts down, the table's top shows as a band (a square table as deep as the frame is
// wide) and nearer spheres cover farther ones, so that the imaging module's heap measurement reads
// the simulated heap exactly as it reads a lab photo (DESIGN.md, "One measurement operator").
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

namespace burdencal::datasets {

struct SideViewOptions {
  double mm_per_px = 1.0;
  double margin_fraction = 0.3;  // free table on each side, as a fraction of the heap width
  int min_width = 400;
  double view_fraction = 0.99;      // the frame holds this fraction of the spheres (see the .cpp)
  double camera_elevation_deg = 0;  // 0: the camera at table level (thesis §4.1.2)
  unsigned seed = 1;
};

// Renders the spheres (centres x, radii r, metres) and writes a PNG to `path` (atomically).
// Spheres below the table (fallen off) are ignored; the frame centres on the median sphere and
// spans the range of view_fraction of them (plus the margins); every sphere is drawn, so strays
// lie on the table in the margins or are cut by the image border, as in a lab photo.
void RenderHeapSideView(const std::vector<Eigen::Vector3d>& x, const std::vector<double>& r,
                        const SideViewOptions& o, const std::string& path);

}  // namespace burdencal::datasets
