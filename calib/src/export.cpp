// Card export (LIGGGHTS include, JSON, HDF5): see export.h.
#include "burdencal/calib/export.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/step_restitution.h"
#include "burdencal/sim/world.h"
#include "h5_util.h"

namespace burdencal::calib {

using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979323846;

// The pair fields of burdencal.card/1 that LIGGGHTS expresses, with their ranges (card.cpp's).
struct PairField {
  const char* key;
  double lo, hi;
  bool lo_open;
};
constexpr PairField kPairFields[] = {{"restitution", 0, 1, true},
                                     {"static_friction", 0, 10, false},
                                     {"rolling_friction", 0, 10, false},
                                     {"cohesion_energy_density_jm3", 0, 1e9, false}};
const PairField* FindPairField(const std::string& key) {
  for (const auto& f : kPairFields)
    if (key == f.key) return &f;
  return nullptr;
}

// Pair fields a later model may write (issue #12's ladder) and what LIGGGHTS 3.8 uses instead.
std::string NearestLiggghts(const std::string& key) {
  if (key.find("kinetic") != std::string::npos)
    return "LIGGGHTS 3.8 has one coefficientFriction for sticking and sliding: the static "
           "friction is exported";
  if (key.find("restitution") != std::string::npos)
    return "coefficientRestitution is a constant in LIGGGHTS 3.8: the card's restitution is "
           "exported";
  if (key.find("rolling") != std::string::npos)
    return "LIGGGHTS 3.8 exports rolling_friction epsd2 (no viscous rolling torque): the card's "
           "rolling_friction is exported";
  return "no LIGGGHTS 3.8 equivalent: not exported";
}

// What a diagnosis measured beyond the card (provenance `diagnosed` in its card), each with
// what LIGGGHTS 3.8 does instead; InputError naming the file when it is not a diagnosis.
json DiagnosisBeyondCard(const json& diagnosis, const json& card, const std::string& file) {
  if (!diagnosis.is_object() || !diagnosis.contains("verdict") || !diagnosis["verdict"].is_string())
    throw InputError(file, "field 'verdict' missing: not a burdencal diagnosis (diagnosis.json)");
  json beyond = json::array();
  if (card.is_object() && card.contains("provenance"))
    for (const auto& [path, prov] : card["provenance"].items()) {
      if (!prov.is_object() || prov.value("source", "") != "diagnosed") continue;
      // "pairs.A-B.key" or "materials.M.key": the value sits at card[group][name][key].
      const auto a = path.find('.'), b = path.rfind('.');
      if (a == std::string::npos || b == a) continue;
      const std::string group = path.substr(0, a), name = path.substr(a + 1, b - a - 1),
                        key = path.substr(b + 1);
      if (!card.contains(group) || !card[group].contains(name) ||
          !card[group][name].contains(key) || !card[group][name][key].is_number())
        throw InputError(file, fmt::format("'{}' has a provenance but no value", path));
      const bool expressed = group == "pairs" && FindPairField(key) != nullptr;
      beyond.push_back(
          {{"key", path},
           {"value", card[group][name][key]},
           {"u", prov.contains("u") ? prov["u"] : json()},
           {"cause", prov.value("cause", "")},
           {"law", prov.value("law", "")},
           {"liggghts", expressed ? "LIGGGHTS 3.8 expresses it; this export carries the card's "
                                    "value, so export a card that holds the diagnosed one to use it"
                                  : NearestLiggghts(key)}});
    }
  return {{"file", file},
          {"verdict", diagnosis["verdict"]},
          {"cause", diagnosis.contains("cause") ? diagnosis["cause"] : json()},
          {"beyond_card", beyond}};
}

std::string DefaultRole(const sim::Material& m) {
  if (!(m.diameter_m > 0)) return "wall";
  const std::string& n = m.name;
  if (n.find("coke") != std::string::npos) return "coke";
  if (n.find("pellet") != std::string::npos || n.find("sinter") != std::string::npos ||
      n.find("ore") != std::string::npos)
    return "ore";
  return "other";
}

// The card's key for the pair (either order), or "" when the card has none.
std::string CardPairKey(const json& card, const std::string& a, const std::string& b) {
  if (!card.contains("pairs")) return "";
  for (const std::string& k : {a + "-" + b, b + "-" + a})
    if (card["pairs"].contains(k)) return k;
  return "";
}

// The smallest sphere of a particle material: its own radius, or its clump's smallest member.
double SmallestRadius(const sim::MaterialCard& card, int i) {
  const sim::Material& m = card.material(i);
  if (m.shape == "sphere") return 0.5 * m.diameter_m;
  double r = 1e300;
  for (const auto& s : sim::TemplateFor(card, i).spheres) r = std::min(r, s.radius);
  return r;
}

std::string Join(const std::vector<std::string>& v, const std::string& sep) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

}  // namespace

