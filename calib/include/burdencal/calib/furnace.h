// What Papers III–IV read from a furnace-throat DEM run (thesis §4.3, issue #13,
// `burdencal furnace analyze`): the radial ore-to-coke mass ratio in equal-width radial boxes
// (a particle counts in the box that holds its centre, as §4.3.3 does), its overall value and the
// normalised ratio S of Eq. 18; the layer structure by height (which role dominates each slice,
// mixed slices where neither does); porosity (Eq. 15: 1 − solid volume / box volume) and
// coordination number by height and by radius; and the Ergun pressure drop (Eq. 2) through the
// bed from those porosities and the particle sizes.
//
// The axis is x = y = 0, z up. A particle's mass is its type's density times its volume: a
// sphere's from the dump's radius; a multisphere body's from the template (types.json
// `volume_m3`), shared equally by its `n_spheres` member atoms when the dump lists members (it
// has a radius column), whole per row when it lists bodies (no radius column).
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::calib {

// One snapshot of a LIGGGHTS `dump custom` (the last complete one of the file).
struct DumpSnapshot {
  long timestep = 0;
  double box_lo[3] = {0, 0, 0}, box_hi[3] = {0, 0, 0};
  std::vector<int> type;
  std::vector<double> x, y, z, radius;  // radius empty when the dump has none
};
// InputError (one line naming the file) for a missing or truncated file, a snapshot without
// `type`, `x`, `y` or `z`, or a non-numeric value.
DumpSnapshot ReadLiggghtsDump(const std::string& path);

// What an atom type is (types.json, as `burdencal export` writes it).
struct AtomType {
  std::string material, role;  // role: ore | coke | other | wall
  double density_kgm3 = 0;
  std::string shape = "sphere";
  double volume_m3 = 0;  // a body's volume (clumps); spheres use the dump's radius
  int n_spheres = 1;     // members per body (clumps)
  double sphericity = 1;
};
std::map<int, AtomType> ReadTypes(const std::string& path);

// The throat's cross-section: the domain a radial box and a height slice cover.
struct FurnaceGeometry {
  std::string kind = "cylinder";  // cylinder | sector | slot
  double sector_deg = 60;         // sector: opening angle about the axis
  double slot_width_m = 0.1;      // slot: width along y; the radius is |x|
  bool IsValid(std::string* error) const;
  // Area of the annulus (or strip) r0 <= r < r1 of the cross-section (m²); a slot counts both
  // sides of its mid-plane when `two_sided`.
  double Area(double r0, double r1, bool two_sided) const;
};
// "cylinder", "sector:60" or "slot:0.1"; InputError("--geometry", ...) otherwise.
FurnaceGeometry ParseFurnaceGeometry(const std::string& text);

struct FurnaceOptions {
  int radial_boxes = 10;
  double radius_m = 0;        // outer radius of the boxes; 0: the largest particle radius position
  double slice_height_m = 0;  // height slices; 0: two mean ore diameters
  FurnaceGeometry geometry;
  // Ergun (Eq. 2): superficial gas velocity and the gas (default air at 0 °C, as Fig. 18).
  double gas_velocity_mps = 1.0;
  double gas_viscosity_pas = 1.72e-5;
  double gas_density_kgm3 = 1.29;
  // A slice is mixed when neither ore nor coke holds this share of its solid volume.
  double dominant_share = 0.7;
  bool IsValid(std::string* error) const;
};

// furnace.json: radial_boxes (r_min_m, r_max_m, ore_kg, coke_kg, ore_to_coke, S,
// ratio_to_total, porosity, coordination), ore_to_coke_total, layers, porosity_by_height, ergun.
nlohmann::json AnalyzeFurnace(const DumpSnapshot& dump, const std::map<int, AtomType>& types,
                              const FurnaceOptions& options, const std::string& dump_path);

}  // namespace burdencal::calib
