// The calibration problem of a session: see problem.h.
#include "burdencal/calib/problem.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "burdencal/calib/run_database.h"
#include "burdencal/imaging/heap.h"
#include "burdencal/imaging/session.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/sim/card.h"
#include "burdencal/sim/clump.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::calib {

namespace {
constexpr double kPi = 3.14159265358979323846;
const std::set<std::string> kPairFields = {"static_friction", "rolling_friction", "restitution"};
constexpr double kMaxSizeWidth = 0.5;

double Positive(const json& o, const char* key, const std::string& mf, const std::string& at) {
  if (!o.contains(key) || !o[key].is_number())
    throw InputError(mf, fmt::format("{}.{} missing or not a number", at, key));
  const double v = o[key].get<double>();
  if (!(v > 0) || !std::isfinite(v))
    throw InputError(mf, fmt::format("{}.{} must be positive (got {})", at, key, v));
  return v;
}

// The card's key for the pair A-B (either order), or "" when the card has neither.
std::string PairKey(const json& card, const std::string& a, const std::string& b) {
  for (const std::string& k : {a + "-" + b, b + "-" + a})
    if (card["pairs"].contains(k)) return k;
  return "";
}
}  // namespace

json HeapExperiment::ExperimentJson() const {
  json j = {
      {"id", RunId()}, {"material", material}, {"surface", surface}, {"n_particles", n_particles}};
  if (funnel)
    j["funnel"] = {{"outlet_radius_m", funnel->outlet_radius_m},
                   {"outlet_height_m", funnel->outlet_height_m},
                   {"half_angle_deg", funnel->half_angle_deg},
                   {"top_radius_m", funnel->top_radius_m}};
  return j;
}

Eigen::VectorXd CalibrationProblem::Values(const Eigen::VectorXd& unit) const {
  Eigen::VectorXd v(free.size());
  for (size_t i = 0; i < free.size(); ++i) v[i] = free[i].lo + unit[i] * (free[i].hi - free[i].lo);
  return v;
}

json CalibrationProblem::CardAt(const Eigen::VectorXd& values) const {
  json c = card;
  for (size_t i = 0; i < free.size(); ++i) {
    if (free[i].aspect) {
      auto& shape = c["materials"][free[i].material]["shape"];
      shape["height_m"] = values[i] * shape["diameter_m"].get<double>();
    } else if (free[i].size_width) {
      auto& shape = c["materials"][free[i].material]["shape"];
      const json dist = SizeDistributionOfWidth(shape["diameter_m"].get<double>(), values[i]);
      if (dist.is_null())
        shape.erase("size_distribution");
      else
        shape["size_distribution"] = dist;
    } else {
      c[json::json_pointer(free[i].card_path)] = values[i];
    }
  }
  return c;
}

json CalibrationProblem::ParamsJson(const Eigen::VectorXd& values) const {
  json j = json::object();
  for (size_t i = 0; i < free.size(); ++i) j[free[i].name] = values[i];
  return j;
}

std::string CalibrationProblem::Fingerprint() const {
  json c = card;
  for (const auto& f : free) {
    if (f.aspect)
      c["materials"][f.material]["shape"].erase("height_m");
    else if (f.size_width)
      c["materials"][f.material]["shape"].erase("size_distribution");
    else
      c[json::json_pointer(f.card_path)] = nullptr;
  }
  if (kind_choice) c["materials"][kind_choice->material]["shape"].erase("kind");
  json j = {{"card", c}, {"free", json::array()}, {"heaps", json::array()}};
  for (const auto& f : free) j["free"].push_back({f.name, f.lo, f.hi});
  for (const auto& h : heaps) j["heaps"].push_back(h.ExperimentJson());
  if (kind_choice) j["kind_choice"] = {kind_choice->name, kind_choice->kinds};
  return RunKey(j, kHeapDemVersion);
}

bool FreeParameter::ActsOn(const HeapExperiment& h) const {
  auto of_heap = [&](const std::string& m) { return m == h.material || m == h.surface; };
  return OfMaterial() ? material == h.material : of_heap(pair_a) && of_heap(pair_b);
}

int ParticlesOfMass(const sim::MaterialCard& materials, int mi, double mass_kg) {
  const sim::Material& mat = materials.material(mi);
  double vp = kPi / 6 * std::pow(mat.diameter_m, 3);
  if (mat.shape != "sphere") {
    vp = sim::TemplateFor(materials, mi).union_props.volume;
  } else if (!mat.size_classes.empty()) {
    // The mean particle's volume: the classes' volumes weighted by their number fractions.
    const std::vector<double> n = mat.SizeClassNumberFractions();
    vp = 0;
    for (size_t k = 0; k < n.size(); ++k)
      vp += n[k] * kPi / 6 * std::pow(mat.size_classes[k].first, 3);
  }
  return static_cast<int>(std::lround(mass_kg / (mat.density_kgm3 * vp)));
}