long LiggghtsSeedPrime(int k) {
  for (long n = 15485863 + 1000L * k;; ++n) {
    bool prime = n % 2 != 0;
    for (long d = 3; prime && d * d <= n; d += 2) prime = n % d != 0;
    if (prime) return n;
  }
}

std::vector<PairValue> ParsePairArgument(const std::string& arg) {
  const auto colon = arg.find(':');
  if (colon == std::string::npos || colon == 0)
    throw InputError("--pair", fmt::format("'{}' must read A-B:key=value[,key=value]", arg));
  const std::string pair = arg.substr(0, colon);
  if (pair.find('-') == std::string::npos || pair.front() == '-' || pair.back() == '-')
    throw InputError("--pair", fmt::format("'{}': the pair must read A-B", pair));
  std::vector<PairValue> out;
  std::stringstream items(arg.substr(colon + 1));
  std::string item;
  while (std::getline(items, item, ',')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw InputError("--pair", fmt::format("'{}' in '{}' must read key=value", item, arg));
    PairValue v{pair, item.substr(0, eq), 0};
    const PairField* f = FindPairField(v.key);
    if (!f)
      throw InputError("--pair", fmt::format("{}: unknown field '{}' (restitution, "
                                             "static_friction, rolling_friction, "
                                             "cohesion_energy_density_jm3)",
                                             pair, v.key));
    const std::string text = item.substr(eq + 1);
    char* end = nullptr;
    v.value = std::strtod(text.c_str(), &end);
    const bool in_range = std::isfinite(v.value) &&
                          (f->lo_open ? v.value > f->lo : v.value >= f->lo) && v.value <= f->hi;
    if (text.empty() || *end != '\0' || !in_range)
      throw InputError("--pair", fmt::format("{}.{} = '{}' must be a number in {}{}, {}]", pair,
                                             v.key, text, f->lo_open ? "(" : "[", f->lo, f->hi));
    out.push_back(v);
  }
  if (out.empty()) throw InputError("--pair", fmt::format("'{}' gives no value", arg));
  return out;
}

bool ExportOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(rayleigh_fraction > 0 && rayleigh_fraction <= 0.5))
    return fail("rayleigh_fraction must be in (0, 0.5]");
  for (const auto& [name, role] : roles)
    if (role != "ore" && role != "coke" && role != "wall" && role != "other")
      return fail(
          fmt::format("--role {}={}: the role must be ore, coke, wall or other", name, role));
  return true;
}

int ExportCard::TypeOf(const std::string& material) const {
  for (size_t k = 0; k < types.size(); ++k)
    if (types[k] == material) return static_cast<int>(k) + 1;
  throw InputError(file, fmt::format("materials.{} is missing", material));
}

