// The single-particle lab experiments in the DEM (thesis Fig. 32–35): drop onto a plate, a
// sphere rolling down a slope, a glued particle on a tilting plane. Each returns its
// trajectory sampled like a camera would (`sample_fps`) plus what the engine itself knows
// (contact-resolved impact velocities, exact onset), so the same trajectory analysis as for lab
// video can be applied by the caller and compared with the engine's own numbers.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "burdencal/sim/world.h"

namespace burdencal::sim {

// Single-particle scenarios cost nothing, so they step finely (0.01 t_R): their trajectories
// are sampled like video, and an impact's rebound is then within 0.003 of e with gravity during
// the contact, without leaning on the step correction of the damping (step_restitution.h) that
// the heap step 0.15 t_R needs.
inline SimOptions FineSimOptions() {
  SimOptions s;
  s.rayleigh_fraction = 0.01;
  return s;
}

struct ScenarioOptions {
  int material = 0;       // particle material (card index)
  int surface = 0;        // plate / slope / plane material
  double diameter_m = 0;  // 0: the card's shape.diameter_m, else 14 mm
  double sample_fps = 800;
  SimOptions sim = FineSimOptions();
};

struct Sample {
  double t_s;
  Vec3 x, v;
};

struct DropResult {
  std::vector<Sample> trajectory;
  struct Impact {
    double t_s, v_in_mps, v_out_mps, cor;
  };
  std::vector<Impact> impacts;  // from the contact start/end velocities
  double dt_s = 0;
  long steps = 0;
};
DropResult SimulateDrop(const MaterialCard& card, const ScenarioOptions& o, double height_m,
                        int max_impacts = 3);

struct RollResult {
  std::vector<Sample> trajectory;
  std::vector<double> s_m;  // distance down the slope per sample
  double accel_mps2 = 0;    // least-squares fit of s(t) after the start-up transient
  bool rolls = false;       // moved more than one radius
  double dt_s = 0;
  long steps = 0;
};
RollResult SimulateRoll(const MaterialCard& card, const ScenarioOptions& o, double slope_deg,
                        double duration_s = 0.4);
// The least-squares a of s = s0 + v0 t + a t²/2 over the last three quarters of the samples.
double RollAcceleration(const RollResult& r);

struct TiltResult {
  std::vector<Sample> trajectory;
  std::vector<double> plane_deg, slide_m;  // per sample
  double onset_angle_deg = -1;             // plane angle when sliding started (-1: never)
  double dt_s = 0;
  long steps = 0;
};
// Stops at the onset, or `after_onset_s` later (the slide sampled, as a clip films it). The
// plate is set down on the plane at start_deg: with μk < μs, start below atan(μk), or a slip
// while it seats goes on as a slide.
TiltResult SimulateTilt(const MaterialCard& card, const ScenarioOptions& o, double start_deg,
                        double rate_deg_s, double max_deg = 80, double after_onset_s = 0);

// The instant sliding starts on a tilting plane, from the speed along the plane. With μk = μs
// the speed grows as (t − t₀)² after onset, so t₀ is back-extrapolated from the first instants
// at 0.25 and 1 mm/s, where √v is linear in t. Samples before t = 0.05 s (the particle
// settling onto the plane) are ignored. Used on our trajectories and on LIGGGHTS's.
class SlideOnset {
 public:
  // Feeds the speed along the plane at time t; returns true once the onset is known.
  bool Add(double t_s, double speed_mps);
  double time_s() const { return t0_; }  // -1 until known

 private:
  double t_quarter_ = -1, v_quarter_ = 0, t0_ = -1;
};

double DiameterOf(const MaterialCard& card, const ScenarioOptions& o);

}  // namespace burdencal::sim

