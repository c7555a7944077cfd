// Lab session runner: see session.h.
#include "burdencal/imaging/session.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "burdencal/imaging/drop.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/imaging/roll.h"
#include "burdencal/imaging/tilt.h"
#include "burdencal/imaging/tracker.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/json_fields.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::imaging {

namespace {

struct Repeats {
  std::vector<double> values, u;
  std::vector<std::string> from;
  json Combine() const {
    const size_t n = values.size();
    double mean = 0;
    for (double v : values) mean += v;
    mean /= n;
    double uu = 0;
    if (n > 1) {
      double s2 = 0;
      for (double v : values) s2 += (v - mean) * (v - mean);
      uu = std::sqrt(s2 / (n - 1) / n);
    } else {
      uu = u[0];
    }
    return {{"value", mean}, {"u", uu}, {"n", n}, {"from", from}};
  }
};

}  // namespace

double ManifestNumber(const json& e, const char* key, const std::string& file,
                      const std::string& id) {
  if (!e.contains(key) || !e.at(key).is_number())
    throw InputError(file,
                     fmt::format("experiment '{}': field '{}' missing or not a number", id, key));
  const double v = e.at(key).get<double>();
  if (!std::isfinite(v) || v <= 0)
    throw InputError(
        file, fmt::format("experiment '{}': field '{}' must be positive (got {})", id, key, v));
  return v;
}

HeapOptions HeapPhotoOptions(const json& e, const std::string& file, const std::string& id) {
  HeapOptions o;
  if (e.contains("mm_per_px")) o.mm_per_px = ManifestNumber(e, "mm_per_px", file, id);
  if (e.contains("roi")) {
    const json& r = e["roi"];
    if (!r.is_array() || r.size() != 4 ||
        !std::all_of(r.begin(), r.end(), [](const json& v) { return v.is_number_integer(); }))
      throw InputError(file, fmt::format("experiment '{}': field 'roi' must be [x, y, width, "
                                         "height] in whole pixels",
                                         id));
    o.roi_x = r[0], o.roi_y = r[1], o.roi_w = r[2], o.roi_h = r[3];
  }
  const std::string where = fmt::format("experiment '{}': ", id);
  o.polarity = io::JsonChoice(e, "polarity", {"dark", "light", "auto"}, "auto", file, where);
  o.flank = io::JsonChoice(e, "flank", {"both", "left", "right"}, "both", file, where);
  if (e.contains("camera_elevation_deg")) {
    if (!e["camera_elevation_deg"].is_number())
      throw InputError(file, fmt::format("experiment '{}': field 'camera_elevation_deg' must be a "
                                         "number (degrees above table level)",
                                         id));
    o.camera_elevation_deg = e["camera_elevation_deg"].get<double>();
  }
  std::string err;
  if (!o.IsValid(&err)) throw InputError(file, fmt::format("experiment '{}': {}", id, err));
  return o;
}