ExportCard PrepareExport(const json& card_in, const std::string& file,
                         const ExportOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw InputError("burdencal export", err);
  const sim::MaterialCard base = sim::MaterialCard::FromJson(card_in, file);
  ExportCard e;
  e.file = file;
  e.card = card_in;
  if (!options.diagnosis.is_null())
    e.diagnosis =
        DiagnosisBeyondCard(options.diagnosis, options.diagnosis_card, options.diagnosis_file);
  if (!e.card.contains("pairs")) e.card["pairs"] = json::object();
  if (!e.card.contains("provenance")) e.card["provenance"] = json::object();

  // Atom types: particle materials, then walls, each in the card's order.
  for (int pass = 0; pass < 2; ++pass)
    for (int i = 0; i < base.material_count(); ++i) {
      const sim::Material& m = base.material(i);
      const bool particle = m.diameter_m > 0;
      if (particle != (pass == 0)) continue;
      e.types.push_back(m.name);
      e.particle.push_back(particle);
      e.roles.push_back(DefaultRole(m));
    }
  for (const auto& [name, role] : options.roles) {
    const auto it = std::find(e.types.begin(), e.types.end(), name);
    if (it == e.types.end())
      throw InputError("--role", fmt::format("unknown material '{}' (the card has {})", name,
                                             Join(e.types, ", ")));
    e.roles[it - e.types.begin()] = role;
  }

  // --pair values: known materials only.
  for (const auto& v : options.pairs) {
    const auto dash = v.pair.find('-');
    for (const std::string& m : {v.pair.substr(0, dash), v.pair.substr(dash + 1)})
      if (std::find(e.types.begin(), e.types.end(), m) == e.types.end())
        throw InputError("--pair", fmt::format("{}: unknown material '{}' (the card has {})",
                                               v.pair, m, Join(e.types, ", ")));
  }

  const size_t n = e.types.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i; j < n; ++j) {
      const std::string& a = e.types[i];
      const std::string& b = e.types[j];
      std::string key = CardPairKey(e.card, a, b);
      std::map<std::string, double> given;
      for (const auto& v : options.pairs) {
        const auto dash = v.pair.find('-');
        const std::string pa = v.pair.substr(0, dash), pb = v.pair.substr(dash + 1);
        if ((pa == a && pb == b) || (pa == b && pb == a)) given[v.key] = v.value;
      }
      if (!key.empty()) {
        for (const auto& [k, value] : given) {
          e.card["pairs"][key][k] = value;
          e.card["provenance"][fmt::format("pairs.{}.{}", key, k)] = {{"source", "given"},
                                                                      {"from", "--pair"}};
        }
        continue;
      }
      key = a + "-" + b;
      e.completed.push_back("pairs." + key);
      json pair = json::object();
      auto mark = [&](const char* k, const json& prov) {
        e.card["provenance"][fmt::format("pairs.{}.{}", key, k)] = prov;
      };
      if (!e.particle[i] && !e.particle[j]) {
        // Two walls never touch: LIGGGHTS wants the matrix entry, nothing uses it.
        pair = {{"restitution", 0.5}, {"static_friction", 0.5}, {"rolling_friction", 0.0}};
        for (const char* k : {"restitution", "static_friction", "rolling_friction"})
          mark(k, {{"source", "unused"}, {"note", "two walls never touch"}});
      } else {
        const std::string ka = CardPairKey(e.card, a, a), kb = CardPairKey(e.card, b, b);
        const bool derivable = options.derive_unlike_pairs && e.particle[i] && e.particle[j] &&
                               i != j && !ka.empty() && !kb.empty();
        for (const char* k : {"restitution", "static_friction", "rolling_friction"}) {
          if (given.count(k)) {
            pair[k] = given[k];
            mark(k, {{"source", "given"}, {"from", "--pair"}});
          } else if (derivable) {
            const json& pa = e.card["pairs"][ka];
            const json& pb = e.card["pairs"][kb];
            const double x = pa.value(k, 0.0), y = pb.value(k, 0.0);
            pair[k] = 0.5 * (x + y);
            mark(k, {{"source", "derived"},
                     {"rule", fmt::format("mean of {} ({:.4g}) and {} ({:.4g})", ka, x, kb, y)}});
          } else {
            const std::string why = e.particle[i] && e.particle[j]
                                        ? (i == j ? "a like pair is never derived"
                                           : options.derive_unlike_pairs
                                               ? "it cannot be derived without both like pairs"
                                               : "deriving unlike pairs is off")
                                        : "a particle–wall pair is never derived";
            throw InputError(file, fmt::format("pairs.{} is missing ({}; give --pair "
                                               "{}:restitution=E,static_friction=MU,"
                                               "rolling_friction=MUR)",
                                               key, why, key));
          }
        }
        if (given.count("cohesion_energy_density_jm3")) {
          pair["cohesion_energy_density_jm3"] = given["cohesion_energy_density_jm3"];
          mark("cohesion_energy_density_jm3", {{"source", "given"}, {"from", "--pair"}});
        } else if (derivable) {
          const double x = e.card["pairs"][ka].value("cohesion_energy_density_jm3", 0.0);
          const double y = e.card["pairs"][kb].value("cohesion_energy_density_jm3", 0.0);
          if (x > 0 || y > 0) {
            pair["cohesion_energy_density_jm3"] = 0.5 * (x + y);
            mark("cohesion_energy_density_jm3",
                 {{"source", "derived"}, {"rule", fmt::format("mean of {} and {}", ka, kb)}});
          }
        }
      }
      e.card["pairs"][key] = pair;
    }

  // The completed card must pass the card's own rules; then what LIGGGHTS cannot say.
  const sim::MaterialCard done = e.Card();
  for (const auto& [key, p] : e.card["pairs"].items()) {
    for (const auto& [k, v] : p.items())
      if (!FindPairField(k))
        e.unsupported.push_back(
            fmt::format("pairs.{}.{} = {}: {}", key, k, v.dump(), NearestLiggghts(k)));
    if (p.value("cohesion_energy_density_jm3", 0.0) > 0) e.cohesion = true;
  }
  static const std::set<std::string> kMaterialKeys = {"density_kgm3", "youngs_modulus_pa",
                                                      "poisson_ratio", "shape"};
  for (const auto& [name, m] : e.card["materials"].items())
    for (const auto& [k, v] : m.items())
      if (!kMaterialKeys.count(k))
        e.unsupported.push_back(
            fmt::format("materials.{}.{}: no LIGGGHTS 3.8 equivalent in "
                        "this export (monodisperse templates); not exported",
                        name, k));

  // The recommended step: the smallest Rayleigh time over the particle materials.
  e.rayleigh_time_s = 1e300;
  for (size_t k = 0; k < n; ++k) {
    if (!e.particle[k]) continue;
    const int i = done.MaterialIndex(e.types[k], "types");
    const sim::Material& m = done.material(i);
    const double r = SmallestRadius(done, i);
    const double tr = sim::RayleighTime(r, m.density_kgm3, m.youngs_modulus_pa, m.poisson_ratio);
    if (tr < e.rayleigh_time_s) {
      e.rayleigh_time_s = tr;
      e.dt_from = fmt::format("{} (sphere radius {:.4g} m)", m.name, r);
    }
  }
  if (e.dt_from.empty())
    throw InputError(file, "the card has no particle material (none gives shape.diameter_m)");
  e.dt_s = options.rayleigh_fraction * e.rayleigh_time_s;
  return e;
}