namespace burdencal::sim {

// Fixed-funnel heap (thesis §4.1.2, Fig. 26): spheres fill a funnel (a cone of 30° from the
// vertical under a cylinder) closed by a gate at its orifice; they settle, the gate is removed,
// and the heap forms on the table below until every sphere is at rest. Dimensions scale with the
// particle diameter d: orifice radius 3.5 d, hopper radius 9 d; the orifice sits above the
// tallest heap expected for the particle count (angle 40°, porosity 0.4).
// A lab's own funnel (session manifest "funnel", issue #11): a frustum from the outlet at
// `outlet_height_m` above the table, `half_angle_deg` from the vertical, up to the top radius,
// then a cylinder holding the charge (its height is sized to the charge).
struct FunnelSpec {
  double outlet_radius_m = 0, outlet_height_m = 0, half_angle_deg = 30, top_radius_m = 0;
  bool IsValid(std::string* error) const;
};

// The heap's time step as a fraction of the Rayleigh time of the smallest sphere
// (SimOptions::rayleigh_fraction): kHeapRayleighFraction for spheres, the step the LIGGGHTS
// equivalence tests use, and kClumpHeapRayleighFraction for a clump material (cylinder, cone,
// clump). Why a clump may step longer: the Rayleigh time is that of its smallest member (a
// 1.2 mm tip sphere of a 14 × 10 mm cone), but a member's contacts carry the whole body's mass
// (World::AddClump), so a Hertz impact of two cone tips at 0.5 m/s lasts ~110 steps of 0.15 t_R
// where one of two 14 mm spheres lasts ~21 (t_c = 2.87 (m*² / (R* E*² v))^⅕, Johnson 1985); at
// 0.5 t_R it lasts ~33. The measured effect on the heap (bench/clump-heap-step.sh): docs/cli.md,
// "Clump heaps: the time step".
inline constexpr double kHeapRayleighFraction = 0.15;
inline constexpr double kClumpHeapRayleighFraction = 0.5;
double HeapRayleighFraction(const MaterialCard& card, int material);

struct HeapOptions {
  int n_particles = 5000;
  std::optional<FunnelSpec> funnel;  // unset: the default funnel sized by n and d (below)
  double rest_speed_mps = 0.02;      // rest: every particle centre slower than this
  double max_time_s = 12.0;
  uint64_t seed = 1;
  int threads = 1;
  // Called about every 0.1 s of simulated time (long heaps take hours): the phase ("settle" or
  // "flow"), the simulated time (s) and the largest sphere speed (m/s).
  std::function<void(const char* phase, double t_s, double max_speed_mps)> progress;
  // Non-empty: the run's state is written here (atomically) every checkpoint_every_s of
  // simulated time, and a run that finds the file continues from it, to the same bits as a run
  // never stopped (for the same card, options and threads). stop_at_s > 0: write the
  // checkpoint at that simulated time and return with `stopped` set (split a long heap).
  std::string checkpoint;
  double checkpoint_every_s = 0.5;
  double stop_at_s = 0;
};

// Funnel geometry for n spheres of diameter d, and the seeded lattice filling of it.
// Particles that are clumps (card shape cylinder, cone or clump) are filled at the pitch of
// their bounding sphere (`fill_diameter_m`) in seeded random orientations; the expected heap
// volume uses the particle volume (0: a sphere of diameter_m).
struct HeapGeometry {
  double r_orifice = 0, r_hopper = 0, z_orifice = 0, funnel_height = 0, tube_height = 0;
};
HeapGeometry HeapGeometryFor(int n_particles, double diameter_m, double particle_volume_m3 = 0,
                             double fill_diameter_m = 0);
// The same with the lab's funnel: only the charge's cylinder is sized (to hold the filling).
HeapGeometry HeapGeometryFor(const FunnelSpec& f, int n_particles, double fill_diameter_m);
std::vector<Vec3> FillHopper(const HeapGeometry& g, int n_particles, double fill_diameter_m,
                             uint64_t seed, const std::string& card_file);

struct HeapResult {
  HeapGeometry geometry;
  std::vector<Vec3> initial_x;         // the filling
  std::vector<double> initial_radius;  // per filled particle (a clump's bounding radius)
  std::vector<Vec3> x;                 // sphere centres at rest (a clump's members included)
  std::vector<double> radius;
  std::vector<int> particle;      // per sphere, its particle
  std::vector<int> coordination;  // per particle, the other particles it touches
  int n_particles = 0;
  std::string shape = "sphere";
  double gate_open_s = 0, end_s = 0;
  double gate_to_rest_wall_s = 0;  // wall-clock time from the gate opening to rest
  bool at_rest = false;
  bool stopped = false;  // at HeapOptions::stop_at_s, with a checkpoint to continue from
  double dt_s = 0;
  long steps = 0;
  double orifice_height_m = 0;
};
HeapResult SimulateHeap(const MaterialCard& card, const ScenarioOptions& o, const HeapOptions& h);

// Porosity of an axis-aligned box (Eq. 15: P = 1 − V_solid / V_box), the solid volume being that
// of the union of the spheres inside the box (partial spheres by their part inside; a clump's
// overlapping members once), sampled on a fixed grid of spacing r_min/8 (≤ 400 per axis).
double BoxPorosity(const std::vector<Vec3>& x, const std::vector<double>& r, const Vec3& lo,
                   const Vec3& hi);

// The thesis's bottom porosity distribution: five boxes of 5 × 5 × 7 cm (scaled by d / 14 mm)
// side by side on the table along +x from the heap axis; `depth_scale` 0.5 gives the cones'
// 5 × 2.5 × 7 cm boxes.
std::vector<double> BottomPorosity(const std::vector<Vec3>& x, const std::vector<double>& r,
                                   double diameter_m, double depth_scale = 1.0);

}  // namespace burdencal::sim
