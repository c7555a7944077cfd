// The DEM world: see world.h.
#include "burdencal/sim/world.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>
#ifdef _OPENMP
#include <omp.h>
#endif

#include <fmt/format.h>

#include "burdencal/io/error.h"
#include "burdencal/sim/clump.h"
#include "burdencal/sim/step_restitution.h"

namespace burdencal::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;

// This thread's number in the current OpenMP team (0 outside one, or without OpenMP).
int ThreadId() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

// Whether a sphere centred at x is farther than `reach` from the funnel's surface, by two
// cheap tests: beyond its height range, or near its axis — inside the radius
// min(r0, r1) − reach / cos α the distance to the generating line is at least
// (min radius − ρ)·cos α > reach, α the funnel's angle from the axis.
bool FarFromFunnel(const FunnelWall& w, const Vec3& x, double reach) {
  if (x.z() <= w.z0 - reach || x.z() >= w.z1 + reach) return true;
  const double cos_a =
      (w.z1 - w.z0) / std::sqrt((w.z1 - w.z0) * (w.z1 - w.z0) + (w.r1 - w.r0) * (w.r1 - w.r0));
  const double rin = std::min(w.r0, w.r1) - reach / cos_a;
  const double dx = x.x() - w.x, dy = x.y() - w.y;
  return rin > 0 && dx * dx + dy * dy < rin * rin;
}

// Runs body(tid) on nt threads, or on this one when nt is 1. An OpenMP region costs a team
// set-up (an allocation and a barrier, some microseconds) even when its `if` clause is false,
// as much as a whole step of a single-particle scene; so a one-thread world never enters one.
template <class Body>
void OnThreads(int nt, const Body& body) {
  if (nt <= 1) return body(0);
#pragma omp parallel num_threads(nt)
  body(ThreadId());
}

// Thread tid's contiguous share [begin, end) of n items split over nt threads: the shares
// joined in thread order are 0 … n−1, so per-thread results join into the serial order.
std::pair<long, long> ThreadShare(long n, int tid, int nt) {
  return {n * tid / nt, n * (tid + 1) / nt};
}

// Rodrigues rotation of v about unit axis k by angle a.
Vec3 Rotate(const Vec3& v, const Vec3& k, double a) {
  return v * std::cos(a) + k.cross(v) * std::sin(a) + k * k.dot(v) * (1 - std::cos(a));
}
}  // namespace

bool SimOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(dt_s >= 0)) return fail("dt must be >= 0");
  if (!(rayleigh_fraction > 0 && rayleigh_fraction <= 0.5))
    return fail("rayleigh_fraction must be in (0, 0.5]");
  if (!(skin_fraction > 0 && skin_fraction <= 1)) return fail("skin_fraction must be in (0, 1]");
  if (!(youngs_scale > 0)) return fail("youngs_scale must be > 0");
  if (!(restitution_reference_speed_mps >= 0))
    return fail("restitution_reference_speed_mps must be >= 0");
  return contact.IsValid(error);
}

double RayleighTime(double radius, double density, double youngs, double poisson) {
  const double g = youngs / (2 * (1 + poisson));
  return kPi * radius * std::sqrt(density / g) / (0.1631 * poisson + 0.8766);
}

World::World(const MaterialCard& card, const SimOptions& options)
    : card_(card), opt_(options), table_(card, options.youngs_scale) {
  std::string err;
  if (!opt_.IsValid(&err)) throw InputError(card.file(), err);
  // The model choice is checked once, centrally; the force loops read flags.
  use_tangential_ = opt_.contact.tangential == "history";
  use_rolling_ = opt_.contact.rolling == "epsd2";
  use_cohesion_ = opt_.contact.cohesion == "sjkr";
  // The extensions cost nothing where no pair or material uses them.
  for (int a = 0; a < card.material_count(); ++a) {
    use_drag_ = use_drag_ || card.material(a).air_drag_per_m > 0;
    for (int b = 0; b < card.material_count(); ++b) {
      use_rolling_viscous_ =
          use_rolling_viscous_ || (table_.has(a, b) && table_(a, b).rolling_damping > 0);
      // A card's cohesion energy density is a statement that the pair is cohesive (LIGGGHTS's
      // cohesionEnergyDensity with `cohesion sjkr`): it acts without a separate switch.
      use_cohesion_ = use_cohesion_ || (table_.has(a, b) && table_(a, b).cohesion > 0);
      use_impact_damping_ =
          use_impact_damping_ || (table_.has(a, b) && table_(a, b).velocity_exponent != 0);
    }
  }
}

Vec3 World::BodyForce(double mass, int material, const Vec3& v) const {
  Vec3 f = mass * opt_.gravity;
  // Quadratic drag, F = −m k |v| v (issue #12's air_drag; k = 3 ρ_air C_d / (4 ρ d)).
  if (use_drag_) f -= (mass * card_.material(material).air_drag_per_m * v.norm()) * v;
  return f;
}

int World::SpeciesOf(int material, double radius, double mass) {
  for (size_t k = 0; k < species_list_.size(); ++k) {
    const Species& sp = species_list_[k];
    if (sp.material == material && sp.radius == radius && sp.mass == mass)
      return static_cast<int>(k);
  }
  // Each kind pair has its constants in a table built once; a size distribution needs classes.
  if (species_list_.size() >= 512)
    throw InputError(card_.file(),
                     "more than 512 distinct particle kinds (material, radius, mass): bin the "
                     "size distribution into classes");
  species_list_.push_back({material, radius, mass});
  return static_cast<int>(species_list_.size()) - 1;
}

int World::AddSphere(const SphereSpec& s) {
  if (s.material < 0 || s.material >= card_.material_count())
    throw InputError(card_.file(), "sphere material out of range");
  if (!(s.radius > 0)) throw InputError(card_.file(), "sphere radius must be > 0");
  const Material& m = card_.material(s.material);
  const double mass = 4.0 / 3.0 * kPi * std::pow(s.radius, 3) * m.density_kgm3;
  place_.push_back({s.x, s.radius});
  motion_.push_back({s.v, s.w});
  load_.push_back({Vec3::Zero(), Vec3::Zero()});
  m_.push_back(mass);
  inertia_.push_back(0.4 * mass * s.radius * s.radius);
  mat_.push_back(s.material);
  lock_.push_back(s.lock_rotation ? 1 : 0);
  body_.push_back(-1);
  offset_.push_back(Vec3::Zero());
  species_.push_back(SpeciesOf(s.material, s.radius, mass));
  NoteRadius(s.radius, m);
  return size() - 1;
}

