// A virtual heap session for the diagnosis's heap causes (issue #12): photos of our DEM's heaps
// with at most one heap effect hidden in the card that made them, the heap side of the virtual
// lab's SynthSession (datasets/lab.h builds the clips, which need no DEM).
//
// The session: 14 mm pellets (3990 kg/m³, Y 5e7 Pa, ν 0.24) poured from the default funnel onto
// a steel table, side views of `repeats` (3) heaps of 300 pellets and as many of 600 (a 14 mm
// sphere spans 12 px), every pair's restitution 0.42, static friction 0.4 and rolling friction 0.2,
// all of them `known` in the manifest: a complete card, so the heaps validate it and the
// diagnosis's heap candidates are what is left to explain a miss. Hidden, picked by `hidden`:
//   cohesion       an SJKR cohesion energy density of 3.5e5 × strength J/m³ between pellets
//                  (LIGGGHTS's cohesion sjkr; 1.25 k_W, which lifts a 300-pellet heap from ~9°
//                  to 12–16°; 7e5 jams the default funnel);
//   wall_friction  the pellets' static friction on the table 0.4 − 0.15 × strength (0.25 at
//                  strength 1 flattens a 300-pellet heap from 10.2° to 6.7°, a 600 from 14.7° to
//                  8.4°; docs/cli.md, "Wall friction from heaps of two sizes");
//   size_distribution  pellets spread in size about 14 mm (SizeDistributionOfWidth, width
//                  0.25 × strength), in weighed samples: its own defaults are `sizes` [3000],
//                  `beakers` and `weighed` true (a 300-pellet heap is lower than the bottom
//                  box, whose porosity then reads the heap's height, not its packing) and
//                  `beaker_boxes` [0, 1];
//   none           the card's own physics (a control).
// `random` lets the seed pick cohesion, wall_friction or none, uniformly (a size distribution
// only when named). The fillings' seeds are 100 × seed + k (k the photo), so a seed repeats bit
// for bit at a fixed thread count.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::calib {

// The effects a virtual heap session can hide (the diagnosis's cause names) that `random`
// picks among.
const std::vector<std::string>& HeapSessionEffects();
// Every effect a spec may name: HeapSessionEffects() and size_distribution, hidden only when
// named (it needs heaps of its own).
const std::vector<std::string>& HeapSessionNamedEffects();

// Spec fields (each optional): seed (1), hidden ("none" | an effect | "random"), strength (1),
// threads (2, the DEM heaps' threads), repeats (3, photos per size, 1–5; with 2 the heap
// benchmark names fewer cohesions, docs/cli.md), engine ("ours" | "liggghts": each filling, time
// step and step count of our heap run again by LIGGGHTS from our deck, whose heap is the one
// photographed; LIGGGHTS failing is an EngineError), np (2, LIGGGHTS's MPI ranks; 1 runs it
// serially), sizes ([300, 600]: the particle counts, `repeats` photos each), beakers (false:
// each photo's experiment gives its heap's bottom porosity, the mean of beakers at the boxes
// `beaker_boxes` along the bottom line, each read with a drainage error of sd 0.005),
// beaker_boxes ([0], the box at the axis; [0, 1] for a size distribution), weighed (false: each
// experiment gives `mass_kg`, the mass of its count of 14 mm pellets, instead of `n_particles`).
// Writes OUT/manifest.json, OUT/heap-K/heap.png and OUT/truth.json (the spec completed, the hidden
// effect and the hidden pair values, each heap's count and filling seed); returns that truth. A bad
// field is an InputError naming `spec_file` and the field.
nlohmann::json SynthHeapSession(const nlohmann::json& spec, const std::string& out_dir,
                                const std::string& spec_file = "truth");

}  // namespace burdencal::calib
