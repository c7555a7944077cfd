// The DEM world: spheres, multi-sphere clumps, walls, neighbour search and the velocity-Verlet
// integrator.
//
// Spheres carry a material index (the card's species). A clump is a rigid body made of member
// spheres (clump.h builds the templates): its mass, centre and inertia tensor are those of the
// union of its spheres; it moves by velocity Verlet for the centre and, for the orientation, the
// symplectic free-rotor splitting of Miller et al. (J. Chem. Phys. 116, 8649, 2002, "NO_SQUISH")
// with the angular momentum held in the body's principal frame and a unit quaternion.
// Contacts between spheres of different bodies use the constants of their kind of body
// (material, radius, body mass) derived once per kind pair from the PairTable. Per-contact
// history (tangential spring, rolling torque) is kept per sphere pair and per wall-sphere pair
// and erased when the contact ends. Walls are planes, infinite or finite (a rectangle),
// optionally rotating about an axis at a constant rate (the tilting plane) or translating at a
// constant velocity for a while (a bottom lowered at a set speed), and axisymmetric frusta
// (hopper, funnel). Neighbours come from a cell list rebuilt when any sphere has moved more than
// half the skin. The time step defaults to a fraction of the Rayleigh time
// t_R = π R √(ρ/G) / (0.1631 ν + 0.8766) of the smallest sphere.
//
// The pair forces take three passes per step: a branch-free touch test over the neighbour
// pairs (FindTouching), then blocks of 64 touching contacts gathered into columns, the contact
// laws of contact.h run over a block with one contact per SIMD lane (PairKernel, cloned for
// AVX-512, AVX2 and the baseline), and the results scattered onto the spheres in contact order.
// The sums, and so the results, are the same for a fixed thread count on any of the clones.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "burdencal/sim/card.h"
#include "burdencal/sim/contact.h"

namespace burdencal::sim {

struct SimOptions {
  double dt_s = 0.0;  // 0: rayleigh_fraction × Rayleigh time
  double rayleigh_fraction = 0.15;
  Vec3 gravity = Vec3(0, 0, -9.80665);
  double skin_fraction = 0.3;  // skin = fraction × largest diameter
  double youngs_scale = 1.0;   // reduced Young's modulus factor (see PairTable)
  // Impact speed at which each pair's damping is corrected for the step so that a stepped
  // head-on impact rebounds with the card's e (step_restitution.h); 0 leaves the continuous β.
  double restitution_reference_speed_mps = 0.5;
  ContactModelOptions contact;
  bool IsValid(std::string* error) const;
};

struct SphereSpec {
  Vec3 x = Vec3::Zero(), v = Vec3::Zero(), w = Vec3::Zero();
  double radius = 0.007;
  int material = 0;
  bool lock_rotation = false;  // a particle glued to a plate: slides, cannot roll
};

struct PlaneWall {
  Vec3 point = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();  // side the spheres are on
  int material = 0;
  Vec3 axis_u = Vec3::UnitX();    // finite extent: half_u along axis_u, half_v along n × axis_u
  double half_u = 0, half_v = 0;  // 0 = infinite
  Vec3 pivot = Vec3::Zero();      // rotation about the line through pivot along rot_axis
  Vec3 rot_axis = Vec3::UnitY();
  double omega = 0;              // rad/s
  Vec3 velocity = Vec3::Zero();  // translation (m/s) from t = 0 until move_until
  double move_until = 1e300;
  double active_until = 1e300;  // removed at this time (a gate)
};

// Axisymmetric wall about the vertical line through (x, y): the frustum between (z0, r0) and
// (z1, r1), with the spheres inside it. r0 = r1 is a cylinder (hopper), r0 < r1 a funnel.
struct FunnelWall {
  double x = 0, y = 0;
  double z0 = 0, r0 = 0.05, z1 = 0.1, r1 = 0.05;
  int material = 0;
};

struct ClumpTemplate;

// The state of one clump handed to AddClump / read back with ClumpX etc.
struct ClumpSpec {
  Vec3 x = Vec3::Zero();                                  // centre of mass
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // orientation of the template frame
  Vec3 v = Vec3::Zero(), w = Vec3::Zero();
  int material = 0;
};

class World {
 public:
  World(const MaterialCard& card, const SimOptions& options);

  int AddSphere(const SphereSpec& s);
  // Adds the spheres of the template as one rigid body; returns the clump's index.
  int AddClump(const ClumpTemplate& t, const ClumpSpec& s);
  int AddPlane(const PlaneWall& w);
  int AddFunnel(const FunnelWall& w);
  // Removes plane k from time t on (the gate under a hopper).
  void RemovePlaneAt(int k, double t) { walls_.at(k).active_until = t; }

  void Step();
  void Advance(double seconds);

