// Contact sub-models (in the manner of LAMMPS GRANULAR's gran_sub_mod_*): one small class per
// piece, each with validated coefficients and one Calculate(). A material pair's constants are
// built once (PairTable); the constants of a contact between two kinds of body (material, radius,
// mass) are derived once from them (ContactConstants); per-contact state lives in ContactHistory.
//
// Forms (DESIGN.md "Physics reference"; LIGGGHTS `gran model hertz tangential history
// rolling_friction epsd2`; thesis Eq. 3–13 with its typesetting slips corrected):
//   Y* = 1/((1−ν₁²)/Y₁ + (1−ν₂²)/Y₂), G* = 1/(2(2−ν₁)(1+ν₁)/Y₁ + 2(2−ν₂)(1+ν₂)/Y₂)
//   Sₙ = 2Y*√(R*δ), Sₜ = 8G*√(R*δ), β = ln e/√(ln²e + π²) (exact for this Hertz dashpot: the
//   continuous impact rebounds with e at any speed; stepped at 0.15 t_R it would rebound up to
//   7 % lower, so World corrects β for its step: step_restitution.h)
//   kₙ = (4/3)Y*√(R*δ), γₙ = −2√(5/6)β√(Sₙm*), kₜ = Sₜ, γₜ = −2√(5/6)β√(Sₜm*)
//   Fₙ = kₙδ − γₙvₙ (vₙ < 0 approaching); tangential spring history truncated at μₛFₙ (Eq. 13);
//   EPSD2 rolling: kᵣ = kₜR*², incremental torque, |Mᵣ| ≤ μᵣR*Fₙ, no damping torque (Eq. 9–12);
//   SJKR cohesion (off by default): F = k_c·A, A = π(2R*δ) the contact area (LIGGGHTS sjkr);
//   the Coulomb and rolling caps take the Hertz Fₙ without it (LIGGGHTS's default
//   tangential_reduce off), so a cohesive contact holds more tangential force, not less.
//   Viscous rolling (off by default): M = −c m* R*² ω_r beside EPSD2 (issue #12's
//   rolling_damping; a sphere rolling on a plane decelerates by an extra c v / (1 + I/mr²)).
//   Velocity-dependent restitution (off by default; issue #12): at first touch a contact
//   takes e(v) = e (v/1 m/s)^(−p) at its normal impact speed v and keeps, for its whole life,
//   both dashpots scaled by β(e(v))/β(e) — the continuous impact then rebounds with e(v)
//   exactly (the scale is that of β, so the step correction made for e is carried over).
//   v is held to [0.1, 10] m/s and e(v) to [0.01, 0.99]: a contact formed at rest keeps a
//   dashpot, and the law is not carried beyond speeds a lab drop reaches.
// The kernels are inline: they run once per contact per step and dominate the engine's time.
// Every stiffness and damping scales with a power of δ, so a contact needs √δ and δ^¼ only.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "burdencal/sim/card.h"

namespace burdencal::sim {

using Vec3 = Eigen::Vector3d;

// Constants of one material pair, built once.
struct PairCoefficients {
  double y_star = 0, g_star = 0, beta = 0;
  double mu_s = 0, mu_k = 0, mu_r = 0, cohesion = 0;
  double restitution = 0;
  double rolling_damping = 0;    // c (1/s)
  double velocity_exponent = 0;  // p of e(v) = e (v/1 m/s)^(−p); 0: constant e
};

// Builds the table for every material pair of the card (missing pairs left unset and reported
// when used). `youngs_scale` multiplies every Young's modulus (the documented reduced-stiffness
// choice for heaps).
class PairTable {
 public:
  PairTable(const MaterialCard& card, double youngs_scale = 1.0);
  const PairCoefficients& operator()(int a, int b) const { return table_[a * n_ + b]; }
  bool has(int a, int b) const { return set_[a * n_ + b]; }

