// Burden-charging decks for LIGGGHTS in the spirit of the thesis's Table 6 (§4.3; issue #13,
// `burdencal export CARD --template slot-throat|sector-throat`): a 2D slot (a full throat
// diameter, 0.1 m wide) or a 3D 60° sector of the throat, charged with alternating coke and ore
// layers from a chute at the charging matrix's angles, the bottom lowered after each layer to
// keep the stockline (uniform descent), or particles deleted in radial boxes at the bottom with
// the centre faster or slower than the wall (Vc > Vw, Vc < Vw; Fig. 43). Materials come from the
// exported include; the particles are spheres (the thesis's Table 6 runs use spheres with fitted
// rolling friction as the shape proxy).
//
// The chute: its tip is at `chute_length` × sin(angle) from the axis, `stockline` + 0.1 m × scale
// above the bottom's start; particles leave it along the chute at `chute_speed_mps`. A ring of a
// layer gets an equal share of the layer's particles; a slot ring throws alternately to both
// sides of the axis, a sector ring into the middle of the sector. The layer's particle count
// is its thickness × cross-section × 0.6 (solid fraction) / the particle volume.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "burdencal/calib/export.h"

namespace burdencal::calib {

// "C:34,32,30;O:33,31": each group a layer of C (coke) or O (ore) with its chute angles
// (degrees from the vertical); the groups alternate in order until `layers` are charged.
struct ChargingMatrix {
  struct Layer {
    char role;  // 'C' or 'O'
    std::vector<double> angles_deg;
  };
  std::vector<Layer> layers;
};
ChargingMatrix ParseChargingMatrix(const std::string& text);  // InputError("--matrix", ...)

struct FurnaceDeckOptions {
  std::string kind = "sector-throat";  // slot-throat | sector-throat
  double radius_m = 2.0;               // throat radius before scaling
  double scale = 1.0;                  // lengths (radius, layer, chute, stockline) × scale
  double slot_width_m = 0.1;           // slot: width (not scaled: it is in particle sizes)
  double sector_deg = 60;
  std::string matrix = "C:34,32,30;O:33,31";
  int layers = 4;
  double layer_thickness_m = 0.2;   // before scaling
  std::string descent = "uniform";  // uniform | center-fast | wall-fast
  double descent_ratio = 2.0;       // Vc/Vw (center-fast) or Vw/Vc (wall-fast)
  std::string ore, coke, wall;      // materials; empty: the card's first of each role
  double chute_speed_mps = 2.0;
  bool IsValid(std::string* error) const;
};

// Writes DIR/in.furnace (and its STL meshes) that includes DIR/materials.in and
// DIR/templates.in (written beside it from `card`); LIGGGHTS writes DIR/final.dump (id type x y
// z radius) at the end, and DIR/layer_K.dump after each layer. Returns the deck's path.
std::string WriteFurnaceDeck(const ExportCard& card, const FurnaceDeckOptions& options,
                             const std::string& dir);

}  // namespace burdencal::calib
