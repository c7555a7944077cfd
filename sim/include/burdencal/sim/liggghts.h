// LIGGGHTS 3.8 input decks equivalent to our scenarios (the cross-check and the export).
//
// The deck uses the same contact forms (gran model hertz tangential history rolling_friction
// epsd2), the same materials and pair values from the card (atom type 1: the particle
// material, type 2: the surface material), the same time step, and prints the particle's
// t, z, vz every step to `traj.txt`, which ReadLiggghtsDrop parses into impacts exactly as our
// engine reports them (velocity at the last step before contact and the first step after).
#pragma once

#include <string>
#include <vector>

#include "burdencal/sim/scenarios.h"

namespace burdencal::sim {

// What the card gives the particle that LIGGGHTS 3.8's gran models cannot express, one line each
// with the nearest equivalent the decks use: μk < μs (sliding friction μs), e(v) (the constant e
// at 1 m/s), a viscous rolling torque (EPSD2 alone), air drag (none). Every deck lists them in
// comments; empty when the decks are exact.
std::vector<std::string> LiggghtsCannotExpress(const MaterialCard& card, const ScenarioOptions& o);

// Writes DIR/in.drop; returns its path.
std::string WriteLiggghtsDropDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double height_m, double dt_s, double duration_s,
                                  const std::string& dir);

// Parses DIR/traj.txt written by that deck.
DropResult ReadLiggghtsDrop(const std::string& dir, double radius_m);

// The roll of SimulateRoll: the slope is the plane z = 0 with gravity tilted by slope_deg, the
// sphere starts touching it at rest; t, x, z, vx are printed at o.sample_fps to DIR/traj.txt.
// Writes DIR/in.roll.
std::string WriteLiggghtsRollDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double slope_deg, double dt_s, double duration_s,
                                  const std::string& dir);
// Parses that trajectory (s = x down the slope) and fits the acceleration as ours.
RollResult ReadLiggghtsRoll(const std::string& dir, double radius_m);

// The tilt of SimulateTilt: the plane is z = 0 and gravity turns instead (LIGGGHTS `gravity
// chute` with the angle start_deg + rate·t), the same in the quasi-static limit. The glued
// particle is integrated by `fix nve`, which moves it and never turns it (no rolling). t, x, vx
// are printed every 10 steps to DIR/traj.txt. Writes DIR/in.tilt.
std::string WriteLiggghtsTiltDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double start_deg, double rate_deg_s, double dt_s,
                                  double duration_s, const std::string& dir);
// Parses that trajectory and finds the onset as ours does (SlideOnset).
TiltResult ReadLiggghtsTilt(const std::string& dir, double start_deg, double rate_deg_s);

}  // namespace burdencal::sim

namespace burdencal::sim {

// A box bed for the side-by-side benchmark: spheres at `x` (radius r, material 0 of the card,
// at rest) between planes x = ±half, y = ±half, z = 0, run for `steps` steps of `dt_s` with
// the same contact model. Writes DIR/in.bed and DIR/bed.data; LIGGGHTS prints its loop time.
std::string WriteLiggghtsBedDeck(const MaterialCard& card, const std::vector<Vec3>& x,
                                 double radius_m, double half_m, double dt_s, long steps,
                                 const std::string& dir);

// The fixed-funnel heap of `heap` (a finished SimulateHeap): the funnel and hopper tube as an
// STL mesh (96 facets around), the table and the gate as z-planes, the same time step, the
// same settling steps before `unfix gate` and the same number of steps after. Spheres: the
// same filling, as a data file (DIR/heap.data). Clumps (cylinder, cone, clump): the template
// as `particletemplate/multisphere`, bodies moved by `fix multisphere`; LIGGGHTS fills the
// hopper itself (`fix insert/pack`, the same count in random positions and orientations, the
// tube raised to hold them at a volume fraction 0.2) and settles at least until they have
// fallen. Writes DIR/in.heap and funnel.stl; LIGGGHTS writes DIR/final.dump with the spheres
// (a clump's members) at the end.
//
// `materials`: by default the deck declares its own two atom types; a validation of an exported
// card passes the exported include instead (`burdencal export --format liggghts`), whose type
// numbering and model-string variables the deck then uses.
struct LiggghtsMaterials {
  std::string include_path;  // empty: the deck's own block (1: particle, 2: surface)
  int n_types = 2, particle_type = 1, surface_type = 2;
};
std::string WriteLiggghtsHeapDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  const HeapResult& heap, const std::string& dir,
                                  const LiggghtsMaterials& materials = {});
// The spheres of DIR/final.dump (x and radius filled).
HeapResult ReadLiggghtsHeap(const std::string& dir);

// "Loop time of T on P procs for N steps" from a LIGGGHTS log (seconds; the last run).
double LiggghtsLoopTime(const std::string& log_path);

}  // namespace burdencal::sim