json SizeDistributionOfWidth(double d, double w) {
  if (!(w > 0)) return nullptr;
  const double s = std::sqrt(3.0) * w;
  return json::array({{{"diameter_m", d * (1 - s)}, {"mass_fraction", 1.0 / 6}},
                      {{"diameter_m", d}, {"mass_fraction", 2.0 / 3}},
                      {{"diameter_m", d * (1 + s)}, {"mass_fraction", 1.0 / 6}}});
}

void CalibrationProblem::MarkFitted() {
  for (auto& h : heaps) {
    h.fitted = false;
    for (const auto& f : free) h.fitted |= f.ActsOn(h);
  }
}

CalibrationProblem CalibrationProblem::WithShapeKind(const std::string& kind) const {
  if (!kind_choice)
    throw InputError(manifest, fmt::format("no free shape kind to set to '{}'", kind));
  const ShapeKindChoice& c = *kind_choice;
  if (std::find(c.kinds.begin(), c.kinds.end(), kind) == c.kinds.end())
    throw InputError(manifest, fmt::format("fit.choices.{}: '{}' is not one of its kinds ({})",
                                           c.name, kind, fmt::join(c.kinds, ", ")));
  CalibrationProblem q = *this;
  q.kind_choice.reset();
  json& shape = q.card["materials"][c.material]["shape"];
  shape["kind"] = kind;
  if (kind == "sphere") {
    shape.erase("height_m"), shape.erase("n_spheres");
    q.free.erase(std::remove_if(
                     q.free.begin(), q.free.end(),
                     [&](const FreeParameter& f) { return f.aspect && f.material == c.material; }),
                 q.free.end());
  } else {
    shape.erase("size_distribution");  // a clump has one template
  }
  q.MarkFitted();
  return q;
}

HeapExperiment ParseHeapExperiment(const json& e, const sim::MaterialCard& materials,
                                   const std::string& mf, const std::string& dir) {
  HeapExperiment h;
  h.id = e.value("id", "");
  const std::string at = fmt::format("experiment '{}'", h.id);
  h.media = (fs::path(dir) / e.value("media", "")).string();
  if (!e.contains("material") || !e["material"].is_string())
    throw InputError(mf, at + ": field 'material' is missing (which material the heap is of)");
  h.material = e["material"].get<std::string>();
  const int mi = materials.MaterialIndex(h.material, at + ".material");
  h.surface = e.value("surface", h.material);
  materials.MaterialIndex(h.surface, at + ".surface");
  const sim::Material& mat = materials.material(mi);
  if (!(mat.diameter_m > 0))
    throw InputError(mf, fmt::format("materials.{}.shape.diameter_m is missing (the heap's "
                                     "particle size)",
                                     h.material));
  h.diameter_m = mat.diameter_m;
  if (e.contains("n_particles")) {
    const double n = Positive(e, "n_particles", mf, at);
    if (n < 10 || n > 200000 || n != std::floor(n))
      throw InputError(mf, at + ".n_particles must be a whole number in [10, 200000]");
    h.n_particles = static_cast<int>(n);
  } else if (e.contains("mass_kg")) {
    h.mass_kg = Positive(e, "mass_kg", mf, at);
    h.n_particles = ParticlesOfMass(materials, mi, h.mass_kg);
    if (h.n_particles < 10 || h.n_particles > 200000)
      throw InputError(mf, fmt::format("{}.mass_kg gives {} particles (10 to 200000 can be "
                                       "simulated)",
                                       at, h.n_particles));
  }  // neither: n_particles stays 0, the heap cannot be simulated (LoadProblem decides)
  if (e.contains("funnel")) {
    const json& f = e["funnel"];
    const std::string fa = at + ".funnel";
    sim::FunnelSpec s;
    s.outlet_radius_m = Positive(f, "outlet_diameter_mm", mf, fa) / 2000;
    s.outlet_height_m = Positive(f, "outlet_height_mm", mf, fa) / 1000;
    s.half_angle_deg = Positive(f, "half_angle_deg", mf, fa);
    s.top_radius_m = Positive(f, "top_diameter_mm", mf, fa) / 2000;
    std::string err;
    if (!s.IsValid(&err)) throw InputError(mf, at + ": " + err);
    if (s.outlet_radius_m < 1.5 * mat.diameter_m)
      throw InputError(mf, fmt::format("{}.funnel.outlet_diameter_mm = {:.0f} is below 3 "
                                       "particle diameters ({:.0f} mm): the outlet would jam",
                                       at, 2000 * s.outlet_radius_m, 3000 * mat.diameter_m));
    h.funnel = s;
  }
  if (e.contains("porosity")) {
    const json& q = e["porosity"];
    const std::string pa = at + ".porosity";
    if (!q.is_object())
      throw InputError(
          mf, pa + " must be an object {\"value\": P, \"u\": U[, \"box\": K or [K, ...]]}");
    h.porosity = Positive(q, "value", mf, pa);
    if (!(h.porosity < 1))
      throw InputError(mf, fmt::format("{}.value must be in (0, 1) (got {})", pa, h.porosity));
    h.porosity_u = Positive(q, "u", mf, pa);
    if (q.contains("box")) {
      // One beaker's box, or several beakers along the line read as their mean.
      const json& b = q["box"];
      const json boxes = b.is_array() ? b : json::array({b});
      if (boxes.empty())
        throw InputError(mf, pa + ".box must not be an empty list (leave it out for the mean of "
                                  "the five boxes)");
      for (const json& k : boxes) {
        if (!k.is_number_integer() || k.get<int>() < 0 || k.get<int>() > 4)
          throw InputError(mf, pa + ".box must be a whole number 0 to 4 (the bottom box, 0 at "
                                    "the axis) or a list of them");
        if (std::find(h.porosity_boxes.begin(), h.porosity_boxes.end(), k.get<int>()) !=
            h.porosity_boxes.end())
          throw InputError(mf, fmt::format("{}.box lists box {} twice", pa, k.get<int>()));
        h.porosity_boxes.push_back(k.get<int>());
      }
    }
    h.has_porosity = true;
    h.porosity_repeats = 1;
  }
  h.photo = imaging::HeapPhotoOptions(e, mf, h.id);
  return h;
}

