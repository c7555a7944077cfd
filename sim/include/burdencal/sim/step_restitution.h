// The restitution of a damped Hertz contact as the velocity-Verlet step resolves it, and the
// damping that restores the card's e at a given step (issue #10, "restitution at the heap's
// time step").
//
// The continuous Hertz dashpot of contact.h (γₙ = −2√(5/6)β√(Sₙm*), β = ln e/√(ln²e + π²))
// rebounds with e at any speed. Stepped as our engine and LIGGGHTS step it — the force at
// x(t+Δt) from the half-kicked velocity v(t+Δt/2), contact detected on the step grid — it
// dissipates more: at the heap step 0.15 t_R a head-on impact rebounds 7 % below e = 0.2, 2.5 %
// below e = 0.35, 1 % below e = 0.5. In the units δ₀ = v t₀, t₀ = (m*/kₙ₀)^(2/5) v^(−1/5)
// (kₙ₀ = (4/3)Y*√R*) the stepped impact is δ̈ = −δ^(3/2) − 2√(5/6)√(3/2)|β| δ^(1/4) δ̇ with
// one parameter besides β, the step Δt/t₀; the stepped rebound is its mean over the phase of
// the step grid at first touch. StepCorrectedBeta solves that one-dimensional problem for the
// β whose stepped rebound is e, at a reference impact speed (t₀ ∝ v^(−1/5): at 0.15 t_R the
// correction holds to 3 % of e for e = 0.2 and 1.5 % for e ≥ 0.35 from 0.1 to 2 m/s, 1 % at the
// reference speed; tests/test_sim.cpp).
#pragma once

#include "burdencal/sim/card.h"

namespace burdencal::sim {

// β of the continuous Hertz dashpot for restitution e (contact.h), and its inverse.
double HertzBeta(double e);
double RestitutionOfBeta(double beta);

// t₀ above, for effective Young's modulus Y*, radius R*, mass m* and impact speed v (SI).
double HertzImpactTimeScale(double y_star, double r_star, double m_star, double speed);

// The stepped head-on rebound of a damped Hertz contact with coefficient β (≤ 0) at step
// Δt/t₀, averaged over `phases` evenly spaced phases of first touch.
double SteppedHertzRestitution(double beta, double step_over_t0, int phases = 16);

// The β (≤ 0) whose stepped rebound at Δt/t₀ is e; the continuous β when the step resolves the
// contact finely (Δt/t₀ ≤ 1e-3) or when no β reaches e (a step too coarse for any damping).
double StepCorrectedBeta(double e, double step_over_t0);

// The restitution to hand to a stepped Hertz dashpot (ours or LIGGGHTS's coefficientRestitution)
// so that it rebounds with e at impact speed `speed` and step `dt_s`, for Y*, R*, m* (SI).
double StepCorrectedRestitution(double e, double y_star, double r_star, double m_star, double dt_s,
                                double speed);

// The same for the card's pair (a, b) between a body of material a (contact radius r_a, mass
// m_a) and one of material b (r_b, m_b; r_b = 0: a wall of material b), Young's moduli scaled
// by `youngs_scale`: the coefficientRestitution that makes a LIGGGHTS deck stepped at dt_s act
// as our engine does (`speed` is SimOptions' restitution_reference_speed_mps; 0 returns e).
double StepCorrectedRestitution(const MaterialCard& card, int a, int b, double r_a, double m_a,
                                double r_b, double m_b, double dt_s, double youngs_scale,
                                double speed);

// The body a one-value-per-type-pair deck corrects its restitution for: a sphere of diameter
// `diameter_m` of the material, or for a clump material its mean member radius with the whole
// body's mass (our engine corrects each member kind on its own).
struct ContactBody {
  double radius = 0, mass = 0;
};
ContactBody RepresentativeContactBody(const MaterialCard& card, int material, double diameter_m);

}  // namespace burdencal::sim