void World::NoteRadius(double radius, const Material& m) {
  const double tr = RayleighTime(radius, m.density_kgm3, m.youngs_modulus_pa * opt_.youngs_scale,
                                 m.poisson_ratio);
  const double dt = opt_.dt_s > 0 ? opt_.dt_s : opt_.rayleigh_fraction * tr;
  dt_ = dt_ == 0 ? dt : std::min(dt_, dt);
  skin_ = std::max(skin_, opt_.skin_fraction * 2 * radius);
  dirty_ = true;
  forces_ready_ = false;
  pairs_checked_ = false;
}

int World::AddClump(const ClumpTemplate& t, const ClumpSpec& s) {
  if (s.material < 0 || s.material >= card_.material_count())
    throw InputError(card_.file(), "clump material out of range");
  if (t.spheres.empty()) throw InputError(card_.file(), "clump template has no spheres");
  const Material& m = card_.material(s.material);
  // Principal frame of the union's inertia tensor (template frame, about the union's centre).
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(t.union_props.inertia_per_density);
  Eigen::Matrix3d axes = eig.eigenvectors();
  if (axes.determinant() < 0) axes.col(2) = -axes.col(2);
  Clump c;
  c.mass = m.density_kgm3 * t.union_props.volume;
  c.inertia = m.density_kgm3 * eig.eigenvalues();
  c.q = (s.q * Eigen::Quaterniond(axes)).normalized();
  c.x = s.x;
  c.v = s.v;
  c.f = c.t = Vec3::Zero();
  // L = R I Rᵀ ω, held in the principal frame: l = I (Rᵀ ω).
  c.l_body = c.inertia.cwiseProduct(c.q.toRotationMatrix().transpose() * s.w);
  c.first = size();
  c.count = static_cast<int>(t.spheres.size());
  c.reach = 0;
  const int body = static_cast<int>(clumps_.size());
  clumps_.push_back(c);
  for (const auto& sp : t.spheres) {
    place_.push_back({Vec3::Zero(), sp.radius});
    motion_.push_back({Vec3::Zero(), Vec3::Zero()});
    load_.push_back({Vec3::Zero(), Vec3::Zero()});
    m_.push_back(c.mass);  // a member's contacts see the whole body's mass
    inertia_.push_back(0);
    mat_.push_back(s.material);
    lock_.push_back(0);
    body_.push_back(body);
    offset_.push_back(axes.transpose() * (sp.center - t.union_props.center));
    species_.push_back(SpeciesOf(s.material, sp.radius, c.mass));
    NoteRadius(sp.radius, m);
    clumps_.back().reach = std::max(clumps_.back().reach, offset_.back().norm() + sp.radius);
  }
  PlaceClumpSpheres(body);
  return body;
}

void World::PlaceClumpSpheres(int k) {
  const Clump& c = clumps_[k];
  const Eigen::Matrix3d rot = c.q.toRotationMatrix();
  const Vec3 omega = rot * c.l_body.cwiseQuotient(c.inertia);
  for (int i = c.first; i < c.first + c.count; ++i) {
    const Vec3 arm = rot * offset_[i];
    place_[i].x = c.x + arm;
    motion_[i].v = c.v + omega.cross(arm);
    motion_[i].w = omega;
  }
}

void World::MoveClumpSpheres(int k) {
  // After the closing kick only the body's velocities have changed: the members keep their
  // places, and their arms are read back from them.
  const Clump& c = clumps_[k];
  const Vec3 omega = clump_omega(k);
  for (int i = c.first; i < c.first + c.count; ++i) {
    motion_[i].v = c.v + omega.cross(place_[i].x - c.x);
    motion_[i].w = omega;
  }
}

Vec3 World::clump_omega(int k) const {
  const Clump& c = clumps_[k];
  return c.q.toRotationMatrix() * c.l_body.cwiseQuotient(c.inertia);
}

Eigen::Matrix3d World::clump_inertia_world(int k) const {
  const Clump& c = clumps_[k];
  const Eigen::Matrix3d rot = c.q.toRotationMatrix();
  return rot * c.inertia.asDiagonal() * rot.transpose();
}

Vec3 World::clump_angular_momentum(int k) const {
  return clumps_[k].q.toRotationMatrix() * clumps_[k].l_body;
}

int World::AddPlane(const PlaneWall& w) {
  PlaneWall p = w;
  p.normal.normalize();
  p.axis_u = (p.axis_u - p.axis_u.dot(p.normal) * p.normal).normalized();
  p.rot_axis.normalize();
  walls_.push_back(p);
  pairs_checked_ = false;
  return static_cast<int>(walls_.size()) - 1;
}

PlaneWall World::WallAt(int k, double t) const {
  PlaneWall p = walls_[k];
  if (p.omega != 0) {
    const double a = p.omega * t;
    p.normal = Rotate(p.normal, p.rot_axis, a);
    p.axis_u = Rotate(p.axis_u, p.rot_axis, a);
    p.point = p.pivot + Rotate(p.point - p.pivot, p.rot_axis, a);
  }
  if (p.velocity.squaredNorm() > 0) p.point += p.velocity * std::min(t, p.move_until);
  return p;
}

int World::AddFunnel(const FunnelWall& w) {
  if (!(w.r0 > 0 && w.r1 > 0 && w.z1 > w.z0))
    throw InputError(card_.file(), "funnel needs r0, r1 > 0 and z1 > z0");
  funnels_.push_back(w);
  pairs_checked_ = false;
  return static_cast<int>(funnels_.size()) - 1;
}