HeapExperiment RepeatOf(const HeapExperiment& h, size_t k) {
  HeapExperiment r = h;
  r.id = h.repeat_ids.at(k);
  r.run_id = h.RunId();  // the same heaps as its condition's
  r.angle_deg = r.angle_left_deg = r.angle_right_deg = h.repeat_angle_deg.at(k);
  r.angle_u_deg = h.repeat_angle_u_deg.at(k);
  r.repeat_ids = {r.id};
  r.repeat_angle_deg = {r.angle_deg}, r.repeat_angle_u_deg = {r.angle_u_deg};
  const double v = k < h.repeat_porosity.size() ? h.repeat_porosity[k] : NAN;
  const double u = k < h.repeat_porosity_u.size() ? h.repeat_porosity_u[k] : NAN;
  r.repeat_porosity = {v}, r.repeat_porosity_u = {u};
  r.PoolPorosity();
  return r;
}

HeapExperiment RepeatsBut(const HeapExperiment& h, size_t k) {
  const size_t n = h.repeat_ids.size();
  if (n < 2 || k >= n) throw std::logic_error("RepeatsBut needs two or more repeats");
  HeapExperiment r = h;
  r.run_id = h.RunId();
  r.repeat_ids.clear(), r.repeat_angle_deg.clear(), r.repeat_angle_u_deg.clear();
  r.repeat_porosity.clear(), r.repeat_porosity_u.clear();
  double sum = 0, u2 = 0;
  for (size_t i = 0; i < n; ++i) {
    if (i == k) continue;
    r.repeat_ids.push_back(h.repeat_ids[i]);
    r.repeat_angle_deg.push_back(h.repeat_angle_deg[i]);
    r.repeat_angle_u_deg.push_back(h.repeat_angle_u_deg[i]);
    r.repeat_porosity.push_back(i < h.repeat_porosity.size() ? h.repeat_porosity[i] : NAN);
    r.repeat_porosity_u.push_back(i < h.repeat_porosity_u.size() ? h.repeat_porosity_u[i] : NAN);
    sum += h.repeat_angle_deg[i], u2 += h.repeat_angle_u_deg[i] * h.repeat_angle_u_deg[i];
  }
  r.id = r.repeat_ids.front();
  r.angle_deg = sum / (n - 1);
  r.angle_u_deg = std::sqrt(u2 / (n - 1));
  r.PoolPorosity();
  return r;
}

void HeapExperiment::PoolPorosity() {
  double sum = 0, u2 = 0;
  int n = 0;
  for (size_t k = 0; k < repeat_porosity.size(); ++k)
    if (std::isfinite(repeat_porosity[k]))
      sum += repeat_porosity[k], u2 += repeat_porosity_u[k] * repeat_porosity_u[k], ++n;
  has_porosity = n > 0;
  porosity_repeats = n;
  porosity = n ? sum / n : 0;
  porosity_u = n ? std::sqrt(u2 / n) : 0;
}

