// Multi-sphere clump templates (thesis §4.1.1, Fig. 25): cylinders and cones of the thesis's
// 14 mm diameter and 10 mm height approximated by overlapping spheres, and the mass properties
// of a union of overlapping spheres.
//
// The union's volume, centre and inertia tensor are integrated over a grid of lines parallel to
// x, each line's covered length computed exactly from the spheres' chords (merged intervals, so
// overlaps count once — not the sum of the spheres). A template places its spheres in layers of
// concentric rings inscribed in the true shape, then fits three factors (all radii, ring radii,
// layer spread) with NLopt's Nelder–Mead so that the union has the solid's volume, centre and
// principal moments — what the rigid-body dynamics sees — with the symmetric-difference volume
// as a tie-breaker. It reports the resulting volume error, the inertia error against the
// analytic solid, the shape error (symmetric difference / volume) and the sphericity of the
// true shape, Eq. 1:
// φ = π^⅓ (6 V_p)^⅔ / A_p. (For the 14 × 10 mm cylinder φ = 0.862, as the thesis's 0.86; for the
// cone Eq. 1 gives 0.734, where the thesis prints 0.67.)
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "burdencal/sim/card.h"

namespace burdencal::sim {

struct ClumpSphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
};

// Mass properties per unit density: volume (m³), centre (m), inertia tensor about the centre
// (m⁵; multiply by the density for kg m²).
struct UnionProperties {
  double volume = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia_per_density = Eigen::Matrix3d::Zero();
};

// `lines` grid lines per axis across the union's bounding box (error ~ (size/lines)²).
UnionProperties UnionMassProperties(const std::vector<ClumpSphere>& spheres, int lines = 240);

struct ClumpTemplate {
  std::string shape;  // cylinder | cone | clump (spheres given by the user)
  double diameter_m = 0, height_m = 0;
  std::vector<ClumpSphere> spheres;  // template frame: axis along z, base at z = 0
  UnionProperties union_props;
  UnionProperties true_props;  // the solid the template approximates (analytic)
  double volume_error = 0;     // (V_union − V_true) / V_true
  double inertia_error = 0;    // largest relative error of the principal moments
  double shape_error = 0;      // symmetric-difference volume / V_true
  double sphericity = 1;       // Eq. 1 of the true shape; −1 for a user clump
};

// Layouts are tried from one layer up; the one whose sphere count is nearest to `n_spheres` is
// kept (the count reached is spheres.size()).
ClumpTemplate CylinderTemplate(double diameter_m, double height_m, int n_spheres);
ClumpTemplate ConeTemplate(double diameter_m, double height_m, int n_spheres);
// A user-given clump (the card's shape kind "clump"): properties of the union, no true shape.
ClumpTemplate SpheresTemplate(const std::vector<ClumpSphere>& spheres);

// The template of a card material whose shape is cylinder, cone or clump (InputError otherwise).
ClumpTemplate TemplateFor(const MaterialCard& card, int material);

// Radius of the smallest sphere about the union's centre that holds every member sphere.
double BoundingRadius(const ClumpTemplate& t);

// Eq. 1.
double Sphericity(double volume, double area);

}  // namespace burdencal::sim