void World::RebuildNeighbours() {
  const int n = size();
  std::vector<PairIndex> fresh;
  if (n >= 2) {
    // The search runs over bodies — each free sphere, and each clump whose members are
    // contiguous — bounded by a sphere about the body's centre that holds every member. Two
    // members within rᵢ + rⱼ + skin lie in bodies whose centres are within reachA + reachB + skin,
    // so the list is the one a search over member spheres gives, at a fraction of its distance
    // checks: a cell of a 10 000-cone heap held ~60 member spheres, 27 cells of them per member.
    struct BodyRange {
      int first, count;
      Vec3 centre;
      double reach;
    };
    std::vector<BodyRange> bodies;
    size_t members = 0;
    for (const Clump& c : clumps_) members += c.count;
    bodies.reserve(clumps_.size() + (n - members));
    for (int i = 0; i < n;) {
      if (body_[i] < 0) {
        bodies.push_back({i, 1, place_[i].x, place_[i].r});
        ++i;
        continue;
      }
      const Clump& c = clumps_[body_[i]];
      bodies.push_back({c.first, c.count, c.x, c.reach});
      i = c.first + c.count;
    }
    const int nb = static_cast<int>(bodies.size());
    double rmax = 0;
    for (const auto& b : bodies) rmax = std::max(rmax, b.reach);
    const double cell = 2 * rmax + skin_;
    Vec3 lo = bodies[0].centre, hi = bodies[0].centre;
    for (const auto& b : bodies) lo = lo.cwiseMin(b.centre), hi = hi.cwiseMax(b.centre);
    const int nx = static_cast<int>((hi.x() - lo.x()) / cell) + 1;
    const int ny = static_cast<int>((hi.y() - lo.y()) / cell) + 1;
    const int nz = static_cast<int>((hi.z() - lo.z()) / cell) + 1;
    // Linked cells: head per cell, next per body (ascending order inside a cell).
    std::vector<int> head(static_cast<size_t>(nx) * ny * nz, -1), next(nb, -1), cidx(nb);
    std::vector<int> tail(head.size(), -1);
    for (int a = 0; a < nb; ++a) {
      const Vec3& x = bodies[a].centre;
      const int cx = std::min(nx - 1, static_cast<int>((x.x() - lo.x()) / cell));
      const int cy = std::min(ny - 1, static_cast<int>((x.y() - lo.y()) / cell));
      const int cz = std::min(nz - 1, static_cast<int>((x.z() - lo.z()) / cell));
      const int c = (cz * ny + cy) * nx + cx;
      cidx[a] = c;
      if (head[c] < 0)
        head[c] = a;
      else
        next[tail[c]] = a;
      tail[c] = a;
    }
    // Each thread searches one contiguous range of bodies (so of i) into its own list; the
    // lists joined in thread order are the serial list (sorted by (i, j)) for any thread count.
    const int nt = EffectiveThreads();
    std::vector<std::vector<PairIndex>> part(nt);
    const int ns = static_cast<int>(species_list_.size());
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      const int tid = ThreadId();
      std::vector<PairIndex>& mine = part[tid];
      std::vector<int> near;
      const auto [a0, a1] = ThreadShare(nb, tid, nt);
      for (int a = a0; a < a1; ++a) {
        const BodyRange& A = bodies[a];
        const int c = cidx[a];
        const int cx = c % nx, cy = (c / nx) % ny, cz = c / (nx * ny);
        near.clear();
        for (int dz = -1; dz <= 1; ++dz) {
          const int z = cz + dz;
          if (z < 0 || z >= nz) continue;
          for (int dy = -1; dy <= 1; ++dy) {
            const int y = cy + dy;
            if (y < 0 || y >= ny) continue;
            for (int dx = -1; dx <= 1; ++dx) {
              const int xq = cx + dx;
              if (xq < 0 || xq >= nx) continue;
              for (int b = head[(z * ny + y) * nx + xq]; b >= 0; b = next[b]) {
                if (b <= a) continue;
                const double cut = A.reach + bodies[b].reach + skin_;
                if ((A.centre - bodies[b].centre).squaredNorm() < cut * cut) near.push_back(b);
              }
            }
          }
        }
        // Bodies in ascending order hold ascending member ranges: the j of each i come sorted.
        std::sort(near.begin(), near.end());
        for (int i = A.first; i < A.first + A.count; ++i)
          for (int b : near)
            for (int j = bodies[b].first; j < bodies[b].first + bodies[b].count; ++j) {
              const double cut = place_[i].r + place_[j].r + skin_;
              if ((place_[i].x - place_[j].x).squaredNorm() < cut * cut)
                mine.push_back({i, j, species_[i] * ns + species_[j]});
            }
      }
    }
    size_t total = 0;
    for (const auto& v : part) total += v.size();
    fresh.reserve(total);
    for (const auto& v : part) fresh.insert(fresh.end(), v.begin(), v.end());
  }
  // Carry the histories of pairs that stay neighbours (both lists sorted by (i, j)).
  std::vector<ContactHistory> hist(fresh.size());
  std::vector<uint8_t> touch(fresh.size(), 0);
  auto before = [](const PairIndex& a, const PairIndex& b) {
    return a.i < b.i || (a.i == b.i && a.j < b.j);
  };
  const long nf = static_cast<long>(fresh.size());
  const int nt = EffectiveThreads();
#pragma omp parallel for num_threads(nt) if (nt > 1) schedule(static)
  for (int t = 0; t < nt; ++t) {
    const auto [q0, q1] = ThreadShare(nf, t, nt);
    if (q0 >= q1) continue;
    size_t k = std::lower_bound(pairs_.begin(), pairs_.end(), fresh[q0], before) - pairs_.begin();
    for (long q = q0; q < q1; ++q) {
      const PairIndex& p = fresh[q];
      while (k < pairs_.size() && before(pairs_[k], p)) ++k;
      if (k < pairs_.size() && pairs_[k].i == p.i && pairs_[k].j == p.j) {
        hist[q] = pair_hist_[k];
        touch[q] = pair_touch_[k];
      }
    }
  }
  pairs_.swap(fresh);
  pair_hist_.swap(hist);
  pair_touch_.swap(touch);
  x_at_build_.resize(n);
  for (int i = 0; i < n; ++i) x_at_build_[i] = place_[i].x;
  BuildWallLists();
  dirty_ = false;
}

void World::BuildWallLists() {
  // A sphere moves less than half the skin between builds (Step), so one farther than r + skin
  // from a fixed wall now cannot touch it before the next build.
  const int n = size(), np = static_cast<int>(walls_.size());
  wall_near_.assign(walls_.size() + funnels_.size(), {});
  for (int k = 0; k < np; ++k) {
    const PlaneWall& w = walls_[k];
    const bool moves = w.omega != 0 || w.velocity.squaredNorm() > 0;
    std::vector<int>& near = wall_near_[k];
    for (int i = 0; i < n; ++i)
      if (moves || (place_[i].x - w.point).dot(w.normal) < place_[i].r + skin_ || wall_touch_[k][i])
        near.push_back(i);
  }
  for (int k = 0; k < static_cast<int>(funnels_.size()); ++k) {
    // FunnelContact's rejection with the reach r + skin for r.
    std::vector<int>& near = wall_near_[np + k];
    for (int i = 0; i < n; ++i)
      if (!FarFromFunnel(funnels_[k], place_[i].x, place_[i].r + skin_) || wall_touch_[np + k][i])
        near.push_back(i);
  }
}