json HeapExperiment::PorosityBoxJson() const {
  if (porosity_boxes.empty()) return "mean";
  if (porosity_boxes.size() == 1) return porosity_boxes[0];
  return porosity_boxes;
}

double HeapExperiment::PorosityOfRun(const json& o) const {
  auto number = [](const json& v) { return v.is_number() ? v.get<double>() : NAN; };
  if (porosity_boxes.empty()) return o.contains("porosity_mean") ? number(o["porosity_mean"]) : NAN;
  if (!o.contains("bpd") || !o["bpd"].is_array()) return NAN;
  double sum = 0;
  for (int k : porosity_boxes) {
    const auto box = static_cast<size_t>(k);
    sum += o["bpd"].size() > box ? number(o["bpd"][box]) : NAN;
  }
  return sum / static_cast<double>(porosity_boxes.size());
}

imaging::HeapSummary MeasureHeapPhoto(HeapExperiment* h) {
  const imaging::HeapSummary s = imaging::MeasureHeap(h->media, h->photo);
  if (!(s.mm_per_px > 0))
    throw InputError(h->media, "the heap photo has no scale (give mm_per_px)");
  // The regression part only: the heap's left/right asymmetry is seed noise, which the fit
  // estimates from the DEM's own runs, and the same straight part reads the simulated heaps.
  h->angle_deg = s.angle_deg, h->angle_u_deg = s.angle_u_fit_deg;
  h->angle_left_deg = s.angle_left_deg, h->angle_right_deg = s.angle_right_deg;
  std::vector<std::pair<double, double>> prof;
  for (const auto& [x, z] : s.profile_px) prof.emplace_back(x * s.mm_per_px, z * s.mm_per_px);
  h->profile = BinProfile(prof, 1000 * h->diameter_m, 0.5 * s.base_px * s.mm_per_px);
  h->measured = true;
  return s;
}

