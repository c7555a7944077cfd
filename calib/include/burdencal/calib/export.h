// Export of a material card for furnace runs (issue #13). The card is first completed to every
// pair of its materials — a LIGGGHTS deck needs the full type-pair matrix — by the values given
// on the command line (`--pair`) or, for an unlike pair of two particle materials nobody
// measured, by a documented rule (the mean of the two like pairs); each completed value is
// marked `derived` in the provenance. The completed card is then written as a LIGGGHTS 3.8
// include (materials, contact model strings, particle templates, the recommended time step), as
// JSON with its scope and the command that reproduces it, or as HDF5 with the same content.
//
// Atom types: the particle materials (those with a shape diameter) first, then the walls, each
// group in the card's order (alphabetical); types.json records the numbering.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "burdencal/sim/card.h"

namespace burdencal::calib {

// One value given on the command line: "A-B:key=value[,key=value...]".
struct PairValue {
  std::string pair, key;  // pair as given (either order), key a pair field of the card
  double value = 0;
};
// Parses one --pair argument; InputError("--pair", ...) naming what is wrong.
std::vector<PairValue> ParsePairArgument(const std::string& arg);

// LIGGGHTS wants primes above 10000 as random seeds, a different one per fix: the first prime
// from 15485863 + 1000 k on (every deck this project writes takes its k-th seed from here).
long LiggghtsSeedPrime(int k);

struct ExportOptions {
  // Values that win over the card and over the rule (the provenance says `given`).
  std::vector<PairValue> pairs;
  // Material name → role in the furnace analysis (ore | coke | wall | other). Default: wall for
  // a material without a shape, coke when the name contains "coke", ore when it contains
  // "pellet", "sinter" or "ore", else other.
  std::map<std::string, std::string> roles;
  // The rule for an unlike pair of two particle materials that neither the card nor --pair
  // gives: each value the mean of the two like pairs. false: such a pair is an error.
  bool derive_unlike_pairs = true;
  // The recommended time step as a fraction of the smallest Rayleigh time: by default the step
  // the heap calibration ran at (sim::SimOptions), so the exported set acts as it was fitted.
  double rayleigh_fraction = 0.15;
  // A diagnosis of the session the card came from (`burdencal diagnose`'s diagnosis.json and its
  // card.json, read from `diagnosis_file`'s folder), or null. Its verdict and every value it
  // measured beyond the card (provenance `diagnosed`, e.g. μk < μs) are listed in README.txt and
  // in the json and HDF5 exports, each with what LIGGGHTS 3.8 does instead. The exported values
  // stay the card's: the card is what was validated.
  nlohmann::json diagnosis, diagnosis_card;
  std::string diagnosis_file;

  bool IsValid(std::string* error) const;
};

// The completed card.
struct ExportCard {
  std::string file;                      // the card's path (errors, provenance)
  nlohmann::json card;                   // burdencal.card/1: every pair, provenance per value
  std::vector<std::string> types;        // material name of atom type k + 1
  std::vector<std::string> roles;        // role of atom type k + 1
  std::vector<bool> particle;            // atom type k + 1 is a particle material (not a wall)
  std::vector<std::string> completed;    // "pairs.A-B": pairs the card did not have
  std::vector<std::string> unsupported;  // what LIGGGHTS 3.8 cannot express, and what is used
  bool cohesion = false;                 // some pair has a cohesion energy density
  double rayleigh_time_s = 0, dt_s = 0;  // smallest Rayleigh time, recommended step
  std::string dt_from;                   // the particle (material, radius) that sets it
  // The session's diagnosis (ExportOptions::diagnosis): `file`, `verdict`, `cause`,
  // `beyond_card` (each `key`, `value`, `u`, `cause`, `law`, `liggghts`); null without one.
  nlohmann::json diagnosis;

  sim::MaterialCard Card() const { return sim::MaterialCard::FromJson(card, file); }
  int TypeOf(const std::string& material) const;  // 1-based; InputError when absent
};

// Validates `card` (sim::MaterialCard's rules) and completes it. InputError naming `file` and
// the field: a missing like pair or particle–wall pair, a --pair of an unknown material, …
ExportCard PrepareExport(const nlohmann::json& card, const std::string& file,
                         const ExportOptions& options);

// The LIGGGHTS include: `fix property/global` for every material property and pair matrix,
// the model strings as variables (bc_pair_model, bc_wall_model), `pair_style` and
// `pair_coeff`, the type numbers (bc_type_NAME) and the recommended step (bc_dt).
std::string LiggghtsMaterialsInclude(const ExportCard& e);
// One particle template and discrete distribution per particle material (bc_pts_NAME,
// bc_pdd_NAME): `particletemplate/sphere`, or `particletemplate/multisphere` with our DEM's
// clump spheres, with volume and sphericity in a comment.
std::string LiggghtsTemplates(const ExportCard& e);
// types.json: material → type, and per type {material, role, density_kgm3, shape, volume_m3}.
nlohmann::json TypesJson(const ExportCard& e);
// DIR/materials.in, templates.in, types.json and README.txt; returns the paths written.
std::vector<std::string> WriteLiggghtsExport(const ExportCard& e, const std::string& dir);

// The card with uncertainty and provenance per value (`values`), the type numbering, the
// recommended step, the card's `scope` (particle sizes, heaps, speeds) and `reproduce`.
nlohmann::json ExportJson(const ExportCard& e);
// The same content as HDF5: root attributes, /materials/NAME and /pairs/A-B groups with
// attributes, /matrices (type × type datasets), /types, /clumps/NAME spheres, /export_json.
void WriteHdf5Export(const ExportCard& e, const std::string& path);

}  // namespace burdencal::calib
