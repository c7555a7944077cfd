// Furnace-throat analysis of a LIGGGHTS dump: see furnace.h.
#include "burdencal/calib/furnace.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::calib {

using json = nlohmann::json;

namespace {
constexpr double kPi = 3.14159265358979323846;

json Num(double v) { return std::isfinite(v) ? json(v) : json(); }
}  // namespace

DumpSnapshot ReadLiggghtsDump(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open the dump");
  DumpSnapshot last, cur;
  bool have = false;
  std::string line;
  long n_atoms = -1;
  auto number_line = [&](const char* what) {
    if (!std::getline(in, line))
      throw InputError(path, fmt::format("truncated: the file ends inside '{}'", what));
    return line;
  };
  while (std::getline(in, line)) {
    if (line.rfind("ITEM: TIMESTEP", 0) == 0) {
      cur = DumpSnapshot();
      cur.timestep = std::atol(number_line("ITEM: TIMESTEP").c_str());
    } else if (line.rfind("ITEM: NUMBER OF ATOMS", 0) == 0) {
      n_atoms = std::atol(number_line("ITEM: NUMBER OF ATOMS").c_str());
    } else if (line.rfind("ITEM: BOX BOUNDS", 0) == 0) {
      for (int k = 0; k < 3; ++k) {
        std::istringstream ls(number_line("ITEM: BOX BOUNDS"));
        if (!(ls >> cur.box_lo[k] >> cur.box_hi[k]))
          throw InputError(path, "a BOX BOUNDS line must hold lo and hi");
      }
    } else if (line.rfind("ITEM: ATOMS", 0) == 0) {
      std::istringstream hs(line.substr(11));
      std::vector<std::string> cols;
      for (std::string c; hs >> c;) cols.push_back(c);
      auto col = [&](const char* name) {
        const auto it = std::find(cols.begin(), cols.end(), name);
        return it == cols.end() ? -1 : static_cast<int>(it - cols.begin());
      };
      const int ct = col("type"), cx = col("x"), cy = col("y"), cz = col("z"), cr = col("radius");
      if (ct < 0)
        throw InputError(path,
                         "the dump has no 'type' column (ITEM: ATOMS" + line.substr(11) + ")");
      if (cx < 0 || cy < 0 || cz < 0)
        throw InputError(
            path, "the dump needs unscaled x y z columns (ITEM: ATOMS" + line.substr(11) + ")");
      if (n_atoms < 0) throw InputError(path, "ITEM: ATOMS before ITEM: NUMBER OF ATOMS");
      std::vector<double> v(cols.size());
      for (long i = 0; i < n_atoms; ++i) {
        if (!std::getline(in, line) || line.rfind("ITEM:", 0) == 0)
          throw InputError(path, fmt::format("truncated: timestep {} lists {} atoms, the file "
                                             "holds {}",
                                             cur.timestep, n_atoms, i));
        std::istringstream ls(line);
        for (double& x : v)
          if (!(ls >> x))
            throw InputError(path, fmt::format("atom line {} of timestep {} is not {} numbers: "
                                               "'{}'",
                                               i + 1, cur.timestep, cols.size(), line));
        cur.type.push_back(static_cast<int>(v[ct]));
        cur.x.push_back(v[cx]), cur.y.push_back(v[cy]), cur.z.push_back(v[cz]);
        if (cr >= 0) cur.radius.push_back(v[cr]);
      }
      last = cur;
      have = true;
      n_atoms = -1;
    }
  }
  if (!have) throw InputError(path, "no snapshot (ITEM: ATOMS) in the dump");
  return last;
}

