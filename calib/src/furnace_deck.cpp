// Burden-charging decks for LIGGGHTS: see furnace_deck.h.
#include "burdencal/calib/furnace_deck.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::calib {

namespace fs = std::filesystem;

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kG = 9.80665;

// STL facets of the polygon fan (centre c, rim points) or of a quad (a, b, c, d).
void Triangle(std::ostringstream& s, const double* a, const double* b, const double* c) {
  s << "  facet normal 0 0 0\n    outer loop\n";
  for (const double* p : {a, b, c})
    s << fmt::format("      vertex {:.9g} {:.9g} {:.9g}\n", p[0], p[1], p[2]);
  s << "    endloop\n  endfacet\n";
}
std::string Quad(const double a[3], const double b[3], const double c[3], const double d[3]) {
  std::ostringstream s;
  s << "solid quad\n";
  Triangle(s, a, b, c);
  Triangle(s, a, c, d);
  s << "endsolid quad\n";
  return s.str();
}

// The first type of `role` in the export, or the named material.
int PickType(const ExportCard& e, const std::string& name, const char* role) {
  if (!name.empty()) return e.TypeOf(name);
  for (size_t k = 0; k < e.types.size(); ++k)
    if (e.roles[k] == role) return static_cast<int>(k) + 1;
  throw InputError(e.file, fmt::format("the card has no {} material (give --{} NAME or a "
                                       "material of that role)",
                                       role, role));
}
}  // namespace

ChargingMatrix ParseChargingMatrix(const std::string& text) {
  ChargingMatrix m;
  std::stringstream groups(text);
  std::string g;
  while (std::getline(groups, g, ';')) {
    const auto colon = g.find(':');
    if (colon != 1 || (g[0] != 'C' && g[0] != 'O'))
      throw InputError("--matrix", fmt::format("'{}' must read C:ANGLE,... or O:ANGLE,...", g));
    ChargingMatrix::Layer l{g[0], {}};
    std::stringstream angles(g.substr(2));
    std::string a;
    while (std::getline(angles, a, ',')) {
      char* end = nullptr;
      const double v = std::strtod(a.c_str(), &end);
      if (a.empty() || *end != '\0' || !(v >= 0 && v < 80))
        throw InputError("--matrix", fmt::format("'{}' in '{}': a chute angle is a number in "
                                                 "[0, 80) deg from the vertical",
                                                 a, g));
      l.angles_deg.push_back(v);
    }
    if (l.angles_deg.empty()) throw InputError("--matrix", fmt::format("'{}' has no angle", g));
    m.layers.push_back(l);
  }
  if (m.layers.empty()) throw InputError("--matrix", "the charging matrix is empty");
  return m;
}

bool FurnaceDeckOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (kind != "slot-throat" && kind != "sector-throat")
    return fail("--template must be slot-throat or sector-throat");
  if (!(radius_m > 0) || !(scale > 0 && scale <= 1))
    return fail("--radius-m > 0, --scale in (0, 1]");
  if (!(slot_width_m > 0)) return fail("--slot-width-m must be > 0");
  if (!(sector_deg > 0 && sector_deg <= 90)) return fail("the sector angle must be in (0, 90]");
  if (layers < 1 || layers > 200) return fail("--layers must be in [1, 200]");
  if (!(layer_thickness_m > 0)) return fail("--layer-thickness-m must be > 0");
  if (descent != "uniform" && descent != "center-fast" && descent != "wall-fast")
    return fail("--descent must be uniform, center-fast (Vc > Vw) or wall-fast (Vc < Vw)");
  if (!(descent_ratio >= 1 && descent_ratio <= 10)) return fail("--descent-ratio in [1, 10]");
  if (!(chute_speed_mps > 0)) return fail("--chute-speed-mps must be > 0");
  return true;
}