void World::CheckPairs() {
  // Every material pair that can meet must be in the card: checked once, before any force.
  std::vector<bool> used(card_.material_count(), false);
  for (int m : mat_) used[m] = true;
  auto need = [&](int a, int b) {
    if (!table_.has(a, b))
      throw InputError(card_.file(), fmt::format("pairs.{}-{} is missing", card_.material(a).name,
                                                 card_.material(b).name));
  };
  for (int a = 0; a < card_.material_count(); ++a) {
    if (!used[a]) continue;
    if (size() > 1)
      for (int b = 0; b < card_.material_count(); ++b)
        if (used[b]) need(a, b);
    for (const auto& w : walls_) need(a, w.material);
    for (const auto& f : funnels_) need(a, f.material);
  }
  // Contact constants of every kind pair and kind–wall-material pair, built once, with the
  // damping corrected for the step at the reference impact speed. The correction depends on
  // the pair's e and the step over the impact time scale only, so it is solved once per
  // material pair and 0.5 % bin of that ratio (a size distribution has up to 512 kinds).
  const int ns = static_cast<int>(species_list_.size()), nm = card_.material_count();
  pair_constants_.assign(static_cast<size_t>(ns) * ns, ContactConstants{});
  wall_constants_.assign(static_cast<size_t>(ns) * nm, ContactConstants{});
  std::map<std::tuple<int, int, long>, double> corrected_beta;
  auto constants = [&](int ma, int mb, double r_star, double m_star) {
    PairCoefficients c = table_(ma, mb);
    const double v_ref = opt_.restitution_reference_speed_mps;
    if (v_ref > 0) {
      const double ratio = dt_ / HertzImpactTimeScale(c.y_star, r_star, m_star, v_ref);
      const long bin = std::lround(std::log(ratio) / std::log1p(0.005));
      auto [it, fresh] = corrected_beta.try_emplace({ma, mb, bin}, 0.0);
      if (fresh) it->second = StepCorrectedBeta(c.restitution, std::pow(1.005, bin));
      c.beta = it->second;
    }
    return ContactConstants::From(c, r_star, m_star);
  };
  for (int a = 0; a < ns; ++a) {
    const Species& A = species_list_[a];
    for (int b = 0; b < ns; ++b) {
      const Species& B = species_list_[b];
      if (!table_.has(A.material, B.material)) continue;
      pair_constants_[a * ns + b] =
          constants(A.material, B.material, A.radius * B.radius / (A.radius + B.radius),
                    A.mass * B.mass / (A.mass + B.mass));
    }
    for (int w = 0; w < nm; ++w)
      if (table_.has(A.material, w))
        wall_constants_[a * nm + w] = constants(A.material, w, A.radius, A.mass);
  }
  const size_t nw = walls_.size() + funnels_.size();
  wall_hist_.assign(nw, std::vector<ContactHistory>(size()));
  wall_touch_.assign(nw, std::vector<uint8_t>(size(), 0));
  pairs_checked_ = true;
  dirty_ = true;  // the wall lists (BuildWallLists) follow the walls
}

void World::FindTouching(long begin, long end, std::vector<int>* touching) {
  touching->resize(end - begin);
  int* out = touching->data();
  long count = 0;
  for (long k = begin; k < end; ++k) {
    const PairIndex& p = pairs_[k];
    const Place& a = place_[p.i];
    const Place& b = place_[p.j];
    const double rs = a.r + b.r;
    const bool touch = (a.x - b.x).squaredNorm() < rs * rs;
    if (touch != static_cast<bool>(pair_touch_[k])) {
      // A contact begins with a fresh history or ends and loses it.
      pair_hist_[k] = ContactHistory{};
      pair_touch_[k] = touch;
    }
    // Branch-free append: whether a neighbour pair touches is close to a coin toss in a
    // packed bed, so a branch here would be mispredicted about half the time.
    out[count] = static_cast<int>(k);
    count += touch;
  }
  touching->resize(count);
}

// One contact of a ContactBlock (column m) with constants c; the switches as factors 1 or 0.
[[gnu::always_inline]] inline void World::ContactLane(int m, const ContactConstants& c, double dt,
                                                      double on_t, double on_r, double on_c,
                                                      double on_v, ContactBlock* b) {
  const V3 d = {b->d[0][m], b->d[1][m], b->d[2][m]};
  const double dist = std::sqrt(Dot(d, d));
  ContactState s;
  s.delta = b->ri[m] + b->rj[m] - dist;
  s.sqrt_delta = std::sqrt(s.delta);
  s.root4_delta = std::sqrt(s.sqrt_delta);
  s.n = (1.0 / dist) * d;
  const double cri = b->ri[m] - 0.5 * s.delta, crj = b->rj[m] - 0.5 * s.delta;
  const V3 wi = {b->wi[0][m], b->wi[1][m], b->wi[2][m]};
  const V3 wj = {b->wj[0][m], b->wj[1][m], b->wj[2][m]};
  const V3 dv = {b->dv[0][m], b->dv[1][m], b->dv[2][m]};
  const V3 vrel = dv - Cross(cri * wi + crj * wj, s.n);
  s.vn = Dot(vrel, s.n);
  s.vt = vrel - s.vn * s.n;
  s.w_rel = wi - wj;
  ContactHistory h;
  h.shear = {b->shear[0][m], b->shear[1][m], b->shear[2][m]};
  h.rolling = {b->roll[0][m], b->roll[1][m], b->roll[2][m]};
  h.sliding = b->sliding[m];
  s.damping = b->damping[m];
  double kt = 0, gt = 0;
  const double fn_hertz = NormalHertz::Calculate(c, s, &kt, &gt);
  // The Coulomb and rolling caps see the Hertz force alone; the cohesion pulls but does not
  // lower them (LIGGGHTS's `cohesion sjkr`, whose default tangential_reduce off keeps it out
  // of the tangential and rolling models' normal force).
  const double fn = fn_hertz + on_c * CohesionSjkr::Calculate(c, s);
  // With μr = 0 the rolling torque and its history stay zero (the cap is zero).
  const V3 ft = on_t * TangentialHistory::Calculate(c, s, fn_hertz, kt, gt, dt, h);
  const V3 mr = on_r * RollingEpsd2::Calculate(c, s, fn_hertz, kt, dt, h) +
                on_v * RollingViscous::Calculate(c, s);
  const V3 force = fn * s.n + ft;
  const V3 tq = Cross(-1.0 * s.n, ft);
  const V3 ti = cri * tq + mr, tj = crj * tq - mr;
  const V3 shear = on_t * h.shear, roll = on_r * h.rolling;
  b->shear[0][m] = shear.x, b->shear[1][m] = shear.y, b->shear[2][m] = shear.z;
  b->roll[0][m] = roll.x, b->roll[1][m] = roll.y, b->roll[2][m] = roll.z;
  b->sliding[m] = on_t * h.sliding;
  b->force[0][m] = force.x, b->force[1][m] = force.y, b->force[2][m] = force.z;
  b->torque_i[0][m] = ti.x, b->torque_i[1][m] = ti.y, b->torque_i[2][m] = ti.z;
  b->torque_j[0][m] = tj.x, b->torque_j[1][m] = tj.y, b->torque_j[2][m] = tj.z;
}