  double time() const { return time_; }
  double dt() const { return dt_; }
  int size() const { return static_cast<int>(place_.size()); }
  const Vec3& x(int i) const { return place_[i].x; }
  const Vec3& v(int i) const { return motion_[i].v; }
  const Vec3& w(int i) const { return motion_[i].w; }
  double radius(int i) const { return place_[i].r; }
  double mass(int i) const { return m_[i]; }
  // The clump sphere i belongs to, -1 for a free sphere.
  int body_of(int i) const { return body_[i]; }
  int clump_count() const { return static_cast<int>(clumps_.size()); }
  const Vec3& clump_x(int c) const { return clumps_[c].x; }
  const Vec3& clump_v(int c) const { return clumps_[c].v; }
  const Eigen::Quaterniond& clump_q(int c) const { return clumps_[c].q; }
  double clump_mass(int c) const { return clumps_[c].mass; }
  Vec3 clump_omega(int c) const;
  // Inertia tensor about the centre in world axes.
  Eigen::Matrix3d clump_inertia_world(int c) const;
  Vec3 clump_angular_momentum(int c) const;
  // Contacts touching after the last step: between spheres, and of spheres with walls.
  int contact_count() const { return pair_contacts_ + wall_contacts_; }
  int pair_contact_count() const { return pair_contacts_; }
  // Sphere pairs in the neighbour list (touching or within the skin).
  int neighbour_pair_count() const { return static_cast<int>(pairs_.size()); }
  // Number of sphere–sphere contacts of each sphere (coordination number).
  std::vector<int> Coordination() const;
  // Particles are the free spheres (in order) followed by the clumps: the number of distinct
  // other particles each one touches (a clump touching another at two spheres counts once).
  int particle_count() const;
  std::vector<int> ParticleIndex() const;  // per sphere, its particle
  std::vector<int> ParticleCoordination() const;
  double MaxSpeed() const;  // of the particle centres (free spheres, clump centres), m/s
  // Uses OpenMP with this many threads for the pair forces (results repeat for a fixed count).
  void SetThreads(int n) { threads_ = std::max(1, n); }
  // Small worlds (single-particle scenarios) run on one thread: a team costs more than it saves.
  int EffectiveThreads() const { return size() > 256 ? threads_ : 1; }
  // The dynamic state (positions, velocities, forces, clump bodies, neighbour pairs, contact
  // histories, walls removed, time) as bytes, and back into a world built the same way (same
  // card, options, particles and walls, added in the same order): it then steps to the same
  // bits as the world saved. LoadState throws InputError naming `file` on a state that does
  // not fit this world. SaveState's bytes follow `head` (a caller's own header: the state of a
  // large world is tens of MB, built once rather than copied behind it).
  std::string SaveState(std::string head = {}) const;
  void LoadState(std::string_view bytes, const std::string& file);
  // Current orientation of a (rotating) wall.
  PlaneWall WallAt(int k, double t) const;

  double KineticEnergy() const;    // translation and rotation, clumps as bodies
  double PotentialEnergy() const;  // gravity, relative to z = 0
  double ElasticEnergy() const;    // stored in the Hertz springs

