// A whole virtual lab session with one effect hidden (issue #12): see lab.h.
//
// The base physics is the one our DEM and the measurements assume (constant restitution, no
// air drag, sliding friction equal to μs, a constant rolling resistance); the hidden effect is
// one nested extension of it, switched on in the generator's own physics (lab_drop.cpp,
// lab_roll.cpp, lab_tilt.cpp), never in a measurement's formula. The session is what a lab
// would hand over: manifest.json and the media. What was hidden goes to truth.json and to
// .truth/, which a diagnosis must not read (the tests delete both before diagnosing).
#include <fmt/ranges.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "burdencal/datasets/lab.h"
#include "burdencal/io/atomic_file.h"
#include "lab_common.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::datasets {

using detail::Field;

const std::vector<std::string>& SessionEffects() {
  static const std::vector<std::string> names = {"velocity_dependent_restitution", "air_drag",
                                                 "kinetic_friction", "rolling_damping"};
  return names;
}

namespace {

// FNV-1a: a stable key for the render cache (std::hash may differ between builds).
uint64_t Fnv1a(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::vector<double> NumberList(const json& spec, const char* key, std::vector<double> def,
                               double lo, double hi, const std::string& file) {
  if (!spec.contains(key)) return def;
  const json& v = spec.at(key);
  if (!v.is_array() || v.empty())
    throw InputError(file, fmt::format("field '{}' must be a non-empty list of numbers", key));
  std::vector<double> out;
  for (const auto& x : v) {
    if (!x.is_number() || x.get<double>() < lo || x.get<double>() > hi)
      throw InputError(
          file, fmt::format("field '{}' holds {} (numbers in [{}, {}])", key, x.dump(), lo, hi));
    out.push_back(x.get<double>());
  }
  return out;
}

// A light camera for sessions of many clips: 2×2 supersampling and 3 instants per exposure
// instead of 4×4 and 6 (the measurements' accuracy tests use the full camera).
json FastCamera(const json& base) {
  json c = base;
  c["supersample"] = 2;
  c["time_samples"] = 3;
  return c;
}

}  // namespace

std::string HiddenEffect(const std::string& hidden, uint64_t seed, uint64_t stream,
                         const std::vector<std::string>& effects, const std::string& file) {
  if (hidden == "random") {
    std::mt19937_64 pick(seed * 0x9E3779B97F4A7C15ull + stream);
    const size_t k = pick() % (effects.size() + 1);
    return k < effects.size() ? effects[k] : "none";
  }
  if (hidden != "none" && std::find(effects.begin(), effects.end(), hidden) == effects.end())
    throw InputError(file, fmt::format("field 'hidden' = '{}' is not none, random, {}", hidden,
                                       fmt::join(effects, ", ")));
  return hidden;
}

json SynthSession(const json& spec, const std::string& out_dir, const std::string& file,
                  const std::string& cache_dir) {
  if (!spec.is_object()) throw InputError(file, "truth specification must be a JSON object");
  const auto seed = static_cast<uint64_t>(Field(spec, "seed", 1, 0, 1e15, file));
  const double strength = Field(spec, "strength", 1.0, 0.0, 100.0, file);
  const std::string hidden =
      HiddenEffect(spec.value("hidden", std::string("none")), seed, 17, SessionEffects(), file);
  const std::string material = spec.value("material", std::string("pellet"));
  const double diameter = Field(spec, "diameter_m", 0.014, 0.004, 0.05, file);
  const double cor = Field(spec, "cor", 0.6, 0.1, 0.95, file);
  const double mu_r = Field(spec, "mu_r", 0.1, 0.0, 0.4, file);
  const double mu_s = Field(spec, "mu_s", 0.5, 0.1, 1.0, file);
  const auto heights = NumberList(spec, "drop_heights_m", {0.15, 0.35}, 0.02, 0.6, file);
  const auto slopes = NumberList(spec, "roll_slopes_deg", {15, 30}, 5, 60, file);
  const int drop_repeats = static_cast<int>(Field(spec, "drop_repeats", 2, 1, 10, file));
  const int roll_repeats = static_cast<int>(Field(spec, "roll_repeats", 2, 1, 10, file));
  const int tilt_repeats = static_cast<int>(Field(spec, "tilt_repeats", 2, 0, 10, file));
  const bool fast = spec.value("fast_camera", true);
  // Effect strengths at strength 1: each resolved by the session's default experiments.
  const double p_cor = hidden == "velocity_dependent_restitution" ? 0.03 * strength : 0.0;
  const double drag = hidden == "air_drag" ? 0.05 * strength : 0.0;
  const double dmu = hidden == "kinetic_friction" ? 0.05 * strength : 0.0;
  const double damping = hidden == "rolling_damping" ? 0.6 * strength : 0.0;
  if (dmu >= mu_s) throw InputError(file, "field 'strength': μs − μk would be below 0");

  fs::create_directories(out_dir);
  const fs::path truth_dir = fs::path(out_dir) / ".truth";
  fs::create_directories(truth_dir);
  const std::string pair = material + "-" + material;
  json experiments = json::array(), truths = json::object();
  int index = 0;
  auto render = [&](const std::string& kind, const std::string& id, json one) {
    one["seed"] = seed * 1000 + static_cast<uint64_t>(index++);
    const std::string folder = id.substr(0, id.find('/')) + "-" + id.substr(id.find('/') + 1);
    const fs::path dir = fs::path(out_dir) / folder;
    const std::string key = fmt::format("{}-{:016x}", kind, Fnv1a(kind + one.dump()));
    const fs::path cached = cache_dir.empty() ? fs::path() : fs::path(cache_dir) / key;
    json truth;
    if (!cache_dir.empty() && fs::exists(cached / "truth.json")) {
      fs::create_directories(dir);
      truth = io::ReadJsonFile(cached / "truth.json");
      fs::copy_file(cached / truth["media"].get<std::string>(),
                    dir / truth["media"].get<std::string>(), fs::copy_options::overwrite_existing);
    } else {
      truth = Synth(kind, one, dir.string(), file);
      if (!cache_dir.empty()) {
        const fs::path tmp = fs::path(cache_dir) / (key + ".tmp");
        fs::create_directories(tmp);
        fs::copy_file(dir / truth["media"].get<std::string>(),
                      tmp / truth["media"].get<std::string>(),
                      fs::copy_options::overwrite_existing);
        io::WriteJsonAtomic(tmp / "truth.json", truth);
        std::error_code ec;
        fs::rename(tmp, cached, ec);  // another builder may have won the race: keep its copy
        if (ec) fs::remove_all(tmp);
      }
      fs::remove(dir / "truth.json");
    }
    io::WriteJsonAtomic(truth_dir / (folder + ".json"), truth);
    truths[id] = truth;
    return fmt::format("{}/{}", folder, truth["media"].get<std::string>());
  };

  for (size_t h = 0; h < heights.size(); ++h)
    for (int r = 0; r < drop_repeats; ++r) {
      const std::string id = fmt::format("drop/{}-h{:02d}-{}", material, h + 1, r + 1);
      json one = {{"height_m", heights[h]},
                  {"diameter_m", diameter},
                  {"cor", cor},
                  {"cor_velocity_exponent", p_cor},
                  {"drag_per_m", drag},
                  {"vx_mps", 0.004 * (r + 1)},
                  {"frames", 500}};
      if (fast) one["camera"] = FastCamera(json::object());
      const std::string media = render("drop", id, one);
      experiments.push_back({{"id", id},
                             {"type", "drop"},
                             {"media", media},
                             {"fps", 800},
                             {"mm_per_px", 0.5},
                             {"pair", pair},
                             {"height_m", heights[h]},
                             {"diameter_mm", diameter * 1000}});
    }
  for (size_t s = 0; s < slopes.size(); ++s)
    for (int r = 0; r < roll_repeats; ++r) {
      const std::string id = fmt::format("roll/{}-s{:02d}-{}", material, s + 1, r + 1);
      json one = {{"slope_deg", slopes[s]},
                  {"mu_r", mu_r},
                  {"diameter_m", diameter},
                  {"rolling_damping_per_s", damping},
                  {"frames", 300}};
      if (fast) one["camera"] = FastCamera(json::object());
      const std::string media = render("roll", id, one);
      experiments.push_back({{"id", id},
                             {"type", "roll"},
                             {"media", media},
                             {"fps", 800},
                             {"mm_per_px", 0.5},
                             {"pair", pair},
                             {"slope_deg", slopes[s]},
                             {"diameter_mm", diameter * 1000}});
    }
  for (int r = 0; r < tilt_repeats; ++r) {
    const std::string id = fmt::format("tilt/{}-{}", material, r + 1);
    json one = {{"mu_s", mu_s}, {"mu_k", mu_s - dmu}, {"tilt_rate_deg_s", 4.0}};
    one["start_deg"] = std::atan(mu_s) * kDegPerRad - 1.5;
    if (fast) one["camera"] = {{"supersample", 2}, {"time_samples", 1}};
    const std::string media = render("tilt", id, one);
    experiments.push_back({{"id", id},
                           {"type", "tilt"},
                           {"media", media},
                           {"fps", 100},
                           {"mm_per_px", 1.0},
                           {"pair", pair}});
  }
  const json manifest = {{"format", "burdencal.session/1"},
                         {"name", fmt::format("virtual session {}", seed)},
                         {"protocol", "virtual lab (burdencal synth session)"},
                         {"experiments", experiments}};
  io::WriteJsonAtomic(fs::path(out_dir) / "manifest.json", manifest);
  json truth = spec;
  truth["experiment"] = "session";
  truth["hidden"] = hidden;
  truth["strength"] = strength;
  truth["parameters"] = {{"cor_velocity_exponent", p_cor},
                         {"drag_per_m", drag},
                         {"static_minus_kinetic_friction", dmu},
                         {"rolling_damping_per_s", damping}};
  truth["experiments"] = truths;
  truth["media"] = "manifest.json";
  io::WriteJsonAtomic(fs::path(out_dir) / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::datasets
