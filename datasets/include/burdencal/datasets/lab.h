// The virtual lab: renders the four thesis experiments from physics with known truth.
//
// Each Synth* function reads a truth specification (the JSON given to `burdencal synth --truth`;
// every field has a default, see docs/virtual-lab.md), integrates the physics, renders the
// media with the virtual camera (camera.h) into `out_dir`, and writes `out_dir/truth.json`: the
// specification completed with its defaults plus the derived truth (impact velocities, onset
// time, ...) and the name of the media file. `spec_file` only names the source in errors.
//   drop: ball released from rest at height_m above a particle plate; gravity, optional
//         quadratic air drag, restitution per impact (optionally velocity-dependent).
//   roll: sphere rolling from rest down a slope with rolling resistance μr:
//         a = g (sin θ − μr cos θ) / (1 + I/(m r²)); `bench_z_m` (< 0) adds the level bench
//         the slope stands on, its top edge at that height across the frame.
//   tilt: particle plate on a plane tilting at a constant rate: stick until tan θ = μs, then
//         slide with kinetic friction μk; `base_z_m` (< −0.013) adds the fixed base below the
//         hinge, its top edge at that height across the frame.
//   heap: still photo of a conical heap with particle-scale roughness, rounded apex, concave
//         foot, optional left/right asymmetry, on a table, seen by a slightly rotated camera.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace burdencal::datasets {

nlohmann::json SynthDrop(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& spec_file = "truth");
nlohmann::json SynthRoll(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& spec_file = "truth");
nlohmann::json SynthTilt(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& spec_file = "truth");
nlohmann::json SynthHeap(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& spec_file = "truth");
// A GranuDrum-style averaged photo of a rotating drum: the free surface an S-curve of known
// angle at the drum's centre and fill fraction (docs/virtual-lab.md).
nlohmann::json SynthDrum(const nlohmann::json& spec, const std::string& out_dir,
                         const std::string& spec_file = "truth");

// A whole lab session (drops at several heights, rolls on several slopes, tilts) for one
// material, with at most one effect hidden in the generator's physics: `hidden` is "none", one
// of SessionEffects(), or "random" (the seed picks one, or none). Writes manifest.json and the
// media, and what was hidden to truth.json and .truth/ (docs/virtual-lab.md). `cache_dir`, when
// given, keeps every rendered clip by a hash of its specification and copies it on reuse.
nlohmann::json SynthSession(const nlohmann::json& spec, const std::string& out_dir,
                            const std::string& spec_file = "truth",
                            const std::string& cache_dir = "");
// The effects a virtual session can hide (the diagnosis's cause names).
const std::vector<std::string>& SessionEffects();
// The effect a session hides: `hidden` as given ("none" or one of `effects`), or for "random"
// one of `effects` or none, picked uniformly by the seed (`stream` keeps the picks of different
// kinds of session apart). Any other name is an InputError naming `file` and the field.
std::string HiddenEffect(const std::string& hidden, uint64_t seed, uint64_t stream,
                         const std::vector<std::string>& effects, const std::string& file);

// Dispatches on the experiment name ("drop", "roll", "tilt", "heap", "session").
nlohmann::json Synth(const std::string& experiment, const nlohmann::json& spec,
                     const std::string& out_dir, const std::string& spec_file);

}  // namespace burdencal::datasets