std::string LiggghtsMaterialsInclude(const ExportCard& e) {
  const sim::MaterialCard card = e.Card();
  const size_t n = e.types.size();
  std::vector<const sim::Material*> mat;
  for (const auto& name : e.types) mat.push_back(&card.material(card.MaterialIndex(name, "types")));
  const std::string model = std::string("model hertz tangential history") +
                            (e.cohesion ? " cohesion sjkr" : "") + " rolling_friction epsd2";
  std::ostringstream in;
  in << "# burdencal export of " << e.file << " (burdencal.card/1) for LIGGGHTS 3.8.\n"
     << "# Include after `create_box " << n << " ...` (or a data file with " << n
     << " atom types); then `timestep ${bc_dt}`\n# and walls as `fix ID all wall/gran "
        "${bc_wall_model} primitive type ${bc_type_WALL} ...`.\n# Atom types:\n";
  for (size_t k = 0; k < n; ++k)
    in << fmt::format("#   {} {} ({}, {})\n", k + 1, e.types[k],
                      e.particle[k] ? "particle" : "wall", e.roles[k]);
  in << fmt::format("variable bc_ntypes equal {}\n", n);
  for (size_t k = 0; k < n; ++k)
    in << fmt::format("variable bc_type_{} equal {}\n", e.types[k], k + 1);
  in << "variable bc_pair_model string \"" << model << "\"\n"
     << "variable bc_wall_model string \"" << model << "\"\n"
     << fmt::format(
            "# recommended step: {:.3g} x the Rayleigh time {:.6g} s of {}, the step of "
            "the heap calibration\n",
            e.dt_s / e.rayleigh_time_s, e.rayleigh_time_s, e.dt_from)
     << fmt::format("variable bc_dt equal {:.6g}\n", e.dt_s);
  auto per_type = [&](const char* id, const char* name, auto get) {
    in << "fix " << id << " all property/global " << name << " peratomtype";
    for (size_t k = 0; k < n; ++k) in << fmt::format(" {:.9g}", get(*mat[k]));
    in << "\n";
  };
  per_type("bc_m1", "youngsModulus", [](const sim::Material& m) { return m.youngs_modulus_pa; });
  per_type("bc_m2", "poissonsRatio", [](const sim::Material& m) { return m.poisson_ratio; });
  // Per type its card index and, for a particle type, the body its contacts are corrected for
  // (sim/step_restitution.h; a wall type has radius 0), built once for every pair matrix.
  std::vector<int> index(n);
  std::vector<sim::ContactBody> body(n);
  for (size_t k = 0; k < n; ++k) {
    index[k] = card.MaterialIndex(e.types[k], "types");
    if (e.particle[k])
      body[k] = sim::RepresentativeContactBody(card, index[k], card.material(index[k]).diameter_m);
  }
  // get(a, b): the value of the type pair (a, b), 0-based.
  auto per_pair_of_types = [&](const char* id, const char* name, auto get) {
    in << "fix " << id << " all property/global " << name << " peratomtypepair " << n;
    for (size_t a = 0; a < n; ++a)
      for (size_t b = 0; b < n; ++b) in << fmt::format(" {:.9g}", get(a, b));
    in << "\n";
  };
  auto per_pair = [&](const char* id, const char* name, auto get) {
    per_pair_of_types(id, name,
                      [&](size_t a, size_t b) { return get(card.Pair(index[a], index[b])); });
  };
  // The restitution our engine acts with at the recommended step (sim/step_restitution.h):
  // LIGGGHTS steps a damped Hertz contact as ours does, so it gets the same corrected damping.
  // A pair of two wall materials never touches and keeps the card's value.
  const double v_ref = sim::SimOptions().restitution_reference_speed_mps;
  per_pair_of_types("bc_m3", "coefficientRestitution", [&](size_t a, size_t b) {
    if (!e.particle[a] && !e.particle[b]) return card.Pair(index[a], index[b]).restitution;
    const size_t p = e.particle[a] ? a : b, q = e.particle[a] ? b : a;  // q: a wall, or a particle
    return sim::StepCorrectedRestitution(card, index[p], index[q], body[p].radius, body[p].mass,
                                         body[q].radius, body[q].mass, e.dt_s, 1.0, v_ref);
  });
  per_pair("bc_m4", "coefficientFriction",
           [](const sim::PairParameters& p) { return p.static_friction; });
  per_pair("bc_m5", "coefficientRollingFriction",
           [](const sim::PairParameters& p) { return p.rolling_friction; });
  if (e.cohesion)
    per_pair("bc_m6", "cohesionEnergyDensity",
             [](const sim::PairParameters& p) { return p.cohesion_energy_density_jm3; });
  in << "pair_style gran ${bc_pair_model}\npair_coeff * *\n";
  return in.str();
}