CalibrationProblem LoadProblem(const std::string& dir, const json& measured) {
  CalibrationProblem p;
  p.session_dir = dir;
  p.manifest = (fs::path(dir) / "manifest.json").string();
  const std::string& mf = p.manifest;
  const json m = io::ReadJsonFile(p.manifest);
  if (!m.contains("materials") || !m["materials"].is_object() || m["materials"].empty())
    throw InputError(mf,
                     "field 'materials' is missing: a heap fit needs each material's "
                     "density_kgm3, youngs_modulus_pa, poisson_ratio and shape");
  p.card = {
      {"format", "burdencal.card/1"}, {"materials", m["materials"]}, {"pairs", json::object()}};
  p.provenance = json::object();
  // `known` first, then the session's own measurements over them.
  if (m.contains("known")) {
    if (!m["known"].is_object()) throw InputError(mf, "field 'known' must be an object of pairs");
    for (const auto& [pair, vals] : m["known"].items()) {
      if (!vals.is_object())
        throw InputError(mf, fmt::format("known.{} must be an object of values", pair));
      for (const auto& [field, v] : vals.items()) {
        if (!kPairFields.count(field))
          throw InputError(mf, fmt::format("known.{}.{}: unknown field (static_friction, "
                                           "rolling_friction, restitution)",
                                           pair, field));
        p.card["pairs"][pair][field] = v;
        p.provenance[fmt::format("pairs.{}.{}", pair, field)] = {{"source", "known"},
                                                                 {"from", "manifest.json"}};
      }
    }
  }
  if (measured.contains("pairs"))
    for (const auto& [pair, vals] : measured["pairs"].items()) {
      const auto dash = pair.find('-');
      std::string key = dash == std::string::npos
                            ? pair
                            : PairKey(p.card, pair.substr(0, dash), pair.substr(dash + 1));
      if (key.empty()) key = pair;
      for (const auto& [field, v] : vals.items()) {
        p.card["pairs"][key][field] = v;
        const std::string prov = fmt::format("pairs.{}.{}", pair, field);
        p.provenance[fmt::format("pairs.{}.{}", key, field)] = measured["provenance"].contains(prov)
                                                                   ? measured["provenance"][prov]
                                                                   : json{{"source", "measured"}};
      }
    }
  // The materials, validated in card form (errors name the manifest and the field).
  const sim::MaterialCard materials = sim::MaterialCard::FromJson(
      {{"format", "burdencal.card/1"}, {"materials", m["materials"]}}, mf);

  // Heap experiments.
  for (const auto& e : m.value("experiments", json::array())) {
    if (e.value("type", "") != "heap") continue;
    HeapExperiment h = ParseHeapExperiment(e, materials, mf, dir);
    const std::string at = fmt::format("experiment '{}'", h.id);
    const int mi = materials.MaterialIndex(h.material, at + ".material");
    const sim::Material& mat = materials.material(mi);
    try {
      const imaging::HeapSummary s = MeasureHeapPhoto(&h);
      // A heap taller than the funnel's outlet would have buried it: that photo is not of
      // this geometry. The default outlet sits 15 % above a 40° heap of this count.
      double z_outlet = 1e300;
      if (h.funnel) {
        z_outlet = h.funnel->outlet_height_m;
      } else if (h.n_particles > 0) {
        double vp = 0, fill = 0;
        if (mat.shape != "sphere") {
          const auto t = sim::TemplateFor(materials, mi);
          vp = t.union_props.volume, fill = 2 * sim::BoundingRadius(t);
        }
        z_outlet = sim::HeapGeometryFor(h.n_particles, h.diameter_m, vp, fill).z_orifice;
      }
      if (s.height_px * s.mm_per_px / 1000 > z_outlet)
        throw InputError(mf,
                         fmt::format("{}: the photographed heap ({:.0f} mm) is taller than "
                                     "the {} funnel's outlet ({:.0f} mm){}",
                                     at, s.height_px * s.mm_per_px, h.funnel ? "given" : "default",
                                     1000 * z_outlet, h.funnel ? "" : ": give its 'funnel'"));
    } catch (const InputError& err) {
      if (err.file() == mf) throw;
      h.error = err.what();
    }
    h.repeat_ids = {h.id};
    h.repeat_angle_deg = {h.angle_deg}, h.repeat_angle_u_deg = {h.angle_u_deg};
    h.repeat_porosity = {h.has_porosity ? h.porosity : NAN};
    h.repeat_porosity_u = {h.has_porosity ? h.porosity_u : NAN};
    // A repeat of an earlier condition joins it.
    HeapExperiment* same = nullptr;
    for (auto& q : p.heaps) {
      json a = q.ExperimentJson(), b = h.ExperimentJson();
      a.erase("id"), b.erase("id");
      if (a == b && q.measured && h.measured) same = &q;
    }
    if (!same) {
      p.heaps.push_back(h);
      continue;
    }
    const double n = static_cast<double>(same->repeat_ids.size());
    auto mix = [&](double a, double b) { return (a * n + b) / (n + 1); };
    same->angle_deg = mix(same->angle_deg, h.angle_deg);
    same->angle_left_deg = mix(same->angle_left_deg, h.angle_left_deg);
    same->angle_right_deg = mix(same->angle_right_deg, h.angle_right_deg);
    same->angle_u_deg =
        std::sqrt(mix(same->angle_u_deg * same->angle_u_deg, h.angle_u_deg * h.angle_u_deg));
    for (size_t b = 0; b < same->profile.h_mm.size(); ++b) {
      const double hb = b < h.profile.h_mm.size() ? h.profile.h_mm[b] : NAN;
      same->profile.h_mm[b] =
          std::isfinite(hb) ? mix(same->profile.h_mm[b], hb) : same->profile.h_mm[b];
    }
    if (h.has_porosity) {
      if (same->has_porosity && same->porosity_boxes != h.porosity_boxes)
        throw InputError(mf, fmt::format("{}.porosity.box differs from that of its repeat '{}' "
                                         "(one condition compares one set of boxes)",
                                         at, same->id));
      same->porosity_boxes = h.porosity_boxes;
    }
    same->repeat_ids.push_back(h.id);
    same->repeat_angle_deg.push_back(h.angle_deg);
    same->repeat_angle_u_deg.push_back(h.angle_u_deg);
    same->repeat_porosity.push_back(h.repeat_porosity[0]);
    same->repeat_porosity_u.push_back(h.repeat_porosity_u[0]);
    same->PoolPorosity();
  }

  // Free parameters.
  std::vector<std::string> names;
  const json fit = m.value("fit", json::object());
  const json bounds = fit.value("bounds", json::object());
  const bool explicit_free = fit.contains("free");
  if (explicit_free) {
    if (!fit["free"].is_array()) throw InputError(mf, "fit.free must be a list of names");
    for (const auto& n : fit["free"]) {
      if (!n.is_string()) throw InputError(mf, "fit.free must be a list of names");
      names.push_back(n.get<std::string>());
    }
  } else {
    for (const auto& h : p.heaps) {
      const std::string key = PairKey(p.card, h.material, h.material);
      if (!key.empty() && p.card["pairs"][key].contains("rolling_friction")) continue;
      const std::string name = h.material + "-" + h.material + ".rolling_friction";
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    }
  }
  // A material whose kind is free may have its aspect free whatever the manifest's kind.
  std::set<std::string> kind_free;
  for (const auto& name : names)
    if (name.size() > 11 && name.substr(name.size() - 11) == ".shape.kind")
      kind_free.insert(name.substr(0, name.size() - 11));
  const json choices = fit.value("choices", json::object());
  if (!choices.is_object()) throw InputError(mf, "fit.choices must be an object {NAME: [kinds]}");
  for (const auto& [name, v] : choices.items())
    if (std::find(names.begin(), names.end(), name) == names.end() ||
        name.find(".shape.kind") == std::string::npos)
      throw InputError(mf, fmt::format("fit.choices.{}: only a free MATERIAL.shape.kind (in "
                                       "fit.free) takes choices",
                                       name));
  for (const auto& name : names) {
    FreeParameter f;
    f.name = name;
    const auto dot = name.find('.');
    if (dot == std::string::npos)
      throw InputError(mf, fmt::format("fit.free: '{}' is not PAIR.field, MATERIAL.shape.aspect, "
                                       "MATERIAL.shape.size_width or MATERIAL.shape.kind",
                                       name));
    const std::string head = name.substr(0, dot), field = name.substr(dot + 1);
    if (field == "shape.aspect") {
      materials.MaterialIndex(head, "fit.free '" + name + "'");
      const std::string kind = m["materials"][head]["shape"].value("kind", "sphere");
      if (kind != "cylinder" && kind != "cone" && !kind_free.count(head))
        throw InputError(mf, fmt::format("fit.free '{}': materials.{}.shape.kind is {}; an aspect "
                                         "needs a cylinder or cone",
                                         name, head, kind));
      f.aspect = true, f.material = head;
    } else if (field == "shape.size_width") {
      materials.MaterialIndex(head, "fit.free '" + name + "'");
      const json& shape = m["materials"][head]["shape"];
      if (shape.value("kind", "sphere") != "sphere" || kind_free.count(head) ||
          shape.contains("size_distribution"))
        throw InputError(mf, fmt::format("fit.free '{}': a size width needs materials.{} of "
                                         "spheres of one size (kind sphere, no size_distribution)",
                                         name, head));
      f.size_width = true, f.material = head;
    } else if (field == "shape.kind") {
      materials.MaterialIndex(head, "fit.free '" + name + "'");
      if (p.kind_choice)
        throw InputError(mf, fmt::format("fit.free '{}': one free shape kind per session ('{}' "
                                         "is free already)",
                                         name, p.kind_choice->name));
      if (bounds.contains(name))
        throw InputError(mf, fmt::format("fit.bounds.{}: a shape kind has choices "
                                         "(fit.choices.{}), not bounds",
                                         name, name));
      ShapeKindChoice c{name, head, {"sphere", "cylinder", "cone"}};
      if (choices.contains(name)) {
        const json& k = choices[name];
        const std::string at = "fit.choices." + name;
        if (!k.is_array() || k.size() < 2)
          throw InputError(mf, at + " must list two or more of sphere, cylinder, cone");
        c.kinds.clear();
        for (const auto& x : k) {
          const std::string kind = x.is_string() ? x.get<std::string>() : x.dump();
          if (kind != "sphere" && kind != "cylinder" && kind != "cone")
            throw InputError(mf, fmt::format("{}: '{}' is not sphere, cylinder or cone", at, kind));
          if (std::find(c.kinds.begin(), c.kinds.end(), kind) != c.kinds.end())
            throw InputError(mf, fmt::format("{}: '{}' is listed twice", at, kind));
          c.kinds.push_back(kind);
        }
      }
      if (std::none_of(p.heaps.begin(), p.heaps.end(),
                       [&](const HeapExperiment& h) { return h.material == head && h.measured; }))
        throw InputError(mf, fmt::format("fit.free '{}': no measured heap of {} to decide its "
                                         "kind",
                                         name, head));
      p.kind_choice = c;
      continue;
    } else if (kPairFields.count(field)) {
      const auto dash = head.find('-');
      if (dash == std::string::npos)
        throw InputError(mf, fmt::format("fit.free '{}': '{}' is not a pair A-B", name, head));
      const std::string a = head.substr(0, dash), b = head.substr(dash + 1);
      materials.MaterialIndex(a, "fit.free '" + name + "'");
      materials.MaterialIndex(b, "fit.free '" + name + "'");
      std::string key = PairKey(p.card, a, b);
      if (key.empty()) key = head;
      f.card_path = fmt::format("/pairs/{}/{}", key, field);
      f.pair_a = a, f.pair_b = b;
      const std::string prov = fmt::format("pairs.{}.{}", key, field);
      if (p.provenance.contains(prov) && p.provenance[prov].value("source", "") == "measured") {
        f.has_prior = true;
        f.prior_value = p.card[json::json_pointer(f.card_path)].get<double>();
        f.prior_u = p.provenance[prov].value("u", 0.0);
        if (!(f.prior_u > 0))
          throw InputError(mf, fmt::format("fit.free '{}' was measured by this session without "
                                           "an uncertainty; it cannot serve as a prior",
                                           name));
      }
    } else {
      throw InputError(mf, fmt::format("fit.free '{}': unknown parameter '{}' (static_friction, "
                                       "rolling_friction, restitution, shape.aspect, "
                                       "shape.size_width, shape.kind)",
                                       name, field));
    }
    if (bounds.contains(name)) {
      const json& b = bounds[name];
      if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number())
        throw InputError(mf, fmt::format("fit.bounds.{} must be [lo, hi]", name));
      f.lo = b[0].get<double>(), f.hi = b[1].get<double>();
    } else if (!explicit_free && field == "rolling_friction") {
      f.lo = 0.0, f.hi = 0.8;
    } else {
      throw InputError(mf, fmt::format("fit.bounds.{} is missing (every free parameter needs "
                                       "[lo, hi])",
                                       name));
    }
    const bool restitution = field == "restitution";
    if (!(f.lo < f.hi) || !std::isfinite(f.lo) || !std::isfinite(f.hi) ||
        (f.aspect ? f.lo <= 0 : f.lo < 0) || (restitution && (f.lo <= 0 || f.hi > 1)) ||
        (f.size_width && f.hi > kMaxSizeWidth))
      throw InputError(
          mf, fmt::format("fit.bounds.{} = [{}, {}] is outside physics ({})", name, f.lo, f.hi,
                          f.aspect       ? "0 < lo < hi"
                          : restitution  ? "0 < lo < hi <= 1"
                          : f.size_width ? "0 <= lo < hi <= 0.5: the smallest class d (1 - "
                                           "sqrt(3) hi) stays above 0.13 d"
                                         : "0 <= lo < hi"));
    p.free.push_back(f);
  }
  p.MarkFitted();
  // A free kind decides its material's heaps even where nothing else is free on them.
  if (p.kind_choice)
    for (auto& h : p.heaps) h.fitted |= h.material == p.kind_choice->material;
  for (const auto& h : p.heaps)
    if (h.fitted && h.n_particles == 0)
      throw InputError(mf, fmt::format("experiment '{}': field 'n_particles' (or 'mass_kg') is "
                                       "needed to simulate the heap",
                                       h.id));
  // Every pair a heap touches must be in the card once the free values are set.
  const json full = p.CardAt(p.Values(Eigen::VectorXd::Constant(p.free.size(), 0.5)));
  for (const auto& h : p.heaps)
    for (const auto& [a, b] :
         {std::pair{h.material, h.material}, std::pair{h.material, h.surface}}) {
      const std::string key = PairKey(full, a, b);
      if (key.empty())
        throw InputError(mf, fmt::format("known.{}-{} is missing (heap '{}' needs its restitution, "
                                         "static and rolling friction)",
                                         a, b, h.id));
      for (const std::string field : {"restitution", "static_friction", "rolling_friction"})
        if (!full["pairs"][key].contains(field))
          throw InputError(mf, fmt::format("known.{}.{} is missing (needed by heap '{}'; or make "
                                           "it free)",
                                           key, field, h.id));
    }
  sim::MaterialCard::FromJson(full, mf);  // every value within physics
  return p;
}

