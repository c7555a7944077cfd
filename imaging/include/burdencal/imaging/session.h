// A lab session: a folder with manifest.json naming each experiment, its media and metadata
// (DESIGN.md, "Data contracts"). RunSession measures every experiment with the same operators
// as `burdencal measure`, combines repeats per material pair, and returns the results plus a
// partial material card (burdencal.card/1) whose values carry their provenance.
//
// manifest.json (format "burdencal.session/1"):
//   {"format": "burdencal.session/1", "name": "...", "protocol": "...",
//    "experiments": [
//      {"id": "drop/p-s-01", "type": "drop", "media": "drop1.mp4", "fps": 800, "mm_per_px": 0.5,
//       "pair": "pellet-steel", "height_m": 1.0, "diameter_mm": 14},
//      {"id": "roll/p-p-01", "type": "roll", ..., "diameter_mm": 14, "slope_deg": 30},
//      {"id": "tilt/p-p-01", "type": "tilt", "media": "...", "fps": 100, "pair": "pellet-pellet"},
//      {"id": "heap/p-01", "type": "heap", "media": "heap.jpg", "mm_per_px": 0.5, "material":
//      "pellet"}]}
// A heap photo may also give "roi": [x, y, width, height] (px), "polarity" ("dark" | "light" |
// "auto") and "flank" ("both" | "left" | "right"), as `measure heap`'s options.
// Repeats of one quantity are combined as their mean, with u = the standard error of the mean
// when there are several repeats (their scatter), or the fit uncertainty of the single run.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "burdencal/imaging/heap.h"

namespace burdencal::imaging {

// Throws InputError naming manifest.json and the field for a malformed manifest; a failing
// experiment is reported in its entry ("error") and does not stop the others.
nlohmann::json RunSession(const std::string& session_dir);

// A positive number of experiment `id` in a manifest (`file`): InputError naming the file, the
// experiment and the field when it is missing, not a number, or not positive. Shared by every
// reader of manifest.json (the session runner, the diagnosis).
double ManifestNumber(const nlohmann::json& experiment, const char* key, const std::string& file,
                      const std::string& id);

// The photo options of heap experiment `id` (mm_per_px, roi, polarity, flank,
// camera_elevation_deg), each checked with an InputError naming the file, the experiment and the
// field.
HeapOptions HeapPhotoOptions(const nlohmann::json& experiment, const std::string& file,
                             const std::string& id);

}  // namespace burdencal::imaging