std::string LiggghtsTemplates(const ExportCard& e) {
  const sim::MaterialCard card = e.Card();
  std::ostringstream in;
  in << "# burdencal particle templates (include after materials.in); one discrete "
        "distribution per material:\n# bc_pdd_NAME, for `fix insert/pack` or `fix "
        "insert/stream ... distributiontemplate bc_pdd_NAME`.\n# Multisphere templates need "
        "`fix multisphere` in the deck. A material with a size distribution has one template per\n"
        "# class (bc_pts_NAME_K) and mass fractions as the distribution's weights (LIGGGHTS's\n"
        "# particledistribution/discrete is mass-based); others are monodisperse.\n";
  int seed = 0, body_type = 0;
  for (size_t k = 0; k < e.types.size(); ++k) {
    if (!e.particle[k]) continue;
    const int i = card.MaterialIndex(e.types[k], "types");
    const sim::Material& m = card.material(i);
    const std::string pts = "bc_pts_" + m.name, pdd = "bc_pdd_" + m.name;
    auto sphere_template = [&](const std::string& id, double diameter) {
      in << fmt::format(
          "fix {} all particletemplate/sphere {} atom_type {} density constant {:.9g} "
          "radius constant {:.9g}\n",
          id, LiggghtsSeedPrime(seed++), k + 1, m.density_kgm3, 0.5 * diameter);
    };
    auto sphere_volume = [](double d) { return kPi / 6 * d * d * d; };
    // The distribution's templates and weights: one template of weight 1 but for a sphere
    // size distribution.
    size_t n_templates = 1;
    std::string weights = " " + pts + " 1.0";
    if (m.shape == "sphere" && !m.size_classes.empty()) {
      n_templates = m.size_classes.size();
      weights.clear();
      for (size_t c = 0; c < n_templates; ++c) {
        const auto [dc, fc] = m.size_classes[c];
        const std::string pc = fmt::format("{}_{}", pts, c + 1);
        in << fmt::format(
            "# {} class {}: sphere, diameter {:.6g} m, volume {:.6g} m3, mass fraction {:.6g}\n",
            m.name, c + 1, dc, sphere_volume(dc), fc);
        sphere_template(pc, dc);
        weights += fmt::format(" {} {:.9g}", pc, fc);
      }
    } else if (m.shape == "sphere") {
      in << fmt::format("# {}: sphere, diameter {:.6g} m, volume {:.6g} m3, sphericity 1 (Eq. 1)\n",
                        m.name, m.diameter_m, sphere_volume(m.diameter_m));
      sphere_template(pts, m.diameter_m);
    } else {
      const sim::ClumpTemplate t = sim::TemplateFor(card, i);
      const std::string solid = m.shape == "clump"
                                    ? "the card's clump"
                                    : fmt::format("{} {:.4g} x {:.4g} m (diameter x height)",
                                                  m.shape, m.diameter_m, m.height_m);
      in << fmt::format("# {}: {} as {} spheres (burdencal's DEM template): volume {:.6g} m3",
                        m.name, solid, t.spheres.size(), t.union_props.volume);
      if (t.sphericity > 0)
        in << fmt::format(" (solid {:.6g} m3), sphericity {:.3f} of the solid (Eq. 1)",
                          t.true_props.volume, t.sphericity);
      in << "\n"
         << fmt::format(
                "fix {} all particletemplate/multisphere {} atom_type {} density constant "
                "{:.9g} nspheres {} ntry 1000000 spheres",
                pts, LiggghtsSeedPrime(seed++), k + 1, m.density_kgm3, t.spheres.size());
      for (const auto& s : t.spheres)
        in << fmt::format(" {:.9g} {:.9g} {:.9g} {:.9g}", s.center.x(), s.center.y(), s.center.z(),
                          s.radius);
      in << fmt::format(" type {}\n", ++body_type);
    }
    in << fmt::format("fix {} all particledistribution/discrete {} {}{}\n", pdd,
                      LiggghtsSeedPrime(seed++), n_templates, weights);
  }
  return in.str();
}