// One clone per instruction set, picked at load time; the loops run one contact per SIMD lane
// (with AVX-512, eight) over the block's arrays. Contraction into FMA is off for the sim
// library, so every clone gives the same bits.
__attribute__((target_clones("avx512f", "avx2", "default"))) void World::PairKernel(
    int count, double dt, bool tangential, bool rolling, bool cohesion, bool viscous,
    const ContactConstants* uniform, ContactBlock* b) {
  // The switches as factors 1 or 0: the switched-off pieces are computed and then dropped
  // (arithmetic, not branches, inside a vectorised loop).
  const double on_t = tangential ? 1.0 : 0.0, on_r = rolling ? 1.0 : 0.0;
  const double on_c = cohesion ? 1.0 : 0.0, on_v = viscous ? 1.0 : 0.0;
  // Each contact reads and writes only its own column: no dependences between iterations.
  if (uniform) {
    const ContactConstants c = *uniform;  // one kind pair for the whole block: broadcast
#pragma GCC ivdep
    for (int m = 0; m < count; ++m) ContactLane(m, c, dt, on_t, on_r, on_c, on_v, b);
  } else {
#pragma GCC ivdep
    for (int m = 0; m < count; ++m) {
      ContactConstants c;
      c.kn0 = b->kn0[m], c.gn0 = b->gn0[m], c.kt0 = b->kt0[m], c.gt0 = b->gt0[m];
      c.mu_s = b->mu_s[m], c.mu_k = b->mu_k[m], c.mu_r = b->mu_r[m], c.r_star = b->r_star[m];
      c.cohesion_area = b->cohesion_area[m];
      c.rolling_viscous = b->rolling_viscous[m];
      ContactLane(m, c, dt, on_t, on_r, on_c, on_v, b);
    }
  }
}

void World::SplitPairs(int nt) {
  // A pair costs about one unit for its touch test and nine more when it touches (measured:
  // touch test vs gather, kernel and scatter). Blocks of equal cost by the touching of the
  // last step keep both threads busy while a heap's contacts crowd into one end of the list.
  // The split is a function of the state, so a run still repeats for a fixed thread count.
  const long np = static_cast<long>(pairs_.size());
  long total = 0;
  for (long k = 0; k < np; ++k) total += 1 + 9 * pair_touch_[k];
  split_.assign(nt + 1, np);
  split_[0] = 0;
  long acc = 0;
  int t = 1;
  for (long k = 0; k < np && t < nt; ++k) {
    acc += 1 + 9 * pair_touch_[k];
    while (t < nt && acc * nt >= total * t) split_[t++] = k + 1;
  }
}

void World::PairForces(const std::vector<int>& touching, ContactBlock* b, Load* load) {
  const long n = static_cast<long>(touching.size());
  for (long first = 0; first < n; first += ContactBlock::kSize) {
    const int count = static_cast<int>(std::min<long>(ContactBlock::kSize, n - first));
    // Gather: the block's contacts into columns (the kernel then reads only contiguous data).
    bool uniform = true;
    for (int m = 0; m < count; ++m) {
      const int k = touching[first + m];
      const PairIndex& p = pairs_[k];
      const Place& pa = place_[p.i];
      const Place& pb = place_[p.j];
      const Motion& ma = motion_[p.i];
      const Motion& mb = motion_[p.j];
      ContactHistory& h = pair_hist_[k];
      const Vec3 d = pa.x - pb.x, dv = ma.v - mb.v;
      for (int q = 0; q < 3; ++q) {
        b->d[q][m] = d[q];
        b->dv[q][m] = dv[q];
        b->wi[q][m] = ma.w[q];
        b->wj[q][m] = mb.w[q];
      }
      if (use_impact_damping_ && h.damping == 0) {
        // First touch: the impact speed along the line of centres (spin adds none for spheres).
        h.damping = pair_constants_[p.constants].ImpactDampingScale(dv.dot(d) / d.norm());
      }
      b->damping[m] = use_impact_damping_ ? h.damping : 1.0;
      b->shear[0][m] = h.shear.x, b->shear[1][m] = h.shear.y, b->shear[2][m] = h.shear.z;
      b->roll[0][m] = h.rolling.x, b->roll[1][m] = h.rolling.y, b->roll[2][m] = h.rolling.z;
      b->sliding[m] = h.sliding;
      b->ri[m] = pa.r, b->rj[m] = pb.r;
      b->kind[m] = p.constants;
      uniform = uniform && p.constants == b->kind[0];
    }
    // Mostly one kind pair fills a block (one species, or its first row): the kernel then
    // broadcasts its constants instead of reading a column of each.
    if (!uniform)
      for (int m = 0; m < count; ++m) {
        const ContactConstants& c = pair_constants_[b->kind[m]];
        b->kn0[m] = c.kn0, b->gn0[m] = c.gn0, b->kt0[m] = c.kt0, b->gt0[m] = c.gt0;
        b->mu_s[m] = c.mu_s, b->mu_k[m] = c.mu_k, b->mu_r[m] = c.mu_r, b->r_star[m] = c.r_star;
        b->cohesion_area[m] = c.cohesion_area;
        b->rolling_viscous[m] = c.rolling_viscous;
      }
    PairKernel(count, dt_, use_tangential_, use_rolling_, use_cohesion_, use_rolling_viscous_,
               uniform ? &pair_constants_[b->kind[0]] : nullptr, b);
    // Scatter: histories back, and the sums onto the spheres in contact order (the same sums
    // for the same thread count).
    for (int m = 0; m < count; ++m) {
      const int k = touching[first + m];
      const PairIndex& p = pairs_[k];
      ContactHistory& h = pair_hist_[k];
      h.shear = {b->shear[0][m], b->shear[1][m], b->shear[2][m]};
      h.rolling = {b->roll[0][m], b->roll[1][m], b->roll[2][m]};
      h.sliding = b->sliding[m];
      Load& li = load[p.i];
      Load& lj = load[p.j];
      const Vec3 f(b->force[0][m], b->force[1][m], b->force[2][m]);
      li.f += f;
      lj.f -= f;
      li.t += Vec3(b->torque_i[0][m], b->torque_i[1][m], b->torque_i[2][m]);
      lj.t += Vec3(b->torque_j[0][m], b->torque_j[1][m], b->torque_j[2][m]);
    }
  }
}