std::map<int, AtomType> ReadTypes(const std::string& path) {
  const json j = io::ReadJsonFile(path);
  if (!j.contains("types") || !j["types"].is_object() || j["types"].empty())
    throw InputError(path, "'types' must map atom types to {material, role, density_kgm3}");
  std::map<int, AtomType> out;
  for (const auto& [key, t] : j["types"].items()) {
    const std::string at = "types." + key;
    char* end = nullptr;
    const long id = std::strtol(key.c_str(), &end, 10);
    if (*end != '\0' || id < 1) throw InputError(path, at + ": the key must be an atom type >= 1");
    AtomType a;
    if (!t.is_object() || !t.contains("material") || !t["material"].is_string())
      throw InputError(path, at + ".material is missing");
    a.material = t["material"];
    a.role = t.value("role", "");
    if (a.role != "ore" && a.role != "coke" && a.role != "other" && a.role != "wall")
      throw InputError(path, at + ".role must be ore, coke, other or wall");
    if (!t.contains("density_kgm3") || !t["density_kgm3"].is_number() ||
        !(t["density_kgm3"].get<double>() > 0))
      throw InputError(path, at + ".density_kgm3 must be a number > 0");
    a.density_kgm3 = t["density_kgm3"];
    a.shape = t.value("shape", "sphere");
    if (a.shape != "sphere") {
      if (!t.contains("volume_m3") || !t["volume_m3"].is_number() ||
          !(t["volume_m3"].get<double>() > 0))
        throw InputError(path, at + ".volume_m3 must be a number > 0 (a " + a.shape + " body)");
      a.volume_m3 = t["volume_m3"];
      a.n_spheres = t.value("n_spheres", 1);
      if (a.n_spheres < 1) throw InputError(path, at + ".n_spheres must be >= 1");
    }
    a.sphericity = t.value("sphericity", 1.0);
    if (!(a.sphericity > 0 && a.sphericity <= 1))
      throw InputError(path, at + ".sphericity must be in (0, 1]");
    out[static_cast<int>(id)] = a;
  }
  return out;
}

bool FurnaceGeometry::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (kind != "cylinder" && kind != "sector" && kind != "slot")
    return fail("--geometry must be cylinder, sector:DEG or slot:WIDTH_M");
  if (kind == "sector" && !(sector_deg > 0 && sector_deg <= 360))
    return fail("--geometry sector: the angle must be in (0, 360] deg");
  if (kind == "slot" && !(slot_width_m > 0)) return fail("--geometry slot: the width must be > 0");
  return true;
}

double FurnaceGeometry::Area(double r0, double r1, bool two_sided) const {
  if (kind == "slot") return (r1 - r0) * slot_width_m * (two_sided ? 2 : 1);
  const double angle = kind == "sector" ? sector_deg * kPi / 180 : 2 * kPi;
  return 0.5 * angle * (r1 * r1 - r0 * r0);
}

FurnaceGeometry ParseFurnaceGeometry(const std::string& text) {
  FurnaceGeometry g;
  const auto colon = text.find(':');
  g.kind = text.substr(0, colon);
  if (colon != std::string::npos) {
    char* end = nullptr;
    const std::string arg = text.substr(colon + 1);
    const double v = std::strtod(arg.c_str(), &end);
    if (arg.empty() || *end != '\0' || g.kind == "cylinder")
      throw InputError("--geometry", fmt::format("'{}' must read cylinder, sector:DEG or "
                                                 "slot:WIDTH_M",
                                                 text));
    (g.kind == "sector" ? g.sector_deg : g.slot_width_m) = v;
  }
  std::string err;
  if (!g.IsValid(&err)) throw InputError("--geometry", fmt::format("'{}': {}", text, err));
  return g;
}

bool FurnaceOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (radial_boxes < 1 || radial_boxes > 10000) return fail("--radial-boxes must be in [1, 10000]");
  if (!(radius_m >= 0)) return fail("--radius-m must be >= 0 (0: from the particles)");
  if (!(slice_height_m >= 0)) return fail("--slice-height-m must be >= 0 (0: automatic)");
  if (!(gas_velocity_mps >= 0)) return fail("--gas-velocity-mps must be >= 0");
  if (!(gas_viscosity_pas > 0) || !(gas_density_kgm3 > 0))
    return fail("the gas viscosity and density must be > 0");
  if (!(dominant_share > 0.5 && dominant_share <= 1))
    return fail("dominant_share must be in (0.5, 1]");
  return geometry.IsValid(error);
}