json TypesJson(const ExportCard& e) {
  const sim::MaterialCard card = e.Card();
  json j = {{"format", "burdencal.types/1"},
            {"card", e.file},
            {"materials", json::object()},
            {"types", json::object()}};
  for (size_t k = 0; k < e.types.size(); ++k) {
    const sim::Material& m = card.material(card.MaterialIndex(e.types[k], "types"));
    j["materials"][m.name] = k + 1;
    json t = {{"material", m.name}, {"role", e.roles[k]}, {"density_kgm3", m.density_kgm3}};
    if (e.particle[k]) {
      t["shape"] = m.shape;
      t["diameter_m"] = m.diameter_m;
      if (m.shape == "sphere") {
        t["volume_m3"] = kPi / 6 * m.diameter_m * m.diameter_m * m.diameter_m;
        // A distribution's spheres carry their own radius in a dump; volume_m3 is then the
        // mass-mean diameter's (the analysis reads a sphere's volume from its radius).
        for (const auto& [dc, fc] : m.size_classes)
          t["size_distribution"].push_back({{"diameter_m", dc}, {"mass_fraction", fc}});
      } else {
        // A multisphere body: the template's volume, its member count (a member dump shares
        // the volume) and the sphericity of the solid it stands for (Eq. 1; 1 for a clump).
        const sim::ClumpTemplate ct = sim::TemplateFor(card, card.MaterialIndex(m.name, "types"));
        t["volume_m3"] = ct.union_props.volume;
        t["n_spheres"] = ct.spheres.size();
        t["sphericity"] = ct.sphericity > 0 ? ct.sphericity : 1.0;
      }
    }
    j["types"][std::to_string(k + 1)] = t;
  }
  return j;
}

