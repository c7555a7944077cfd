// What a simulated heap shows a camera: the observables the calibration compares with a lab
// photo. The heap is rendered as side views from several azimuths (the virtual camera of
// datasets/side_view.h) and each view is measured by imaging's MeasureHeap, the operator that
// reads the lab photo (DESIGN.md, "One measurement operator"): the angle is the mean of the
// views' angles (each the mean of its two flanks) with the standard error of that mean, and the
// surface profile h(r) is the views' profiles folded about the apex and averaged in radial bins.
// The profile straight from the particles (top of the spheres per radial bin) is kept beside it,
// so calibration and diagnosis can compare profiles, not just angles.
#pragma once

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "burdencal/imaging/heap.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::calib {

struct HeapViewOptions {
  int views = 4;                // azimuths 0, 180/views, ... (a view sees two flanks)
  double px_per_particle = 12;  // a particle diameter spans this many pixels
  double profile_bin_m = 0;     // radial bin of the profile; 0: one particle diameter
  std::string dir;              // where the views are written (side_view_<az>.png); required
  double max_height_m = 0;      // spheres above this (left in the funnel) are not heap; 0: none
  bool IsValid(std::string* error) const;
};

struct HeapView {
  double azimuth_deg = 0;
  double angle_deg = 0, angle_u_deg = 0, angle_left_deg = 0, angle_right_deg = 0;
  double height_mm = 0, base_mm = 0;
  std::string image;  // file name inside HeapViewOptions::dir
};

// A radial profile: heights (mm) at bin centres (mm); NaN where a bin holds no data.
struct RadialProfile {
  std::vector<double> r_mm, h_mm;
  nlohmann::json ToJson() const;
};

struct HeapObservables {
  double angle_deg = 0, angle_se_deg = 0;  // mean of the views, standard error of that mean
  double angle_left_deg = 0, angle_right_deg = 0;
  double height_mm = 0, base_mm = 0;
  std::vector<HeapView> views;
  RadialProfile profile;            // from the rendered views (the lab's observable)
  RadialProfile profile_particles;  // from the sphere tops
  nlohmann::json ToJson() const;
};

// Folds a measured profile (x from the apex, h; mm) about the apex into radial bins of
// `bin_mm` from 0 to `r_max_mm`: the mean height of the columns in each bin.
RadialProfile BinProfile(const std::vector<std::pair<double, double>>& profile_mm, double bin_mm,
                         double r_max_mm);

// Renders and measures the heap of spheres (centres x, radii r, m; the heap axis is z through
// the origin). Throws InputError (naming the first view) when no view can be measured.
HeapObservables MeasureSimulatedHeap(const std::vector<Eigen::Vector3d>& x,
                                     const std::vector<double>& r, double particle_diameter_m,
                                     const HeapViewOptions& o);

// What the particles of a finished heap say beyond the camera: the bottom porosity boxes (Eq. 15,
// thesis §4.1.2: 5 × 5 × 7 cm, 5 × 2.5 × 7 cm for cones) `bpd` and their mean `porosity_mean`,
// the mean coordination of the particles on the table `coordination_mean`, the crude
// `angle_height_base_deg` = atan(H / R) that also reads flat heaps (H the top within 1.5 d of
// the axis, R the radius holding 95 % of the spheres), `height_particles_mm`, `n_particles`,
// `n_spheres`, `n_in_funnel` (particles left above the outlet) and `funnel_jammed` (more than
// 1 % of them, at least 3: the funnel arched and no heap formed).
nlohmann::json HeapBulkJson(const sim::HeapResult& hr, double particle_diameter_m);

// RMS of the height difference over the bins both profiles hold (NaN when none).
double ProfileRmsMm(const RadialProfile& a, const RadialProfile& b);

}  // namespace burdencal::calib
