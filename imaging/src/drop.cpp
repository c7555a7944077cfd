// Coefficient of restitution from a drop-bounce track: see drop.h.
#include "burdencal/imaging/drop.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool DropOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(mm_per_px > 0) || !std::isfinite(mm_per_px))
    return fail(fmt::format("--mm-per-px must be a positive number (got {})", mm_per_px));
  if (!(exclude_frames >= 0)) return fail("exclude_frames must be >= 0");
  if (min_arc_frames < 4) return fail("min_arc_frames must be >= 4");
  if (!(drop_height_m >= 0)) return fail("--height-m must be >= 0");
  return true;
}

std::string DropSummary::BriefReport() const {
  std::string s = fmt::format("{} arcs, {} frames, a = {:.4f} ± {:.4f} m/s², rms {:.3f} px", arcs,
                              frames_used, accel_mps2, accel_u_mps2, residual_rms_px);
  for (size_t i = 0; i < impacts.size(); ++i)
    s += fmt::format(
        "\n impact {}: t = {:.5f} s, v_in = {:.4f}, v_out = {:.4f} m/s, e = {:.4f} ± {:.4f}", i + 1,
        impacts[i].t_s, impacts[i].v_in_mps, impacts[i].v_out_mps, impacts[i].cor,
        impacts[i].cor_u);
  return s;
}

namespace {

// State (y, v) moved by dt under ÿ = a − k|v|v (image y down), classical RK4 with steps no
// longer than h_max. Exact for k = 0.
void Propagate(double& y, double& v, double a, double k, double dt, double h_max) {
  if (dt == 0) return;
  const int n = std::max(1, static_cast<int>(std::ceil(std::abs(dt) / h_max)));
  const double h = dt / n;
  auto acc = [&](double vv) { return a - k * std::abs(vv) * vv; };
  for (int i = 0; i < n; ++i) {
    const double k1y = v, k1v = acc(v);
    const double k2y = v + 0.5 * h * k1v, k2v = acc(v + 0.5 * h * k1v);
    const double k3y = v + 0.5 * h * k2v, k3v = acc(v + 0.5 * h * k2v);
    const double k4y = v + h * k3v, k4v = acc(v + h * k3v);
    y += h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y);
    v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
  }
}

struct Arc {
  std::vector<double> t, y;
  double t_ref = 0;
  double y_min_obs = 0;      // highest observed point (smallest image y)
  bool apex_inside = false;  // the observed apex is not at either end of the arc
};

struct ArcModel {
  double t_ref, h_max;
  // Evaluates y and v at time t given arc parameters p = (y0, v0) and a, k.
  void At(const double* p, double a, double k, double t, double* y, double* v) const {
    double yy = p[0], vv = p[1];
    Propagate(yy, vv, a, k, t - t_ref, h_max);
    *y = yy;
    if (v) *v = vv;
  }
};

// Residuals of one arc: model y(t_i) − observed y_i, integrating outward from t_ref so that
// each sample costs one step from its neighbour.
struct ArcResidual {
  const Arc* arc;
  ArcModel model;
  bool operator()(double const* const* params, double* residuals) const {
    const double* p = params[0];
    const double a = params[1][0], k = params[2][0];
    const size_t n = arc->t.size();
    const size_t mid = std::lower_bound(arc->t.begin(), arc->t.end(), model.t_ref) - arc->t.begin();
    double y = p[0], v = p[1], t = model.t_ref;
    for (size_t i = mid; i < n; ++i) {
      Propagate(y, v, a, k, arc->t[i] - t, model.h_max);
      t = arc->t[i];
      residuals[i] = y - arc->y[i];
    }
    y = p[0], v = p[1], t = model.t_ref;
    for (size_t i = mid; i-- > 0;) {
      Propagate(y, v, a, k, arc->t[i] - t, model.h_max);
      t = arc->t[i];
      residuals[i] = y - arc->y[i];
    }
    return true;
  }
};