std::vector<std::string> WriteLiggghtsExport(const ExportCard& e, const std::string& dir) {
  // Everything is composed before the first file is written.
  const std::string materials = LiggghtsMaterialsInclude(e);
  const std::string templates = LiggghtsTemplates(e);
  const json types = TypesJson(e);
  std::ostringstream readme;
  readme << "burdencal export of " << e.file << " for LIGGGHTS 3.8\n\n"
         << "materials.in  fix property/global for every material and pair, the model strings "
            "(bc_pair_model,\n              bc_wall_model), pair_style and pair_coeff, the type "
            "numbers (bc_type_NAME), the step (bc_dt)\n"
         << "templates.in  particle templates and distributions (bc_pts_NAME, bc_pdd_NAME)\n"
         << "types.json    material -> atom type, and per type its role (ore, coke, wall), "
            "density, shape, volume\n\n"
         << "Use: create_box " << e.types.size()
         << " ... ; include materials.in ; include templates.in ; timestep ${bc_dt}\n\n"
         << "Atom types:\n";
  for (size_t k = 0; k < e.types.size(); ++k)
    readme << fmt::format("  {}  {}  ({}, {})\n", k + 1, e.types[k],
                          e.particle[k] ? "particle" : "wall", e.roles[k]);
  readme << fmt::format(
      "\nTime step: {:.6g} s = {:.3g} x the Rayleigh time {:.6g} s of {}. The heap calibration "
      "ran at this fraction,\nso the fitted rolling friction holds at it. A damped Hertz contact "
      "stepped this "
      "coarsely dissipates\nmore than its restitution says (7 % for e = 0.2, 1 % for e = 0.5), "
      "so coefficientRestitution holds the value\nwhose stepped impact at {:.2g} m/s rebounds "
      "with the card's e, as burdencal's DEM uses it; at another\nstep the card's e must be "
      "corrected anew. The Young's moduli are the "
      "card's (a reduced stiffness if the card used one):\nchanging them changes the step and "
      "needs a new calibration.\n",
      e.dt_s, e.dt_s / e.rayleigh_time_s, e.rayleigh_time_s, e.dt_from,
      sim::SimOptions().restitution_reference_speed_mps);
  readme << "\nPairs the card did not give (completed by this export; see provenance in a json "
            "export):\n";
  if (e.completed.empty()) readme << "  none\n";
  for (const auto& p : e.completed) {
    std::string how;
    for (const char* k : {"restitution", "static_friction", "rolling_friction"}) {
      const json& prov = e.card["provenance"][p + "." + k];
      how = prov.value("source", "") == "derived" ? prov.value("rule", "") + " (derived)"
                                                  : prov.value("source", "");
      readme << fmt::format("  {}.{} = {:.6g}: {}\n", p, k,
                            e.card["pairs"][p.substr(6)][k].get<double>(), how);
    }
  }
  readme << "\nWhat LIGGGHTS 3.8 cannot express, and what is exported instead:\n";
  if (e.unsupported.empty())
    readme << "  nothing: every value of the card maps onto hertz / tangential history / "
              "rolling_friction epsd2"
           << (e.cohesion ? " / cohesion sjkr" : "") << "\n";
  for (const auto& u : e.unsupported) readme << "  " << u << "\n";
  if (e.diagnosis.is_object()) {
    readme << fmt::format(
        "\nThe session's diagnosis ({}): {}{}\n", e.diagnosis["file"].get<std::string>(),
        e.diagnosis["verdict"].get<std::string>(),
        e.diagnosis["cause"].is_string() ? ", cause " + e.diagnosis["cause"].get<std::string>()
                                         : std::string());
    if (e.diagnosis["beyond_card"].empty()) readme << "  nothing measured beyond this card\n";
    for (const auto& b : e.diagnosis["beyond_card"])
      readme << fmt::format(
          "  {} = {:.6g}{} ({}: {}); not in this export: {}\n", b["key"].get<std::string>(),
          b["value"].get<double>(),
          b["u"].is_number() ? fmt::format(" ± {:.2g}", b["u"].get<double>()) : std::string(),
          b["cause"].get<std::string>(), b["law"].get<std::string>(),
          b["liggghts"].get<std::string>());
  }

  fs::create_directories(dir);
  const fs::path d(dir);
  io::WriteFileAtomic(d / "materials.in", materials);
  io::WriteFileAtomic(d / "templates.in", templates);
  io::WriteJsonAtomic(d / "types.json", types);
  io::WriteFileAtomic(d / "README.txt", readme.str());
  return {(d / "materials.in").string(), (d / "templates.in").string(), (d / "types.json").string(),
          (d / "README.txt").string()};
}

json ExportJson(const ExportCard& e) {
  json j = e.card;
  const sim::MaterialCard card = e.Card();
  json values = json::object();
  for (const auto& [key, p] : e.card["pairs"].items())
    for (const auto& [k, v] : p.items()) {
      const std::string path = fmt::format("pairs.{}.{}", key, k);
      json entry = {{"value", v}};
      const json& prov = e.card["provenance"].contains(path) ? e.card["provenance"][path] : json();
      entry["source"] = prov.is_object() ? prov.value("source", "card") : "card";
      entry["u"] = prov.is_object() && prov.contains("u") ? prov["u"] : json();
      values[path] = entry;
    }
  j["values"] = values;
  j["types"] = TypesJson(e);
  j["time_step"] = {{"rayleigh_time_s", e.rayleigh_time_s},
                    {"dt_s", e.dt_s},
                    {"rayleigh_fraction", e.dt_s / e.rayleigh_time_s},
                    {"from", e.dt_from}};
  j["completed_pairs"] = e.completed;
  j["unsupported"] = e.unsupported;
  json scope = e.card.contains("scope") ? e.card["scope"] : json::object();
  for (size_t k = 0; k < e.types.size(); ++k)
    if (e.particle[k] && !scope["particle_diameter_m"].contains(e.types[k]))
      scope["particle_diameter_m"][e.types[k]] =
          card.material(card.MaterialIndex(e.types[k], "types")).diameter_m;
  j["scope"] = scope;
  j["reproduce"] = e.card.contains("reproduce") ? e.card["reproduce"] : json();
  j["exported_from"] = e.file;
  j["diagnosis"] = e.diagnosis;
  return j;
}