namespace {

// The deck's types and their materials: ore and coke must be sphere particles, the wall a wall.
struct DeckTypes {
  int ore = 0, coke = 0, wall = 0;
  sim::MaterialCard card;
  const sim::Material& material(const ExportCard& e, int t) const {
    return card.material(card.MaterialIndex(e.types[t - 1], "types"));
  }
};

DeckTypes CheckDeckTypes(const ExportCard& e, const FurnaceDeckOptions& o) {
  DeckTypes t{PickType(e, o.ore, "ore"), PickType(e, o.coke, "coke"), PickType(e, o.wall, "wall"),
              e.Card()};
  for (int k : {t.ore, t.coke}) {
    if (!e.particle[k - 1])
      throw InputError(e.file,
                       fmt::format("materials.{} is a wall, not a particle", e.types[k - 1]));
    if (t.material(e, k).shape != "sphere")
      throw InputError(e.file, fmt::format("materials.{}.shape.kind: the furnace templates take "
                                           "spheres (Table 6's shape proxy with fitted rolling "
                                           "friction)",
                                           e.types[k - 1]));
  }
  if (e.particle[t.wall - 1])
    throw InputError(e.file,
                     fmt::format("materials.{} is a particle, not a wall", e.types[t.wall - 1]));
  return t;
}

// The throat's dimensions (m, s) at the template's scale.
struct ThroatGeometry {
  bool slot = false;
  double R = 0, thick = 0, W = 0, th = 0, d_max = 0, area = 0;
  double v_chute = 0, v_descent = 0, chute = 0, z_tip = 0, zlo = 0, zhi = 0, dt = 0, t_fall = 0;
  long steps(double t) const { return std::max(1L, std::lround(t / dt)); }
};

ThroatGeometry Geometry(const ExportCard& e, const FurnaceDeckOptions& o, const DeckTypes& t,
                        const ChargingMatrix& matrix) {
  ThroatGeometry g;
  g.slot = o.kind == "slot-throat";
  g.R = o.radius_m * o.scale, g.thick = o.layer_thickness_m * o.scale;
  g.W = o.slot_width_m, g.th = o.sector_deg * kPi / 180;
  g.d_max = std::max(t.material(e, t.ore).diameter_m, t.material(e, t.coke).diameter_m);
  g.area = g.slot ? 2 * g.R * g.W : 0.5 * g.th * g.R * g.R;
  g.v_chute = o.chute_speed_mps * std::sqrt(o.scale);  // Froude scaling
  g.v_descent = 0.1 * std::sqrt(o.scale);
  double max_angle = 0;
  for (const auto& l : matrix.layers)
    for (double a : l.angles_deg) max_angle = std::max(max_angle, a);
  // The chute's tip reaches 0.6 R at the widest angle; the fall adds the rest.
  g.chute = 0.6 * g.R / std::max(std::sin(max_angle * kPi / 180), 0.2);
  g.z_tip = 3 * g.thick + 0.1 * o.scale;
  g.zlo = -(o.layers + 1) * g.thick - 2 * g.d_max;
  g.zhi = g.z_tip + 0.2 * o.scale + 4 * g.d_max;
  g.dt = e.dt_s;
  g.t_fall = std::sqrt(2 * g.z_tip / kG) + 0.3;
  return g;
}

// The side walls, and the bottom as a mesh that the uniform descent lowers (its STL files
// written beside the deck).
void WriteWalls(std::ostringstream& in, const ThroatGeometry& g, int t_wall, const fs::path& d) {
  const std::string wall = "wall/gran ${bc_wall_model}";
  const double R = g.R, W = g.W, b0 = 0;
  if (g.slot) {
    in << fmt::format("fix wx1 all {} primitive type {} xplane {:.9g}\n", wall, t_wall, -R)
       << fmt::format("fix wx2 all {} primitive type {} xplane {:.9g}\n", wall, t_wall, R)
       << fmt::format("fix wy1 all {} primitive type {} yplane {:.9g}\n", wall, t_wall, -0.5 * W)
       << fmt::format("fix wy2 all {} primitive type {} yplane {:.9g}\n", wall, t_wall, 0.5 * W);
    const double p[4][3] = {
        {-R, -0.5 * W, b0}, {R, -0.5 * W, b0}, {R, 0.5 * W, b0}, {-R, 0.5 * W, b0}};
    io::WriteFileAtomic(d / "bottom.stl", Quad(p[0], p[1], p[2], p[3]));
  } else {
    in << fmt::format("fix wr all {} primitive type {} zcylinder {:.9g} 0.0 0.0\n", wall, t_wall, R)
       << fmt::format("fix wy0 all {} primitive type {} yplane 0.0\n", wall, t_wall);
    const double c = std::cos(g.th), s = std::sin(g.th);
    const double q[4][3] = {
        {0, 0, g.zlo}, {R * c, R * s, g.zlo}, {R * c, R * s, g.zhi}, {0, 0, g.zhi}};
    io::WriteFileAtomic(d / "side.stl", Quad(q[0], q[1], q[2], q[3]));
    in << fmt::format("fix side all mesh/surface file side.stl type {}\n", t_wall);
    std::ostringstream fan;
    fan << "solid bottom\n";
    const int seg = 24;
    const double centre[3] = {0, 0, b0};
    for (int k = 0; k < seg; ++k) {
      const double a0 = g.th * k / seg, a1 = g.th * (k + 1) / seg;
      const double p0[3] = {R * std::cos(a0), R * std::sin(a0), b0};
      const double p1[3] = {R * std::cos(a1), R * std::sin(a1), b0};
      Triangle(fan, centre, p0, p1);
    }
    fan << "endsolid bottom\n";
    io::WriteFileAtomic(d / "bottom.stl", fan.str());
  }
  in << fmt::format("fix bottom all mesh/surface file bottom.stl type {}\n", t_wall)
     // LIGGGHTS takes one mesh wall fix: the bottom and (sector) the side plane together.
     << "fix wbottom all " << wall
     << (g.slot ? " mesh n_meshes 1 meshes bottom\n" : " mesh n_meshes 2 meshes side bottom\n");
}

// One layer charged from the chute: each ring (and for a slot each side) gets an equal share,
// inserted from a box of 4 diameters at the chute's tip at a rate of a 30 % fill per
// box-crossing time of the stream, given half as long again to make up an insertion the crowd
// held back. `seed` counts the insertions of the deck.
void WriteCharge(std::ostringstream& in, const ThroatGeometry& g, const ChargingMatrix::Layer& l,
                 int layer, const sim::Material& m, long n_layer, int* seed) {
  const int sides = g.slot ? 2 : 1;
  const double vp = kPi / 6 * std::pow(m.diameter_m, 3);
  const long per = std::max(1L, n_layer / static_cast<long>(l.angles_deg.size() * sides));
  const double a_box = 4 * m.diameter_m;
  const long k_box =
      std::max(1L, std::lround(0.3 * a_box * a_box * std::min(a_box, g.W - m.diameter_m) / vp));
  for (size_t ring = 0; ring < l.angles_deg.size(); ++ring)
    for (int side = 0; side < sides; ++side) {
      const double a = l.angles_deg[ring] * kPi / 180;
      const double r_tip = g.chute * std::sin(a);
      const double sign = side == 0 ? 1 : -1;
      double cx, cy, vx, vy;
      if (g.slot) {
        cx = sign * r_tip, cy = 0, vx = sign * g.v_chute * std::sin(a), vy = 0;
      } else {
        cx = r_tip * std::cos(0.5 * g.th), cy = r_tip * std::sin(0.5 * g.th);
        vx = g.v_chute * std::sin(a) * std::cos(0.5 * g.th),
        vy = g.v_chute * std::sin(a) * std::sin(0.5 * g.th);
      }
      const double half_y = g.slot ? 0.5 * (g.W - m.diameter_m) : 0.5 * a_box;
      const std::string id = fmt::format("l{}r{}s{}", layer + 1, ring + 1, side);
      const double leave = a_box / std::max(g.v_chute, 0.5);
      const long every = g.steps(leave);
      const long insertions = (per + k_box - 1) / k_box;
      in << fmt::format("region {} block {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} units box\n", id,
                        cx - 0.5 * a_box, cx + 0.5 * a_box, cy - half_y, cy + half_y, g.z_tip,
                        g.z_tip + a_box)
         << fmt::format(
                "fix ins_{} all insert/rate/region seed {} distributiontemplate "
                "bc_pdd_{} nparticles {} particlerate {:.9g} insert_every {} "
                "overlapcheck yes all_in yes vel constant {:.6g} {:.6g} {:.6g} region "
                "{} ntry_mc 10000\n",
                id, LiggghtsSeedPrime(100 + (*seed)++), m.name, per,
                std::min(per, k_box) / (every * g.dt), every, vx, vy, -g.v_chute * std::cos(a), id)
         << fmt::format("run {}\nunfix ins_{}\n", every * (insertions + insertions / 2 + 1), id);
    }
}

// Descent by one layer's thickness on average. Uniform: the bottom is lowered by it.
// Non-uniform (Fig. 43): the bottom is lowered at the slow zone's rate and particles are
// deleted at the bottom of the fast zone (the centre half of the radius for center-fast, the
// wall half for wall-fast) until it has descended `ratio` times as far: one bottom monolayer (a
// diameter of the layer's particles) per deletion. `bottom` is the bottom's height, lowered.
void WriteDescent(std::ostringstream& in, const ThroatGeometry& g, const FurnaceDeckOptions& o,
                  int layer, const sim::Material& m, double* bottom) {
  const double rc = 0.5 * g.R;
  const double a_c = g.slot ? 2 * rc * g.W : 0.5 * g.th * rc * rc;
  const bool center_fast = o.descent == "center-fast";
  const double ratio = o.descent == "uniform" ? 1 : o.descent_ratio;
  const double a_fast = center_fast ? a_c : g.area - a_c, a_slow = g.area - a_fast;
  const double h_slow = g.thick * g.area / (a_slow + ratio * a_fast);
  in << fmt::format("fix lower all move/mesh mesh bottom linear 0.0 0.0 {:.9g}\n", -g.v_descent)
     << fmt::format("run {}\nunfix lower\nrun {}\n", g.steps(h_slow / g.v_descent), g.steps(0.2));
  *bottom -= h_slow;
  const int deletions =
      o.descent == "uniform"
          ? 0
          : std::max(1, static_cast<int>(std::lround((ratio - 1) * h_slow / m.diameter_m)));
  const double z0 = *bottom - g.d_max, z1 = *bottom + 0.5 * m.diameter_m + 0.25 * m.diameter_m;
  const std::string del = fmt::format("del{}", layer + 1);
  if (deletions > 0) {
    if (g.slot && center_fast)
      in << fmt::format("region {} block {:.9g} {:.9g} INF INF {:.9g} {:.9g} units box\n", del, -rc,
                        rc, z0, z1);
    if (g.slot && !center_fast)
      in << fmt::format("region {}a block INF {:.9g} INF INF {:.9g} {:.9g} units box\n", del, -rc,
                        z0, z1)
         << fmt::format("region {}b block {:.9g} INF INF INF {:.9g} {:.9g} units box\n", del, rc,
                        z0, z1)
         << fmt::format("region {} union 2 {}a {}b\n", del, del, del);
    if (!g.slot && center_fast)
      in << fmt::format("region {} cylinder z 0 0 {:.9g} {:.9g} {:.9g} units box\n", del, rc, z0,
                        z1);
    if (!g.slot && !center_fast)
      in << fmt::format("region {} cylinder z 0 0 {:.9g} {:.9g} {:.9g} side out units box\n", del,
                        rc, z0, z1);
  }
  for (int c = 0; c < deletions; ++c)
    in << fmt::format("delete_atoms region {}\nrun {}\n", del, g.steps(0.15));
}

}  // namespace