json HeapRunCard(const json& full, const std::string& material, const std::string& surface) {
  json card = {
      {"format", "burdencal.card/1"}, {"materials", json::object()}, {"pairs", json::object()}};
  for (const auto& m : {material, surface}) card["materials"][m] = full["materials"][m];
  for (const auto& [key, v] : full["pairs"].items()) {
    const auto dash = key.find('-');
    const std::string a = key.substr(0, dash), b = key.substr(dash + 1);
    if (card["materials"].contains(a) && card["materials"].contains(b)) card["pairs"][key] = v;
  }
  return card;
}

double HeapRunRayleighFraction(const json& run_card, const std::string& material) {
  const sim::MaterialCard card = sim::MaterialCard::FromJson(run_card, "run card");
  return sim::HeapRayleighFraction(card, card.MaterialIndex(material, "experiment.material"));
}

json HeapRunInputs(const CalibrationProblem& p, const HeapExperiment& h,
                   const Eigen::VectorXd& values, uint64_t seed) {
  const json card = HeapRunCard(p.CardAt(values), h.material, h.surface);
  json experiment = h.ExperimentJson();
  // A weighed sample: its count at this point's particles (the same as the manifest's unless a
  // free value changes the particles' mean mass).
  if (h.mass_kg > 0) {
    const sim::MaterialCard m = sim::MaterialCard::FromJson(card, "run card");
    const int n = ParticlesOfMass(m, m.MaterialIndex(h.material, "experiment.material"), h.mass_kg);
    if (n < 10 || n > 200000)
      throw InputError(p.manifest, fmt::format("experiment '{}': mass_kg gives {} particles at "
                                               "{} (10 to 200000 can be simulated)",
                                               h.id, n, p.ParamsJson(values).dump()));
    experiment["n_particles"] = n;
  }
  json in = {{"card", card},
             {"experiment", experiment},
             {"params", h.fitted ? p.ParamsJson(values) : json::object()},
             {"seed", seed},
             {"rayleigh_fraction", HeapRunRayleighFraction(card, h.material)},
             {"views", 4},
             {"px_per_particle", 12}};
  // Before 2026-12-16 our DEM read a card's cohesion and left it off; the keys of cohesive runs
  // carry the model, so no database can hand out such a run as a cohesive one (the others'
  // keys are unchanged). Since 2026-12-24 the Coulomb and rolling caps of a cohesive contact
  // take the Hertz force alone, as LIGGGHTS's sjkr does ("sjkr" runs had them lowered by the
  // cohesion); cohesionless runs are bit for bit the same.
  for (const auto& [key, v] : in["card"]["pairs"].items())
    if (v.value("cohesion_energy_density_jm3", 0.0) > 0) in["cohesion"] = "sjkr, hertz caps";
  return in;
}