bool World::WallContact(int k, int i, const PlaneWall& w) {
  const Vec3 rel = place_[i].x - w.point;
  const double dist = rel.dot(w.normal);
  const double delta = place_[i].r - dist;
  bool inside = delta > 0 && dist > -place_[i].r && time_ < w.active_until;
  if (inside && (w.half_u > 0 || w.half_v > 0)) {
    const Vec3 av = w.normal.cross(w.axis_u);
    inside = std::abs(rel.dot(w.axis_u)) <= w.half_u && std::abs(rel.dot(av)) <= w.half_v;
  }
  if (!inside) {
    if (wall_touch_[k][i]) wall_hist_[k][i] = ContactHistory{}, wall_touch_[k][i] = 0;
    return false;
  }
  ContactHistory& h = wall_hist_[k][i];
  wall_touch_[k][i] = 1;
  const ContactConstants& c = WallConstants(species_[i], w.material);
  ContactState s;
  s.delta = delta;
  s.sqrt_delta = std::sqrt(delta);
  s.root4_delta = std::sqrt(s.sqrt_delta);
  const Vec3& n = w.normal;
  s.n = ToV3(n);
  const double cri = place_[i].r - 0.5 * delta;
  const Vec3 contact = place_[i].x - cri * n;
  Vec3 vwall = time_ < w.move_until ? w.velocity : Vec3::Zero();
  if (w.omega != 0) vwall += w.omega * w.rot_axis.cross(contact - w.pivot);
  const Vec3 vrel = motion_[i].v - vwall - (cri * motion_[i].w).cross(n);
  s.vn = vrel.dot(n);
  s.vt = ToV3(vrel - s.vn * n);
  s.w_rel = ToV3(motion_[i].w - w.omega * w.rot_axis);
  if (use_impact_damping_) {
    if (h.damping == 0) h.damping = c.ImpactDampingScale(s.vn);
    s.damping = h.damping;
  }
  double kt = 0, gt = 0;
  // As between particles: the caps see the Hertz force alone (LIGGGHTS's sjkr default).
  const double fn_hertz = NormalHertz::Calculate(c, s, &kt, &gt);
  const double fn = use_cohesion_ ? fn_hertz + CohesionSjkr::Calculate(c, s) : fn_hertz;
  Vec3 ft = Vec3::Zero();
  if (use_tangential_) ft = ToVec3(TangentialHistory::Calculate(c, s, fn_hertz, kt, gt, dt_, h));
  load_[i].f += fn * n + ft;
  load_[i].t += cri * (-n.cross(ft));
  if (use_rolling_ && c.mu_r > 0)
    load_[i].t += ToVec3(RollingEpsd2::Calculate(c, s, fn_hertz, kt, dt_, h));
  if (use_rolling_viscous_ && c.rolling_viscous > 0)
    load_[i].t += ToVec3(RollingViscous::Calculate(c, s));
  return true;
}

bool World::FunnelContact(int k, int i) {
  const FunnelWall& w = funnels_[k];
  const int slot = static_cast<int>(walls_.size()) + k;
  ContactHistory& h = wall_hist_[slot][i];
  // Cheap rejection first: most spheres are far from the funnel most of the time.
  if (FarFromFunnel(w, place_[i].x, place_[i].r)) {
    if (wall_touch_[slot][i]) h = ContactHistory{}, wall_touch_[slot][i] = 0;
    return false;
  }
  // Closest point of the generating segment in the (ρ, z) half-plane of the sphere.
  const double dx = place_[i].x.x() - w.x, dy = place_[i].x.y() - w.y;
  const double rho = std::sqrt(dx * dx + dy * dy);
  const double sz = w.z1 - w.z0, sr = w.r1 - w.r0;
  double u = ((rho - w.r0) * sr + (place_[i].x.z() - w.z0) * sz) / (sr * sr + sz * sz);
  u = std::clamp(u, 0.0, 1.0);
  const double qr = w.r0 + u * sr, qz = w.z0 + u * sz;
  const double er = qr - rho, ez = qz - place_[i].x.z();  // from the sphere centre to the surface
  const double dist = std::sqrt(er * er + ez * ez);
  const bool inside_side = rho < qr + 1e-12;
  if (!(dist < place_[i].r) || !inside_side || rho < 1e-12) {
    if (wall_touch_[slot][i]) h = ContactHistory{}, wall_touch_[slot][i] = 0;
    return false;
  }
  const Vec3 radial(dx / rho, dy / rho, 0);
  const Vec3 to_wall = (er * radial + Vec3(0, 0, ez)) / dist;
  PlaneWall tangent;
  tangent.normal = -to_wall;
  tangent.point = place_[i].x + dist * to_wall;
  tangent.material = w.material;
  // Same contact law as a plane tangent to the funnel at the closest point (R* = r, m* = m).
  return WallContact(slot, i, tangent);
}

