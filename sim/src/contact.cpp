// Contact sub-models: see contact.h.
#include "burdencal/sim/contact.h"

#include <algorithm>
#include <cmath>

#include "burdencal/sim/step_restitution.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;
const double kSqrt56 = std::sqrt(5.0 / 6.0);
}  // namespace

PairTable::PairTable(const MaterialCard& card, double youngs_scale) : n_(card.material_count()) {
  table_.resize(n_ * n_);
  set_.assign(n_ * n_, false);
  for (int a = 0; a < n_; ++a)
    for (int b = 0; b < n_; ++b) {
      PairCoefficients c;
      const Material& A = card.material(a);
      const Material& B = card.material(b);
      const double ya = A.youngs_modulus_pa * youngs_scale, yb = B.youngs_modulus_pa * youngs_scale;
      c.y_star = 1.0 / ((1 - A.poisson_ratio * A.poisson_ratio) / ya +
                        (1 - B.poisson_ratio * B.poisson_ratio) / yb);
      c.g_star = 1.0 / (2 * (2 - A.poisson_ratio) * (1 + A.poisson_ratio) / ya +
                        2 * (2 - B.poisson_ratio) * (1 + B.poisson_ratio) / yb);
      try {
        const PairParameters& p = card.Pair(a, b);
        c.beta = HertzBeta(p.restitution);
        c.mu_s = p.static_friction;
        c.mu_k = p.kinetic_friction;
        c.mu_r = p.rolling_friction;
        c.cohesion = p.cohesion_energy_density_jm3;
        c.restitution = p.restitution;
        c.rolling_damping = p.rolling_damping_per_s;
        c.velocity_exponent = p.restitution_velocity_exponent;
        set_[a * n_ + b] = true;
      } catch (...) {
        // Pair absent from the card: only an error if a contact of this pair occurs.
      }
      table_[a * n_ + b] = c;
    }
}

ContactConstants ContactConstants::From(const PairCoefficients& c, double r_star, double m_star) {
  ContactConstants k;
  k.r_star = r_star;
  const double sr = std::sqrt(r_star), qr = std::sqrt(sr);
  k.kn0 = 4.0 / 3.0 * c.y_star * sr;
  k.kt0 = 8 * c.g_star * sr;
  // γ = −2√(5/6)β√(S m*) with S = S0·√(R*δ): γ = gamma0·δ^¼.
  k.gn0 = -2 * kSqrt56 * c.beta * std::sqrt(2 * c.y_star * m_star) * qr;
  k.gt0 = -2 * kSqrt56 * c.beta * std::sqrt(8 * c.g_star * m_star) * qr;
  k.mu_s = c.mu_s;
  k.mu_k = c.mu_k;
  k.mu_r = c.mu_r;
  k.cohesion_area = c.cohesion * kPi * 2 * r_star;
  k.rolling_viscous = c.rolling_damping * m_star * r_star * r_star;
  k.restitution = c.restitution;
  k.velocity_exponent = c.velocity_exponent;
  k.beta = c.beta;
  return k;
}

double ContactConstants::ImpactDampingScale(double vn) const {
  if (velocity_exponent == 0) return 1.0;
  const double v = std::clamp(std::abs(vn), 0.1, 10.0);
  const double e = std::clamp(restitution * std::pow(v, -velocity_exponent), 0.01, 0.99);
  return HertzBeta(e) / beta;
}

bool ContactModelOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (normal != "hertz") return fail("contact.normal must be 'hertz'");
  if (tangential != "history" && tangential != "off")
    return fail("contact.tangential must be history or off");
  if (rolling != "epsd2" && rolling != "off") return fail("contact.rolling must be epsd2 or off");
  if (cohesion != "sjkr" && cohesion != "off") return fail("contact.cohesion must be sjkr or off");
  return true;
}

}  // namespace burdencal::sim