HeapDemRun SimulateHeapDem(const json& in, int threads) {
  HeapDemRun r{sim::MaterialCard::FromJson(in.at("card"), "run card"), {}, {}};
  const sim::MaterialCard& card = r.card;
  const json& e = in.at("experiment");
  sim::ScenarioOptions& o = r.options;
  o.material = card.MaterialIndex(e.at("material").get<std::string>(), "experiment.material");
  o.surface = card.MaterialIndex(e.at("surface").get<std::string>(), "experiment.surface");
  o.sim.rayleigh_fraction = in.at("rayleigh_fraction").get<double>();
  sim::HeapOptions ho;
  ho.n_particles = e.at("n_particles").get<int>();
  ho.seed = in.at("seed").get<uint64_t>();
  ho.threads = threads;
  if (e.contains("funnel")) {
    sim::FunnelSpec f;
    f.outlet_radius_m = e["funnel"]["outlet_radius_m"];
    f.outlet_height_m = e["funnel"]["outlet_height_m"];
    f.half_angle_deg = e["funnel"]["half_angle_deg"];
    f.top_radius_m = e["funnel"]["top_radius_m"];
    ho.funnel = f;
  }
  r.heap = sim::SimulateHeap(card, o, ho);
  if (!r.heap.at_rest)
    throw InputError("", fmt::format("the heap did not come to rest within {:.0f} s after the "
                                     "gate opened",
                                     ho.max_time_s));
  return r;
}

