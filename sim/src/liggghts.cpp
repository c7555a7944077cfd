// LIGGGHTS decks: see liggghts.h.
#include "burdencal/sim/liggghts.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/step_restitution.h"

namespace burdencal::sim {

std::vector<std::string> LiggghtsCannotExpress(const MaterialCard& card, const ScenarioOptions& o) {
  std::vector<std::string> out;
  const Material& m = card.material(o.material);
  for (const int other : {o.material, o.surface}) {
    const PairParameters& p = card.Pair(o.material, other);
    const std::string pair = m.name + "-" + card.material(other).name;
    if (p.kinetic_friction < p.static_friction)
      out.push_back(
          fmt::format("{} kinetic_friction {} < static_friction {}: the deck slides at "
                      "mu_s",
                      pair, p.kinetic_friction, p.static_friction));
    if (p.restitution_velocity_exponent != 0)
      out.push_back(
          fmt::format("{} restitution_velocity_exponent {}: the deck's restitution is "
                      "the constant e at 1 m/s",
                      pair, p.restitution_velocity_exponent));
    if (p.rolling_damping_per_s > 0)
      out.push_back(fmt::format("{} rolling_damping_per_s {}: the deck has EPSD2 alone", pair,
                                p.rolling_damping_per_s));
    if (other == o.material && o.surface == o.material) break;
  }
  if (m.air_drag_per_m > 0)
    out.push_back(
        fmt::format("{} air_drag_per_m {}: the deck has no drag", m.name, m.air_drag_per_m));
  return out;
}

namespace {
// SJKR cohesion (LIGGGHTS's `cohesion sjkr`, F = k A) is on in a deck when the particle's pair
// with itself or with the surface has it, as it is in our engine (contact.h).
bool Cohesive(const MaterialCard& card, const ScenarioOptions& o) {
  return card.Pair(o.material, o.material).cohesion_energy_density_jm3 > 0 ||
         card.Pair(o.material, o.surface).cohesion_energy_density_jm3 > 0;
}
std::string ContactModel(const MaterialCard& card, const ScenarioOptions& o) {
  return std::string("model hertz tangential history") +
         (Cohesive(card, o) ? " cohesion sjkr" : "") + " rolling_friction epsd2";
}
std::string WallModel(const MaterialCard& card, const ScenarioOptions& o) {
  return "wall/gran " + ContactModel(card, o);
}

std::string NotExpressedComments(const MaterialCard& card, const ScenarioOptions& o) {
  std::string s;
  for (const auto& line : LiggghtsCannotExpress(card, o))
    s += "# not in LIGGGHTS 3.8: " + line + "\n";
  return s;
}

// Materials of a two-type deck (1: the particle, 2: the surface) and the contact model, the
// restitutions those our engine uses at step dt_s (step_restitution.h).
std::string MaterialBlock(const MaterialCard& card, const ScenarioOptions& o, double dt_s) {
  const Material& p = card.material(o.material);
  const Material& s = card.material(o.surface);
  const PairParameters& pp = card.Pair(o.material, o.material);
  const PairParameters& ps = card.Pair(o.material, o.surface);
  // Surface–surface values never act (the surface is a wall) but LIGGGHTS wants a full matrix.
  PairParameters ss = ps;
  try {
    ss = card.Pair(o.surface, o.surface);
  } catch (const InputError&) {
  }
  const ContactBody b = RepresentativeContactBody(card, o.material, DiameterOf(card, o));
  const double v_ref = o.sim.restitution_reference_speed_mps;
  const double e_pp = StepCorrectedRestitution(card, o.material, o.material, b.radius, b.mass,
                                               b.radius, b.mass, dt_s, o.sim.youngs_scale, v_ref);
  const double e_ps = StepCorrectedRestitution(card, o.material, o.surface, b.radius, b.mass, 0, 0,
                                               dt_s, o.sim.youngs_scale, v_ref);
  const double scale = o.sim.youngs_scale;
  return NotExpressedComments(card, o) +
         fmt::format("fix m1 all property/global youngsModulus peratomtype {:.9g} {:.9g}\n",
                     p.youngs_modulus_pa * scale, s.youngs_modulus_pa * scale) +
         fmt::format("fix m2 all property/global poissonsRatio peratomtype {} {}\n",
                     p.poisson_ratio, s.poisson_ratio) +
         fmt::format(
             "fix m3 all property/global coefficientRestitution peratomtypepair 2 {:.9g} {:.9g} "
             "{:.9g} {}\n",
             e_pp, e_ps, e_ps, ss.restitution) +
         fmt::format(
             "fix m4 all property/global coefficientFriction peratomtypepair 2 {} {} {} {}\n",
             pp.static_friction, ps.static_friction, ps.static_friction, ss.static_friction) +
         fmt::format(
             "fix m5 all property/global coefficientRollingFriction peratomtypepair 2 {} {} {} "
             "{}\n",
             pp.rolling_friction, ps.rolling_friction, ps.rolling_friction, ss.rolling_friction) +
         (Cohesive(card, o)
              ? fmt::format("fix m6 all property/global cohesionEnergyDensity peratomtypepair 2 "
                            "{:.9g} {:.9g} {:.9g} {:.9g}\n",
                            pp.cohesion_energy_density_jm3, ps.cohesion_energy_density_jm3,
                            ps.cohesion_energy_density_jm3, ss.cohesion_energy_density_jm3)
              : std::string()) +
         "pair_style gran " + ContactModel(card, o) + "\npair_coeff * *\n";
}

// Every deck: granular atoms with a map, fixed boundaries, SI units.
constexpr const char* kDeckPreamble =
    "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
    "communicate single vel yes\nunits si\n";

// The part every one-particle deck (drop, roll, tilt) shares: the box `region_block` (the
// arguments of `region reg block`), neighbour settings, materials, time step.
std::string OneParticleHead(const MaterialCard& card, const ScenarioOptions& o,
                            const std::string& region_block, double dt_s) {
  return std::string(kDeckPreamble) + "region reg block " + region_block + " units box\n" +
         "create_box 2 reg\nneighbor 0.002 bin\nneigh_modify delay 0\nhard_particles yes\n" +
         MaterialBlock(card, o, dt_s) + fmt::format("timestep {:.9g}\n", dt_s);
}

// The particle of a one-particle deck, at rest with its centre at height z.
std::string OneParticleAt(const MaterialCard& card, const ScenarioOptions& o, double z) {
  const double d = DiameterOf(card, o);
  return fmt::format("create_atoms 1 single 0 0 {:.9g} units box\n", z) +
         fmt::format("set atom 1 diameter {:.9g} density {:.9g}\n", d,
                     card.material(o.material).density_kgm3) +
         "velocity all set 0 0 0\n";
}

// The deck's run of duration_s, then the deck written atomically as DIR/name.
std::string WriteDeck(std::ostringstream& in, double duration_s, double dt_s,
                      const std::string& dir, const char* name) {
  in << fmt::format("run {}\n", static_cast<long>(std::ceil(duration_s / dt_s)));
  std::filesystem::create_directories(dir);
  const auto path = std::filesystem::path(dir) / name;
  io::WriteFileAtomic(path, in.str());
  return path.string();
}

// The rows of DIR/traj.txt (written by a deck's `fix print`) with at least `columns` numbers;
// comment lines and shorter lines are skipped. `path` receives the file's name for errors.
std::vector<std::vector<double>> ReadTrajectoryRows(const std::string& dir, int columns,
                                                    std::string* path) {
  *path = (std::filesystem::path(dir) / "traj.txt").string();
  std::ifstream in(*path);
  if (!in) throw InputError(*path, "LIGGGHTS wrote no trajectory");
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::vector<double> row(columns);
    bool ok = true;
    for (double& v : row) ok = ok && static_cast<bool>(ls >> v);
    if (ok) rows.push_back(std::move(row));
  }
  return rows;
}
}  // namespace

