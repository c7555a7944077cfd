// Stepped Hertz restitution and its step correction: see step_restitution.h.
#include "burdencal/sim/step_restitution.h"

#include <algorithm>
#include <cmath>

#include "burdencal/constants.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/contact.h"

namespace burdencal::sim {

namespace {
// 2√(5/6)·√(3/2): the dashpot coefficient of the dimensionless impact, per unit |β|.
const double kDampingPerBeta = 2 * std::sqrt(5.0 / 6.0) * std::sqrt(1.5);
}  // namespace

double HertzBeta(double e) {
  if (e >= 1) return 0;
  const double le = std::log(e);
  return le / std::sqrt(le * le + kPi * kPi);
}

double RestitutionOfBeta(double beta) {
  if (beta >= 0) return 1;
  return std::exp(kPi * beta / std::sqrt(1 - beta * beta));
}

double HertzImpactTimeScale(double y_star, double r_star, double m_star, double speed) {
  const double kn0 = 4.0 / 3.0 * y_star * std::sqrt(r_star);
  return std::pow(m_star / kn0, 0.4) * std::pow(speed, -0.2);
}

double SteppedHertzRestitution(double beta, double step_over_t0, int phases) {
  const double dt = step_over_t0, h = 0.5 * dt, c = kDampingPerBeta * std::abs(beta);
  double sum = 0;
  for (int k = 0; k < phases; ++k) {
    // δ is the overlap, δ̇ the approach speed (1 at impact). The first step that overlaps
    // starts the contact; before it the bodies fly freely, so only the phase matters.
    double x = -(k + 0.5) / phases * dt, v = 1, f = 0;
    bool touched = false;
    // A contact lasts about 3 t₀; 1e7 steps bound a stalled (overdamped) one, which counts as
    // no rebound.
    for (long step = 0; step < 10000000L; ++step) {
      v += h * f;  // the engine's step: half kick, drift, force at the new overlap, half kick
      x += dt * v;
      f = 0;
      if (x > 0) {
        const double s = std::sqrt(x);
        f = -(s * x + c * std::sqrt(s) * v);  // Hertz + dashpot on the half-kicked velocity
        touched = true;
      }
      v += h * f;
      if (touched && x <= 0) break;
    }
    sum += x <= 0 ? -v : 0.0;
  }
  return sum / phases;
}

double StepCorrectedBeta(double e, double step_over_t0) {
  const double beta = HertzBeta(e);
  if (e >= 1 || step_over_t0 <= 1e-3) return beta;
  // The stepped rebound falls as |β| grows; a stepped contact dissipates more than the
  // continuous one, so the root lies between the continuous β and 0.
  double lo = beta, hi = 0;  // rebound(lo) <= e <= rebound(hi)
  if (SteppedHertzRestitution(lo, step_over_t0) >= e) return beta;
  if (SteppedHertzRestitution(hi, step_over_t0) < e) return 0;
  for (int i = 0; i < 40; ++i) {
    const double mid = 0.5 * (lo + hi);
    (SteppedHertzRestitution(mid, step_over_t0) < e ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

double StepCorrectedRestitution(double e, double y_star, double r_star, double m_star, double dt_s,
                                double speed) {
  const double t0 = HertzImpactTimeScale(y_star, r_star, m_star, speed);
  return RestitutionOfBeta(StepCorrectedBeta(e, dt_s / t0));
}

double StepCorrectedRestitution(const MaterialCard& card, int a, int b, double r_a, double m_a,
                                double r_b, double m_b, double dt_s, double youngs_scale,
                                double speed) {
  const double e = card.Pair(a, b).restitution;
  if (speed <= 0) return e;
  const double y_star = PairTable(card, youngs_scale)(a, b).y_star;
  const bool wall = r_b <= 0;
  const double r_star = wall ? r_a : r_a * r_b / (r_a + r_b);
  const double m_star = wall ? m_a : m_a * m_b / (m_a + m_b);
  return StepCorrectedRestitution(e, y_star, r_star, m_star, dt_s, speed);
}

ContactBody RepresentativeContactBody(const MaterialCard& card, int material, double diameter_m) {
  const Material& p = card.material(material);
  if (p.shape == "sphere") {
    const double r = 0.5 * diameter_m;
    return {r, 4.0 / 3.0 * kPi * r * r * r * p.density_kgm3};
  }
  const ClumpTemplate t = TemplateFor(card, material);
  double r = 0;
  for (const auto& s : t.spheres) r += s.radius / t.spheres.size();
  return {r, t.union_props.volume * p.density_kgm3};
}

}  // namespace burdencal::sim