json RunSession(const std::string& dir) {
  const fs::path manifest_path = fs::path(dir) / "manifest.json";
  const std::string mf = manifest_path.string();
  const json manifest = io::ReadJsonFile(manifest_path);
  if (manifest.value("format", "") != "burdencal.session/1")
    throw InputError(mf, "field 'format' must be \"burdencal.session/1\"");
  if (!manifest.contains("experiments") || !manifest["experiments"].is_array() ||
      manifest["experiments"].empty())
    throw InputError(mf, "field 'experiments' must be a non-empty list");

  json results = json::array();
  std::map<std::string, Repeats> cor, mu_s, mu_r, angle;
  for (const auto& e : manifest["experiments"]) {
    const std::string id = e.value("id", "");
    const std::string type = e.value("type", "");
    if (id.empty()) throw InputError(mf, "an experiment lacks its 'id'");
    if (!e.contains("media") || !e["media"].is_string())
      throw InputError(mf, fmt::format("experiment '{}': field 'media' missing", id));
    const std::string media = (fs::path(dir) / e["media"].get<std::string>()).string();
    json r = {{"id", id}, {"type", type}, {"media", e["media"]}};
    try {
      if (type == "drop") {
        const Track t = TrackParticle(media, ManifestNumber(e, "fps", mf, id));
        DropOptions o;
        o.mm_per_px = ManifestNumber(e, "mm_per_px", mf, id);
        o.fit_drag = e.value("drag", false);
        o.drop_height_m = e.value("height_m", 0.0);
        const DropSummary s = MeasureDrop(t, o, media);
        r["cor"] = s.impacts[0].cor;
        r["cor_u"] = s.impacts[0].cor_u;
        r["v_in_mps"] = s.impacts[0].v_in_mps;
        r["impacts"] = s.impacts.size();
        cor[e.value("pair", "unknown")].values.push_back(s.impacts[0].cor);
        cor[e.value("pair", "unknown")].u.push_back(s.impacts[0].cor_u);
        cor[e.value("pair", "unknown")].from.push_back(id);
      } else if (type == "roll") {
        const Track t = TrackParticle(media, ManifestNumber(e, "fps", mf, id));
        RollOptions o;
        o.mm_per_px = ManifestNumber(e, "mm_per_px", mf, id);
        o.diameter_mm = ManifestNumber(e, "diameter_mm", mf, id);
        if (e.contains("slope_deg")) o.slope_deg = ManifestNumber(e, "slope_deg", mf, id);
        o.inertia_factor = e.value("inertia_factor", 0.4);
        const RollSummary s = MeasureRoll(t, o, media);
        r.update(s.ToJson());
        auto& rep = mu_r[e.value("pair", "unknown")];
        rep.values.push_back(s.mu_r), rep.u.push_back(s.mu_r_u), rep.from.push_back(id);
      } else if (type == "tilt") {
        const TiltSummary s = MeasureTilt(media, ManifestNumber(e, "fps", mf, id), {});
        r["mu_s"] = s.mu_s, r["mu_s_u"] = s.mu_s_u, r["onset_angle_deg"] = s.onset_angle_deg;
        auto& rep = mu_s[e.value("pair", "unknown")];
        rep.values.push_back(s.mu_s), rep.u.push_back(s.mu_s_u), rep.from.push_back(id);
      } else if (type == "heap") {
        const HeapSummary s = MeasureHeap(media, HeapPhotoOptions(e, mf, id));
        json hj = s.ToJson();
        hj.erase("profile_mm");
        hj.erase("profile_px");
        r.update(hj);
        auto& rep = angle[e.value("material", "unknown")];
        rep.values.push_back(s.angle_deg), rep.u.push_back(s.angle_u_deg), rep.from.push_back(id);
      } else {
        throw InputError(
            mf,
            fmt::format("experiment '{}': unknown type '{}' (drop, roll, tilt, heap)", id, type));
      }
      r["ok"] = true;
    } catch (const InputError& err) {
      if (err.file() == mf) throw;
      r["ok"] = false;
      r["error"] = err.what();
    }
    results.push_back(r);
  }
  // Partial card: pair values with provenance.
  json card = {
      {"format", "burdencal.card/1"}, {"pairs", json::object()}, {"provenance", json::object()}};
  json combined = json::object();
  auto put = [&](const std::map<std::string, Repeats>& m, const char* field, const char* kind) {
    for (const auto& [pair, rep] : m) {
      const json c = rep.Combine();
      card["pairs"][pair][field] = c["value"];
      card["provenance"][fmt::format("pairs.{}.{}", pair, field)] = {
          {"source", "measured"}, {"from", c["from"]}, {"u", c["u"]}, {"method", kind}};
      combined[pair][field] = c;
    }
  };
  put(cor, "restitution", "drop-bounce video, arc fits (burdencal measure drop)");
  put(mu_s, "static_friction",
      "tilting-plane video, back-extrapolated onset (burdencal measure tilt)");
  put(mu_r, "rolling_friction",
      "rolling-slope video, energy balance with rotation (burdencal measure roll)");
  json heaps = json::object();
  for (const auto& [mat, rep] : angle) heaps[mat] = rep.Combine();
  return {{"format", "burdencal.session-results/1"},
          {"session", manifest.value("name", dir)},
          {"experiments", results},
          {"pairs", combined},
          {"angle_of_repose_deg", heaps},
          {"card", card}};
}

}  // namespace burdencal::imaging