void World::ComputeForces() {
  forces_ready_ = true;
  if (!pairs_checked_) CheckPairs();
  if (dirty_) RebuildNeighbours();
  const int n = size();
  const int nt = EffectiveThreads();
  int touching = 0;
  const long np = static_cast<long>(pairs_.size());
  if (static_cast<int>(touching_.size()) != nt) touching_.assign(nt, {}), blocks_.resize(nt);
  if (nt == 1) {
    // One thread: pair forces go straight into the spheres' sums.
    for (int i = 0; i < n; ++i) {
      load_[i].f = body_[i] < 0 ? BodyForce(m_[i], mat_[i], motion_[i].v) : Vec3::Zero();
      load_[i].t = Vec3::Zero();
    }
    std::vector<int>& list = touching_[0];
    FindTouching(0, np, &list);
    PairForces(list, &blocks_[0], load_.data());
    touching = static_cast<int>(list.size());
  } else {
    if (static_cast<int>(load_buf_.size()) != nt || static_cast<int>(load_buf_[0].size()) != n)
      load_buf_.assign(nt, std::vector<Load>(n));
    SplitPairs(nt);
#pragma omp parallel num_threads(nt) reduction(+ : touching)
    {
      const int tid = ThreadId();
      std::vector<Load>& lb = load_buf_[tid];
      std::fill(lb.begin(), lb.end(), Load{Vec3::Zero(), Vec3::Zero()});
      // Each thread takes one contiguous block of pairs (see SplitPairs).
      const long begin = split_[tid], end = split_[tid + 1];
      std::vector<int>& list = touching_[tid];
      FindTouching(begin, end, &list);
      PairForces(list, &blocks_[tid], lb.data());
      touching += static_cast<int>(list.size());
    }
  }
  pair_contacts_ = touching;
  // Per sphere: the fixed-order reduction of the thread buffers (the same sums for the same
  // thread count), then its wall contacts — each sphere writes only its own force and torque,
  // so spheres split over threads freely.
  std::vector<PlaneWall>& planes = planes_now_;  // reused: no allocation per step
  planes.clear();
  for (int k = 0; k < static_cast<int>(walls_.size()); ++k) planes.push_back(WallAt(k, time_));
  const int nplanes = static_cast<int>(planes.size()), nfun = static_cast<int>(funnels_.size());
  int wall_touching = 0;
  // Each thread owns one contiguous range of spheres in every loop, so the loops need no
  // barriers between them.
  std::vector<int> wall_touching_of(nt, 0);
  OnThreads(nt, [&](int tid) {
    int& wall_touching = wall_touching_of[tid];
    const auto [i0, i1] = ThreadShare(n, tid, nt);
    if (nt > 1) {
      for (int i = i0; i < i1; ++i) {
        Vec3 f = body_[i] < 0 ? BodyForce(m_[i], mat_[i], motion_[i].v) : Vec3::Zero(),
             t = Vec3::Zero();
        for (int k = 0; k < nt; ++k) f += load_buf_[k][i].f, t += load_buf_[k][i].t;
        load_[i].f = f;
        load_[i].t = t;
      }
    }
    // Only the spheres within reach of a wall (wall_near_) are tested: most spheres are far
    // from most walls.
    auto mine = [&](int slot) {
      const std::vector<int>& near = wall_near_[slot];
      return std::make_pair(std::lower_bound(near.begin(), near.end(), i0),
                            std::lower_bound(near.begin(), near.end(), i1));
    };
    for (int k = 0; k < nplanes; ++k) {
      // Those still marked as touching go through the contact too: their history must reset.
      const PlaneWall& w = planes[k];
      const Vec3 p = w.point, nrm = w.normal;
      const uint8_t* touch = wall_touch_[k].data();
      const auto [first, last] = mine(k);
      for (auto it = first; it != last; ++it) {
        const int i = *it;
        if ((place_[i].x - p).dot(nrm) >= place_[i].r && !touch[i]) continue;
        wall_touching += WallContact(k, i, w);
      }
    }
    for (int k = 0; k < nfun; ++k) {
      const auto [first, last] = mine(nplanes + k);
      for (auto it = first; it != last; ++it) wall_touching += FunnelContact(k, *it);
    }
  });
  for (int t : wall_touching_of) wall_touching += t;
  wall_contacts_ = wall_touching;
  ClumpForces(nt);
}

void World::ClumpForces(int nt) {
  const int nc = clump_count();
  if (nc == 0) return;
#pragma omp parallel for num_threads(nt) if (nt > 1 && nc > 64) schedule(static)
  for (int k = 0; k < nc; ++k) {
    Clump& c = clumps_[k];
    Vec3 f = BodyForce(c.mass, mat_[c.first], c.v), t = Vec3::Zero();
    for (int i = c.first; i < c.first + c.count; ++i) {
      f += load_[i].f;
      t += (place_[i].x - c.x).cross(load_[i].f) + load_[i].t;
    }
    c.f = f;
    c.t = t;
  }
}

namespace {
// Free rotation of a rigid body about its principal axis k for time tau (Miller et al. 2002):
// the orientation turns by φ = tau·l_k/I_k about body axis k and the body-frame angular
// momentum turns by −φ about it (the world-frame momentum is unchanged).
// One sine and cosine of φ/2 serve both turns (cos φ = 1 − 2 sin²(φ/2), sin φ = 2 sin cos):
// a clump heap calls this five times per clump and step, and Eigen's angle-axis forms took a
// quarter of its time in trigonometry.
void FreeRotate(int k, double tau, const Vec3& inertia, Eigen::Quaterniond& q, Vec3& l) {
  const double phi = tau * l[k] / inertia[k];
  if (phi == 0) return;
  const double s = std::sin(0.5 * phi), c = std::cos(0.5 * phi);
  Eigen::Quaterniond turn(c, 0, 0, 0);
  turn.coeffs()[k] = s;  // coeffs() is (x, y, z, w)
  q = q * turn;
  const double cp = 1 - 2 * s * s, sp = 2 * s * c;
  const int a = (k + 1) % 3, b = (k + 2) % 3;
  const double la = l[a], lb = l[b];
  l[a] = cp * la + sp * lb;  // a turn by −φ about axis k
  l[b] = cp * lb - sp * la;
}
}  // namespace

void World::IntegrateClumpsFirstHalf(int nt) {
  const int nc = clump_count();
  const double h = 0.5 * dt_;
  if (nc == 0) return;
#pragma omp parallel for num_threads(nt) if (nt > 1 && nc > 64) schedule(static)
  for (int k = 0; k < nc; ++k) {
    Clump& c = clumps_[k];
    c.v += h * c.f / c.mass;
    c.l_body += h * (c.q.conjugate() * c.t);
    // Symmetric splitting R3(h/2) R2(h/2) R1(h) R2(h/2) R3(h/2) of the free rotor: symplectic,
    // time-reversible, and exact for a body spinning about one principal axis.
    FreeRotate(2, h, c.inertia, c.q, c.l_body);
    FreeRotate(1, h, c.inertia, c.q, c.l_body);
    FreeRotate(0, dt_, c.inertia, c.q, c.l_body);
    FreeRotate(1, h, c.inertia, c.q, c.l_body);
    FreeRotate(2, h, c.inertia, c.q, c.l_body);
    c.q.normalize();
    c.x += dt_ * c.v;
    PlaceClumpSpheres(k);
  }
}

std::vector<int> World::Coordination() const {
  std::vector<int> c(size(), 0);
  for (size_t k = 0; k < pairs_.size(); ++k)
    if (pair_touch_[k]) ++c[pairs_[k].i], ++c[pairs_[k].j];
  return c;
}

int World::particle_count() const {
  int free = 0;
  for (int b : body_) free += b < 0;
  return free + clump_count();
}

std::vector<int> World::ParticleIndex() const {
  std::vector<int> index(size());
  int free = 0;
  for (int i = 0; i < size(); ++i)
    if (body_[i] < 0) index[i] = free++;
  for (int i = 0; i < size(); ++i)
    if (body_[i] >= 0) index[i] = free + body_[i];
  return index;
}