 private:
  // Sphere state grouped by what the pair loop reads together: the touch test reads Place
  // (one 32-byte load per sphere), the contact Motion, and it adds into Load.
  struct alignas(32) Place {
    Vec3 x;
    double r;
  };
  struct Motion {
    Vec3 v, w;
  };
  struct Load {
    Vec3 f, t;
  };
  void ComputeForces();
  void RebuildNeighbours();
  // Per wall, the spheres that can reach it before the next neighbour build (see wall_near_).
  void BuildWallLists();
  void CheckPairs();
  bool WallContact(int k, int i, const PlaneWall& w);
  bool FunnelContact(int k, int i);
  int SpeciesOf(int material, double radius, double mass);
  const ContactConstants& WallConstants(int si, int wall_material) const {
    return wall_constants_[si * card_.material_count() + wall_material];
  }
  void IntegrateClumpsFirstHalf(int nt);
  void ClumpForces(int nt);
  void PlaceClumpSpheres(int c);  // members' places and velocities from their body
  void MoveClumpSpheres(int c);   // members' velocities only (the body has not moved)
  void NoteRadius(double radius, const Material& m);
  struct PairIndex {
    int i, j;
    int constants;  // index into pair_constants_
  };
  struct Species {
    int material;
    double radius, mass;
  };
  struct Clump {
    Vec3 x, v, f, t;
    Eigen::Quaterniond q;  // principal frame → world
    Vec3 l_body;           // angular momentum in the principal frame
    Vec3 inertia;          // principal moments
    double mass;
    int first, count;  // member spheres first … first + count − 1
    double reach;      // max |offset| + r over members: a rigid body's bounding sphere
  };
  // The pairs begin … end−1 that touch now (indices into pairs_); contacts that begin or end
  // get a fresh history.
  void FindTouching(long begin, long end, std::vector<int>* touching);
  // Up to kSize contacts as columns, small enough to stay in L1. In: separation d = xᵢ − xⱼ,
  // radii, relative velocity, spins, the pair's constants and the histories. Out: the updated
  // histories, the force on i (j receives its opposite) and the torques on i and j (from the
  // tangential force and the rolling torque).
  struct ContactBlock {
    static constexpr int kSize = 64;
    using Column = double[kSize];
    alignas(64) Column d[3], dv[3], wi[3], wj[3], ri, rj;
    alignas(64) int kind[kSize];  // index into pair_constants_
    alignas(64) Column kn0, gn0, kt0, gt0, mu_s, mu_k, mu_r, r_star, cohesion_area;
    alignas(64) Column rolling_viscous;
    alignas(64) Column shear[3], roll[3], sliding, damping;
    alignas(64) Column force[3], torque_i[3], torque_j[3];
  };
  // The contact laws (contact.h) for the block's first count contacts, with the constants
  // `uniform` for all of them, or (nullptr) each its own from the block's columns.
  static void PairKernel(int count, double dt, bool tangential, bool rolling, bool cohesion,
                         bool viscous, const ContactConstants* uniform, ContactBlock* b);
  static void ContactLane(int m, const ContactConstants& c, double dt, double on_t, double on_r,
                          double on_c, double on_v, ContactBlock* b);
  // Gravity and, where the material has it, air drag on a free body of mass m at velocity v.
  Vec3 BodyForce(double mass, int material, const Vec3& v) const;
  // split_[t] … split_[t+1]−1: the pairs of thread t, of about equal cost.
  void SplitPairs(int nt);
  // All touching contacts, block by block, added onto load.
  void PairForces(const std::vector<int>& touching, ContactBlock* block, Load* load);

  const MaterialCard& card_;
  SimOptions opt_;
  PairTable table_;
  double dt_ = 0, time_ = 0;
  std::vector<Place> place_;
  std::vector<Motion> motion_;
  std::vector<Load> load_;
  std::vector<Vec3> x_at_build_;
  struct Kick {
    double v, w, x;  // h/m, h/I (0 if locked), dt; all 0 for a clump's member
  };
  std::vector<Kick> kick_;  // built in Step for the half step kick_h_
  // The runs [begin, end) of free spheres (not a clump's members), built with kick_: the sphere
  // loops of Step skip the members, which their clumps place (in a clump heap, 19 of 20).
  std::vector<std::pair<int, int>> free_runs_;
  double kick_h_ = 0;
  std::vector<double> m_, inertia_;
  std::vector<int> mat_, species_, body_;
  std::vector<uint8_t> lock_;
  std::vector<Vec3> offset_;  // member sphere's position in its clump's principal frame
  std::vector<Clump> clumps_;
  std::vector<Species> species_list_;
  std::vector<ContactConstants> pair_constants_;  // [si * ns + sj], built in CheckPairs
  std::vector<ContactConstants> wall_constants_;  // [si * materials + wall material]
  std::vector<PlaneWall> walls_;
  std::vector<FunnelWall> funnels_;
  std::vector<PlaneWall> planes_now_;  // the planes at the current time (ComputeForces)
  // Neighbour pairs sorted by (i, j); each pair's history and touching flag in parallel arrays
  // so that the touch test streams only the indices.
  std::vector<PairIndex> pairs_;
  std::vector<ContactHistory> pair_hist_;
  std::vector<uint8_t> pair_touch_;
  std::vector<long> split_;                             // see SplitPairs
  std::vector<std::vector<int>> touching_;              // per thread: its touching pairs this step
  std::vector<ContactBlock> blocks_;                    // per thread
  std::vector<std::vector<ContactHistory>> wall_hist_;  // [plane, then funnel][sphere]
  std::vector<std::vector<uint8_t>> wall_touch_;
  // [plane, then funnel]: ascending indices of the spheres within reach of a fixed wall at the
  // last neighbour build (closer than r + skin, or touching); a moving plane lists every sphere.
  std::vector<std::vector<int>> wall_near_;
  std::vector<std::vector<Load>> load_buf_;  // per-thread accumulators
  int pair_contacts_ = 0, wall_contacts_ = 0, threads_ = 1;
  bool pairs_checked_ = false;
  bool use_tangential_ = true, use_rolling_ = true, use_cohesion_ = false;
  bool use_rolling_viscous_ = false, use_drag_ = false;  // some pair / material has it
  bool use_impact_damping_ = false;                      // some pair has e(v)
  double skin_ = 0;
  bool dirty_ = true;
  bool forces_ready_ = false;
};

// Rayleigh time of a sphere (s).
double RayleighTime(double radius, double density, double youngs, double poisson);

}  // namespace burdencal::sim
