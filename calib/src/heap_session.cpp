// A virtual heap session with one heap effect hidden: see heap_session.h.
#include "burdencal/calib/heap_session.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>

#include "burdencal/calib/heap_observables.h"
#include "burdencal/calib/problem.h"
#include "burdencal/calib/validate.h"
#include "burdencal/datasets/lab.h"
#include "burdencal/datasets/side_view.h"
#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/json_fields.h"
#include "burdencal/sim/card.h"
#include "burdencal/sim/liggghts.h"
#include "burdencal/sim/scenarios.h"

namespace burdencal::calib {

namespace fs = std::filesystem;
using json = nlohmann::json;

const std::vector<std::string>& HeapSessionEffects() {
  static const std::vector<std::string> effects = {"cohesion", "wall_friction"};
  return effects;
}

const std::vector<std::string>& HeapSessionNamedEffects() {
  static const std::vector<std::string> effects = [] {
    std::vector<std::string> e = HeapSessionEffects();
    e.push_back("size_distribution");
    return e;
  }();
  return effects;
}

namespace {

// The photographs' scale: a 14 mm pellet spans 12 px, as in the heap fit's own side views.
constexpr double kMmPerPx = 14.0 / 12;
constexpr double kMuS = 0.4, kMuR = 0.2, kCor = 0.42;
constexpr double kDiameter = 0.014, kDensity = 3990;
// The hidden size distribution's width at strength 1 (relative sd of the diameter by mass; the
// thesis's Table 3 pellets span 10-16 mm), and the beakers' drainage error.
constexpr double kSizeWidth = 0.25, kBeakerU = 0.005;

}  // namespace

json SynthHeapSession(const json& spec, const std::string& out_dir, const std::string& file) {
  if (!spec.is_object()) throw InputError(file, "truth specification must be a JSON object");
  const auto seed = static_cast<uint64_t>(io::JsonNumber(spec, "seed", 1, 0, 1e13, file));
  const double strength = io::JsonNumber(spec, "strength", 1.0, 0.0, 2.0, file);
  const int threads = static_cast<int>(io::JsonNumber(spec, "threads", 2, 1, 256, file));
  const int repeats = static_cast<int>(io::JsonNumber(spec, "repeats", 3, 1, 5, file));
  const std::string engine = io::JsonChoice(spec, "engine", {"ours", "liggghts"}, "ours", file);
  const int np = static_cast<int>(io::JsonNumber(spec, "np", 2, 1, 64, file));
  // The seed's pick is a stream apart from the clip sessions'. A size distribution is hidden
  // only when named: it needs heaps of its own (weighed, deep enough for beakers), and joining
  // the pick would change what every earlier seed hides.
  const std::string asked = spec.value("hidden", std::string("none"));
  datasets::HiddenEffect(asked == "random" ? "none" : asked, seed, 29, HeapSessionNamedEffects(),
                         file);  // a known name
  const std::string hidden =
      asked == "size_distribution"
          ? asked
          : datasets::HiddenEffect(asked, seed, 29, HeapSessionEffects(), file);
  const bool spread = hidden == "size_distribution";
  // Checked before they are read: a string where a boolean belongs is a one-line error.
  for (const char* key : {"beakers", "weighed"})
    if (spec.contains(key) && !spec[key].is_boolean())
      throw InputError(file, fmt::format("field '{}' must be true or false", key));
  const bool beakers = spec.value("beakers", spread);
  const bool weighed = spec.value("weighed", spread);
  if (spread && !beakers)
    throw InputError(file,
                     "field 'beakers': a hidden size distribution shows in the heaps' "
                     "porosity; it needs beakers (true)");
  // The beakers' boxes: two along the line where a 3000-pellet heap holds its bulk (boxes 0
  // and 1, 0-10 cm from the axis; box 2 reads the flank's height) for a size distribution,
  // whose porosity shift (about 0.035 at w 0.3) is four fillings' scatter in one box (0.008) and
  // five in two boxes' mean (0.0065: their fillings correlate at 0.16); one otherwise.
  std::vector<int> beaker_boxes = spread ? std::vector<int>{0, 1} : std::vector<int>{0};
  if (spec.contains("beaker_boxes")) {
    const json& b = spec["beaker_boxes"];
    if (!b.is_array() || b.empty() || b.size() > 5)
      throw InputError(file, "field 'beaker_boxes' must be a list of 1 to 5 bottom boxes (0-4)");
    beaker_boxes.clear();
    for (const auto& k : b) {
      if (!k.is_number_integer() || k.get<int>() < 0 || k.get<int>() > 4 ||
          std::find(beaker_boxes.begin(), beaker_boxes.end(), k.get<int>()) != beaker_boxes.end())
        throw InputError(file,
                         "field 'beaker_boxes': each box must be a whole number 0 to 4, once");
      beaker_boxes.push_back(k.get<int>());
    }
  }
  std::vector<int> counts = spread ? std::vector<int>{3000} : std::vector<int>{300, 600};
  if (spec.contains("sizes")) {
    const json& z = spec["sizes"];
    if (!z.is_array() || z.empty() || z.size() > 4)
      throw InputError(file, "field 'sizes' must be a list of 1 to 4 particle counts");
    counts.clear();
    for (const auto& c : z) {
      if (!c.is_number_integer() || c.get<int>() < 50 || c.get<int>() > 20000)
        throw InputError(file, "field 'sizes': each count must be a whole number in [50, 20000]");
      counts.push_back(c.get<int>());
    }
  }

  const json pair = {{"restitution", kCor}, {"static_friction", kMuS}, {"rolling_friction", kMuR}};
  json card = {
      {"format", "burdencal.card/1"},
      {"materials",
       {{"pellet",
         {{"density_kgm3", 3990},
          {"youngs_modulus_pa", 5e7},
          {"poisson_ratio", 0.24},
          {"shape", {{"kind", "sphere"}, {"diameter_m", 0.014}}}}},
        {"steel", {{"density_kgm3", 7850}, {"youngs_modulus_pa", 2e11}, {"poisson_ratio", 0.3}}}}},
      {"pairs", {{"pellet-pellet", pair}, {"steel-pellet", pair}}}};
  // What the photos carry and the manifest does not.
  json hidden_pairs = json::object();
  if (hidden == "cohesion")
    hidden_pairs["pellet-pellet"]["cohesion_energy_density_jm3"] = 3.5e5 * strength;
  if (hidden == "wall_friction")
    hidden_pairs["steel-pellet"]["static_friction"] = kMuS - 0.15 * strength;
  for (const auto& [p, v] : hidden_pairs.items()) card["pairs"][p].update(v);
  json hidden_card_json = card;
  const double width = spread ? kSizeWidth * strength : 0.0;
  if (spread)
    hidden_card_json["materials"]["pellet"]["shape"]["size_distribution"] =
        SizeDistributionOfWidth(kDiameter, width);
  const sim::MaterialCard hidden_card =
      sim::MaterialCard::FromJson(hidden_card_json, "hidden card");
  // A weighed sample is the mass of `count` pellets of the card's size (what the manifest says);
  // the hidden heap holds as many of its own pellets as that mass makes.
  const double pellet_kg = kDensity * M_PI / 6 * std::pow(kDiameter, 3);

  const fs::path dir(out_dir);
  fs::create_directories(dir);
  json experiments = json::array(), heaps = json::array();
  std::vector<int> sizes;
  for (int c : counts) sizes.insert(sizes.end(), repeats, c);
  sim::ScenarioOptions o;
  o.material = hidden_card.MaterialIndex("pellet", "hidden card");
  o.surface = hidden_card.MaterialIndex("steel", "hidden card");
  o.sim.rayleigh_fraction = sim::HeapRayleighFraction(hidden_card, o.material);
  datasets::SideViewOptions vo;
  vo.mm_per_px = kMmPerPx;
  for (size_t k = 0; k < sizes.size(); ++k) {
    sim::HeapOptions h;
    const double mass_kg = sizes[k] * pellet_kg;
    h.n_particles = weighed ? ParticlesOfMass(hidden_card, o.material, mass_kg) : sizes[k];
    h.seed = 100 * seed + k;
    h.threads = threads;
    const sim::HeapResult hr = sim::SimulateHeap(hidden_card, o, h);
    if (!hr.at_rest)
      throw InputError(file, fmt::format("the hidden heap {} ({} pellets, seed {}) did not come "
                                         "to rest in {} s",
                                         k, sizes[k], h.seed, h.max_time_s));
    const std::string media = fmt::format("heap-{}/heap.png", k);
    fs::create_directories(dir / fmt::format("heap-{}", k));
    // With LIGGGHTS, the same filling, time step and step counts run by LIGGGHTS (our deck,
    // cohesion as its `cohesion sjkr`); its heap is the one photographed.
    const sim::HeapResult photographed = engine == "ours" ? hr : [&] {
      const fs::path lig = dir / ".truth" / fmt::format("liggghts-heap-{}", k);
      sim::WriteLiggghtsHeapDeck(hidden_card, o, hr, lig.string());
      RunLiggghtsDeck(lig.string(), "in.heap", np, "liggghts", "mpirun",
                      fmt::format("the hidden heap {} ({} pellets, seed {})", k, sizes[k], h.seed));
      return sim::ReadLiggghtsHeap(lig.string());
    }();
    // The camera beside the table sees the particles below the outlet.
    std::vector<Eigen::Vector3d> x;
    std::vector<double> r;
    for (size_t i = 0; i < photographed.x.size(); ++i)
      if (photographed.x[i].z() < hr.orifice_height_m)
        x.push_back(photographed.x[i]), r.push_back(photographed.radius[i]);
    datasets::RenderHeapSideView(x, r, vo, (dir / media).string());
    json e = {{"id", fmt::format("heap/p-{}", k)},
              {"type", "heap"},
              {"media", media},
              {"mm_per_px", kMmPerPx},
              {"material", "pellet"},
              {"surface", "steel"}};
    if (weighed)
      e["mass_kg"] = mass_kg;
    else
      e["n_particles"] = sizes[k];
    json truth_heap = {{"media", media},
                       {"n_particles", h.n_particles},
                       {"seed", h.seed},
                       {"n_photographed", x.size()}};
    if (beakers) {
      // Beakers buried along the bottom line (thesis §4.1.2, Eq. 14 by drainage): the bottom
      // boxes of the photographed heap (Eq. 15), each read with its own drainage error of sd
      // kBeakerU, seeded per photo (box 0's draw first, as before there were several), and
      // given as their mean with u kBeakerU / √n.
      const json bpd = HeapBulkJson(photographed, kDiameter)["bpd"];
      std::mt19937_64 rng(7100 + 100 * seed + k);
      double read = 0;
      json truth_boxes = json::array();
      for (int b : beaker_boxes) {
        const double porosity = bpd.at(b).get<double>();
        read += (porosity + kBeakerU * std::normal_distribution<double>(0, 1)(rng)) /
                static_cast<double>(beaker_boxes.size());
        truth_boxes.push_back(porosity);
      }
      const double n_beakers = static_cast<double>(beaker_boxes.size());
      e["porosity"] = {
          {"value", read},
          {"u", kBeakerU / std::sqrt(n_beakers)},
          {"box", beaker_boxes.size() == 1 ? json(beaker_boxes[0]) : json(beaker_boxes)}};
      truth_heap["porosity_box0"] = bpd.at(0).get<double>();
      truth_heap["porosity_boxes"] = truth_boxes;
    }
    if (weighed) truth_heap["mass_kg"] = mass_kg;
    experiments.push_back(e);
    heaps.push_back(truth_heap);
  }
  const json known_pair = {
      {"static_friction", kMuS}, {"rolling_friction", kMuR}, {"restitution", kCor}};
  const json manifest = {{"format", "burdencal.session/1"},
                         {"name", fmt::format("virtual heap session, seed {}{}", seed,
                                              engine == "ours" ? "" : ", LIGGGHTS heaps")},
                         {"materials", card["materials"]},
                         {"known", {{"pellet-pellet", known_pair}, {"pellet-steel", known_pair}}},
                         {"experiments", experiments}};
  io::WriteJsonAtomic(dir / "manifest.json", manifest);
  json truth = spec;
  truth.update({{"seed", seed},
                {"strength", strength},
                {"threads", threads},
                {"repeats", repeats},
                {"engine", engine},
                {"hidden", hidden},
                {"hidden_pairs", hidden_pairs},
                {"heaps", heaps}});
  if (spread) truth["size_width"] = width;
  if (spec.contains("sizes") || spread) truth["sizes"] = counts;
  if (spec.contains("beakers") || beakers) truth["beakers"] = beakers;
  if (beakers) truth["beaker_boxes"] = beaker_boxes;
  if (spec.contains("weighed") || weighed) truth["weighed"] = weighed;
  if (engine == "liggghts") truth["np"] = np;
  io::WriteJsonAtomic(dir / "truth.json", truth);
  return truth;
}

}  // namespace burdencal::calib