std::string WriteLiggghtsDropDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double height_m, double dt_s, double duration_s,
                                  const std::string& dir) {
  const double d = DiameterOf(card, o);
  std::ostringstream in;
  in << "# burdencal: drop of one " << card.material(o.material).name << " sphere onto a "
     << card.material(o.surface).name << " plate\n"
     << OneParticleHead(card, o, fmt::format("-0.1 0.1 -0.1 0.1 -0.01 {}", height_m + d + 0.1),
                        dt_s)
     << fmt::format("fix gravi all gravity {} vector 0.0 0.0 -1.0\n", -o.sim.gravity.z())
     << "fix plate all " << WallModel(card, o) << " primitive type 2 zplane 0.0\n"
     << OneParticleAt(card, o, height_m + 0.5 * d) << "fix integr all nve/sphere\n"
     << "variable t equal time\nvariable z equal z[1]\nvariable vz equal vz[1]\n"
     << "fix out all print 1 \"${t} ${z} ${vz}\" file traj.txt screen no\n"
     << "thermo 10000\n";
  return WriteDeck(in, duration_s, dt_s, dir, "in.drop");
}

std::string WriteLiggghtsRollDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double slope_deg, double dt_s, double duration_s,
                                  const std::string& dir) {
  const double d = DiameterOf(card, o);
  const double th = slope_deg * 3.14159265358979323846 / 180, g = -o.sim.gravity.z();
  const long every = std::max(1L, std::lround(1.0 / (o.sample_fps * dt_s)));
  std::ostringstream in;
  in << "# burdencal: one " << card.material(o.material).name << " sphere rolling down a "
     << slope_deg << " deg " << card.material(o.surface).name
     << " slope (gravity tilted, slope = the plane z = 0)\n"
     << OneParticleHead(card, o, "-0.05 2.0 -0.05 0.05 -0.01 0.1", dt_s)
     << fmt::format("fix gravi all gravity {} vector {:.12g} 0.0 {:.12g}\n", g, std::sin(th),
                    -std::cos(th))
     << "fix slope all " << WallModel(card, o) << " primitive type 2 zplane 0.0\n"
     << OneParticleAt(card, o, 0.5 * d) << "fix integr all nve/sphere\n"
     << "variable t equal time\nvariable x equal x[1]\nvariable z equal z[1]\n"
     << "variable vx equal vx[1]\n"
     << fmt::format(
            "fix out all print {} \"${{t}} ${{x}} ${{z}} ${{vx}}\" file traj.txt screen no\n",
            every)
     << "thermo 100000\n";
  return WriteDeck(in, duration_s, dt_s, dir, "in.roll");
}