std::vector<int> World::ParticleCoordination() const {
  const std::vector<int> index = ParticleIndex();
  std::vector<std::pair<int, int>> touching;
  for (size_t k = 0; k < pairs_.size(); ++k)
    if (pair_touch_[k]) {
      const PairIndex& p = pairs_[k];
      const int a = index[p.i], b = index[p.j];
      touching.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(touching.begin(), touching.end());
  touching.erase(std::unique(touching.begin(), touching.end()), touching.end());
  std::vector<int> c(particle_count(), 0);
  for (const auto& [a, b] : touching) ++c[a], ++c[b];
  return c;
}

double World::MaxSpeed() const {
  // Particle centres: a clump's members also carry ω × r, and a clump spinning in place about
  // its contact normal (Hertz–Mindlin and EPSD2 resist no twist, as in LIGGGHTS) would keep a
  // heap "moving" whose shape no longer changes; a sphere's spin never counted either.
  double m = 0;
  for (size_t i = 0; i < motion_.size(); ++i)
    if (body_[i] < 0) m = std::max(m, motion_[i].v.squaredNorm());
  for (const auto& c : clumps_) m = std::max(m, c.v.squaredNorm());
  return std::sqrt(m);
}

void World::Step() {
  if (dt_ == 0) throw InputError(card_.file(), "world has no particles");
  if (!forces_ready_) ComputeForces();
  const double h = 0.5 * dt_;
  const int n = size();
  const int nt = EffectiveThreads();
  // The largest displacement since the last neighbour build, taken in the same pass.
  const bool track = !x_at_build_.empty();
  if (kick_h_ != h || static_cast<int>(kick_.size()) != n) {
    // Per sphere the factors of the kick and the drift, zero where a sphere does not move on
    // its own (a clump's member, placed by its clump) or cannot turn: the loops below then
    // have no branches, and the same bits as dividing each step.
    kick_.resize(n);
    for (int i = 0; i < n; ++i) {
      const bool free = body_[i] < 0;
      kick_[i] = {free ? h / m_[i] : 0.0, free && !lock_[i] ? h / inertia_[i] : 0.0,
                  free ? dt_ : 0.0};
    }
    kick_h_ = h;
    free_runs_.clear();
    for (int i = 0; i < n; ++i)
      if (body_[i] < 0) {
        if (free_runs_.empty() || free_runs_.back().second != i) free_runs_.push_back({i, i});
        free_runs_.back().second = i + 1;
      }
  }
  // A thread's share of the free spheres: its contiguous share of all spheres, cut to the runs.
  auto over_free = [&](int tid, auto&& body) {
    const auto [i0, i1] = ThreadShare(n, tid, nt);
    for (const auto& [b, e] : free_runs_)
      for (long i = std::max<long>(b, i0), end = std::min<long>(e, i1); i < end; ++i) body(i);
  };
  // The sphere loops split into contiguous shares (OnThreads); each sphere is updated on its
  // own, and the largest displacement is a max, so any split gives the same bits.
  std::vector<double> max_disp2_of(nt, 0.0);
  // A member's displacement is taken after its clump has moved it (below); before, it is the
  // last step's, already checked then.
  OnThreads(nt, [&](int tid) {
    double m = 0;
    over_free(tid, [&](long i) {
      const Kick& k = kick_[i];
      motion_[i].v += k.v * load_[i].f;
      motion_[i].w += k.w * load_[i].t;
      place_[i].x += k.x * motion_[i].v;
      if (track) m = std::max(m, (place_[i].x - x_at_build_[i]).squaredNorm());
    });
    max_disp2_of[tid] = m;
  });
  double max_disp2 = *std::max_element(max_disp2_of.begin(), max_disp2_of.end());
  IntegrateClumpsFirstHalf(nt);
  if (track && clump_count() > 0) {
#pragma omp parallel for num_threads(nt) if (nt > 1) schedule(static) reduction(max : max_disp2)
    for (int i = 0; i < n; ++i)
      if (body_[i] >= 0)
        max_disp2 = std::max(max_disp2, (place_[i].x - x_at_build_[i]).squaredNorm());
  }
  if (4 * max_disp2 > skin_ * skin_) dirty_ = true;
  time_ += dt_;
  ComputeForces();
  OnThreads(nt, [&](int tid) {
    over_free(tid, [&](long i) {
      motion_[i].v += kick_[i].v * load_[i].f;
      motion_[i].w += kick_[i].w * load_[i].t;
    });
  });
  const int nc = clump_count();
  if (nc == 0) return;
#pragma omp parallel for num_threads(nt) if (nt > 1 && nc > 64) schedule(static)
  for (int k = 0; k < nc; ++k) {
    Clump& c = clumps_[k];
    c.v += h * c.f / c.mass;
    c.l_body += h * (c.q.conjugate() * c.t);
    MoveClumpSpheres(k);
  }
}

void World::Advance(double seconds) {
  const double end = time_ + seconds;
  while (time_ < end - 0.5 * dt_) Step();
}

double World::KineticEnergy() const {
  double e = 0;
  for (int i = 0; i < size(); ++i)
    if (body_[i] < 0)
      e +=
          0.5 * m_[i] * motion_[i].v.squaredNorm() + 0.5 * inertia_[i] * motion_[i].w.squaredNorm();
  for (const Clump& c : clumps_)
    e += 0.5 * c.mass * c.v.squaredNorm() + 0.5 * c.l_body.dot(c.l_body.cwiseQuotient(c.inertia));
  return e;
}

double World::PotentialEnergy() const {
  double e = 0;
  for (int i = 0; i < size(); ++i)
    if (body_[i] < 0) e -= m_[i] * opt_.gravity.dot(place_[i].x);
  for (const Clump& c : clumps_) e -= c.mass * opt_.gravity.dot(c.x);
  return e;
}

double World::ElasticEnergy() const {
  double e = 0;
  for (const auto& p : pairs_) {
    const int i = p.i, j = p.j;
    const double delta = place_[i].r + place_[j].r - (place_[i].x - place_[j].x).norm();
    if (delta > 0 && table_.has(mat_[i], mat_[j]))
      e += NormalHertz::Energy(table_(mat_[i], mat_[j]),
                               place_[i].r * place_[j].r / (place_[i].r + place_[j].r), delta);
  }
  for (int k = 0; k < static_cast<int>(walls_.size()); ++k) {
    const PlaneWall w = WallAt(k, time_);
    for (int i = 0; i < size(); ++i) {
      const double delta = place_[i].r - (place_[i].x - w.point).dot(w.normal);
      if (delta > 0 && table_.has(mat_[i], w.material))
        e += NormalHertz::Energy(table_(mat_[i], w.material), place_[i].r, delta);
    }
  }
  return e;
}

}  // namespace burdencal::sim
