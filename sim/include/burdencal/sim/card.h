// The material card (burdencal.card/1, DESIGN.md "Data contracts"): materials (species) and
// per-pair contact parameters, kept separate from any per-contact state (as MercuryDPM does).
//
// Pair keys are the two material names joined by '-' in either order. Every value is checked
// on reading; a bad one raises InputError naming the file and the field (e.g.
// "card.json: pairs.pellet-steel.restitution = 1.2 is outside (0, 1]").
#pragma once

#include <array>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::sim {

struct Material {
  std::string name;
  double density_kgm3 = 0;
  double youngs_modulus_pa = 0;
  double poisson_ratio = 0;
  std::string shape = "sphere";  // sphere | cylinder | cone | clump
  double diameter_m = 0;         // 0 when the card gives none (walls)
  // cylinder / cone: height (default 10/14 of the diameter, the thesis's 14 × 10 mm) and the
  // number of spheres of the clump template (default 18 cylinder, 20 cone).
  double height_m = 0;
  int n_spheres = 0;
  // clump: the member spheres {x, y, z, radius} (m) in the clump's own frame.
  std::vector<std::array<double, 4>> clump_spheres;
  // sphere: a discrete size distribution, {diameter_m, mass_fraction} per class (fractions
  // sum to 1; LIGGGHTS's particledistribution/discrete is mass-based too); empty:
  // monodisperse at diameter_m, which otherwise defaults to the mass-mean diameter.
  std::vector<std::pair<double, double>> size_classes;
  // The number fraction of each class, ∝ mass_fraction / d³ (one density per material).
  std::vector<double> SizeClassNumberFractions() const;
  // Quadratic air drag on free flight, a = −k |v| v (1/m; 3 ρ_air C_d / (4 ρ d) for a sphere);
  // 0 = off. The diagnosis's `air_drag` extension (issue #12).
  double air_drag_per_m = 0;
};

struct PairParameters {
  double restitution = 0.5;
  double static_friction = 0.5;
  // Sliding friction, μk ≤ μs: a contact that slips is held at μk Fn until it sticks again,
  // and must reach μs Fn to slip anew (issue #12's kinetic_friction). Defaults to μs.
  double kinetic_friction = 0.5;
  double rolling_friction = 0.0;
  double cohesion_energy_density_jm3 = 0.0;  // LIGGGHTS sjkr k; 0 = off
  // A viscous rolling torque beside EPSD2, M = −c m* R*² ω_r (1/s; LIGGGHTS epsd3's damping
  // in a form whose coefficient a roll measures directly); 0 = off (issue #12).
  double rolling_damping_per_s = 0.0;
  // Velocity-dependent restitution, e(v) = e (v / 1 m/s)^(−p) at a contact's impact speed v
  // (issue #12's velocity_dependent_restitution; the diagnosis's law, a power-law fit of
  // Ramírez et al. 1999's viscoelastic 1 − a v^(1/5) over a lab's speed range); 0 = off. See
  // contact.h for how it acts and where it is held constant.
  double restitution_velocity_exponent = 0.0;
};

class MaterialCard {
 public:
  static MaterialCard FromJson(const nlohmann::json& j, const std::string& file);
  static MaterialCard Load(const std::string& path);

  int MaterialIndex(const std::string& name, const std::string& context) const;
  const Material& material(int i) const { return materials_.at(i); }
  int material_count() const { return static_cast<int>(materials_.size()); }
  // Throws InputError naming the card when the pair is missing.
  const PairParameters& Pair(int a, int b) const;
  const std::string& file() const { return file_; }

 private:
  std::string file_;
  std::vector<Material> materials_;
  std::map<std::pair<int, int>, PairParameters> pairs_;
};

}  // namespace burdencal::sim
