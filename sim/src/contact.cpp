// Contact sub-models: see contact.h.
#include "burdencal/sim/contact.h"

#include <cmath>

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
        const double le = std::log(p.restitution);
        c.beta = le / std::sqrt(le * le + kPi * kPi);
        c.mu_s = p.static_friction;
        c.mu_r = p.rolling_friction;
        c.cohesion = p.cohesion_energy_density_jm3;
        c.restitution = p.restitution;
        set_[a * n_ + b] = true;
      } catch (...) {
        // Pair absent from the card: only an error if a contact of this pair occurs.
      }
      table_[a * n_ + b] = c;
    }
}

double NormalHertz::Calculate(const PairCoefficients& c, const ContactState& s, double* kt,
                              double* gamma_t) {
  const double sq = std::sqrt(s.r_star * s.delta);
  const double sn = 2 * c.y_star * sq, st = 8 * c.g_star * sq;
  const double kn = 4.0 / 3.0 * c.y_star * sq;
  const double gamma_n = -2 * kSqrt56 * c.beta * std::sqrt(sn * s.m_star);
  *kt = st;
  *gamma_t = -2 * kSqrt56 * c.beta * std::sqrt(st * s.m_star);
  return kn * s.delta - gamma_n * s.vn;
}

double NormalHertz::Energy(const PairCoefficients& c, double r_star, double delta) {
  return 8.0 / 15.0 * c.y_star * std::sqrt(r_star) * std::pow(delta, 2.5);
}

Vec3 TangentialHistory::Calculate(const PairCoefficients& c, const ContactState& s, double fn,
                                  double kt, double gamma_t, double dt, ContactHistory& h) {
  // Keep the spring in the tangent plane without changing its length (the contact rotates).
  const double len = h.shear.norm();
  h.shear -= h.shear.dot(s.n) * s.n;
  const double len2 = h.shear.norm();
  if (len2 > 0) h.shear *= len / len2;
  h.shear += s.vt * dt;
  const Vec3 spring = -kt * h.shear;
  const double cap = c.mu_s * std::max(fn, 0.0);
  const double f2 = spring.squaredNorm();
  if (f2 > cap * cap) {
    // Coulomb (Eq. 13): the spring is truncated to the friction limit; sliding, no damping.
    const double ratio = f2 > 0 ? cap / std::sqrt(f2) : 0.0;
    h.shear *= ratio;
    return spring * ratio;
  }
  return spring - gamma_t * s.vt;
}

Vec3 RollingEpsd2::Calculate(const PairCoefficients& c, const ContactState& s, double fn, double kt,
                             double dt, ContactHistory& h) {
  if (c.mu_r <= 0) return Vec3::Zero();
  // Torsion (rotation about the normal) does not contribute (LIGGGHTS torsionTorque off).
  const Vec3 wr = s.w_rel - s.w_rel.dot(s.n) * s.n;
  const double len = h.rolling.norm();
  h.rolling -= h.rolling.dot(s.n) * s.n;
  const double len2 = h.rolling.norm();
  if (len2 > 0) h.rolling *= len / len2;
  const double kr = kt * s.r_star * s.r_star;
  h.rolling -= kr * wr * dt;
  const double cap = c.mu_r * s.r_star * std::max(fn, 0.0);
  const double m = h.rolling.norm();
  if (m > cap) h.rolling *= (m > 0 ? cap / m : 0.0);
  return h.rolling;
}

double CohesionSjkr::Calculate(const PairCoefficients& c, const ContactState& s) {
  if (c.cohesion <= 0) return 0.0;
  // Contact area of two spheres of effective radius R* at overlap δ: π·(2R*δ).
  return -c.cohesion * kPi * 2 * s.r_star * s.delta;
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