RollResult ReadLiggghtsRoll(const std::string& dir, double radius_m) {
  std::string path;
  RollResult r;
  for (const auto& row : ReadTrajectoryRows(dir, 4, &path)) {  // t x z vx
    r.trajectory.push_back({row[0], Vec3(row[1], 0, row[2]), Vec3(row[3], 0, 0)});
    r.s_m.push_back(row[1]);
  }
  if (r.trajectory.size() < 8) throw InputError(path, "LIGGGHTS trajectory too short");
  r.rolls = r.s_m.back() > radius_m;
  r.accel_mps2 = RollAcceleration(r);
  return r;
}

std::string WriteLiggghtsTiltDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double start_deg, double rate_deg_s, double dt_s,
                                  double duration_s, const std::string& dir) {
  const double d = DiameterOf(card, o), g = -o.sim.gravity.z();
  std::ostringstream in;
  in << "# burdencal: one glued " << card.material(o.material).name << " particle on a "
     << card.material(o.surface).name << " plane tilting from " << start_deg << " deg at "
     << rate_deg_s << " deg/s (gravity turns, the plane is z = 0)\n"
     << OneParticleHead(card, o, "-0.05 1.0 -0.05 0.05 -0.01 0.1", dt_s)
     << fmt::format("variable tilt equal {:.12g}+{:.12g}*time\n", start_deg, rate_deg_s)
     << fmt::format("fix gravi all gravity {} chute v_tilt\n", g) << "fix plane all "
     << WallModel(card, o) << " primitive type 2 zplane 0.0\n"
     << OneParticleAt(card, o, 0.5 * d)
     << "# translation only: the particle is glued to its plate and cannot roll\n"
     << "fix integr all nve\n"
     << "variable t equal time\nvariable x equal x[1]\nvariable vx equal vx[1]\n"
     << "fix out all print 10 \"${t} ${x} ${vx}\" file traj.txt screen no\n"
     << "thermo 100000\n";
  return WriteDeck(in, duration_s, dt_s, dir, "in.tilt");
}

TiltResult ReadLiggghtsTilt(const std::string& dir, double start_deg, double rate_deg_s) {
  std::string path;
  TiltResult r;
  SlideOnset onset;
  for (const auto& row : ReadTrajectoryRows(dir, 3, &path)) {  // t x vx
    const double t = row[0];
    r.trajectory.push_back({t, Vec3(row[1], 0, 0), Vec3(row[2], 0, 0)});
    r.plane_deg.push_back(start_deg + rate_deg_s * t);
    r.slide_m.push_back(row[1]);
    if (onset.Add(t, std::abs(row[2])) && r.onset_angle_deg < 0)
      r.onset_angle_deg = start_deg + rate_deg_s * onset.time_s();
  }
  if (r.trajectory.size() < 8) throw InputError(path, "LIGGGHTS trajectory too short");
  return r;
}