void WriteHdf5Export(const ExportCard& e, const std::string& path) {
  using namespace h5;
  const json full = ExportJson(e);
  const sim::MaterialCard card = e.Card();
  const size_t n = e.types.size();
  fs::create_directories(fs::path(path).parent_path().empty() ? fs::path(".")
                                                              : fs::path(path).parent_path());
  const fs::path tmp = io::TempPathFor(path);
  {
    H5Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    if (file < 0) throw InputError(path, "cannot create the HDF5 file");
    WriteStringAttr(file, "format", "burdencal.export/1");
    WriteStringAttr(file, "card_format", "burdencal.card/1");
    WriteStringAttr(file, "exported_from", e.file);
    WriteStringAttr(file, "reproduce",
                    full["reproduce"].is_string() ? full["reproduce"].get<std::string>() : "");
    WriteStringAttr(file, "scope_json", full["scope"].dump());
    if (e.diagnosis.is_object()) WriteStringAttr(file, "diagnosis_json", e.diagnosis.dump());
    WriteNumberAttr(file, "dt_s", e.dt_s);
    WriteNumberAttr(file, "rayleigh_time_s", e.rayleigh_time_s);
    WriteStrings(file, "types", e.types);
    WriteStrings(file, "roles", e.roles);
    WriteStrings(file, "export_json", {full.dump()});

    H5Id materials(H5Gcreate2(file, "materials", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    H5Id clumps(H5Gcreate2(file, "clumps", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    for (size_t k = 0; k < n; ++k) {
      const int i = card.MaterialIndex(e.types[k], "types");
      const sim::Material& m = card.material(i);
      H5Id g(H5Gcreate2(materials, m.name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Gclose);
      WriteNumberAttr(g, "atom_type", static_cast<double>(k + 1));
      WriteNumberAttr(g, "density_kgm3", m.density_kgm3);
      WriteNumberAttr(g, "youngs_modulus_pa", m.youngs_modulus_pa);
      WriteNumberAttr(g, "poisson_ratio", m.poisson_ratio);
      WriteStringAttr(g, "role", e.roles[k]);
      if (!e.particle[k]) continue;
      WriteStringAttr(g, "shape_kind", m.shape);
      WriteNumberAttr(g, "diameter_m", m.diameter_m);
      if (!m.size_classes.empty()) {
        // One row per class: diameter (m), mass fraction.
        std::vector<double> v;
        for (const auto& [dc, fc] : m.size_classes) v.insert(v.end(), {dc, fc});
        WriteMatrix(g, "size_distribution", v, m.size_classes.size(), 2);
      }
      if (m.shape == "sphere") continue;
      WriteNumberAttr(g, "height_m", m.height_m);
      const sim::ClumpTemplate t = sim::TemplateFor(card, i);
      std::vector<double> s;
      for (const auto& q : t.spheres)
        s.insert(s.end(), {q.center.x(), q.center.y(), q.center.z(), q.radius});
      WriteMatrix(clumps, m.name.c_str(), s, t.spheres.size(), 4);
    }
    H5Id pairs(H5Gcreate2(file, "pairs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    for (const auto& [key, p] : e.card["pairs"].items()) {
      H5Id g(H5Gcreate2(pairs, key.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      for (const auto& [k, v] : p.items()) {
        if (!v.is_number()) continue;
        WriteNumberAttr(g, k.c_str(), v.get<double>());
        const json& entry = full["values"][fmt::format("pairs.{}.{}", key, k)];
        WriteStringAttr(g, (k + "_source").c_str(), entry["source"].get<std::string>());
        if (entry["u"].is_number())
          WriteNumberAttr(g, (k + "_u").c_str(), entry["u"].get<double>());
      }
    }
    H5Id matrices(H5Gcreate2(file, "matrices", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    WriteStringAttr(matrices, "index", "row and column k are atom type k + 1 (see /types)");
    for (const auto& f : kPairFields) {
      std::vector<double> v;
      for (size_t a = 0; a < n; ++a)
        for (size_t b = 0; b < n; ++b) {
          const sim::PairParameters& p = card.Pair(card.MaterialIndex(e.types[a], "types"),
                                                   card.MaterialIndex(e.types[b], "types"));
          const std::string k = f.key;
          v.push_back(k == "restitution"        ? p.restitution
                      : k == "static_friction"  ? p.static_friction
                      : k == "rolling_friction" ? p.rolling_friction
                                                : p.cohesion_energy_density_jm3);
        }
      WriteMatrix(matrices, f.key, v, n, n);
    }
  }
  io::CommitTemp(tmp, path);
}

}  // namespace burdencal::calib