json AnalyzeFurnace(const DumpSnapshot& d, const std::map<int, AtomType>& types,
                    const FurnaceOptions& o, const std::string& dump_path) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("burdencal furnace analyze", err);
  const size_t n = d.type.size();
  const bool has_radius = !d.radius.empty();
  // Per atom: the role, the mass and volume it carries, the radius of its sphere (or of the
  // body's equal-volume sphere), the radial position, and the diameter and sphericity of the
  // particle it belongs to (Ergun's d_e φ).
  struct Atom {
    int role;  // 0 ore, 1 coke, 2 other
    double mass, volume, rad, r, z, d_e, phi;
    bool sphere;
  };
  std::vector<Atom> atoms;
  atoms.reserve(n);
  bool two_sided = false, clumps = false;
  double ore_diam_sum = 0, all_diam_sum = 0;
  int ore_count = 0;
  for (size_t i = 0; i < n; ++i) {
    const auto it = types.find(d.type[i]);
    if (it == types.end())
      throw InputError(dump_path, fmt::format("atom type {} is not in the types file", d.type[i]));
    const AtomType& t = it->second;
    if (t.role == "wall")
      throw InputError(dump_path, fmt::format("atom type {} is a wall ({}) in the types file",
                                              d.type[i], t.material));
    Atom a;
    a.role = t.role == "ore" ? 0 : t.role == "coke" ? 1 : 2;
    a.sphere = t.shape == "sphere";
    if (a.sphere) {
      if (!has_radius)
        throw InputError(dump_path, "the dump has no 'radius' column (needed by sphere type " +
                                        std::to_string(d.type[i]) + ")");
      a.rad = d.radius[i];
      a.volume = 4.0 / 3.0 * kPi * a.rad * a.rad * a.rad;
      a.d_e = 2 * a.rad;
    } else {
      clumps = true;
      // Members share their body's volume; a body row carries it whole.
      a.volume = has_radius ? t.volume_m3 / t.n_spheres : t.volume_m3;
      a.d_e = std::cbrt(6 * t.volume_m3 / kPi);
      a.rad = has_radius ? d.radius[i] : 0.5 * a.d_e;
    }
    a.phi = t.sphericity;
    a.mass = t.density_kgm3 * a.volume;
    a.r = o.geometry.kind == "slot" ? std::abs(d.x[i]) : std::hypot(d.x[i], d.y[i]);
    if (o.geometry.kind == "slot" && d.x[i] < 0) two_sided = true;
    a.z = d.z[i];
    if (a.role == 0) ore_diam_sum += a.d_e, ++ore_count;
    all_diam_sum += a.d_e;
    atoms.push_back(a);
  }
  if (atoms.empty()) throw InputError(dump_path, "the snapshot holds no atoms");

  double r_max = o.radius_m;
  if (r_max <= 0)
    for (const auto& a : atoms) r_max = std::max(r_max, a.r * (1 + 1e-12) + 1e-15);
  const int nb = o.radial_boxes;
  const double w = r_max / nb;
  auto box_of = [&](const Atom& a) {
    return a.r < r_max ? std::min(nb - 1, static_cast<int>(a.r / w)) : -1;
  };
  double z0 = 1e300, z_top = -1e300;
  for (const auto& a : atoms) z0 = std::min(z0, a.z - a.rad), z_top = std::max(z_top, a.z + a.rad);
  // The bed's surface over each radial box (its highest particle top); the porosities count
  // the bed below the lowest of them, not the void above it.
  std::vector<double> top(nb, -1e300);
  int outside = 0;
  for (const auto& a : atoms) {
    const int b = box_of(a);
    if (b < 0) {
      ++outside;
      continue;
    }
    top[b] = std::max(top[b], a.z + a.rad);
  }
  double z_surface = 1e300;
  for (double t : top)
    if (t > -1e299) z_surface = std::min(z_surface, t);

  // Coordination: spheres closer than the sum of their radii (a 0.1 % tolerance for the
  // rounding of a dump); not defined for multisphere member dumps (members of one body touch).
  std::vector<int> contacts(atoms.size(), 0);
  const bool coordination = has_radius && !clumps;
  if (coordination) {
    double rmax = 0;
    for (const auto& a : atoms) rmax = std::max(rmax, a.rad);
    const double cell = 2 * rmax * 1.001;
    std::unordered_map<long long, std::vector<int>> grid;
    auto key = [&](long long i, long long j, long long k) {
      return (i * 1000003LL + j) * 1000003LL + k;
    };
    auto idx = [&](double v) { return static_cast<long long>(std::floor(v / cell)); };
    for (size_t i = 0; i < atoms.size(); ++i)
      grid[key(idx(d.x[i]), idx(d.y[i]), idx(d.z[i]))].push_back(static_cast<int>(i));
    for (size_t i = 0; i < atoms.size(); ++i) {
      const long long ci = idx(d.x[i]), cj = idx(d.y[i]), ck = idx(d.z[i]);
      for (long long a = -1; a <= 1; ++a)
        for (long long b = -1; b <= 1; ++b)
          for (long long c = -1; c <= 1; ++c) {
            const auto it = grid.find(key(ci + a, cj + b, ck + c));
            if (it == grid.end()) continue;
            for (int j : it->second) {
              if (j <= static_cast<int>(i)) continue;
              const double dx = d.x[i] - d.x[j], dy = d.y[i] - d.y[j], dz = d.z[i] - d.z[j];
              const double s = (atoms[i].rad + atoms[j].rad) * 1.001;
              if (dx * dx + dy * dy + dz * dz < s * s) ++contacts[i], ++contacts[j];
            }
          }
    }
  }

  // Radial boxes (§4.3.3; Eq. 18).
  struct Sum {
    double ore = 0, coke = 0, other = 0, v_bed = 0, contacts = 0;
    int n = 0;
  };
  std::vector<Sum> box(nb);
  Sum total;
  for (size_t i = 0; i < atoms.size(); ++i) {
    const Atom& a = atoms[i];
    const int b = box_of(a);
    if (b < 0) continue;
    double* m = a.role == 0 ? &box[b].ore : a.role == 1 ? &box[b].coke : &box[b].other;
    *m += a.mass;
    (a.role == 0 ? total.ore : a.role == 1 ? total.coke : total.other) += a.mass;
    if (a.z < z_surface) box[b].v_bed += a.volume;
    box[b].contacts += contacts[i];
    ++box[b].n;
  }
  const double oc_total = total.coke > 0 ? total.ore / total.coke : NAN;
  json radial = json::array();
  for (int b = 0; b < nb; ++b) {
    const double oc = box[b].coke > 0 ? box[b].ore / box[b].coke : NAN;
    const double v_cell = o.geometry.Area(b * w, (b + 1) * w, two_sided) * (z_surface - z0);
    radial.push_back(
        {{"r_min_m", b * w},
         {"r_max_m", (b + 1) * w},
         {"n_particles", box[b].n},
         {"ore_kg", box[b].ore},
         {"coke_kg", box[b].coke},
         {"other_kg", box[b].other},
         {"ore_to_coke", Num(oc)},
         {"S", Num(oc / oc_total - 1)},
         {"ratio_to_total", Num(oc / oc_total)},
         {"porosity", Num(v_cell > 0 ? 1 - box[b].v_bed / v_cell : NAN)},
         {"coordination", Num(coordination && box[b].n ? box[b].contacts / box[b].n : NAN)}});
  }

  // Height slices: composition, porosity, coordination, Ergun.
  const double h = o.slice_height_m > 0
                       ? o.slice_height_m
                       : 2 * (ore_count ? ore_diam_sum / ore_count : all_diam_sum / atoms.size());
  const int ns = std::max(1, static_cast<int>(std::ceil((z_top - z0) / h - 1e-9)));
  struct Slice {
    double ore_v = 0, coke_v = 0, other_v = 0, ore_kg = 0, coke_kg = 0, contacts = 0;
    double d3 = 0, d2 = 0, phi_v = 0;
    int n = 0;
  };
  std::vector<Slice> sl(ns);
  for (size_t i = 0; i < atoms.size(); ++i) {
    const Atom& a = atoms[i];
    if (box_of(a) < 0) continue;
    const int k = std::clamp(static_cast<int>((a.z - z0) / h), 0, ns - 1);
    Slice& s = sl[k];
    (a.role == 0 ? s.ore_v : a.role == 1 ? s.coke_v : s.other_v) += a.volume;
    if (a.role == 0) s.ore_kg += a.mass;
    if (a.role == 1) s.coke_kg += a.mass;
    s.contacts += contacts[i];
    // Sauter mean over particles: a member atom stands for 1/n_spheres of its body.
    const double share = a.volume / (kPi / 6 * a.d_e * a.d_e * a.d_e);
    s.d3 += share * a.d_e * a.d_e * a.d_e, s.d2 += share * a.d_e * a.d_e;
    s.phi_v += a.phi * a.volume;
    ++s.n;
  }
  const double area = o.geometry.Area(0, r_max, two_sided);
  const double U = o.gas_velocity_mps, eta = o.gas_viscosity_pas, rho = o.gas_density_kgm3;
  json by_height = json::array(), ergun_slices = json::array();
  std::vector<std::string> roles(ns);
  std::vector<double> porosity(ns);
  double dp_total = 0;
  for (int k = 0; k < ns; ++k) {
    const Slice& s = sl[k];
    const double vs = s.ore_v + s.coke_v + s.other_v;
    const double lo = z0 + k * h, hi = lo + h;
    porosity[k] = 1 - vs / (area * h);
    roles[k] = vs <= 0                             ? "empty"
               : s.ore_v >= o.dominant_share * vs  ? "ore"
               : s.coke_v >= o.dominant_share * vs ? "coke"
                                                   : "mixed";
    const bool below = hi <= z_surface + 1e-12;
    by_height.push_back({{"z_min_m", lo},
                         {"z_max_m", hi},
                         {"n_particles", s.n},
                         {"ore_kg", s.ore_kg},
                         {"coke_kg", s.coke_kg},
                         {"role", roles[k]},
                         {"porosity", porosity[k]},
                         {"below_surface", below},
                         {"coordination", Num(coordination && s.n ? s.contacts / s.n : NAN)}});
    if (!below || vs <= 0) continue;
    // Eq. 2 (Ergun): the thesis prints an extra factor v on the viscous term; Ergun's
    // viscous term is linear in the superficial velocity, as here.
    const double eps = porosity[k], de = s.d3 / s.d2, phi = s.phi_v / vs;
    const double dp =
        150 * eta * U * (1 - eps) * (1 - eps) / ((de * phi) * (de * phi) * eps * eps * eps) +
        1.75 * (1 - eps) * rho * U * U / (de * phi * eps * eps * eps);
    dp_total += dp * h;
    ergun_slices.push_back({{"z_min_m", lo},
                            {"z_max_m", hi},
                            {"porosity", eps},
                            {"d_e_m", de},
                            {"sphericity", phi},
                            {"dp_per_m_pa", dp}});
  }
  // Layers: runs of slices of one role; a mixed layer shows as a porosity minimum.
  json layers = json::array();
  for (int k = 0; k < ns;) {
    int e = k;
    double ore = 0, coke = 0, pv = 0;
    while (e < ns && roles[e] == roles[k])
      ore += sl[e].ore_kg, coke += sl[e].coke_kg, pv += porosity[e], ++e;
    layers.push_back({{"z_min_m", z0 + k * h},
                      {"z_max_m", z0 + e * h},
                      {"role", roles[k]},
                      {"n_slices", e - k},
                      {"ore_kg", ore},
                      {"coke_kg", coke},
                      {"porosity", pv / (e - k)}});
    k = e;
  }
  for (size_t l = 0; l < layers.size(); ++l) {
    const double p = layers[l]["porosity"];
    const bool below_prev = l == 0 || p < layers[l - 1]["porosity"].get<double>();
    const bool below_next = l + 1 == layers.size() || p < layers[l + 1]["porosity"].get<double>();
    layers[l]["porosity_minimum"] = layers.size() > 1 && below_prev && below_next;
  }
  return {{"format", "burdencal.furnace/1"},
          {"dump", dump_path},
          {"timestep", d.timestep},
          {"n_atoms", n},
          {"n_outside_radius", outside},
          {"geometry",
           {{"kind", o.geometry.kind},
            {"sector_deg", o.geometry.sector_deg},
            {"slot_width_m", o.geometry.slot_width_m},
            {"two_sided", two_sided}}},
          {"radius_m", r_max},
          {"bed_bottom_m", z0},
          {"bed_surface_min_m", z_surface},
          {"slice_height_m", h},
          {"ore_kg_total", total.ore},
          {"coke_kg_total", total.coke},
          {"ore_to_coke_total", Num(oc_total)},
          {"S_note",
           "S = (o/c)_i / (o/c)_tot - 1 (thesis Eq. 18 as printed); ratio_to_total = (o/c)_i / "
           "(o/c)_tot"},
          {"radial_boxes", radial},
          {"porosity_by_height", by_height},
          {"layers", layers},
          {"ergun",
           {{"gas_velocity_mps", U},
            {"gas_viscosity_pas", eta},
            {"gas_density_kgm3", rho},
            {"bed_height_m", z_surface - z0},
            {"dp_total_pa", dp_total},
            {"slices", ergun_slices}}}};
}

}  // namespace burdencal::calib