DropResult ReadLiggghtsDrop(const std::string& dir, double radius_m) {
  std::string path;
  DropResult r;
  bool in_contact = false;
  double v_prev = 0, v_in = 0, t_in = 0;
  for (const auto& row : ReadTrajectoryRows(dir, 3, &path)) {  // t z vz
    const double t = row[0], z = row[1], vz = row[2];
    ++r.steps;
    const bool touching = z < radius_m;
    if (touching && !in_contact) v_in = std::abs(v_prev), t_in = t;
    if (!touching && in_contact) r.impacts.push_back({0.5 * (t_in + t), v_in, vz, vz / v_in});
    in_contact = touching;
    v_prev = vz;
    r.trajectory.push_back({t, Vec3(0, 0, z), Vec3(0, 0, vz)});
  }
  if (r.trajectory.empty()) throw InputError(path, "LIGGGHTS trajectory is empty");
  return r;
}

}  // namespace burdencal::sim

namespace burdencal::sim {

std::string WriteLiggghtsBedDeck(const MaterialCard& card, const std::vector<Vec3>& x,
                                 double radius_m, double half_m, double dt_s, long steps,
                                 const std::string& dir) {
  const Material& m = card.material(0);
  const PairParameters& p = card.Pair(0, 0);
  const ContactBody sphere = RepresentativeContactBody(card, 0, 2 * radius_m);
  double ztop = 0;
  for (const auto& q : x) ztop = std::max(ztop, q.z());
  std::ostringstream data;
  data << "burdencal bed\n\n"
       << x.size() << " atoms\n1 atom types\n\n"
       << fmt::format(
              "{:.9g} {:.9g} xlo xhi\n{:.9g} {:.9g} ylo yhi\n{:.9g} {:.9g} zlo zhi\n\nAtoms\n\n",
              -half_m, half_m, -half_m, half_m, -0.01, ztop + 0.05);
  for (size_t i = 0; i < x.size(); ++i)
    data << fmt::format("{} 1 {:.9g} {:.9g} {:.12g} {:.12g} {:.12g}\n", i + 1, 2 * radius_m,
                        m.density_kgm3, x[i].x(), x[i].y(), x[i].z());
  std::ostringstream in;
  // μr = 0: Hertz–Mindlin alone (EPSD2 with a zero cap acts nothing), the model combination
  // LIGGGHTS's build optimises; it warns that it runs EPSD2 unoptimised.
  const bool rolling = p.rolling_friction > 0;
  const std::string model =
      std::string("model hertz tangential history") + (rolling ? " rolling_friction epsd2" : "");
  in << "# burdencal bench: settled bed, same contact model\n"
     << kDeckPreamble << "hard_particles yes\n"
     << "read_data bed.data\n"
     << fmt::format("neighbor {:.9g} bin\nneigh_modify delay 0\n", 0.3 * 2 * radius_m)
     << fmt::format("fix m1 all property/global youngsModulus peratomtype {:.9g}\n",
                    m.youngs_modulus_pa)
     << fmt::format("fix m2 all property/global poissonsRatio peratomtype {}\n", m.poisson_ratio)
     // The restitution our engine uses between two bed spheres at this step (the walls, which
     // ours correct for a sphere's own mass, differ by a fraction of that correction).
     << fmt::format("fix m3 all property/global coefficientRestitution peratomtypepair 1 {:.9g}\n",
                    StepCorrectedRestitution(card, 0, 0, sphere.radius, sphere.mass, sphere.radius,
                                             sphere.mass, dt_s, 1.0,
                                             SimOptions().restitution_reference_speed_mps))
     << fmt::format("fix m4 all property/global coefficientFriction peratomtypepair 1 {}\n",
                    p.static_friction);
  if (rolling)
    in << fmt::format(
        "fix m5 all property/global coefficientRollingFriction peratomtypepair 1 {}\n",
        p.rolling_friction);
  in << "pair_style gran " << model << "\npair_coeff * *\n"
     << fmt::format("timestep {:.9g}\n", dt_s)
     << "fix gravi all gravity 9.80665 vector 0.0 0.0 -1.0\n"
     << "fix wz all wall/gran " << model << " primitive type 1 zplane 0.0\n"
     << fmt::format("fix wx1 all wall/gran {} primitive type 1 xplane {:.9g}\n", model, -half_m)
     << fmt::format("fix wx2 all wall/gran {} primitive type 1 xplane {:.9g}\n", model, half_m)
     << fmt::format("fix wy1 all wall/gran {} primitive type 1 yplane {:.9g}\n", model, -half_m)
     << fmt::format("fix wy2 all wall/gran {} primitive type 1 yplane {:.9g}\n", model, half_m)
     << "fix integr all nve/sphere\nthermo 5000\n"
     << fmt::format("run {}\n", steps);
  std::filesystem::create_directories(dir);
  io::WriteFileAtomic(std::filesystem::path(dir) / "bed.data", data.str());
  const auto path = std::filesystem::path(dir) / "in.bed";
  io::WriteFileAtomic(path, in.str());
  return path.string();
}

namespace {
// ASCII STL of the frustum between (z0, r0) and (z1, r1) about the z axis, `segments` facets
// around (the chord error r (1 − cos(π/segments)) is 0.05 % of r at 96).
void AppendFrustum(std::ostringstream& stl, double z0, double r0, double z1, double r1,
                   int segments) {
  const double kPi = 3.14159265358979323846;
  auto vertex = [&](double r, double a, double z) {
    stl << fmt::format("      vertex {:.9g} {:.9g} {:.9g}\n", r * std::cos(a), r * std::sin(a), z);
  };
  for (int k = 0; k < segments; ++k) {
    const double a0 = 2 * kPi * k / segments, a1 = 2 * kPi * (k + 1) / segments;
    const double am = 0.5 * (a0 + a1);
    for (int tri = 0; tri < 2; ++tri) {
      stl << fmt::format("  facet normal {:.6g} {:.6g} 0\n    outer loop\n", std::cos(am),
                         std::sin(am));
      if (tri == 0)
        vertex(r0, a0, z0), vertex(r0, a1, z0), vertex(r1, a1, z1);
      else
        vertex(r0, a0, z0), vertex(r1, a1, z1), vertex(r1, a0, z1);
      stl << "    endloop\n  endfacet\n";
    }
  }
}
}  // namespace

namespace {
// The lines both heap decks share: materials, time step, gravity, the funnel mesh, the table
// and the gate.
std::string HeapWalls(const MaterialCard& card, const ScenarioOptions& o, const HeapResult& heap,
                      const LiggghtsMaterials& m) {
  const bool own = m.include_path.empty();
  const std::string wall = own ? WallModel(card, o) : "wall/gran ${bc_wall_model}";
  const std::string materials =
      own ? MaterialBlock(card, o, heap.dt_s) : "include " + m.include_path + "\n";
  // LIGGGHTS refuses a granular run whose types in use do not start at 1 ("Atom types must
  // start from 1"); when neither of the heap's types is 1, a plane of type 1 below the table
  // (which no particle passes) puts it in use.
  const std::string type1 =
      own || m.particle_type == 1 || m.surface_type == 1
          ? ""
          : "fix bc_type1_in_use all " + wall + " primitive type 1 zplane -0.05\n";
  return "thermo_modify lost ignore norm no\n" + materials + type1 +
         fmt::format("timestep {:.9g}\n", heap.dt_s) +
         fmt::format("fix gravi all gravity {} vector 0.0 0.0 -1.0\n", -o.sim.gravity.z()) +
         fmt::format("fix funnel all mesh/surface file funnel.stl type {}\n", m.surface_type) +
         "fix walls all " + wall + " mesh n_meshes 1 meshes funnel\n" + "fix table all " + wall +
         fmt::format(" primitive type {} zplane 0.0\n", m.surface_type) + "fix gate all " + wall +
         fmt::format(" primitive type {} zplane {:.9g}\n", m.surface_type, heap.geometry.z_orifice);
}

// The end both heap decks share: the steps our run settled on the gate (at least
// `min_settle`), then as many steps as our run took after it opened, and the spheres at the
// end in DIR/final.dump.
std::string HeapRuns(const HeapResult& heap, long min_settle = 0) {
  const long ours_settle = std::lround(heap.gate_open_s / heap.dt_s);
  const long settle = std::max(ours_settle, min_settle);
  const long flow = std::max(1L, heap.steps - ours_settle);
  return fmt::format("thermo 20000\nrun {}\nunfix gate\nrun {}\n", settle, flow) +
         "dump final all custom 1 final.dump id type x y z radius\nrun 0\n";
}

// The clump-heap deck: LIGGGHTS cannot read rigid bodies from a data file, so it fills the
// hopper itself: `fix insert/pack` puts the same number of bodies of the same template
// (`particletemplate/multisphere`, mass and inertia by its Monte Carlo integration), in random
// positions and orientations, into a cylinder above the funnel at a bounding-sphere volume
// fraction of 0.2; the tube of the mesh is extended to hold it. The bodies move by
// `fix multisphere`. Settling lasts until they have fallen onto the gate, and at least as
// long as ours; the flow runs our number of steps. Appends the tube to `stl`.
std::string ClumpHeapDeck(const MaterialCard& card, const ScenarioOptions& o,
                          const HeapResult& heap, double half, const LiggghtsMaterials& m,
                          std::ostringstream* stl) {
  const HeapGeometry& g = heap.geometry;
  const ClumpTemplate t = TemplateFor(card, o.material);
  const Material& p = card.material(o.material);
  const double kPi = 3.14159265358979323846, grav = -o.sim.gravity.z();
  const double fill_d = 2 * BoundingRadius(t);
  const long n = heap.n_particles;
  double r_min = 1e300;
  for (const auto& s : t.spheres) r_min = std::min(r_min, s.radius);
  const double z_funnel_top = g.z_orifice + g.funnel_height;
  const double r_fill = g.r_hopper - 0.6 * fill_d;
  const double h_fill = n * (kPi / 6 * fill_d * fill_d * fill_d) / (0.2 * kPi * r_fill * r_fill);
  const double z_fill1 = z_funnel_top + h_fill + fill_d, top = z_fill1 + fill_d;
  AppendFrustum(*stl, z_funnel_top, g.r_hopper, top, g.r_hopper, 96);
  const double fall_s = std::sqrt(2 * (z_fill1 - g.z_orifice) / grav) + 0.3;
  std::string spheres;
  for (const auto& s : t.spheres)
    spheres += fmt::format(" {:.9g} {:.9g} {:.9g} {:.9g}", s.center.x(), s.center.y(), s.center.z(),
                           s.radius);
  std::ostringstream in;
  in << "# burdencal: fixed-funnel heap (thesis Fig. 26) of " << n << " " << p.name << " "
     << heap.shape << "s (" << t.spheres.size()
     << "-sphere clumps); LIGGGHTS fills the hopper itself (random positions and "
        "orientations); the same time step and flow steps as burdencal's run\n"
     << kDeckPreamble << "hard_particles yes\n"
     << fmt::format("region reg block {:.9g} {:.9g} {:.9g} {:.9g} -0.01 {:.9g} units box\n", -half,
                    half, -half, half, top + 0.05)
     << fmt::format("create_box {} reg\n", m.n_types)
     << fmt::format("neighbor {:.9g} bin\nneigh_modify delay 0\n", 0.6 * r_min)
     << HeapWalls(card, o, heap, m)
     << fmt::format(
            "fix pts1 all particletemplate/multisphere 15485863 atom_type {} density constant {} "
            "nspheres {} ntry 1000000 spheres{} type 1\n",
            m.particle_type, p.density_kgm3, t.spheres.size(), spheres)
     << "fix pdd1 all particledistribution/discrete 32452843 1 pts1 1.0\n"
     << "fix ms all multisphere\n"
     << fmt::format("region fill cylinder z 0 0 {:.9g} {:.9g} {:.9g} units box\n", r_fill,
                    z_funnel_top, z_fill1)
     << fmt::format(
            "fix ins all insert/pack seed 49979687 distributiontemplate pdd1 vel constant 0 0 0 "
            "insert_every once overlapcheck yes all_in yes particles_in_region {} region fill\n",
            n)
     << HeapRuns(heap, std::lround(fall_s / heap.dt_s));
  return in.str();
}
}  // namespace

std::string WriteLiggghtsHeapDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  const HeapResult& heap, const std::string& dir,
                                  const LiggghtsMaterials& materials) {
  const HeapGeometry& g = heap.geometry;
  const double d = DiameterOf(card, o);
  const Material& p = card.material(o.material);
  const double top = g.z_orifice + g.funnel_height + g.tube_height;
  // The table is infinite for us; LIGGGHTS needs a box: wide enough for the heap's foot.
  const double half = std::max(0.4, 40 * d);
  std::ostringstream stl;
  stl << "solid funnel\n";
  AppendFrustum(stl, g.z_orifice, g.r_orifice, g.z_orifice + g.funnel_height, g.r_hopper, 96);
  const auto path = std::filesystem::path(dir) / "in.heap";
  if (heap.shape != "sphere") {
    const std::string deck = ClumpHeapDeck(card, o, heap, half, materials, &stl);
    stl << "endsolid funnel\n";
    std::filesystem::create_directories(dir);
    io::WriteFileAtomic(std::filesystem::path(dir) / "funnel.stl", stl.str());
    io::WriteFileAtomic(path, deck);
    return path.string();
  }
  AppendFrustum(stl, g.z_orifice + g.funnel_height, g.r_hopper, top, g.r_hopper, 96);
  stl << "endsolid funnel\n";
  std::ostringstream data;
  data << "burdencal heap filling\n\n"
       << heap.initial_x.size() << " atoms\n"
       << materials.n_types << " atom types\n\n"
       << fmt::format(
              "{:.9g} {:.9g} xlo xhi\n{:.9g} {:.9g} ylo yhi\n{:.9g} {:.9g} zlo zhi\n\nAtoms\n\n",
              -half, half, -half, half, -0.01, top + 0.05);
  // Each sphere's own diameter: a size distribution's classes as our run placed them.
  const bool sized = heap.initial_radius.size() == heap.initial_x.size();
  for (size_t i = 0; i < heap.initial_x.size(); ++i)
    data << fmt::format("{} {} {:.9g} {:.9g} {:.12g} {:.12g} {:.12g}\n", i + 1,
                        materials.particle_type, sized ? 2 * heap.initial_radius[i] : d,
                        p.density_kgm3, heap.initial_x[i].x(), heap.initial_x[i].y(),
                        heap.initial_x[i].z());
  std::ostringstream in;
  in << "# burdencal: fixed-funnel heap (thesis Fig. 26) of " << heap.initial_x.size() << " "
     << p.name << " spheres, the same filling, time step and step counts as burdencal's run\n"
     << kDeckPreamble << "hard_particles yes\n"
     << "read_data heap.data\n"
     << fmt::format("neighbor {:.9g} bin\nneigh_modify delay 0\n", 0.3 * d)
     << HeapWalls(card, o, heap, materials) << "fix integr all nve/sphere\n"
     << HeapRuns(heap);
  std::filesystem::create_directories(dir);
  io::WriteFileAtomic(std::filesystem::path(dir) / "funnel.stl", stl.str());
  io::WriteFileAtomic(std::filesystem::path(dir) / "heap.data", data.str());
  io::WriteFileAtomic(path, in.str());
  return path.string();
}

