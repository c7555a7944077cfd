// Contact sub-models (in the manner of LAMMPS GRANULAR's gran_sub_mod_*): one small class per
// piece, each with validated coefficients and one Calculate(). A pair's derived constants are
// built once per material pair (PairTable), per-contact state lives in ContactHistory.
//
// Forms (DESIGN.md "Physics reference"; LIGGGHTS `gran model hertz tangential history
// rolling_friction epsd2`; thesis Eq. 3–13 with its typesetting slips corrected):
//   Y* = 1/((1−ν₁²)/Y₁ + (1−ν₂²)/Y₂), G* = 1/(2(2−ν₁)(1+ν₁)/Y₁ + 2(2−ν₂)(1+ν₂)/Y₂)
//   Sₙ = 2Y*√(R*δ), Sₜ = 8G*√(R*δ), β = ln e/√(ln²e + π²) (exact for this Hertz dashpot: the
//   continuous impact rebounds with e at any speed; a discretised one at 0.15 t_R loses ~5 %)
//   kₙ = (4/3)Y*√(R*δ), γₙ = −2√(5/6)β√(Sₙm*), kₜ = Sₜ, γₜ = −2√(5/6)β√(Sₜm*)
//   Fₙ = kₙδ − γₙvₙ (vₙ < 0 approaching); tangential spring history truncated at μₛFₙ (Eq. 13);
//   EPSD2 rolling: kᵣ = kₜR*², incremental torque, |Mᵣ| ≤ μᵣR*Fₙ, no damping torque (Eq. 9–12);
//   SJKR cohesion (off by default): F = k_c·A, A = π(2R*δ) the contact area (LIGGGHTS sjkr).
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "burdencal/sim/card.h"

namespace burdencal::sim {

using Vec3 = Eigen::Vector3d;

// Constants of one material pair, built once.
struct PairCoefficients {
  double y_star = 0, g_star = 0, beta = 0;
  double mu_s = 0, mu_r = 0, cohesion = 0;
  double restitution = 0;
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

// Per-contact state: named history slots (LIGGGHTS style), reset when the contact ends.
struct ContactHistory {
  Vec3 shear = Vec3::Zero();    // tangential spring elongation δₜ (m)
  Vec3 rolling = Vec3::Zero();  // EPSD2 rolling torque (N m)
};

// Geometry and kinematics of one contact, filled by the caller.
struct ContactState {
  double delta = 0;        // overlap (m), > 0
  Vec3 n = Vec3::UnitZ();  // unit normal, from j to i
  double r_star = 0, m_star = 0;
  double vn = 0;              // relative normal velocity (v_i − v_j)·n
  Vec3 vt = Vec3::Zero();     // relative tangential velocity at the contact point
  Vec3 w_rel = Vec3::Zero();  // ω_i − ω_j
};

struct NormalHertz {
  // Returns Fₙ (may be slightly negative at the end of a damped contact, as in LIGGGHTS without
  // limitForce); sets kt and gamma_t for the tangential piece.
  static double Calculate(const PairCoefficients& c, const ContactState& s, double* kt,
                          double* gamma_t);
  // Elastic energy stored at overlap δ: (8/15) Y* √R* δ^(5/2).
  static double Energy(const PairCoefficients& c, double r_star, double delta);
};

struct TangentialHistory {
  // Updates the spring (projected onto the current tangent plane), returns Fₜ on i.
  static Vec3 Calculate(const PairCoefficients& c, const ContactState& s, double fn, double kt,
                        double gamma_t, double dt, ContactHistory& h);
};

struct RollingEpsd2 {
  // Returns the rolling torque on i (j receives its negative).
  static Vec3 Calculate(const PairCoefficients& c, const ContactState& s, double fn, double kt,
                        double dt, ContactHistory& h);
};

struct CohesionSjkr {
  static double Calculate(const PairCoefficients& c, const ContactState& s);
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