json MeasureHeapDem(const HeapDemRun& r, const json& in, int threads, const std::string& scratch) {
  const sim::HeapResult& hr = r.heap;
  const double d = sim::DiameterOf(r.card, r.options);
  const json bulk = HeapBulkJson(hr, d);
  if (bulk["funnel_jammed"])
    throw InputError("", fmt::format("the funnel jammed: {} of {} particles stayed above the "
                                     "outlet (an arch); no heap to compare",
                                     bulk["n_in_funnel"].get<int>(), hr.n_particles));
  HeapViewOptions vo;
  vo.dir = scratch;
  vo.views = in.value("views", 4);
  vo.px_per_particle = in.value("px_per_particle", 12.0);
  vo.max_height_m = hr.orifice_height_m;
  json obs = MeasureSimulatedHeap(hr.x, hr.radius, d, vo).ToJson();
  obs.update(bulk);
  obs["gate_to_rest_wall_s"] = hr.gate_to_rest_wall_s;
  obs["steps"] = hr.steps;
  obs["dt_s"] = hr.dt_s;
  obs["threads"] = threads;
  return obs;
}

json SimulateHeapRun(const json& in, int threads, const std::string& scratch) {
  return MeasureHeapDem(SimulateHeapDem(in, threads), in, threads, scratch);
}

}  // namespace burdencal::calib