HeapResult ReadLiggghtsHeap(const std::string& dir) {
  const auto path = std::filesystem::path(dir) / "final.dump";
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "LIGGGHTS wrote no final dump");
  HeapResult r;
  std::string line;
  bool atoms = false;
  while (std::getline(in, line)) {
    if (line.rfind("ITEM: ATOMS", 0) == 0) {
      atoms = true;
      continue;
    }
    if (line.rfind("ITEM:", 0) == 0) {
      atoms = false;
      continue;
    }
    if (!atoms) continue;
    std::istringstream ls(line);
    long id;
    int type;
    double x, y, z, rad;
    if (!(ls >> id >> type >> x >> y >> z >> rad))
      throw InputError(path.string(), "bad atom line: " + line);
    r.x.emplace_back(x, y, z);
    r.radius.push_back(rad);
  }
  if (r.x.empty()) throw InputError(path.string(), "final dump holds no atoms");
  r.n_particles = static_cast<int>(r.x.size());
  return r;
}

double LiggghtsLoopTime(const std::string& log_path) {
  std::ifstream in(log_path);
  if (!in) throw InputError(log_path, "no LIGGGHTS log");
  std::string line;
  double t = -1;
  while (std::getline(in, line)) {
    const auto k = line.find("Loop time of ");
    if (k != std::string::npos) t = std::stod(line.substr(k + 13));
  }
  if (t < 0) throw InputError(log_path, "LIGGGHTS log has no 'Loop time' line (the run failed?)");
  return t;
}

}  // namespace burdencal::sim
