// Material card parsing and validation: see card.h.
#include "burdencal/sim/card.h"

#include <cmath>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::sim {

namespace {
double Get(const nlohmann::json& obj, const std::string& path, const char* key, double lo,
           double hi, bool lo_open, const std::string& file, const double* def = nullptr) {
  if (!obj.contains(key)) {
    if (def) return *def;
    throw InputError(file, fmt::format("{}.{} is missing", path, key));
  }
  if (!obj.at(key).is_number())
    throw InputError(file, fmt::format("{}.{} must be a number", path, key));
  const double v = obj.at(key).get<double>();
  const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && v <= hi;
  if (!ok)
    throw InputError(file, fmt::format("{}.{} = {} is outside {}{}, {}]", path, key, v,
                                       lo_open ? "(" : "[", lo, hi));
  return v;
}
}  // namespace

MaterialCard MaterialCard::FromJson(const nlohmann::json& j, const std::string& file) {
  MaterialCard card;
  card.file_ = file;
  if (!j.is_object() || j.value("format", "") != "burdencal.card/1")
    throw InputError(file, "format must be \"burdencal.card/1\"");
  if (!j.contains("materials") || !j["materials"].is_object() || j["materials"].empty())
    throw InputError(file, "materials must be a non-empty object");
  for (const auto& [name, m] : j["materials"].items()) {
    const std::string path = "materials." + name;
    if (name.find('-') != std::string::npos)
      throw InputError(file, path + ": material names may not contain '-' (it joins pair keys)");
    Material mat;
    mat.name = name;
    mat.density_kgm3 = Get(m, path, "density_kgm3", 0, 1e5, true, file);
    mat.youngs_modulus_pa = Get(m, path, "youngs_modulus_pa", 0, 1e13, true, file);
    mat.poisson_ratio = Get(m, path, "poisson_ratio", -1, 0.5, true, file);
    if (m.contains("shape")) {
      const auto& s = m["shape"];
      mat.shape = s.value("kind", "sphere");
      if (mat.shape != "sphere" && mat.shape != "cylinder" && mat.shape != "cone" &&
          mat.shape != "clump")
        throw InputError(file, path + ".shape.kind must be sphere, cylinder, cone or clump");
      const double zero = 0;
      mat.diameter_m = Get(s, path + ".shape", "diameter_m", 0, 10, false, file, &zero);
    }
    card.materials_.push_back(mat);
  }
  if (j.contains("pairs")) {
    for (const auto& [key, p] : j["pairs"].items()) {
      const std::string path = "pairs." + key;
      const auto dash = key.find('-');
      if (dash == std::string::npos) throw InputError(file, path + ": pair key must be A-B");
      const int a = card.MaterialIndex(key.substr(0, dash), path);
      const int b = card.MaterialIndex(key.substr(dash + 1), path);
      PairParameters pp;
      pp.restitution = Get(p, path, "restitution", 0, 1, true, file);
      pp.static_friction = Get(p, path, "static_friction", 0, 10, false, file);
      const double zero = 0;
      pp.rolling_friction = Get(p, path, "rolling_friction", 0, 10, false, file, &zero);
      pp.cohesion_energy_density_jm3 =
          Get(p, path, "cohesion_energy_density_jm3", 0, 1e9, false, file, &zero);
      card.pairs_[{std::min(a, b), std::max(a, b)}] = pp;
    }
  }
  return card;
}

MaterialCard MaterialCard::Load(const std::string& path) {
  return FromJson(io::ReadJsonFile(path), path);
}

int MaterialCard::MaterialIndex(const std::string& name, const std::string& context) const {
  for (size_t i = 0; i < materials_.size(); ++i)
    if (materials_[i].name == name) return static_cast<int>(i);
  throw InputError(file_, fmt::format("{}: unknown material '{}'", context, name));
}

const PairParameters& MaterialCard::Pair(int a, int b) const {
  const auto it = pairs_.find({std::min(a, b), std::max(a, b)});
  if (it == pairs_.end())
    throw InputError(file_,
                     fmt::format("pairs.{}-{} is missing", materials_[a].name, materials_[b].name));
  return it->second;
}

}  // namespace burdencal::sim
