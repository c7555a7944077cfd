// LIGGGHTS decks: see liggghts.h.
#include "burdencal/sim/liggghts.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"

namespace burdencal::sim {

std::string WriteLiggghtsDropDeck(const MaterialCard& card, const ScenarioOptions& o,
                                  double height_m, double dt_s, double duration_s,
                                  const std::string& dir) {
  const Material& p = card.material(o.material);
  const Material& s = card.material(o.surface);
  const PairParameters& pp = card.Pair(o.material, o.material);
  const PairParameters& ps = card.Pair(o.material, o.surface);
  // Surface–surface values never act (the plate is a wall) but LIGGGHTS wants a full matrix.
  PairParameters ss = ps;
  try {
    ss = card.Pair(o.surface, o.surface);
  } catch (const InputError&) {
  }
  const double d = DiameterOf(card, o);
  const double scale = o.sim.youngs_scale;
  std::ostringstream in;
  in << "# burdencal: drop of one " << p.name << " sphere onto a " << s.name << " plate\n"
     << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
     << "communicate single vel yes\nunits si\n"
     << fmt::format("region reg block -0.1 0.1 -0.1 0.1 -0.01 {} units box\n", height_m + d + 0.1)
     << "create_box 2 reg\nneighbor 0.002 bin\nneigh_modify delay 0\n"
     << "hard_particles yes\n"
     << fmt::format("fix m1 all property/global youngsModulus peratomtype {:.9g} {:.9g}\n",
                    p.youngs_modulus_pa * scale, s.youngs_modulus_pa * scale)
     << fmt::format("fix m2 all property/global poissonsRatio peratomtype {} {}\n", p.poisson_ratio,
                    s.poisson_ratio)
     << fmt::format(
            "fix m3 all property/global coefficientRestitution peratomtypepair 2 {} {} {} {}\n",
            pp.restitution, ps.restitution, ps.restitution, ss.restitution)
     << fmt::format(
            "fix m4 all property/global coefficientFriction peratomtypepair 2 {} {} {} {}\n",
            pp.static_friction, ps.static_friction, ps.static_friction, ss.static_friction)
     << fmt::format(
            "fix m5 all property/global coefficientRollingFriction peratomtypepair 2 {} {} {} {}\n",
            pp.rolling_friction, ps.rolling_friction, ps.rolling_friction, ss.rolling_friction)
     << "pair_style gran model hertz tangential history rolling_friction epsd2\npair_coeff * *\n"
     << fmt::format("timestep {:.9g}\n", dt_s)
     << fmt::format("fix gravi all gravity {} vector 0.0 0.0 -1.0\n", -o.sim.gravity.z())
     << "fix plate all wall/gran model hertz tangential history rolling_friction epsd2 primitive "
        "type 2 zplane 0.0\n"
     << fmt::format("create_atoms 1 single 0 0 {:.9g} units box\n", height_m + 0.5 * d)
     << fmt::format("set atom 1 diameter {:.9g} density {:.9g}\n", d, p.density_kgm3)
     << "velocity all set 0 0 0\nfix integr all nve/sphere\n"
     << "variable t equal time\nvariable z equal z[1]\nvariable vz equal vz[1]\n"
     << "fix out all print 1 \"${t} ${z} ${vz}\" file traj.txt screen no\n"
     << "thermo 10000\n"
     << fmt::format("run {}\n", static_cast<long>(std::ceil(duration_s / dt_s)));
  std::filesystem::create_directories(dir);
  const auto path = std::filesystem::path(dir) / "in.drop";
  io::WriteFileAtomic(path, in.str());
  return path.string();
}

DropResult ReadLiggghtsDrop(const std::string& dir, double radius_m) {
  const auto path = std::filesystem::path(dir) / "traj.txt";
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "LIGGGHTS wrote no trajectory");
  DropResult r;
  std::string line;
  double t, z, vz;
  bool in_contact = false;
  double v_prev = 0, v_in = 0, t_in = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    if (!(ls >> t >> z >> vz)) continue;
    ++r.steps;
    const bool touching = z < radius_m;
    if (touching && !in_contact) v_in = std::abs(v_prev), t_in = t;
    if (!touching && in_contact) r.impacts.push_back({0.5 * (t_in + t), v_in, vz, vz / v_in});
    in_contact = touching;
    v_prev = vz;
    r.trajectory.push_back({t, Vec3(0, 0, z), Vec3(0, 0, vz)});
  }
  if (r.trajectory.empty()) throw InputError(path.string(), "LIGGGHTS trajectory is empty");
  return r;
}

}  // namespace burdencal::sim

namespace burdencal::sim {

std::string WriteLiggghtsBedDeck(const MaterialCard& card, const std::vector<Vec3>& x,
                                 double radius_m, double half_m, double dt_s, long steps,
                                 const std::string& dir) {
  const Material& m = card.material(0);
  const PairParameters& p = card.Pair(0, 0);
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
  in << "# burdencal bench: settled bed, same contact model\n"
     << "atom_style granular\natom_modify map array\nboundary f f f\nnewton off\n"
     << "communicate single vel yes\nunits si\nhard_particles yes\n"
     << "read_data bed.data\n"
     << fmt::format("neighbor {:.9g} bin\nneigh_modify delay 0\n", 0.3 * 2 * radius_m)
     << fmt::format("fix m1 all property/global youngsModulus peratomtype {:.9g}\n",
                    m.youngs_modulus_pa)
     << fmt::format("fix m2 all property/global poissonsRatio peratomtype {}\n", m.poisson_ratio)
     << fmt::format("fix m3 all property/global coefficientRestitution peratomtypepair 1 {}\n",
                    p.restitution)
     << fmt::format("fix m4 all property/global coefficientFriction peratomtypepair 1 {}\n",
                    p.static_friction)
     << fmt::format("fix m5 all property/global coefficientRollingFriction peratomtypepair 1 {}\n",
                    p.rolling_friction)
     << "pair_style gran model hertz tangential history rolling_friction epsd2\npair_coeff * *\n"
     << fmt::format("timestep {:.9g}\n", dt_s)
     << "fix gravi all gravity 9.80665 vector 0.0 0.0 -1.0\n"
     << "fix wz all wall/gran model hertz tangential history rolling_friction epsd2 primitive type "
        "1 zplane 0.0\n"
     << fmt::format(
            "fix wx1 all wall/gran model hertz tangential history rolling_friction epsd2 primitive "
            "type 1 xplane {:.9g}\n",
            -half_m)
     << fmt::format(
            "fix wx2 all wall/gran model hertz tangential history rolling_friction epsd2 primitive "
            "type 1 xplane {:.9g}\n",
            half_m)
     << fmt::format(
            "fix wy1 all wall/gran model hertz tangential history rolling_friction epsd2 primitive "
            "type 1 yplane {:.9g}\n",
            -half_m)
     << fmt::format(
            "fix wy2 all wall/gran model hertz tangential history rolling_friction epsd2 primitive "
            "type 1 yplane {:.9g}\n",
            half_m)
     << "fix integr all nve/sphere\nthermo 5000\n"
     << fmt::format("run {}\n", steps);
  std::filesystem::create_directories(dir);
  io::WriteFileAtomic(std::filesystem::path(dir) / "bed.data", data.str());
  const auto path = std::filesystem::path(dir) / "in.bed";
  io::WriteFileAtomic(path, in.str());
  return path.string();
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