 private:
  int n_;
  std::vector<PairCoefficients> table_;
  std::vector<bool> set_;
};

// The constants of a contact between two given bodies: the pair's coefficients folded with the
// effective radius R* and mass m*, so that kₙ = kn0·√δ, γₙ = gn0·δ^¼, kₜ = kt0·√δ, γₜ = gt0·δ^¼.
struct ContactConstants {
  double r_star = 0;
  double kn0 = 0, gn0 = 0, kt0 = 0, gt0 = 0;
  double mu_s = 0, mu_k = 0, mu_r = 0, cohesion_area = 0;  // cohesion_area = k_c·2πR*
  double rolling_viscous = 0;                              // η = c m* R*² (N m s)
  double restitution = 0, velocity_exponent = 0;           // e and p of e(v); not in kernels
  double beta = 0;                                         // β(e), the pair's damping ratio
  static ContactConstants From(const PairCoefficients& c, double r_star, double m_star);
  // The factor on both dashpots of a contact that begins at normal impact speed |vn| (m/s):
  // β(e(v))/β(e); 1 when p = 0.
  double ImpactDampingScale(double vn) const;
};

// A 3-vector of plain doubles for the contact kernels. It holds no SIMD intrinsics (Eigen's
// Vec3 does), so a loop over contacts vectorises across contacts, one contact per SIMD lane.
struct V3 {
  double x = 0, y = 0, z = 0;
};
#define BURDENCAL_LANE [[gnu::always_inline]] inline
BURDENCAL_LANE V3 operator+(const V3& a, const V3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
BURDENCAL_LANE V3 operator-(const V3& a, const V3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
BURDENCAL_LANE V3 operator*(double s, const V3& a) { return {s * a.x, s * a.y, s * a.z}; }
BURDENCAL_LANE double Dot(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
BURDENCAL_LANE V3 Cross(const V3& a, const V3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
// Component-wise choice, written so that it compiles to a blend inside a vectorised loop.
BURDENCAL_LANE V3 Select(bool c, const V3& a, const V3& b) {
  return {c ? a.x : b.x, c ? a.y : b.y, c ? a.z : b.z};
}
inline V3 ToV3(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
inline Vec3 ToVec3(const V3& v) { return Vec3(v.x, v.y, v.z); }

// Per-contact state: named history slots (LIGGGHTS style), reset when the contact ends.
struct ContactHistory {
  V3 shear;            // tangential spring elongation δₜ (m)
  V3 rolling;          // EPSD2 rolling torque (N m)
  double sliding = 0;  // 1 while the tangential spring slips (held at μk), else 0
  double damping = 0;  // the dashpots' factor from the impact speed (e(v)); 0: not yet set
};

// Geometry and kinematics of one contact, filled by the caller.
struct ContactState {
  double delta = 0;        // overlap (m), > 0
  double sqrt_delta = 0;   // √δ
  double root4_delta = 0;  // δ^¼ (the damping's power)
  V3 n = {0, 0, 1};        // unit normal, from j to i
  double vn = 0;           // relative normal velocity (v_i − v_j)·n
  V3 vt;                   // relative tangential velocity at the contact point
  V3 w_rel;                // ω_i − ω_j
  double damping = 1;      // factor on both dashpots (ContactHistory::damping; 1: constant e)
};

// The kernels below are branch-free (choices are blends): they run in vectorised loops.

// Keeps a history vector in the tangent plane without changing its length (the contact rotates).
// The rescale factor 1/√(1 − x), x = (h·n)²/|h|², is taken from its series when x is small —
// the normal turns little in one step, so x ~ 1e-6 and the series is good to 1e-12 — and
// from the square root otherwise.
BURDENCAL_LANE void ProjectKeepingLength(V3& h, const V3& n) {
  const double len2 = Dot(h, h);
  const double hn = Dot(h, n);
  h = h - hn * n;
  // Every expression is evaluated and then chosen from, so the compiler may vectorise (a
  // division under a condition would stay a branch); unused results may be inf or NaN.
  const double x_any = hn * hn / len2;
  const double x = len2 > 0 ? x_any : 0.0;
  const double series = 1 + x * (0.5 + 0.375 * x);
  const double exact = 1 / std::sqrt(1 - x);  // unused (blended away) when x is small or ~1
  const double scale = x < 1e-4 ? series : (x < 1 - 1e-12 ? exact : 1.0);
  h = scale * h;
}

struct NormalHertz {
  // Returns Fₙ (may be slightly negative at the end of a damped contact, as in LIGGGHTS without
  // limitForce); sets kt and gamma_t for the tangential piece.
  BURDENCAL_LANE static double Calculate(const ContactConstants& c, const ContactState& s,
                                         double* kt, double* gamma_t) {
    const double q = s.root4_delta * s.damping;
    *kt = c.kt0 * s.sqrt_delta;
    *gamma_t = c.gt0 * q;
    return c.kn0 * s.sqrt_delta * s.delta - c.gn0 * q * s.vn;
  }
  // Elastic energy stored at overlap δ: (8/15) Y* √R* δ^(5/2).
  static double Energy(const PairCoefficients& c, double r_star, double delta) {
    return 8.0 / 15.0 * c.y_star * std::sqrt(r_star) * std::pow(delta, 2.5);
  }
};

struct TangentialHistory {
  // Updates the spring (projected onto the current tangent plane), returns Fₜ on i.
  BURDENCAL_LANE static V3 Calculate(const ContactConstants& c, const ContactState& s, double fn,
                                     double kt, double gamma_t, double dt, ContactHistory& h) {
    ProjectKeepingLength(h.shear, s.n);
    h.shear = h.shear + dt * s.vt;
    const V3 spring = -kt * h.shear;
    const double fn_pos = std::max(fn, 0.0);
    const double cap_k = c.mu_k * fn_pos;
    // A sticking contact slips at μs Fn; a slipping one keeps slipping while its spring
    // exceeds μk Fn (static above kinetic friction; with μk = μs, Coulomb's single limit).
    const double limit = h.sliding > 0.5 ? cap_k : c.mu_s * fn_pos;
    const double f2 = Dot(spring, spring);
    // Coulomb (Eq. 13): beyond the limit the spring is truncated to the sliding force μk Fn;
    // sliding, no damping.
    const bool slide = f2 > limit * limit;
    const double ratio = cap_k / std::sqrt(f2);  // used only when sliding (then f2 > 0)
    h.shear = Select(slide, ratio * h.shear, h.shear);
    h.sliding = slide ? 1.0 : 0.0;
    return Select(slide, ratio * spring, spring - gamma_t * s.vt);
  }
};

struct RollingEpsd2 {
  // Returns the rolling torque on i (j receives its negative).
  BURDENCAL_LANE static V3 Calculate(const ContactConstants& c, const ContactState& s, double fn,
                                     double kt, double dt, ContactHistory& h) {
    // Torsion (rotation about the normal) does not contribute (LIGGGHTS torsionTorque off).
    const V3 wr = s.w_rel - Dot(s.w_rel, s.n) * s.n;
    ProjectKeepingLength(h.rolling, s.n);
    const double kr = kt * c.r_star * c.r_star;
    h.rolling = h.rolling - (kr * dt) * wr;
    const double cap = c.mu_r * c.r_star * std::max(fn, 0.0);
    const double m2 = Dot(h.rolling, h.rolling);
    const double ratio = cap / std::sqrt(m2);  // used only when capped (then m2 > 0)
    const double scale = m2 > cap * cap ? ratio : 1.0;
    const V3 torque = scale * h.rolling;
    h.rolling = torque;
    return torque;
  }
};

struct RollingViscous {
  // Returns the viscous rolling torque on i (j receives its negative): −η ω_r, the relative
  // spin without its component about the normal (torsion is not resisted, as in EPSD2).
  BURDENCAL_LANE static V3 Calculate(const ContactConstants& c, const ContactState& s) {
    const V3 wr = s.w_rel - Dot(s.w_rel, s.n) * s.n;
    return -c.rolling_viscous * wr;
  }
};

struct CohesionSjkr {
  // Contact area of two spheres of effective radius R* at overlap δ: π·(2R*δ).
  BURDENCAL_LANE static double Calculate(const ContactConstants& c, const ContactState& s) {
    return -c.cohesion_area * s.delta;
  }
};

// Which pieces are active (a registry in miniature: keyword -> piece).
struct ContactModelOptions {
  std::string normal = "hertz";
  std::string tangential = "history";  // history | off
  std::string rolling = "epsd2";       // epsd2 | off
  std::string cohesion = "off";        // sjkr | off
  bool IsValid(std::string* error) const;
};

}  // namespace burdencal::sim

#undef BURDENCAL_LANE  // the kernels' inlining marker stays inside this header
