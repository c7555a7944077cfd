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
    {
      const double zero = 0;
      mat.air_drag_per_m = Get(m, path, "air_drag_per_m", 0, 100, false, file, &zero);
    }
    if (m.contains("shape")) {
      const auto& s = m["shape"];
      mat.shape = s.value("kind", "sphere");
      if (mat.shape != "sphere" && mat.shape != "cylinder" && mat.shape != "cone" &&
          mat.shape != "clump")
        throw InputError(file, path + ".shape.kind must be sphere, cylinder, cone or clump");
      const double zero = 0;
      mat.diameter_m = Get(s, path + ".shape", "diameter_m", 0, 10, false, file, &zero);
      if (mat.shape == "cylinder" || mat.shape == "cone") {
        if (!(mat.diameter_m > 0))
          throw InputError(file,
                           path + ".shape.diameter_m is missing (needed by a " + mat.shape + ")");
        const double h = mat.diameter_m * 10.0 / 14.0;
        mat.height_m = Get(s, path + ".shape", "height_m", 0, 10, true, file, &h);
        const double n = mat.shape == "cylinder" ? 18 : 20;
        mat.n_spheres =
            static_cast<int>(Get(s, path + ".shape", "n_spheres", 1, 1000, false, file, &n));
      }
      if (s.contains("size_distribution")) {
        const std::string at = path + ".shape.size_distribution";
        const auto& dist = s["size_distribution"];
        if (mat.shape != "sphere")
          throw InputError(file, at + " is for spheres only (a clump has one template)");
        if (!dist.is_array() || dist.empty() || dist.size() > 64)
          throw InputError(file, at + " must be a list of 1 to 64 classes {\"diameter_m\": d, "
                                      "\"mass_fraction\": f}");
        double sum = 0, mass_mean = 0;
        for (size_t k = 0; k < dist.size(); ++k) {
          const std::string ck = fmt::format("{}[{}]", at, k);
          if (!dist[k].is_object()) throw InputError(file, ck + " must be an object");
          const double d = Get(dist[k], ck, "diameter_m", 0, 10, true, file);
          const double f = Get(dist[k], ck, "mass_fraction", 0, 1, true, file);
          for (const auto& [d0, f0] : mat.size_classes)
            if (d0 == d)
              throw InputError(file, fmt::format("{}: diameter {} appears twice", ck, d));
          mat.size_classes.emplace_back(d, f);
          sum += f, mass_mean += f * d;
        }
        if (std::abs(sum - 1) > 1e-3)
          throw InputError(file,
                           fmt::format("{}: the mass fractions sum to {:.6g}, not 1", at, sum));
        for (auto& [d, f] : mat.size_classes) f /= sum;
        if (!(mat.diameter_m > 0)) mat.diameter_m = mass_mean / sum;
      }
      if (mat.shape == "clump") {
        if (!s.contains("spheres") || !s["spheres"].is_array() || s["spheres"].empty())
          throw InputError(file, path + ".shape.spheres must be a non-empty list of [x, y, z, r]");
        for (size_t k = 0; k < s["spheres"].size(); ++k) {
          const auto& q = s["spheres"][k];
          const std::string at = fmt::format("{}.shape.spheres[{}]", path, k);
          if (!q.is_array() || q.size() != 4 || !q[0].is_number() || !q[1].is_number() ||
              !q[2].is_number() || !q[3].is_number())
            throw InputError(file, at + " must be [x_m, y_m, z_m, radius_m]");
          std::array<double, 4> v{q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                  q[3].get<double>()};
          if (!(v[3] > 0 && v[3] < 10) || !std::isfinite(v[0] + v[1] + v[2]))
            throw InputError(file, at + ": radius must be in (0, 10) m and centres finite");
          mat.clump_spheres.push_back(v);
        }
        if (!(mat.diameter_m > 0)) {
          double ext = 0;
          for (const auto& v : mat.clump_spheres)
            ext = std::max(ext, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + v[3]);
          mat.diameter_m = 2 * ext;
        }
      }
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
      pp.kinetic_friction =
          Get(p, path, "kinetic_friction", 0, pp.static_friction, false, file, &pp.static_friction);
      const double zero = 0;
      pp.rolling_friction = Get(p, path, "rolling_friction", 0, 10, false, file, &zero);
      pp.cohesion_energy_density_jm3 =
          Get(p, path, "cohesion_energy_density_jm3", 0, 1e9, false, file, &zero);
      pp.rolling_damping_per_s = Get(p, path, "rolling_damping_per_s", 0, 1e4, false, file, &zero);
      pp.restitution_velocity_exponent =
          Get(p, path, "restitution_velocity_exponent", -0.5, 0.5, false, file, &zero);
      // The law scales the pair's dashpot, so there must be one (e < 1) to scale.
      if (pp.restitution_velocity_exponent != 0 && !(pp.restitution < 1))
        throw InputError(file, path + ".restitution_velocity_exponent needs restitution < 1");
      card.pairs_[{std::min(a, b), std::max(a, b)}] = pp;
    }
  }
  return card;
}

std::vector<double> Material::SizeClassNumberFractions() const {
  std::vector<double> n;
  double sum = 0;
  for (const auto& [d, f] : size_classes) n.push_back(f / (d * d * d)), sum += n.back();
  for (double& v : n) v /= sum;
  return n;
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
