// LIGGGHTS 3.8 input decks equivalent to our scenarios (the cross-check and the export).
//
// The deck uses the same contact forms (gran model hertz tangential history rolling_friction
// epsd2), the same materials and pair values from the card (atom type 1: the particle
// material, type 2: the surface material), the same time step, and prints the particle's
// t, z, vz every step to `traj.txt`, which ReadLiggghtsDrop parses into impacts exactly as our
// engine reports them (velocity at the last step before contact and the first step after).
#pragma once

#include <string>

#include "burdencal/sim/scenarios.h"

namespace burdencal::sim {

// Writes DIR/in.drop; returns its path.
std::string WriteLiggghtsDropDeck(const MaterialCard& card, const ScenarioOptions& o, double height_m,
                                  double dt_s, double duration_s, const std::string& dir);

// Parses DIR/traj.txt written by that deck.
DropResult ReadLiggghtsDrop(const std::string& dir, double radius_m);

}  // namespace burdencal::sim