std::string WriteFurnaceDeck(const ExportCard& e, const FurnaceDeckOptions& o,
                             const std::string& dir) {
  std::string err;
  if (!o.IsValid(&err)) throw InputError("burdencal export --template", err);
  const ChargingMatrix matrix = ParseChargingMatrix(o.matrix);
  const DeckTypes t = CheckDeckTypes(e, o);
  const ThroatGeometry g = Geometry(e, o, t, matrix);
  const double R = g.R, d_max = g.d_max;

  fs::create_directories(dir);
  const fs::path d(dir);
  WriteLiggghtsExport(e, dir);
  std::ostringstream in;
  in << fmt::format(
            "# burdencal {} deck (thesis §4.3, Table 6): throat radius {:.4g} m ({:.4g} m x scale "
            "{:.4g}), {} layers of {:.4g} m from the charging matrix \"{}\", descent {}{}.\n"
            "# Materials: {} (ore, type {}), {} (coke, type {}), {} (walls, type {}) from "
            "materials.in.\n",
            o.kind, R, o.radius_m, o.scale, o.layers, g.thick, o.matrix, o.descent,
            o.descent == "uniform" ? "" : fmt::format(" (ratio {:.3g})", o.descent_ratio),
            e.types[t.ore - 1], t.ore, e.types[t.coke - 1], t.coke, e.types[t.wall - 1], t.wall)
     << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
        "communicate single vel yes\nunits si\n"
     << (g.slot ? "# a thin slot: ranks split the radius and the height\nprocessors * 1 *\n"
                : "# a sector: ranks split the horizontal plane\nprocessors * * 1\n");
  if (g.slot)
    in << fmt::format("region reg block {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} units box\n",
                      -R - d_max, R + d_max, -0.5 * g.W - d_max, 0.5 * g.W + d_max, g.zlo, g.zhi);
  else
    in << fmt::format("region reg block {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} units box\n",
                      -d_max, R + d_max, -d_max, R * std::sin(g.th) + d_max, g.zlo, g.zhi);
  in << fmt::format("create_box {} reg\n", e.types.size())
     << fmt::format("neighbor {:.9g} bin\nneigh_modify delay 0\nhard_particles yes\n", 0.3 * d_max)
     << "include materials.in\ninclude templates.in\ntimestep ${bc_dt}\n"
     << fmt::format("fix gravi all gravity {} vector 0.0 0.0 -1.0\n", kG)
     << "thermo_modify lost ignore norm no\n";
  if (1 != t.ore && 1 != t.coke && 1 != t.wall)  // LIGGGHTS wants the types in use to start at 1
    in << "fix bc_type1_in_use all wall/gran ${bc_wall_model}"
       << fmt::format(" primitive type 1 zplane {:.9g}\n", g.zlo + 0.5 * d_max);
  WriteWalls(in, g, t.wall, d);
  in << "fix integr all nve/sphere\nthermo 20000\n";

  double bottom = 0;  // the bottom's height as the descent lowers it
  int seed = 0;
  for (int layer = 0; layer < o.layers; ++layer) {
    const auto& l = matrix.layers[layer % matrix.layers.size()];
    const int type = l.role == 'C' ? t.coke : t.ore;
    const sim::Material& m = t.material(e, type);
    const double vp = kPi / 6 * std::pow(m.diameter_m, 3);
    const long n_layer = std::max(1L, std::lround(g.thick * g.area * 0.6 / vp));
    in << fmt::format("# layer {}: {} ({}), {} particles at chute angles", layer + 1,
                      l.role == 'C' ? "coke" : "ore", m.name, n_layer);
    for (double a : l.angles_deg) in << " " << a;
    in << "\n";
    WriteCharge(in, g, l, layer, m, n_layer, &seed);
    in << fmt::format("run {}\n", g.steps(g.t_fall));
    WriteDescent(in, g, o, layer, m, &bottom);
    in << fmt::format(
        "dump d{} all custom 1 layer_{}.dump id type x y z radius\nrun 0\nundump d{}\n", layer + 1,
        layer + 1, layer + 1);
  }
  in << "dump final all custom 1 final.dump id type x y z radius\nrun 0\n";
  const fs::path path = d / "in.furnace";
  io::WriteFileAtomic(path, in.str());
  return path.string();
}

}  // namespace burdencal::calib