// The instant where the falling arc A meets the rising arc B (bisection on yA − yB).
double MeetTime(const ArcModel& ma, const double* pa, const ArcModel& mb, const double* pb,
                double a, double k, double lo, double hi) {
  auto f = [&](double t) {
    double ya, yb;
    ma.At(pa, a, k, t, &ya, nullptr);
    mb.At(pb, a, k, t, &yb, nullptr);
    return ya - yb;
  };
  double flo = f(lo), fhi = f(hi);
  if (flo > 0 || fhi < 0) {
    // No crossing in the gap (noise at a tiny bounce): take the end closer to crossing.
    return std::abs(flo) < std::abs(fhi) ? lo : hi;
  }
  for (int i = 0; i < 80; ++i) {
    const double m = 0.5 * (lo + hi);
    (f(m) < 0 ? lo : hi) = m;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

DropSummary MeasureDrop(const Track& track, const DropOptions& opt, const std::string& source) {
  std::string err;
  if (!opt.IsValid(&err)) throw InputError(source, err);
  std::vector<double> t, y;
  double radius = 0;
  for (const auto& p : track.points) {
    if (!p.found || p.touches_border) continue;  // a cut-off particle has a biased centre
    t.push_back(p.t_s);
    y.push_back(p.y_px);
    radius += p.radius_px;
  }
  if (t.size() < 10) throw InputError(source, "particle found in fewer than 10 frames");
  radius /= t.size();
  const double dt_frame =
      (t.back() - t.front()) /
      std::max<double>(1, track.points.back().frame - track.points.front().frame);
  // Bounces: local maxima of image y near the lowest level reached (the plate).
  const double y_low = *std::max_element(y.begin(), y.end());
  const double tol = std::max(3.0, 0.6 * radius);
  std::vector<size_t> bounces;
  for (size_t i = 1; i + 1 < y.size(); ++i) {
    if (y[i] < y_low - tol) continue;
    const size_t lo = i >= 2 ? i - 2 : 0, hi = std::min(y.size() - 1, i + 2);
    bool is_max = true;
    for (size_t j = lo; j <= hi; ++j) is_max &= (y[j] <= y[i]);
    // The particle must come down before and go up after.
    if (is_max && y[lo] < y[i] - 0.5 && y[hi] < y[i] - 0.5) {
      if (bounces.empty() || t[i] - t[bounces.back()] > 4 * dt_frame) bounces.push_back(i);
    }
  }
  if (bounces.empty())
    throw InputError(source, "no impact found: the particle never hits the plate in the clip");

  // Arcs between bounces, without the frames near each bounce.
  std::vector<Arc> arcs;
  const double excl = opt.exclude_frames * dt_frame + 1e-9;
  for (size_t b = 0; b <= bounces.size(); ++b) {
    const double t_start = b == 0 ? -1e300 : t[bounces[b - 1]] + excl;
    const double t_end = b == bounces.size() ? 1e300 : t[bounces[b]] - excl;
    Arc arc;
    for (size_t i = 0; i < t.size(); ++i)
      if (t[i] > t_start && t[i] < t_end) arc.t.push_back(t[i]), arc.y.push_back(y[i]);
    if (static_cast<int>(arc.t.size()) < opt.min_arc_frames) {
      if (b <= 1)
        throw InputError(source, fmt::format("arc {} has only {} frames; need {} to fit", b + 1,
                                             arc.t.size(), opt.min_arc_frames));
      break;  // later bounces too small to measure
    }
    arc.t_ref = 0.5 * (arc.t.front() + arc.t.back());
    const auto it = std::min_element(arc.y.begin(), arc.y.end());
    arc.y_min_obs = *it;
    const size_t k = it - arc.y.begin();
    arc.apex_inside = k > 1 && k + 2 < arc.y.size();
    arcs.push_back(std::move(arc));
  }
  if (arcs.size() < 2) throw InputError(source, "no outgoing arc after the first impact");

  // Start values: a parabola per arc. An arc that a parabola does not describe (two small
  // bounces merged because the second was not resolved, the particle at rest) ends the series.
  std::vector<std::array<double, 2>> p;
  std::vector<double> arc_rms, arc_a;
  for (const auto& arc : arcs) {
    Eigen::MatrixXd A(arc.t.size(), 3);
    Eigen::VectorXd bv(arc.t.size());
    for (size_t j = 0; j < arc.t.size(); ++j) {
      const double tau = arc.t[j] - arc.t_ref;
      A.row(j) << 1, tau, 0.5 * tau * tau;
      bv(j) = arc.y[j];
    }
    const Eigen::Vector3d c = A.colPivHouseholderQr().solve(bv);
    p.push_back({c[0], c[1]});
    arc_rms.push_back(std::sqrt((A * c - bv).squaredNorm() / arc.t.size()));
    arc_a.push_back(c[2]);
  }
  {
    std::vector<double> sorted = arc_rms;
    std::sort(sorted.begin(), sorted.end());
    const double med = sorted[sorted.size() / 2];
    for (size_t i = 1; i < arcs.size(); ++i) {
      // Rise of the arc: a hop lower than a quarter radius is not resolved as a free flight.
      const double rise = *std::max_element(arcs[i].y.begin(), arcs[i].y.end()) - arcs[i].y_min_obs;
      if (arc_rms[i] > std::max(4 * med, 0.5) || rise < std::max(2.0, 0.25 * radius)) {
        arcs.resize(i);
        p.resize(i);
        break;
      }
    }
  }
  if (arcs.size() < 2)
    throw InputError(source, "no outgoing arc after the first impact could be fitted");
  const double h_max = dt_frame / 4;
  double a = arc_a[0], k = 0;
  for (size_t i = 0; i < arcs.size(); ++i)
    if (arcs[i].t.size() > arcs[0].t.size()) a = arc_a[i];
  ceres::Problem problem;
  std::vector<ArcModel> models;
  for (const auto& arc : arcs) models.push_back({arc.t_ref, h_max});
  size_t n_res = 0;
  for (size_t i = 0; i < arcs.size(); ++i) {
    auto* cost = new ceres::DynamicNumericDiffCostFunction<ArcResidual, ceres::CENTRAL>(
        new ArcResidual{&arcs[i], models[i]});
    cost->AddParameterBlock(2);
    cost->AddParameterBlock(1);
    cost->AddParameterBlock(1);
    cost->SetNumResiduals(static_cast<int>(arcs[i].t.size()));
    problem.AddResidualBlock(cost, nullptr, {p[i].data(), &a, &k});
    n_res += arcs[i].t.size();
  }
  if (!opt.fit_drag)
    problem.SetParameterBlockConstant(&k);
  else if (!opt.drag_may_be_negative)
    problem.SetParameterLowerBound(&k, 0, 0.0);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 100;
  so.function_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (!summary.IsSolutionUsable())
    throw InputError(source, "trajectory fit failed: " + summary.message);

  const int n_par = static_cast<int>(2 * arcs.size() + 1 + (opt.fit_drag ? 1 : 0));
  const double s2 = 2 * summary.final_cost / std::max<double>(1, n_res - n_par);

  // Covariance of all free parameters, in one vector: arcs..., a, (k).
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(n_par, n_par);
  {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.null_space_rank = -1;
    ceres::Covariance covariance(co);
    std::vector<const double*> blocks;
    for (auto& pp : p) blocks.push_back(pp.data());
    blocks.push_back(&a);
    if (opt.fit_drag) blocks.push_back(&k);
    std::vector<std::pair<const double*, const double*>> pairs;
    for (auto* b1 : blocks)
      for (auto* b2 : blocks) pairs.emplace_back(b1, b2);
    if (covariance.Compute(pairs, &problem)) {
      std::vector<int> offset, size;
      int o = 0;
      for (size_t i = 0; i < blocks.size(); ++i) {
        const int sz = i < arcs.size() ? 2 : 1;
        offset.push_back(o);
        size.push_back(sz);
        o += sz;
      }
      for (size_t i = 0; i < blocks.size(); ++i)
        for (size_t j = 0; j < blocks.size(); ++j) {
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(size[i],
                                                                                   size[j]);
          covariance.GetCovarianceBlock(blocks[i], blocks[j], m.data());
          cov.block(offset[i], offset[j], size[i], size[j]) = m;
        }
    }
  }
  cov *= s2;

  // e for impact j as a function of the parameter vector, for the propagation of uncertainty.
  auto pack = [&]() {
    Eigen::VectorXd x(n_par);
    for (size_t i = 0; i < arcs.size(); ++i) x[2 * i] = p[i][0], x[2 * i + 1] = p[i][1];
    x[2 * arcs.size()] = a;
    if (opt.fit_drag) x[2 * arcs.size() + 1] = k;
    return x;
  };
  struct ImpactEval {
    double t, yc, vin, vout;
  };
  auto eval_impact = [&](const Eigen::VectorXd& x, size_t j) {
    const double aa = x[2 * arcs.size()];
    const double kk = opt.fit_drag ? x[2 * arcs.size() + 1] : k;
    const double pa[2] = {x[2 * j], x[2 * j + 1]}, pb[2] = {x[2 * j + 2], x[2 * j + 3]};
    const double lo = arcs[j].t.back(), hi = arcs[j + 1].t.front();
    const double tm = MeetTime(models[j], pa, models[j + 1], pb, aa, kk, lo, hi);
    ImpactEval e{tm, 0, 0, 0};
    double yb;
    models[j].At(pa, aa, kk, tm, &e.yc, &e.vin);
    models[j + 1].At(pb, aa, kk, tm, &yb, &e.vout);
    e.vout = -e.vout;
    return e;
  };

  DropSummary out;
  const double mps = opt.mm_per_px / 1000.0;
  const Eigen::VectorXd x0 = pack();
  for (size_t j = 0; j + 1 < arcs.size(); ++j) {
    const ImpactEval e0 = eval_impact(x0, j);
    if (!(e0.vin > 0) || !(e0.vout > 0)) continue;
    Impact imp;
    imp.t_s = e0.t;
    imp.v_in_mps = e0.vin * mps;
    imp.v_out_mps = e0.vout * mps;
    imp.cor = e0.vout / e0.vin;
    imp.contact_y_px = e0.yc;
    Eigen::VectorXd grad(n_par);
    for (int q = 0; q < n_par; ++q) {
      const double h = 1e-6 * std::max(1.0, std::abs(x0[q]));
      Eigen::VectorXd xp = x0, xm = x0;
      xp[q] += h;
      xm[q] -= h;
      const ImpactEval ep = eval_impact(xp, j), em = eval_impact(xm, j);
      grad[q] = (ep.vout / ep.vin - em.vout / em.vin) / (2 * h);
    }
    imp.cor_u = std::sqrt(std::max(0.0, grad.dot(cov * grad)));
    // Height ratio from observed apexes (independent of the fit).
    const double h_out = e0.yc - arcs[j + 1].y_min_obs;
    double h_in = arcs[j].apex_inside ? e0.yc - arcs[j].y_min_obs : 0.0;
    if (j == 0 && !arcs[j].apex_inside && opt.drop_height_m > 0) h_in = opt.drop_height_m / mps;
    if (h_in > 0 && h_out > 0 && arcs[j + 1].apex_inside)
      imp.cor_height_ratio = std::sqrt(h_out / h_in);
    out.impacts.push_back(imp);
  }
  if (out.impacts.empty())
    throw InputError(source, "no impact with a falling and a rising arc could be measured");
  out.accel_mps2 = a * mps;
  out.accel_u_mps2 = std::sqrt(std::max(0.0, cov(2 * arcs.size(), 2 * arcs.size()))) * mps;
  out.drag_per_m = k / mps;
  if (opt.fit_drag)
    out.drag_u_per_m =
        std::sqrt(std::max(0.0, cov(2 * arcs.size() + 1, 2 * arcs.size() + 1))) / mps;
  out.residual_rms_px = std::sqrt(2 * summary.final_cost / n_res);
  out.arcs = static_cast<int>(arcs.size());
  out.frames_used = static_cast<int>(n_res);
  return out;
}

}  // namespace burdencal::imaging
